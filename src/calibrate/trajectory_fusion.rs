//! The camera trajectory fused with the LiDAR trajectory as prior (Zhang et al.'s graph
//! optimization, Section IV A/B): stage one of the two-stage calibration, and, with the
//! extrinsic and time offset free, the joint calibration problem.
//!
//! # Problem
//!
//! Variables: one metric camera pose `C_k = T_world_camera(τ_k)` per camera key frame whose LiDAR
//! time `τ_k + δ` lies inside the LiDAR trajectory (`world` = the LiDAR odometry's world, metres), one
//! scale `s_m` (camera units per metre) per VO segment `m` (a relocalization into a new map
//! starts a new segment), the extrinsic `X = T_lidar_camera` and the time offset `δ`
//! (`t_lidar = t_camera + δ`).
//!
//! Factors:
//! * [`VoBetweenFactor::with_scale`] between consecutive key frames of one segment without a
//!   gap between them: `r = Log(D_s(Z)⁻¹ C_k⁻¹ C_{k+1})` with the measured VO motion `Z = B_k⁻¹ B_{k+1}` (camera
//!   units), `D_s(Z) = (R_Z, t_Z / s)`, and the speed-dependent covariance of eq. 13,
//!   `Σ_rv = (v + λ) Σ_r0 / k` (`v` metric speed, `Σ_r0` in rad² and m²); optionally robust
//!   (frozen poses and tracking glitches).
//! * [`LidarTrajectoryPrior`] on each camera pose: `r = Log((L(τ_k + δ) X)⁻¹ C_k)`, `L` the LiDAR
//!   pose interpolated on SE(3), with the LiDAR pose covariance moved to the camera frame
//!   (eqs. 14–15: the least-squares fusion of the two is the information-weighted mean).
//! * Optional holds ([`DirectionalPriorSE3`]) on weak directions of `X`.
//!
//! Key frames (`keyframe_interval_s`): camera poses at least that far apart along each unbroken
//! VO chain (the first pose after a gap, a new segment or an unusable stretch always starts a
//! new chain); 0 keeps every pose. VO noise that is white per pose (jitter rather than drift)
//! is large against the motion of consecutive 30 Hz frames, and consecutive steps share a
//! pose's jitter, so steps treated as independent are mis-weighted and bias the scale low
//! (errors in variables); key frames a few tenths of a second apart give each step a useful
//! baseline and bound the problem's size, as key-frame estimators do.
//!
//! Two-stage (paper): `X` and `δ` fixed at their current estimates; the fused camera trajectory
//! and the scales come out, and the hand-eye problem is solved on the fused trajectory next.
//! Joint: `X`, `δ` and the scales free in this one problem; their joint marginal covariance is
//! read from the engine (`H⁻¹` at the solution, camera poses marginalized).
//!
//! Noise models that depend on the estimate (the prior's covariance moved by `X`, the VO speed
//! computed with the scale) are recomputed at the solution and the problem solved again
//! (two rounds), unless the calibration variables moved too little to change them
//! (`noise_rounds`).

use super::keyframes::{select_keyframes, KeyFrames};
use super::lidar_pose_noise::lidar_pose_covariance_at;
use super::noise_rounds::calibration_moved;
use super::refine::{scale_key, EXTRINSIC_KEY, TIME_OFFSET_KEY};
use nalgebra::{DMatrix, Matrix6};
use rigcal_engine::Factor;
use rigcal_engine::{
    EngineError, FactorGraph, Key, Optimizer, RobustKernel, SolverOptions, Termination, Values, Variable,
    VectorVariable, SE3,
};
use rigcal_factors::directional_prior_se3::DirectionalPriorSE3;
use rigcal_factors::vo_between::SpeedDependentNoise;
use rigcal_factors::{LidarPriorReference, LidarTrajectoryPrior, PoseSnippet, VoBetweenFactor};

/// Key of the fused camera pose `k` (index into the used camera poses).
pub fn camera_pose_key(k: usize) -> Key {
    Key::symbol('c', k as u64)
}

/// Settings of [`fuse`].
#[derive(Clone, Debug)]
pub struct FusionSettings {
    /// VO noise of eq. 13 (`Σ_r0` metric: rad², m²; `λ`, `k` in m/s).
    pub vo_noise: SpeedDependentNoise,
    /// Per-pose LiDAR covariance `[ω; v]` (rad², m²) where the trajectory has none.
    pub lidar_pose_covariance: Matrix6<f64>,
    /// Robust kernel on the VO factors.
    pub robust_vo: Option<RobustKernel>,
    /// Estimate the scales (else the camera is metric: scales held at 1).
    pub estimate_scale: bool,
    /// Estimate `X` (joint) or hold it fixed (two-stage).
    pub extrinsic_free: bool,
    /// Estimate `δ` (joint) or hold it fixed.
    pub time_offset_free: bool,
    /// A camera step longer than this (seconds) gets no VO factor.
    pub max_gap_s: f64,
    /// Smallest spacing of the key frames fused, seconds (0: every camera pose); ≥ 0. The VO
    /// factor between consecutive key frames spans the camera motion between them.
    pub keyframe_interval_s: f64,
    /// LiDAR time kept around each camera pose for `δ` to move in, seconds.
    pub time_margin_s: f64,
    /// χ² (6 dof) above which a VO factor counts as an outlier at the solution.
    pub outlier_chi2: f64,
    /// Solver options.
    pub solver: SolverOptions,
    /// Polled once per solver iteration: `true` stops the solve at its last accepted point.
    pub should_stop: fn() -> bool,
}

impl FusionSettings {
    /// Defaults with the given VO noise.
    pub fn new(vo_noise: SpeedDependentNoise, lidar_pose_covariance: Matrix6<f64>) -> Self {
        Self {
            vo_noise,
            lidar_pose_covariance,
            robust_vo: Some(RobustKernel::Huber(1.345)),
            estimate_scale: true,
            extrinsic_free: false,
            time_offset_free: false,
            max_gap_s: 0.5,
            keyframe_interval_s: 0.0,
            time_margin_s: 0.2,
            outlier_chi2: 16.81,
            // LM converges linearly here (the robust VO kernel): each iteration past 1e-10
            // relative changes the cost by < 1e-6 of σ² (measured on the 10-minute recording).
            solver: SolverOptions { function_tolerance: 1e-10, max_iterations: 50, ..SolverOptions::default() },
            should_stop: || false,
        }
    }
}

/// The inputs of [`fuse`].
pub struct FusionInput<'a> {
    /// LiDAR trajectory `T_world_lidar` (reference clock).
    pub lidar: &'a PoseSnippet,
    /// Its per-pose covariances, if known.
    pub lidar_covariances: Option<&'a [Matrix6<f64>]>,
    /// Camera stamps (camera clock).
    pub camera_stamps: &'a [f64],
    /// VO poses `T_c0_camera` (camera units).
    pub camera_poses: &'a [SE3],
    /// VO segment of each camera pose.
    pub segments: &'a [usize],
    /// Initial (or fixed) extrinsic.
    pub extrinsic: SE3,
    /// Initial scale per segment.
    pub scales: &'a [f64],
    /// Initial (or fixed) time offset.
    pub time_offset: f64,
    /// Holds on weak directions of `X` (joint only).
    pub holds: &'a [DirectionalPriorSE3],
}

/// The fused trajectory and estimates.
#[derive(Clone, Debug)]
pub struct Fused {
    /// Camera stamps of the fused poses (camera clock).
    pub stamps: Vec<f64>,
    /// Fused metric camera poses `T_world_camera` in the LiDAR world.
    pub poses: Vec<SE3>,
    /// Index of each fused pose in the input camera trajectory.
    pub source_index: Vec<usize>,
    /// `X` (the input one when fixed).
    pub extrinsic: SE3,
    /// Scale per segment.
    pub scales: Vec<f64>,
    /// σ per scale (infinite when `X` is held: no covariance is computed then).
    pub scale_std: Vec<f64>,
    /// `δ`.
    pub time_offset: f64,
    /// σ of `δ` when estimated.
    pub time_offset_std: Option<f64>,
    /// Marginal covariance of `X` when estimated.
    pub covariance: Option<Matrix6<f64>>,
    /// VO factors and how many are outliers at the solution.
    pub vo_factors: usize,
    /// See `vo_factors`.
    pub vo_outliers: usize,
    /// Final cost and iterations of the last round.
    pub final_cost: f64,
    /// See `final_cost`.
    pub iterations: usize,
}

/// The fusion failed.
#[derive(Debug, thiserror::Error)]
pub enum FusionError {
    /// Inputs of different lengths or no usable pose.
    #[error("trajectory fusion: {0}")]
    Input(String),
    /// A factor could not be built.
    #[error("trajectory fusion, camera pose {pose}: {message}")]
    Factor {
        /// Camera pose index.
        pose: usize,
        /// Why.
        message: String,
    },
    /// The engine failed.
    #[error(transparent)]
    Engine(#[from] rigcal_engine::EngineError),
}

fn lidar_cov_at(input: &FusionInput, settings: &FusionSettings, t: f64) -> Matrix6<f64> {
    lidar_pose_covariance_at(input.lidar.stamps(), input.lidar_covariances, &settings.lidar_pose_covariance, t)
}

/// The factors at the current values (noise propagated there).
struct Built {
    vo: Vec<VoBetweenFactor>,
    priors: Vec<LidarTrajectoryPrior>,
}

fn build(
    input: &FusionInput,
    settings: &FusionSettings,
    keyframes: &KeyFrames,
    values: &Values,
) -> Result<Built, FusionError> {
    let used = &keyframes.source;
    let x = *values.get::<SE3>(EXTRINSIC_KEY).unwrap_or(&input.extrinsic);
    let delta = values.get::<VectorVariable>(TIME_OFFSET_KEY).map(|v| v.0[0]).unwrap_or(input.time_offset);
    let reference = LidarPriorReference::new(x, delta);
    let mut vo = Vec::new();
    let mut priors = Vec::with_capacity(used.len());
    for (k, &i) in used.iter().enumerate() {
        let err = |m: String| FusionError::Factor { pose: i, message: m };
        let tau = input.camera_stamps[i];
        let t = tau + delta;
        let margin = if settings.time_offset_free { settings.time_margin_s } else { 0.0 };
        let window = input
            .lidar
            .window((t - margin - 0.2).max(input.lidar.start()), (t + margin + 0.2).min(input.lidar.end()))
            .map_err(|e| err(e.to_string()))?;
        let cov = lidar_cov_at(input, settings, t);
        let prior = if settings.time_offset_free {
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
        }
        .map_err(|e| err(e.to_string()))?;
        priors.push(prior);
        if k + 1 < used.len() {
            let j = used[k + 1];
            let dt = input.camera_stamps[j] - tau;
            if keyframes.linked[k] {
                let seg = input.segments[i];
                let s = values.get::<VectorVariable>(scale_key(seg)).map(|v| v.0[0]).unwrap_or(1.0);
                let z = input.camera_poses[i].between(&input.camera_poses[j]);
                let f = VoBetweenFactor::with_scale(
                    camera_pose_key(k),
                    camera_pose_key(k + 1),
                    scale_key(seg),
                    z,
                    dt,
                    &settings.vo_noise,
                    s,
                )
                .map_err(|e| err(e.to_string()))?;
                vo.push(match settings.robust_vo {
                    Some(kernel) => f.with_robust(kernel),
                    None => f,
                });
            }
        }
    }
    Ok(Built { vo, priors })
}

fn graph_of(built: &Built, holds: &[DirectionalPriorSE3]) -> FactorGraph {
    let mut graph = FactorGraph::new();
    for f in &built.vo {
        graph.add(f.clone());
    }
    for f in &built.priors {
        graph.add(f.clone());
    }
    for h in holds {
        graph.add(h.clone());
    }
    graph
}

/// Fuses the camera trajectory with the LiDAR trajectory; see the module documentation.
pub fn fuse(input: &FusionInput, settings: &FusionSettings) -> Result<Fused, FusionError> {
    let n = input.camera_stamps.len();
    if input.camera_poses.len() != n || input.segments.len() != n {
        return Err(FusionError::Input(format!(
            "{n} camera stamps, {} poses and {} segment ids: expected one of each per pose",
            input.camera_poses.len(),
            input.segments.len()
        )));
    }
    if !(settings.keyframe_interval_s.is_finite() && settings.keyframe_interval_s >= 0.0) {
        return Err(FusionError::Input(format!(
            "keyframe_interval_s = {}: expected a finite spacing ≥ 0 s",
            settings.keyframe_interval_s
        )));
    }
    // Camera poses whose LiDAR time (with room for δ to move) lies inside the LiDAR trajectory.
    let margin = if settings.time_offset_free { settings.time_margin_s } else { 0.0 };
    let usable: Vec<bool> = (0..n)
        .map(|i| {
            let t = input.camera_stamps[i] + input.time_offset;
            t - margin >= input.lidar.start() && t + margin <= input.lidar.end()
        })
        .collect();
    let keyframes = select_keyframes(
        input.camera_stamps,
        input.segments,
        |i| usable[i],
        settings.keyframe_interval_s,
        settings.max_gap_s,
    );
    let used = keyframes.source.clone();
    if used.len() < 3 {
        return Err(FusionError::Input(format!(
            "only {} camera pose(s) fall inside the LiDAR trajectory ({:.3} … {:.3} s) at δ = {:.4} s",
            used.len(),
            input.lidar.start(),
            input.lidar.end(),
            input.time_offset
        )));
    }
    let segments = input.segments.iter().copied().max().unwrap_or(0) + 1;
    let mut values = Values::new();
    values.insert(EXTRINSIC_KEY, input.extrinsic)?;
    let mut estimated = Vec::new();
    if settings.extrinsic_free {
        estimated.push(EXTRINSIC_KEY);
    }
    for m in 0..segments {
        let s = input.scales.get(m).copied().filter(|s| s.is_finite() && *s > 0.0).unwrap_or(1.0);
        values.insert(scale_key(m), VectorVariable::scalar(s))?;
    }
    if settings.time_offset_free {
        values.insert(TIME_OFFSET_KEY, VectorVariable::scalar(input.time_offset))?;
    }
    for (k, &i) in used.iter().enumerate() {
        let t = input.camera_stamps[i] + input.time_offset;
        let l = input.lidar.pose_at(t).map_err(|e| FusionError::Factor { pose: i, message: e.to_string() })?;
        values.insert(camera_pose_key(k), l.compose(&input.extrinsic))?;
    }
    let mut fixed: Vec<Key> = if settings.extrinsic_free { Vec::new() } else { vec![EXTRINSIC_KEY] };
    if !settings.estimate_scale {
        for m in 0..segments {
            values.insert_or_assign_boxed(scale_key(m), Box::new(VectorVariable::scalar(1.0)));
            fixed.push(scale_key(m));
        }
    }
    let holds = if settings.extrinsic_free { input.holds } else { &[] };

    let mut built = build(input, settings, &keyframes, &values)?;
    // Segments without a single VO factor have an undetermined scale: an error, not a number.
    let mut seg_factors = vec![0usize; segments];
    for f in &built.vo {
        if let Some(m) = (0..segments).find(|m| f.keys()[2] == scale_key(*m)) {
            seg_factors[m] += 1;
        }
    }
    let present: Vec<usize> = (0..segments).filter(|m| input.segments.iter().any(|s| s == m)).collect();
    if let Some(m) = present.iter().find(|m| seg_factors[**m] == 0 && used.iter().any(|&i| input.segments[i] == **m)) {
        return Err(FusionError::Input(format!(
            "VO segment {m} has no consecutive camera poses inside the LiDAR trajectory: its scale is undetermined"
        )));
    }
    let mut cost = 0.0;
    let mut iterations = 0;
    for _round in 0..2 {
        let graph = graph_of(&built, holds);
        let mut opt = Optimizer::new(&graph, &values, &fixed, settings.solver.clone())?;
        opt.set_interrupt(&settings.should_stop);
        let summary = opt.run()?.clone();
        if summary.termination == Termination::Interrupted {
            return Err(EngineError::Interrupted.into());
        }
        cost = summary.final_cost;
        iterations = summary.iterations;
        let built_at = std::mem::replace(&mut values, opt.values());
        built = build(input, settings, &keyframes, &values)?;
        // Solved again at the re-propagated noise only if the calibration moved enough to
        // change it (`noise_rounds`).
        if !calibration_moved(&built_at, &values, segments) {
            break;
        }
    }

    // Marginal covariance of the estimated calibration variables.
    let used_segments: Vec<usize> = (0..segments).filter(|m| seg_factors[*m] > 0).collect();
    let mut keys = estimated.clone();
    if settings.estimate_scale {
        keys.extend(used_segments.iter().map(|m| scale_key(*m)));
    }
    if settings.time_offset_free {
        keys.push(TIME_OFFSET_KEY);
    }
    // (Only when X is estimated: with X held (two-stage stage one) no covariance is reported.)
    let marginal = if settings.extrinsic_free {
        let graph = graph_of(&built, holds);
        let mut opt = Optimizer::new(&graph, &values, &fixed, settings.solver.clone())?;
        Some(opt.marginal_covariance(&keys)?)
    } else {
        None
    };
    let block = |key: Key| -> Option<DMatrix<f64>> { marginal.as_ref().and_then(|m| m.block(key)) };
    let covariance =
        if settings.extrinsic_free { block(EXTRINSIC_KEY).map(|m| Matrix6::from_fn(|r, c| m[(r, c)])) } else { None };
    let scalar = |key: Key| values.get::<VectorVariable>(key).map(|v| v.0[0]);
    let mut scales = Vec::with_capacity(segments);
    let mut scale_std = Vec::with_capacity(segments);
    for m in 0..segments {
        scales.push(scalar(scale_key(m)).unwrap_or(f64::NAN));
        scale_std.push(block(scale_key(m)).map(|b| b[(0, 0)].max(0.0).sqrt()).unwrap_or(f64::INFINITY));
    }
    let (time_offset, time_offset_std) = if settings.time_offset_free {
        (
            scalar(TIME_OFFSET_KEY).unwrap_or(input.time_offset),
            block(TIME_OFFSET_KEY).map(|b| b[(0, 0)].max(0.0).sqrt()),
        )
    } else {
        (input.time_offset, None)
    };
    let vo_outliers = built
        .vo
        .iter()
        .filter(|f| {
            let vars: Vec<&dyn Variable> = f.keys().iter().filter_map(|k| values.get_dyn(*k)).collect();
            let mut r = vec![0.0; 6];
            if f.evaluate(&vars, &mut r, None).is_err() {
                return true;
            }
            f.noise_model().whiten(&mut r);
            r.iter().map(|v| v * v).sum::<f64>() >= settings.outlier_chi2
        })
        .count();
    let poses: Vec<SE3> =
        (0..used.len()).map(|k| *values.get::<SE3>(camera_pose_key(k)).unwrap_or(&SE3::identity())).collect();
    Ok(Fused {
        stamps: used.iter().map(|&i| input.camera_stamps[i]).collect(),
        poses,
        source_index: used,
        extrinsic: *values.get::<SE3>(EXTRINSIC_KEY).unwrap_or(&input.extrinsic),
        scales,
        scale_std,
        time_offset,
        time_offset_std,
        covariance,
        vo_factors: built.vo.len(),
        vo_outliers,
        final_cost: cost,
        iterations,
    })
}
