//! Per-point deskewing of a LiDAR frame with the IMU-propagated poses.
//!
//! # Math
//!
//! A point `p_l` (m, LiDAR frame) measured at time `t = t_s + τ` (frame start `t_s`, per-point
//! offset `τ`) is moved into the IMU frame at the frame's reference time `t_e` (the state's
//! time) with the IMU poses `T_world_imu(t)` of the propagation ([`super::imu_propagation::pose_at`],
//! linear between IMU steps) and the extrinsic `T_imu_lidar`:
//!
//! ```text
//! p_e = T_world_imu(t_e)⁻¹ · T_world_imu(t) · T_imu_lidar · p_l
//! ```
//!
//! Point times are rounded to 20 µs slots ([`TIME_BUCKET_S`]) so consecutive points share one
//! pose evaluation.
//!
//! Only the relative motion over the frame enters, so an error of the absolute pose cancels; an
//! error of the propagated velocity or rotation rate over the 0.1 s frame does not.

use super::imu_propagation::{pose_at, PoseSample};
use nalgebra::Vector3;
use rigcal_engine::SE3;

/// Point times are rounded to this slot (s) for the pose look-up: at most 10 µs off, i.e. below
/// 0.5 mm at 20 m range for 2 rad/s, far below the range noise.
pub const TIME_BUCKET_S: f64 = 2e-5;

/// Deskews `points` (LiDAR frame, m) measured at `frame_start + offsets[i]` seconds into the IMU
/// frame at `t_ref` (see the module documentation). Non-finite points are skipped; points
/// outside `range = [min, max]` (m, from the LiDAR origin) too.
pub fn deskew(
    points: &[Vector3<f32>],
    offsets: &[f32],
    frame_start: f64,
    t_ref: f64,
    poses: &[PoseSample],
    imu_lidar: &SE3,
    range: (f64, f64),
) -> Vec<Vector3<f64>> {
    let (min_range, max_range) = range;
    let (r_e, p_e) = pose_at(poses, t_ref);
    let r_e_inv = r_e.inverse();
    let (min2, max2) = (min_range * min_range, max_range * max_range);
    let mut out = Vec::with_capacity(points.len());
    // Points of one frame come (nearly) time-sorted; the pose is evaluated once per
    // `TIME_BUCKET_S` slot of offsets (at the slot's centre) and reused within it.
    let mut last_slot = i64::MIN;
    let mut rel = SE3::identity();
    for (p, &tau) in points.iter().zip(offsets) {
        let p = p.cast::<f64>();
        let n2 = p.norm_squared();
        if !n2.is_finite() || n2 < min2 || n2 > max2 {
            continue;
        }
        let slot = (f64::from(tau) / TIME_BUCKET_S).round() as i64;
        if slot != last_slot {
            let (r_t, p_t) = pose_at(poses, frame_start + slot as f64 * TIME_BUCKET_S);
            let world_imu_t = SE3::new(r_t, p_t);
            let e_world = SE3::new(r_e_inv, -(r_e_inv.act(&p_e)));
            rel = e_world.compose(&world_imu_t).compose(imu_lidar);
            last_slot = slot;
        }
        out.push(rel.act(&p));
    }
    out
}
