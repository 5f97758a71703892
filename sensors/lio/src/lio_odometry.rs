//! The per-frame LiDAR-inertial odometry loop: an iterated error-state Kalman filter (as
//! FAST-LIO2) over the IMU navigation state and biases, with point-to-plane scan-to-map
//! registration as its measurement.
//!
//! # State, frames, units
//!
//! State `x = (R, p, v, b_a, b_g)` at the frame's reference time `t_e = t_s + T` (frame start
//! `t_s`, scan period `T`): `T_world_imu = (R, p)` (m), world velocity `v` (m/s), biases
//! `b_a` (m/s²) and `b_g` (rad/s); error state `δx = [δθ; δp; δv; δb_a; δb_g]` (15, right
//! perturbation on `R`), covariance `P` ([`super::imu_propagation`]). LiDAR points are mapped to
//! the IMU by the fixed extrinsic `T_imu_lidar`; the output pose is
//! `T_world_lidar = T_world_imu · T_imu_lidar` at `t_e`.
//!
//! # Per frame
//!
//! 1. **Propagate** `(x, P)` with the IMU from the previous state time to `t_e`, recording the
//!    IMU poses ([`super::imu_propagation::propagate`]): the prior `(x̂, P̂)`.
//! 2. **Deskew** every point to the IMU frame at `t_e` ([`super::deskew`]) and **downsample** on
//!    a voxel grid ([`super::voxel_downsample`]): points `p_i` (m, IMU frame at `t_e`).
//! 3. **Update** (iterated, Gauss–Newton on the MAP cost): at iterate `x_k`, each `p_i` goes to
//!    `w_i = R_k p_i + p_k`, its local plane `(n_i, c_i)` is looked up in the map
//!    ([`super::local_map::LocalMap::plane`]), and
//!
//!    ```text
//!    r_i = n_iᵀ(w_i − c_i)                      (m, noise σ, Huber kernel with threshold kσ)
//!    H_i = [ −n_iᵀ R_k [p_i]×,  n_iᵀ,  0₁ₓ₉ ]   (∂r_i/∂δx, 1×15)
//!    e   = x_k ⊟ x̂,   J = ∂(x_k ⊞ δ ⊟ x̂)/∂δ = diag(Jr⁻¹(e_θ), I₁₂)
//!    A   = Jᵀ P̂⁻¹ J + Σ w_i H_iᵀ H_i / σ²        b = −Jᵀ P̂⁻¹ e − Σ w_i H_iᵀ r_i / σ²
//!    x_{k+1} = x_k ⊞ A⁻¹ b
//!    ```
//!
//!    (`w_i` the Huber weight; the planes are looked up again only after a step that moves the
//!    points by more than 2 cm), until the step is below the tolerances or after
//!    `max_iterations`; the posterior covariance is `P = A⁻¹`. Residuals above `max_residual`
//!    (m) are not used.
//! 4. **Map**: the deskewed points, downsampled at the map's spacing, are moved to the world with
//!    the posterior and added to the local map; far voxels are dropped.
//!
//! The first frame only builds the map (at the propagated pose of the known initial state).
//!
//! # Output covariance
//!
//! The 6×6 covariance of `T_world_lidar` in `[ω; v]`, right perturbation (docs/conventions.md):
//! `Σ = Ad(T_imu_lidar⁻¹) G P_pose Gᵀ Ad(T_imu_lidar⁻¹)ᵀ` with `G = diag(I, Rᵀ)` (the world
//! position error `δp` is `R v` in the body-frame tangent).
//!
//! # Smoother
//!
//! With [`LioOptions::smoother`] set, step 3 is followed by the sliding-window smoother
//! ([`super::smoother`]): the frame enters the window at the filter's posterior, the window is
//! solved on the engine, and the filter continues from (and the map is built at) the smoothed
//! newest state (the filter keeps its own covariance). A frame's estimate is final, with the
//! smoother's marginal covariance, when it leaves the window ([`LioOdometry::finish`] gives the
//! frames still in it theirs). Without it (the default) each filter estimate is final.

use super::deskew::deskew;
use super::error::LioError;
use super::imu_propagation::{block, propagate, ImuNoise, LioState, Matrix15, PoseSample, Vector15};
use super::local_map::{LocalMap, LocalMapOptions, Plane};
use super::smoother::{RegistrationSettings, Smoother, SmootherOptions};
use super::voxel_downsample::voxel_downsample;
use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3, Vector6};
use rigcal_engine::lie::hat;
use rigcal_engine::{SE3, SO3};
use rigcal_io::scan::LidarFrame;
use rigcal_io::{ImuSample, Trajectory};
use std::time::Instant;

/// An update step moving points by more than this (m) triggers a new association.
const REASSOCIATE_STEP_M: f64 = 0.02;
/// Lever arm (m) that turns a rotation step into a point displacement for that test.
const REASSOCIATE_LEVER_M: f64 = 10.0;

/// Options of the [`LioOdometry`] (metres, seconds, radians).
#[derive(Clone, Debug, PartialEq)]
pub struct LioOptions {
    /// `T_imu_lidar`.
    pub imu_lidar: SE3,
    /// IMU noise and gravity.
    pub noise: ImuNoise,
    /// Scan period `T`: the state of a frame is at `t_s + T`, s.
    pub scan_period_s: f64,
    /// Longest IMU gap bridged by holding a measurement, s.
    pub max_imu_gap_s: f64,
    /// Points nearer than this to the LiDAR are dropped, m.
    pub min_range_m: f64,
    /// Points farther than this from the LiDAR are dropped, m.
    pub max_range_m: f64,
    /// Voxel edge of the scan downsampling for registration, m.
    pub scan_voxel_size: f64,
    /// Voxel edge of the downsampling of the points added to the map, m.
    pub map_insert_voxel_size: f64,
    /// The local map.
    pub local_map: LocalMapOptions,
    /// Noise `σ` of one point-to-plane residual, m.
    pub point_sigma: f64,
    /// Huber threshold `k`, in units of `σ`.
    pub huber_k: f64,
    /// Residuals above this are not used, m.
    pub max_residual: f64,
    /// Most iterations of the update.
    pub max_iterations: usize,
    /// Stop when the rotation step is below this, rad.
    pub rotation_tolerance: f64,
    /// Stop when the translation step is below this, m.
    pub translation_tolerance: f64,
    /// Fewer correspondences than this: the frame keeps the IMU prediction.
    pub min_correspondences: usize,
    /// The sliding-window smoother behind the filter (`None`: the filter alone).
    pub smoother: Option<SmootherOptions>,
}

impl LioOptions {
    /// Defaults for a 10 Hz LiDAR with the extrinsic `imu_lidar` and IMU noise `noise`.
    pub fn new(imu_lidar: SE3, noise: ImuNoise) -> Self {
        Self {
            imu_lidar,
            noise,
            scan_period_s: 0.1,
            max_imu_gap_s: 0.05,
            min_range_m: 0.5,
            max_range_m: 100.0,
            scan_voxel_size: 0.5,
            map_insert_voxel_size: 0.2,
            local_map: LocalMapOptions::default(),
            point_sigma: 0.05,
            huber_k: 2.0,
            max_residual: 0.5,
            max_iterations: 5,
            rotation_tolerance: 1e-4,
            translation_tolerance: 1e-3,
            min_correspondences: 30,
            smoother: None,
        }
    }

    /// Checks the ranges of the options.
    pub fn validate(&self) -> Result<(), LioError> {
        let positive = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(LioError::InvalidOption { name, expected: "finite and > 0", value: v.to_string() })
            }
        };
        positive("scan_period_s", self.scan_period_s)?;
        positive("max_imu_gap_s", self.max_imu_gap_s)?;
        positive("max_range_m", self.max_range_m)?;
        positive("scan_voxel_size", self.scan_voxel_size)?;
        positive("map_insert_voxel_size", self.map_insert_voxel_size)?;
        positive("point_sigma", self.point_sigma)?;
        positive("huber_k", self.huber_k)?;
        positive("max_residual", self.max_residual)?;
        positive("rotation_tolerance", self.rotation_tolerance)?;
        positive("translation_tolerance", self.translation_tolerance)?;
        if !(self.min_range_m.is_finite() && self.min_range_m >= 0.0 && self.min_range_m < self.max_range_m) {
            return Err(LioError::InvalidOption {
                name: "min_range_m",
                expected: "finite, ≥ 0 and < max_range_m",
                value: self.min_range_m.to_string(),
            });
        }
        if self.max_iterations == 0 {
            return Err(LioError::InvalidOption { name: "max_iterations", expected: "≥ 1", value: "0".into() });
        }
        let n = &self.noise;
        for (name, v) in [
            ("noise.gyro_noise_density", n.gyro_noise_density),
            ("noise.accel_noise_density", n.accel_noise_density),
            ("noise.gyro_bias_random_walk", n.gyro_bias_random_walk),
            ("noise.accel_bias_random_walk", n.accel_bias_random_walk),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(LioError::InvalidOption { name, expected: "finite and ≥ 0", value: v.to_string() });
            }
        }
        if !n.gravity.iter().all(|g| g.is_finite()) {
            return Err(LioError::InvalidOption {
                name: "noise.gravity",
                expected: "finite",
                value: format!("{:?}", n.gravity),
            });
        }
        if let Some(s) = &self.smoother {
            s.validate()?;
        }
        self.local_map.validate()
    }
}

/// The odometry's estimate at one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameEstimate {
    /// Reference time `t_e = t_s + T` of the frame, s.
    pub stamp_s: f64,
    /// `T_world_lidar` at `t_e`.
    pub world_lidar: SE3,
    /// Covariance of `world_lidar`, `[ω; v]`, right perturbation (rad², m²).
    pub covariance: Matrix6<f64>,
    /// The full state at `t_e`.
    pub state: LioState,
    /// Its 15×15 covariance (`[δθ; δp; δv; δb_a; δb_g]`).
    pub state_covariance: Matrix15,
    /// Raw points of the frame.
    pub raw_points: usize,
    /// Points after deskewing and downsampling.
    pub scan_points: usize,
    /// Point-to-plane correspondences of the last iteration.
    pub correspondences: usize,
    /// Update iterations (0 for the first frame, or when the IMU prediction was kept).
    pub iterations: usize,
    /// Point-to-plane information `Σ w_i h_i h_iᵀ / σ²` of the last iteration over
    /// `[δθ; δp]` (zero without an update); see [`super::degeneracy`].
    pub information: Matrix6<f64>,
    /// Processing time of the frame, s.
    pub seconds: f64,
}

/// The LiDAR-inertial odometry (see the module documentation).
#[derive(Clone, Debug)]
pub struct LioOdometry {
    options: LioOptions,
    state: LioState,
    covariance: Matrix15,
    time: f64,
    imu: Vec<ImuSample>,
    map: LocalMap,
    last_frame: Option<f64>,
    estimates: Vec<FrameEstimate>,
    smoother: Option<Smoother>,
}

impl LioOdometry {
    /// An odometry starting from the known `state` with covariance `covariance` at `time_s`
    /// (seconds; at or before the first frame's reference time).
    pub fn new(options: LioOptions, state: LioState, covariance: Matrix15, time_s: f64) -> Result<Self, LioError> {
        options.validate()?;
        if !time_s.is_finite() {
            return Err(LioError::NonFinite { what: "initial time", stamp_s: time_s });
        }
        let finite = state.position.iter().chain(&state.velocity).chain(&state.bias_acc).chain(&state.bias_gyro);
        if !finite.copied().all(f64::is_finite) || !covariance.iter().all(|v| v.is_finite()) {
            return Err(LioError::NonFinite { what: "initial state", stamp_s: time_s });
        }
        let map = LocalMap::new(options.local_map.clone())?;
        let smoother = match &options.smoother {
            Some(s) => {
                let registration = RegistrationSettings {
                    point_sigma: options.point_sigma,
                    huber_k: options.huber_k,
                    max_residual: options.max_residual,
                    min_correspondences: options.min_correspondences,
                };
                Some(Smoother::new(s.clone(), registration, options.noise, options.max_imu_gap_s)?)
            }
            None => None,
        };
        Ok(Self {
            options,
            state,
            covariance,
            time: time_s,
            imu: Vec::new(),
            map,
            last_frame: None,
            estimates: vec![],
            smoother,
        })
    }

    /// The options.
    pub fn options(&self) -> &LioOptions {
        &self.options
    }

    /// The current state and its time (s).
    pub fn state(&self) -> (&LioState, f64) {
        (&self.state, self.time)
    }

    /// The local map.
    pub fn map(&self) -> &LocalMap {
        &self.map
    }

    /// The estimates of the frames processed so far.
    pub fn estimates(&self) -> &[FrameEstimate] {
        &self.estimates
    }

    /// Buffers one IMU sample (stamps must increase; values finite).
    pub fn push_imu(&mut self, sample: &ImuSample) -> Result<(), LioError> {
        if !sample.stamp.is_finite() {
            return Err(LioError::NonFinite { what: "IMU stamp", stamp_s: sample.stamp });
        }
        if !sample.angular_velocity.iter().chain(&sample.linear_acceleration).all(|v| v.is_finite()) {
            return Err(LioError::NonFinite { what: "IMU measurement", stamp_s: sample.stamp });
        }
        if let Some(last) = self.imu.last() {
            if sample.stamp <= last.stamp {
                return Err(LioError::NonMonotonicImu { previous_s: last.stamp, stamp_s: sample.stamp });
            }
        }
        self.imu.push(sample.clone());
        Ok(())
    }

    /// The LiDAR trajectory `T_world_lidar` at the frames' reference times, with covariances.
    pub fn trajectory(&self) -> Trajectory {
        Trajectory {
            stamps: self.estimates.iter().map(|e| e.stamp_s).collect(),
            poses: self.estimates.iter().map(|e| e.world_lidar).collect(),
            covariances: Some(self.estimates.iter().map(|e| e.covariance).collect()),
            frame_id: Some("world".into()),
            child_frame_id: Some("lidar".into()),
        }
    }

    /// Processes one LiDAR frame (the IMU up to its reference time must be buffered). On error
    /// the odometry is unchanged and may take the next frame.
    pub fn process(&mut self, frame: &LidarFrame) -> Result<&FrameEstimate, LioError> {
        let start = Instant::now();
        let o = &self.options;
        let t_s = frame.stamp_s;
        if !t_s.is_finite() {
            return Err(LioError::NonFinite { what: "LiDAR frame stamp", stamp_s: t_s });
        }
        if let Some(prev) = self.last_frame {
            if t_s <= prev {
                return Err(LioError::NonMonotonicScan { previous_s: prev, stamp_s: t_s });
            }
        }
        let t_e = t_s + o.scan_period_s;
        if t_e < self.time {
            return Err(LioError::NonMonotonicScan { previous_s: self.time, stamp_s: t_s });
        }
        if frame.points.len() != frame.time_offsets_s.len() {
            return Err(LioError::MalformedScan {
                stamp_s: t_s,
                reason: format!("{} points but {} time offsets", frame.points.len(), frame.time_offsets_s.len()),
            });
        }
        if let Some(bad) = frame
            .time_offsets_s
            .iter()
            .find(|&&d| !(d.is_finite() && d >= 0.0 && f64::from(d) <= 2.0 * o.scan_period_s))
        {
            return Err(LioError::MalformedScan {
                stamp_s: t_s,
                reason: format!("point time offset {bad} s outside [0, 2 × scan period]"),
            });
        }
        if frame.points.is_empty() {
            return Err(LioError::EmptyScan { stamp_s: t_s, raw: 0 });
        }

        // 1. Propagation.
        let mut prior = self.state;
        let mut p_prior = self.covariance;
        let mut poses: Vec<PoseSample> = Vec::with_capacity(32);
        if t_e > self.time {
            propagate(&mut prior, &mut p_prior, &self.imu, (self.time, t_e), &o.noise, o.max_imu_gap_s, &mut poses)?;
        } else {
            poses.push(PoseSample { t: t_e, rotation: prior.rotation, position: prior.position });
        }

        // 2. Deskew and downsample.
        let deskewed = deskew(
            &frame.points,
            &frame.time_offsets_s,
            t_s,
            t_e,
            &poses,
            &o.imu_lidar,
            (o.min_range_m, o.max_range_m),
        );
        if deskewed.is_empty() {
            return Err(LioError::EmptyScan { stamp_s: t_s, raw: frame.points.len() });
        }
        let scan = voxel_downsample(&deskewed, o.scan_voxel_size);

        // 3. Update.
        let (state, covariance, correspondences, iterations, information) = if self.map.is_empty() {
            (prior, p_prior, 0, 0, Matrix6::zeros())
        } else {
            self.update(&prior, &p_prior, &scan, t_s)?
        };

        // 3b. Smoother: the window moves the newest state and the older frames' estimates.
        let state = match self.smoother.as_mut() {
            Some(smoother) => {
                let step = smoother.add_frame(t_e, &state, &covariance, scan.clone(), &self.imu, &self.map)?;
                apply_smoother_step(&mut self.estimates, &step, &o.imu_lidar);
                step.window.last().map_or(state, |(_, s)| *s)
            }
            None => state,
        };

        // 4. Map.
        let to_map: Vec<Vector3<f64>> = voxel_downsample(&deskewed, o.map_insert_voxel_size)
            .iter()
            .map(|p| state.rotation.act(p) + state.position)
            .collect();
        self.map.insert(&to_map);
        if self.estimates.len().is_multiple_of(10) {
            self.map.remove_far(&state.position);
        }

        // Output.
        let cov_lidar = lidar_pose_covariance(&covariance, &state.rotation, &o.imu_lidar);
        let estimate = FrameEstimate {
            stamp_s: t_e,
            world_lidar: state.pose().compose(&o.imu_lidar),
            covariance: cov_lidar,
            state,
            state_covariance: covariance,
            raw_points: frame.points.len(),
            scan_points: scan.len(),
            correspondences,
            iterations,
            information,
            seconds: 0.0,
        };
        // Commit.
        self.state = state;
        self.covariance = covariance;
        self.time = t_e;
        self.last_frame = Some(t_s);
        let keep_from = self.imu.partition_point(|s| s.stamp < t_e - 2.0 * o.max_imu_gap_s);
        self.imu.drain(..keep_from);
        self.estimates.push(estimate);
        let last = self.estimates.last_mut().expect("just pushed");
        last.seconds = start.elapsed().as_secs_f64();
        Ok(last)
    }

    /// Gives the frames still in the smoother's window their smoother covariance (call once
    /// after the last frame; nothing to do without a smoother).
    pub fn finish(&mut self) -> Result<(), LioError> {
        let Some(smoother) = &self.smoother else { return Ok(()) };
        for (index, cov) in smoother.window_covariances()? {
            if let Some(e) = self.estimates.get_mut(index as usize) {
                e.state_covariance = cov;
                e.covariance = lidar_pose_covariance(&cov, &e.state.rotation, &self.options.imu_lidar);
            }
        }
        Ok(())
    }

    /// The smoother, when enabled.
    pub fn smoother(&self) -> Option<&Smoother> {
        self.smoother.as_ref()
    }

    /// The iterated update (step 3 of the module documentation): posterior state, covariance,
    /// correspondences, iterations and the point-to-plane information of the last iteration.
    fn update(
        &self,
        prior: &LioState,
        p_prior: &Matrix15,
        scan: &[Vector3<f64>],
        t_s: f64,
    ) -> Result<(LioState, Matrix15, usize, usize, Matrix6<f64>), LioError> {
        let o = &self.options;
        let info_prior = p_prior.cholesky().ok_or(LioError::Singular { stamp_s: t_s })?.inverse();
        let inv_s2 = 1.0 / (o.point_sigma * o.point_sigma);
        let mut x = *prior;
        let mut a = info_prior;
        let mut used = 0;
        let mut iterations = 0;
        let mut information = Matrix6::zeros();
        // Planes of the last association; re-associate while the iterate still moves by more
        // than `REASSOCIATE_STEP_M` (at the map's scale a plane stays the same below that).
        let mut planes: Vec<Option<Plane>> = vec![None; scan.len()];
        let mut reassociate = true;
        for it in 0..o.max_iterations {
            iterations = it + 1;
            let r = x.rotation.matrix();
            if reassociate {
                for (plane, p) in planes.iter_mut().zip(scan) {
                    *plane = self.map.plane(&(r * p + x.position));
                }
            }
            let mut hth = Matrix6::<f64>::zeros();
            let mut htr = Vector6::<f64>::zeros();
            let mut count = 0;
            for (plane, p) in planes.iter().zip(scan) {
                let Some(plane) = plane else { continue };
                let w = r * p + x.position;
                let res = plane.normal.dot(&(w - plane.point));
                if res.abs() > o.max_residual {
                    continue;
                }
                let e = res.abs() / o.point_sigma;
                let weight = if e <= o.huber_k { 1.0 } else { o.huber_k / e };
                let j_rot = -(plane.normal.transpose() * r * hat(p));
                let h = Vector6::new(j_rot[0], j_rot[1], j_rot[2], plane.normal.x, plane.normal.y, plane.normal.z);
                let wi = weight * inv_s2;
                hth += h * h.transpose() * wi;
                htr += h * (res * wi);
                count += 1;
            }
            used = count;
            if count < o.min_correspondences {
                return Ok((*prior, *p_prior, count, 0, Matrix6::zeros()));
            }
            information = hth;
            let e = x.boxminus(prior);
            let mut jac = Matrix15::identity();
            let e_rot = Vector3::new(e[block::ROT], e[block::ROT + 1], e[block::ROT + 2]);
            let jr_inv: Matrix3<f64> = SO3::right_jacobian_inv(&e_rot);
            jac.fixed_view_mut::<3, 3>(block::ROT, block::ROT).copy_from(&jr_inv);
            a = jac.transpose() * info_prior * jac;
            let mut top = a.fixed_view_mut::<6, 6>(0, 0);
            top += hth;
            let mut b: Vector15 = -(jac.transpose() * info_prior * e);
            let mut b_top = b.fixed_rows_mut::<6>(0);
            b_top -= htr;
            let chol = a.cholesky().ok_or(LioError::Singular { stamp_s: t_s })?;
            let delta: SMatrix<f64, 15, 1> = chol.solve(&b);
            x = x.boxplus(&delta);
            let rot_step = delta.fixed_rows::<3>(block::ROT).norm();
            let pos_step = delta.fixed_rows::<3>(block::POS).norm();
            reassociate = pos_step + rot_step * REASSOCIATE_LEVER_M > REASSOCIATE_STEP_M;
            if rot_step < o.rotation_tolerance && pos_step < o.translation_tolerance {
                break;
            }
        }
        let cov = a.cholesky().ok_or(LioError::Singular { stamp_s: t_s })?.inverse();
        Ok((x, 0.5 * (cov + cov.transpose()), used, iterations, information))
    }
}

/// The covariance of `T_world_lidar` (`[ω; v]`, right perturbation) from the 15×15 filter error
/// state covariance (see "Output covariance" in the module documentation).
fn lidar_pose_covariance(covariance: &Matrix15, rotation: &SO3, imu_lidar: &SE3) -> Matrix6<f64> {
    let mut g = Matrix6::identity();
    g.fixed_view_mut::<3, 3>(3, 3).copy_from(&rotation.matrix().transpose());
    let p_pose: Matrix6<f64> = covariance.fixed_view::<6, 6>(0, 0).into_owned();
    let ad = imu_lidar.inverse().adjoint();
    let c = ad * g * p_pose * g.transpose() * ad.transpose();
    0.5 * (c + c.transpose())
}

/// Moves the estimates of the frames in the smoother's window (all but the newest, not pushed
/// yet) to their smoothed states, and gives the frame that left the window its covariance.
fn apply_smoother_step(estimates: &mut [FrameEstimate], step: &super::smoother::SmootherStep, imu_lidar: &SE3) {
    for (index, state) in &step.window {
        if let Some(e) = estimates.get_mut(*index as usize) {
            e.state = *state;
            e.world_lidar = state.pose().compose(imu_lidar);
        }
    }
    if let Some(f) = &step.finalized {
        if let Some(e) = estimates.get_mut(f.index as usize) {
            e.state = f.state;
            e.world_lidar = f.state.pose().compose(imu_lidar);
            e.state_covariance = f.state_covariance;
            e.covariance = lidar_pose_covariance(&f.state_covariance, &f.state.rotation, imu_lidar);
        }
    }
}
