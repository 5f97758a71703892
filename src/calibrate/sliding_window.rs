//! Sliding-window calibration: the extrinsic `X = T_lidar_camera` (with the camera scales and
//! the time offset) estimated online over a moving time window, old camera poses marginalized
//! into a prior, so the estimate and its covariance converge as data arrives.
//!
//! # Problem of one window
//!
//! The joint problem of [`super::trajectory_fusion`] restricted to the camera poses whose stamps
//! `τ_k` (camera clock) lie in `[t_end − window_s, t_end]`:
//!
//! * variables: one metric camera pose `C_k = T_world_camera(τ_k)` per (key-frame) camera pose
//!   of the window (LiDAR world, metres), and the persistent `X`, one scale `s_m` per VO segment
//!   (camera units per metre; held at the initial values unless `estimate_scale`) and the time
//!   offset `δ` (`t_lidar = t_camera + δ`; held at the initial value unless
//!   `estimate_time_offset`);
//! * [`VoBetweenFactor::with_scale`] between consecutive key frames `i, j` of one segment with no
//!   camera step longer than `max_gap_s` between them: measured `Z = B_i⁻¹ B_j` (camera units),
//!   speed-dependent covariance `Σ = (v + λ) Σ_r0 / k` (eq. 13) at the current scale;
//! * [`LidarTrajectoryPrior`] on each pose (`r = Log((L(τ_k + δ) X)⁻¹ C_k)`, LiDAR pose covariance
//!   moved to the camera frame at the current `X`);
//! * the [`MarginalPrior`] left by the poses that have left the window.
//!
//! Key frames: with `keyframe_interval_s > 0` only camera poses at least that far apart (and the
//! first pose of each VO segment or after a gap) are used; the VO factor then spans the motion
//! between key frames. Per-pose VO noise that is white (jitter, not drift) makes the motion of
//! consecutive 30 Hz frames tiny compared with its noise; spacing key frames by a few tenths of
//! a second gives the VO steps (and the hand-eye constraint they carry) a useful baseline, as
//! key-frame sliding-window estimators do. `vo_noise` is the noise of one key-frame step.
//!
//! # Marginalization
//!
//! The window ends move by `step_s`: first `window_s` after the first key frame (or at the last
//! one, if the recording is shorter), then every `step_s`, and a last window ends at the last key
//! frame. When it moves, the poses older than the new window are eliminated
//! ([`rigcal_engine::marginalization`]) from the factors that touch them — their LiDAR priors,
//! their VO factors (including the one to the oldest remaining pose) and the previous marginal
//! prior — linearized at the current estimate. The result is a Gaussian prior on their Markov
//! blanket (`X`, the scales, `δ`, the oldest remaining pose), which replaces those factors: the
//! window keeps the information of all data seen so far at a bounded cost. Its linearization
//! point is fixed at marginalization; the difference to the full batch solution is that
//! linearization error (measured in `tests/sliding_window.rs`).
//!
//! # Output
//!
//! One [`WindowUpdate`] per window: the estimate after solving it and the marginal covariance
//! of `X` (`[ω; v]`, camera frame, right perturbation; rad², m²) from the engine
//! ([`Optimizer::marginal_covariance`]), i.e. the information of everything seen so far.

use super::input_checks::check_trajectory;
use super::keyframes::{select_keyframes, KeyFrames};
use super::lidar_pose_noise::lidar_pose_covariance_at;
use super::refine::{scale_key, EXTRINSIC_KEY, TIME_OFFSET_KEY};
use super::trajectory_fusion::camera_pose_key;
use nalgebra::Matrix6;
use rigcal_engine::marginalization::marginalize;
use rigcal_engine::{
    EngineError, FactorGraph, Key, MarginalPrior, Optimizer, RobustKernel, SolverOptions, Termination, Values,
    VectorVariable, SE3,
};
use rigcal_factors::directional_prior_se3::DirectionalPriorSE3;
use rigcal_factors::pose_interpolation::Interpolation;
use rigcal_factors::vo_between::SpeedDependentNoise;
use rigcal_factors::{LidarPriorReference, LidarTrajectoryPrior, PoseSnippet, VoBetweenFactor};
use rigcal_io::Trajectory;

/// Settings of [`sliding_window_calibration`].
#[derive(Clone, Debug)]
pub struct SlidingWindowOptions {
    /// Length of the window, seconds (camera clock); > 0.
    pub window_s: f64,
    /// How far the window moves between updates, seconds; `0 < step_s ≤ window_s`.
    pub step_s: f64,
    /// Smallest spacing of the key frames used, seconds (0: every camera pose); ≥ 0.
    pub keyframe_interval_s: f64,
    /// Estimate one scale per VO segment (else held at the initial scales).
    pub estimate_scale: bool,
    /// Estimate the time offset (else held at the initial value).
    pub estimate_time_offset: bool,
    /// VO noise of one key-frame step (eq. 13; `Σ_r0` metric: rad², m²; `λ`, `k` in m/s).
    pub vo_noise: SpeedDependentNoise,
    /// Per-pose LiDAR covariance `[ω; v]` (rad², m²) where the trajectory has none.
    pub lidar_pose_covariance: Matrix6<f64>,
    /// Robust kernel on the VO factors (none by default: the reported covariance assumes
    /// Gaussian noise).
    pub robust_vo: Option<RobustKernel>,
    /// A camera step longer than this (seconds) breaks the VO chain; > 0.
    pub max_gap_s: f64,
    /// LiDAR time kept around each camera pose for `δ` to move in, seconds; ≥ 0.
    pub time_margin_s: f64,
    /// Holds on weak directions of `X` (from the refinement's observability analysis), added to
    /// every window (never to the marginalization, so they are not counted twice).
    pub holds: Vec<DirectionalPriorSE3>,
    /// How the LiDAR trajectory is interpolated at the camera stamps (default: the geodesic;
    /// the pipeline passes its association setting, the C¹ cubic Hermite, which on the
    /// evaluation suite's handheld cases brings the δ error from 5–7 ms to ≤ 1.2 ms).
    pub interpolation: Interpolation,
    /// Solver options of each window.
    pub solver: SolverOptions,
    /// Polled once per solver iteration and before each window: `true` ends the run with
    /// [`SlidingWindowError::Interrupted`].
    pub should_stop: fn() -> bool,
}

impl SlidingWindowOptions {
    /// Defaults (10 s window moved by 2 s, key frames 0.2 s apart, scale and time offset
    /// estimated) with the given noise.
    pub fn new(vo_noise: SpeedDependentNoise, lidar_pose_covariance: Matrix6<f64>) -> Self {
        Self {
            window_s: 10.0,
            step_s: 2.0,
            keyframe_interval_s: 0.2,
            estimate_scale: true,
            estimate_time_offset: true,
            vo_noise,
            lidar_pose_covariance,
            robust_vo: None,
            max_gap_s: 0.5,
            time_margin_s: 0.2,
            holds: Vec::new(),
            interpolation: Interpolation::Geodesic,
            solver: SolverOptions { function_tolerance: 1e-12, max_iterations: 50, ..SolverOptions::default() },
            should_stop: || false,
        }
    }
}

/// The estimate after one window.
#[derive(Clone, Debug)]
pub struct WindowUpdate {
    /// End of the window, seconds (camera clock).
    pub t_end: f64,
    /// `X = T_lidar_camera`.
    pub extrinsic: SE3,
    /// Marginal covariance of `X` (`[ω; v]`, camera frame, rad², m²).
    pub covariance: Matrix6<f64>,
    /// Scale per VO segment (the initial value for segments not seen yet).
    pub scales: Vec<f64>,
    /// σ per scale (`∞` for segments not seen yet, 0 for scales held fixed).
    pub scale_std: Vec<f64>,
    /// `δ` (`t_lidar = t_camera + δ`).
    pub time_offset: f64,
    /// σ of `δ` when estimated.
    pub time_offset_std: Option<f64>,
    /// Camera poses (key frames) in this window.
    pub poses_in_window: usize,
    /// Camera poses marginalized so far.
    pub poses_marginalized: usize,
    /// Rank of the marginal prior in this window's problem (0: none yet).
    pub prior_rank: usize,
    /// Iterations and final cost of this window's solve.
    pub iterations: usize,
    /// See `iterations`.
    pub final_cost: f64,
}

/// Why the sliding-window calibration failed.
#[derive(Debug, thiserror::Error)]
pub enum SlidingWindowError {
    /// A setting is out of range.
    #[error("sliding-window setting {field} = {value}: {expected}")]
    BadSetting {
        /// The field of [`SlidingWindowOptions`] (or the argument) at fault.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What was expected.
        expected: String,
    },
    /// The inputs cannot be used (lengths, too few poses, no overlap).
    #[error("sliding-window calibration: {0}")]
    Input(String),
    /// A window holds too few camera poses.
    #[error(
        "the window ending at {t_end:.3} s holds {poses} camera pose(s) (window_s = {window_s} s, \
         keyframe_interval_s = {keyframe_interval_s} s): at least 3 are needed; lengthen window_s"
    )]
    TooFewPoses {
        /// End of the window.
        t_end: f64,
        /// Poses in it.
        poses: usize,
        /// The window length.
        window_s: f64,
        /// The key-frame spacing.
        keyframe_interval_s: f64,
    },
    /// The time offset left the range the LiDAR windows were cut for: the window's data do not
    /// determine it (e.g. too few key frames), and the estimate would be a confident wrong
    /// number.
    #[error(
        "the window ending at {t_end:.3} s moved the time offset to {delta:.4} s, more than \
         time_margin_s = {margin} s from the initial {initial:.4} s: the window does not determine it \
         (too few or too sparse camera poses); use the two-stage mode or a longer window"
    )]
    TimeOffsetDiverged {
        /// End of the window.
        t_end: f64,
        /// The estimate.
        delta: f64,
        /// The initial value.
        initial: f64,
        /// The allowed range.
        margin: f64,
    },
    /// A factor could not be built.
    #[error("sliding-window calibration, camera pose {pose}: {message}")]
    Factor {
        /// Index of the camera pose in the input trajectory.
        pose: usize,
        /// Why.
        message: String,
    },
    /// The engine failed.
    #[error(transparent)]
    Engine(#[from] EngineError),
}

fn bad(field: &'static str, value: f64, expected: &str) -> SlidingWindowError {
    SlidingWindowError::BadSetting { field, value, expected: expected.to_string() }
}

fn check_options(o: &SlidingWindowOptions) -> Result<(), SlidingWindowError> {
    if !(o.window_s.is_finite() && o.window_s > 0.0) {
        return Err(bad("window_s", o.window_s, "expected a finite length > 0 s"));
    }
    if !(o.step_s.is_finite() && o.step_s > 0.0) {
        return Err(bad("step_s", o.step_s, "expected a finite step > 0 s"));
    }
    if o.step_s > o.window_s {
        return Err(bad(
            "step_s",
            o.step_s,
            &format!("expected at most window_s = {} s (otherwise data between windows is skipped)", o.window_s),
        ));
    }
    if !(o.keyframe_interval_s.is_finite() && o.keyframe_interval_s >= 0.0) {
        return Err(bad("keyframe_interval_s", o.keyframe_interval_s, "expected a finite spacing ≥ 0 s"));
    }
    if !(o.max_gap_s.is_finite() && o.max_gap_s > 0.0) {
        return Err(bad("max_gap_s", o.max_gap_s, "expected a finite duration > 0 s"));
    }
    if !(o.time_margin_s.is_finite() && o.time_margin_s >= 0.0) {
        return Err(bad("time_margin_s", o.time_margin_s, "expected a finite duration ≥ 0 s"));
    }
    Ok(())
}

/// Everything the factor builders need.
struct Problem<'a> {
    lidar: PoseSnippet,
    lidar_covariances: Option<&'a [Matrix6<f64>]>,
    camera: &'a Trajectory,
    segments: &'a [usize],
    keyframes: KeyFrames,
    options: &'a SlidingWindowOptions,
    margin: f64,
    fixed_delta: f64,
}

impl Problem<'_> {
    fn stamp(&self, k: usize) -> f64 {
        self.camera.stamps[self.keyframes.source[k]]
    }

    fn factor_error(&self, k: usize, message: String) -> SlidingWindowError {
        SlidingWindowError::Factor { pose: self.keyframes.source[k], message }
    }

    fn lidar_cov_at(&self, t: f64) -> Matrix6<f64> {
        lidar_pose_covariance_at(self.lidar.stamps(), self.lidar_covariances, &self.options.lidar_pose_covariance, t)
    }

    fn current(&self, values: &Values) -> (SE3, f64) {
        let x = *values.get::<SE3>(EXTRINSIC_KEY).unwrap_or(&SE3::identity());
        let d = values.get::<VectorVariable>(TIME_OFFSET_KEY).map(|v| v.0[0]).unwrap_or(self.fixed_delta);
        (x, d)
    }

    /// The LiDAR prior on key frame `k`, noise propagated at the current `X`, `δ`.
    fn lidar_prior(&self, k: usize, values: &Values) -> Result<LidarTrajectoryPrior, SlidingWindowError> {
        let (x, delta) = self.current(values);
        let tau = self.stamp(k);
        let t = tau + delta;
        let (lo, hi) = (self.lidar.start(), self.lidar.end());
        let window = self
            .lidar
            .window((t - self.margin - 0.2).max(lo), (t + self.margin + 0.2).min(hi))
            .map_err(|e| self.factor_error(k, e.to_string()))?;
        let cov = self.lidar_cov_at(t);
        let reference = LidarPriorReference::new(x, delta);
        let f = if self.options.estimate_time_offset {
            LidarTrajectoryPrior::with_time_offset(
                camera_pose_key(k),
                EXTRINSIC_KEY,
                TIME_OFFSET_KEY,
                tau,
                window,
                cov,
                reference,
            )
        } else {
            LidarTrajectoryPrior::new(camera_pose_key(k), EXTRINSIC_KEY, tau, window, cov, reference)
        };
        f.map_err(|e| self.factor_error(k, e.to_string()))
    }

    /// The VO factor between key frames `k` and `k + 1`, if they are linked.
    fn vo(&self, k: usize, values: &Values) -> Result<Option<VoBetweenFactor>, SlidingWindowError> {
        if !self.keyframes.linked.get(k).copied().unwrap_or(false) {
            return Ok(None);
        }
        let (i, j) = (self.keyframes.source[k], self.keyframes.source[k + 1]);
        let seg = self.segments[i];
        let s = values.get::<VectorVariable>(scale_key(seg)).map(|v| v.0[0]).unwrap_or(1.0);
        let z = self.camera.poses[i].between(&self.camera.poses[j]);
        let dt = self.camera.stamps[j] - self.camera.stamps[i];
        let f = VoBetweenFactor::with_scale(
            camera_pose_key(k),
            camera_pose_key(k + 1),
            scale_key(seg),
            z,
            dt,
            &self.options.vo_noise,
            s,
        )
        .map_err(|e| self.factor_error(k, e.to_string()))?;
        Ok(Some(match self.options.robust_vo {
            Some(kernel) => f.with_robust(kernel),
            None => f,
        }))
    }

    /// Factors of key frames `range` (LiDAR priors, VO factors from each of them to the next
    /// one if `k + 1 < vo_end`), plus the marginal prior.
    fn graph(
        &self,
        range: std::ops::Range<usize>,
        vo_end: usize,
        prior: Option<&MarginalPrior>,
        holds: &[DirectionalPriorSE3],
        values: &Values,
    ) -> Result<FactorGraph, SlidingWindowError> {
        let mut g = FactorGraph::new();
        for h in holds {
            g.add(h.clone());
        }
        for k in range {
            g.add(self.lidar_prior(k, values)?);
            if k + 1 < vo_end {
                if let Some(f) = self.vo(k, values)? {
                    g.add(f);
                }
            }
        }
        if let Some(p) = prior {
            g.add(p.clone());
        }
        Ok(g)
    }
}

/// Runs the sliding-window calibration; see the module documentation. `segments` gives the VO
/// segment of each camera pose (`0..`; a relocalization starts a new one), `initial_scales` one
/// scale per segment (camera units per metre; `[1.0]` for a metric camera). The initial values
/// come from the closed form (e.g. [`super::pipeline::calibrate_trajectories`]) and should be
/// within a few degrees / centimetres / tens of milliseconds.
pub fn sliding_window_calibration(
    lidar: &Trajectory,
    camera: &Trajectory,
    segments: &[usize],
    initial_extrinsic: SE3,
    initial_scales: &[f64],
    initial_time_offset: f64,
    options: &SlidingWindowOptions,
) -> Result<Vec<WindowUpdate>, SlidingWindowError> {
    check_options(options)?;
    check_trajectory("LiDAR", lidar).map_err(|e| SlidingWindowError::Input(e.to_string()))?;
    check_trajectory("camera", camera).map_err(|e| SlidingWindowError::Input(e.to_string()))?;
    if segments.len() != camera.poses.len() {
        return Err(SlidingWindowError::Input(format!(
            "{} segment ids for {} camera poses: expected one per pose",
            segments.len(),
            camera.poses.len()
        )));
    }
    let n_segments = segments.iter().copied().max().unwrap_or(0) + 1;
    if initial_scales.len() < n_segments {
        return Err(bad(
            "initial_scales",
            initial_scales.len() as f64,
            &format!("expected one scale per VO segment ({n_segments})"),
        ));
    }
    if let Some(s) = initial_scales.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
        return Err(bad("initial_scales", *s, "expected finite scales > 0"));
    }
    if !initial_time_offset.is_finite() {
        return Err(bad("initial_time_offset", initial_time_offset, "expected a finite offset"));
    }
    let q = initial_extrinsic.rotation.quaternion();
    if !initial_extrinsic.translation.iter().chain(q.coords.iter()).all(|v| v.is_finite()) {
        return Err(SlidingWindowError::Input("the initial extrinsic is not finite".into()));
    }
    let lidar_snippet = PoseSnippet::new(lidar.stamps.clone(), lidar.poses.clone())
        .map_err(|e| SlidingWindowError::Input(format!("the LiDAR trajectory: {e}")))?
        .with_interpolation(options.interpolation);
    let margin = if options.estimate_time_offset { options.time_margin_s } else { 0.0 };
    let (l0, l1) = (lidar_snippet.start(), lidar_snippet.end());
    let usable = |tau: f64| {
        let t = tau + initial_time_offset;
        t - margin >= l0 && t + margin <= l1
    };
    let keyframes = select_keyframes(
        &camera.stamps,
        segments,
        |i| usable(camera.stamps[i]),
        options.keyframe_interval_s,
        options.max_gap_s,
    );
    if keyframes.source.len() < 3 {
        return Err(SlidingWindowError::Input(format!(
            "only {} camera pose(s) fall inside the LiDAR trajectory ({l0:.3} … {l1:.3} s) at δ = {initial_time_offset} s",
            keyframes.source.len()
        )));
    }
    let problem = Problem {
        lidar: lidar_snippet,
        lidar_covariances: lidar.covariances.as_deref(),
        camera,
        segments,
        keyframes,
        options,
        margin,
        fixed_delta: initial_time_offset,
    };
    let n = problem.keyframes.source.len();

    // Persistent variables.
    let mut values = Values::new();
    values.insert(EXTRINSIC_KEY, initial_extrinsic)?;
    for (m, s) in initial_scales.iter().enumerate().take(n_segments) {
        values.insert(scale_key(m), VectorVariable::scalar(*s))?;
    }
    if options.estimate_time_offset {
        values.insert(TIME_OFFSET_KEY, VectorVariable::scalar(initial_time_offset))?;
    }
    let fixed: Vec<Key> = if options.estimate_scale { Vec::new() } else { (0..n_segments).map(scale_key).collect() };

    // Window ends.
    let (t_first, t_last) = (problem.stamp(0), problem.stamp(n - 1));
    let mut ends = Vec::new();
    let mut t = (t_first + options.window_s).min(t_last);
    while t < t_last - 1e-9 {
        ends.push(t);
        t += options.step_s;
    }
    ends.push(t_last);

    let mut prior: Option<MarginalPrior> = None;
    let mut first = 0; // oldest key frame in the window
    let mut next = 0; // first key frame not added yet
    let mut marginalized = 0;
    let mut updates = Vec::with_capacity(ends.len());
    for &t_end in &ends {
        let t_start = t_end - options.window_s;
        // Marginalize the key frames that leave the window.
        let mut leave = first;
        while leave < next && problem.stamp(leave) < t_start - 1e-9 {
            leave += 1;
        }
        if leave > first {
            let graph = problem.graph(first..leave, leave + 1, prior.as_ref(), &[], &values)?;
            let keys: Vec<Key> = (first..leave).map(camera_pose_key).collect();
            let m = marginalize(&graph, &values, &keys, &fixed)?;
            prior = m.prior;
            marginalized += leave - first;
            first = leave;
        }
        // Add the new key frames, at the pose the LiDAR trajectory and the current X give.
        let (x, delta) = problem.current(&values);
        while next < n && problem.stamp(next) <= t_end + 1e-9 {
            if problem.stamp(next) >= t_start - 1e-9 {
                let l = problem
                    .lidar
                    .pose_at(problem.stamp(next) + delta)
                    .map_err(|e| problem.factor_error(next, e.to_string()))?;
                values.insert_or_assign_boxed(camera_pose_key(next), Box::new(l.compose(&x)));
            } else {
                // Skipped entirely (cannot happen with step_s ≤ window_s); not part of any window.
                first = next + 1;
            }
            next += 1;
        }
        let poses = next - first;
        if poses < 3 {
            return Err(SlidingWindowError::TooFewPoses {
                t_end,
                poses,
                window_s: options.window_s,
                keyframe_interval_s: options.keyframe_interval_s,
            });
        }
        let graph = problem.graph(first..next, next, prior.as_ref(), &options.holds, &values)?;
        let mut opt = Optimizer::new(&graph, &values, &fixed, options.solver.clone())?;
        opt.set_interrupt(&options.should_stop);
        let summary = opt.run()?.clone();
        if summary.termination == Termination::Interrupted {
            return Err(EngineError::Interrupted.into());
        }
        opt.update_values(&mut values);
        if options.estimate_time_offset {
            let delta = problem.current(&values).1;
            if !(delta - initial_time_offset).abs().le(&options.time_margin_s) {
                return Err(SlidingWindowError::TimeOffsetDiverged {
                    t_end,
                    delta,
                    initial: initial_time_offset,
                    margin: options.time_margin_s,
                });
            }
        }

        // Covariance of the calibration variables.
        let used = graph.keys();
        let mut keys = vec![EXTRINSIC_KEY];
        let scale_keys: Vec<Key> =
            (0..n_segments).map(scale_key).filter(|k| options.estimate_scale && used.contains(k)).collect();
        keys.extend(&scale_keys);
        if options.estimate_time_offset {
            keys.push(TIME_OFFSET_KEY);
        }
        let marginal = opt.marginal_covariance(&keys)?;
        let xb = marginal.block(EXTRINSIC_KEY).ok_or(EngineError::NoCovariance(EXTRINSIC_KEY))?;
        let covariance = Matrix6::from_fn(|r, c| xb[(r, c)]);
        let scalar = |k: Key| values.get::<VectorVariable>(k).map(|v| v.0[0]);
        let scales: Vec<f64> = (0..n_segments).map(|m| scalar(scale_key(m)).unwrap_or(initial_scales[m])).collect();
        let scale_std: Vec<f64> = (0..n_segments)
            .map(|m| {
                if !options.estimate_scale {
                    0.0
                } else {
                    marginal.block(scale_key(m)).map(|b| b[(0, 0)].max(0.0).sqrt()).unwrap_or(f64::INFINITY)
                }
            })
            .collect();
        let (time_offset, time_offset_std) = if options.estimate_time_offset {
            (
                scalar(TIME_OFFSET_KEY).unwrap_or(initial_time_offset),
                marginal.block(TIME_OFFSET_KEY).map(|b| b[(0, 0)].max(0.0).sqrt()),
            )
        } else {
            (initial_time_offset, None)
        };
        updates.push(WindowUpdate {
            t_end,
            extrinsic: *values.get::<SE3>(EXTRINSIC_KEY).unwrap_or(&initial_extrinsic),
            covariance,
            scales,
            scale_std,
            time_offset,
            time_offset_std,
            poses_in_window: poses,
            poses_marginalized: marginalized,
            prior_rank: prior.as_ref().map(|p| p.rank()).unwrap_or(0),
            iterations: summary.iterations,
            final_cost: summary.final_cost,
        });
    }
    Ok(updates)
}
