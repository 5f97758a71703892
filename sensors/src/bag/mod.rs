//! MCAP / ROS 2 recordings (filled by the bag reader work).
