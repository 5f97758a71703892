//! The LiDAR pose covariance at a time, shared by the refinement, the trajectory fusion and the
//! sliding window: the trajectory's own per-pose covariance (`[ω; v]`, right perturbation,
//! rad² and m²) of the first pose at or after `t` (the last pose after the end), or the
//! configured per-pose noise when the trajectory carries none.

use nalgebra::Matrix6;

/// The covariance of the LiDAR pose at `t` (seconds, LiDAR clock); see the module
/// documentation. `stamps` are the trajectory's, `covariances` its per-pose covariances if any.
pub fn lidar_pose_covariance_at(
    stamps: &[f64],
    covariances: Option<&[Matrix6<f64>]>,
    configured: &Matrix6<f64>,
    t: f64,
) -> Matrix6<f64> {
    match covariances {
        Some(c) if !c.is_empty() => c[stamps.partition_point(|&s| s < t).min(c.len() - 1)],
        _ => *configured,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pose_at_or_after_t_or_the_configured_noise() {
        let stamps = [0.0, 0.1, 0.2];
        let c: Vec<Matrix6<f64>> = (1..=3).map(|k| Matrix6::identity() * k as f64).collect();
        let configured = Matrix6::identity() * 9.0;
        assert_eq!(lidar_pose_covariance_at(&stamps, Some(&c), &configured, 0.05)[(0, 0)], 2.0);
        assert_eq!(lidar_pose_covariance_at(&stamps, Some(&c), &configured, 0.1)[(0, 0)], 2.0);
        assert_eq!(lidar_pose_covariance_at(&stamps, Some(&c), &configured, 5.0)[(0, 0)], 3.0);
        assert_eq!(lidar_pose_covariance_at(&stamps, Some(&[]), &configured, 0.1)[(0, 0)], 9.0);
        assert_eq!(lidar_pose_covariance_at(&stamps, None, &configured, 0.1)[(0, 0)], 9.0);
    }
}
