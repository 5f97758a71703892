//! Checks shared by the calibration entry points: an input trajectory must have at least 3
//! poses, finite values and strictly increasing stamps; the error names the trajectory.

use rigcal_io::Trajectory;

/// Checks one input trajectory: at least 3 poses, finite, strictly increasing stamps.
pub fn check_trajectory(name: &str, t: &Trajectory) -> Result<(), String> {
    if t.stamps.len() != t.poses.len() {
        return Err(format!(
            "the {name} trajectory has {} stamps and {} poses: expected one pose per stamp",
            t.stamps.len(),
            t.poses.len()
        ));
    }
    if t.poses.len() < 3 {
        return Err(format!(
            "the {name} trajectory has {} pose(s): at least 3 are needed (and many more for a calibration)",
            t.poses.len()
        ));
    }
    for (k, (s, p)) in t.stamps.iter().zip(&t.poses).enumerate() {
        let q = p.rotation.quaternion();
        if !s.is_finite() || !p.translation.iter().chain(q.coords.iter()).all(|v| v.is_finite()) {
            return Err(format!("the {name} trajectory's pose {k} is not finite"));
        }
        if k > 0 && *s <= t.stamps[k - 1] {
            return Err(format!(
                "the {name} trajectory's stamp {s} (pose {k}) is not after the previous one, {}: expected strictly increasing stamps",
                t.stamps[k - 1]
            ));
        }
    }
    Ok(())
}
