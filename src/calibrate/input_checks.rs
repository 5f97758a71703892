//! Checks shared by the calibration entry points: an input trajectory must have at least 3
//! poses, finite values and strictly increasing stamps; the error names the trajectory.

use rigcal_io::Trajectory;

/// Why an input trajectory cannot be used; `name` is the trajectory (`LiDAR`, `camera`).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TrajectoryCheckError {
    /// Not one pose per stamp.
    #[error("the {name} trajectory has {stamps} stamps and {poses} poses: expected one pose per stamp")]
    Lengths {
        /// The trajectory.
        name: String,
        /// Number of stamps.
        stamps: usize,
        /// Number of poses.
        poses: usize,
    },
    /// Fewer than 3 poses.
    #[error("the {name} trajectory has {poses} pose(s): at least 3 are needed (and many more for a calibration)")]
    TooFewPoses {
        /// The trajectory.
        name: String,
        /// Number of poses.
        poses: usize,
    },
    /// A stamp or pose is not finite.
    #[error("the {name} trajectory's pose {index} is not finite")]
    NonFinite {
        /// The trajectory.
        name: String,
        /// Index of the pose.
        index: usize,
    },
    /// A stamp is not after the previous one.
    #[error(
        "the {name} trajectory's stamp {stamp} (pose {index}) is not after the previous one, {previous}: expected strictly increasing stamps"
    )]
    NotIncreasing {
        /// The trajectory.
        name: String,
        /// Index of the pose.
        index: usize,
        /// Its stamp.
        stamp: f64,
        /// The previous pose's stamp.
        previous: f64,
    },
}

/// Checks one input trajectory: at least 3 poses, finite, strictly increasing stamps.
pub fn check_trajectory(name: &str, t: &Trajectory) -> Result<(), TrajectoryCheckError> {
    let name = || name.to_string();
    if t.stamps.len() != t.poses.len() {
        return Err(TrajectoryCheckError::Lengths { name: name(), stamps: t.stamps.len(), poses: t.poses.len() });
    }
    if t.poses.len() < 3 {
        return Err(TrajectoryCheckError::TooFewPoses { name: name(), poses: t.poses.len() });
    }
    for (k, (s, p)) in t.stamps.iter().zip(&t.poses).enumerate() {
        let q = p.rotation.quaternion();
        if !s.is_finite() || !p.translation.iter().chain(q.coords.iter()).all(|v| v.is_finite()) {
            return Err(TrajectoryCheckError::NonFinite { name: name(), index: k });
        }
        if k > 0 && *s <= t.stamps[k - 1] {
            return Err(TrajectoryCheckError::NotIncreasing {
                name: name(),
                index: k,
                stamp: *s,
                previous: t.stamps[k - 1],
            });
        }
    }
    Ok(())
}
