//! Point clouds (filled by the point-cloud reader work).
