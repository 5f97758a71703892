//! Associating two trajectories in time, and the motion pairs `(A_i, B_i)` of the hand-eye
//! problem.
//!
//! # Association
//!
//! The reference (LiDAR) runs on its clock `t`, the target (camera) on its clock `τ`, with
//! `t = τ + δ` (docs/conventions.md). The samples are the **camera stamps**: the camera poses are used
//! where they were measured, and the LiDAR trajectory is interpolated on SE(3) at `τ_k + δ`
//! ([`rigcal_factors::PoseSnippet`], by default the C¹ cubic Hermite of
//! [`rigcal_factors::pose_interpolation`]) — never nearest neighbour. This holds whichever
//! trajectory is denser: interpolating the visual odometry, whose per-pose noise is larger, would
//! make the noise of a sample depend on where it falls between two camera poses, and so on the
//! time offset, which biases the offset estimated later (see [`crate::calibrate::refine`]). The
//! LiDAR odometry is metric, less noisy and smooth at its rate; the cubic keeps its
//! interpolation error at 10 Hz well below its noise (the geodesic's is about as large).
//!
//! A sample is dropped (and counted) when its LiDAR time lies outside the LiDAR trajectory or
//! inside a LiDAR interval longer than `max_gap_s`: interpolating over a tracking loss would
//! invent poses.
//!
//! Gaps are reported: LiDAR intervals longer than `max_gap_s`, camera intervals longer than
//! `max_gap_s` and than `camera_gap_periods` median camera periods (a keyframe trajectory's
//! normal spacing is not a tracking loss). Stamps that do not increase strictly are an error
//! naming the pose.
//!
//! # Motion pairs
//!
//! From the associated samples `k`, pairs `(k, k + m)` with `m` the smallest step whose time
//! span reaches `pair_interval_s`: `A = T_ref(k)⁻¹ T_ref(k+m)`, `B = T_tgt(k)⁻¹ T_tgt(k+m)`.
//! A pair never spans a gap (of either trajectory) or a VO segment break. A new pair starts at
//! the first sample `pair_interval_s / pairs_per_interval` after the previous pair's start:
//! `pairs_per_interval` interleaved chains, in each of which a pair starts where the previous
//! one ended. Pairs of different chains overlap in time but share hardly any camera pose (none
//! with a 30 Hz camera), so their per-pose camera noise is independent (it is what limits the accuracy), and a cubic LiDAR
//! query uses the samples within two LiDAR periods, so at 10 Hz chains a third of a second
//! apart share hardly any LiDAR sample either. With a 30 Hz camera, one chain would use one
//! camera pose in 30; three chains (the default) use one in 10. The observability test of the
//! refinement discounts the chains (`RefineSettings::observability_information_share`).
//!
//! # VO segments
//!
//! A relocalization into a new map shows as a jump of the target trajectory: one step whose
//! translation or rotation speed exceeds `jump_factor` times the median step speed (and a floor).
//! Each jump starts a new segment, which gets its own scale in the closed form; the pair that
//! would span it is not formed.

use rigcal_engine::SE3;
use rigcal_factors::pose_interpolation::Interpolation;
use rigcal_factors::PoseSnippet;
use rigcal_io::Trajectory;
use rigcal_solvers::hand_eye_closed_form::MotionPair;

/// Settings of [`associate`] and [`motion_pairs`].
#[derive(Clone, Debug, PartialEq)]
pub struct AssociationSettings {
    /// An interval of either trajectory longer than this (seconds) is a gap.
    pub max_gap_s: f64,
    /// Target time span of one motion pair, seconds.
    pub pair_interval_s: f64,
    /// Pairs started per `pair_interval_s` (interleaved chains of pairs; 1: one chain, each
    /// pair starting where the previous one ended).
    pub pairs_per_interval: usize,
    /// A target step faster than this factor times the median step speed is a jump.
    pub jump_factor: f64,
    /// A camera interval is a gap only if it is also longer than this many median camera
    /// periods (keyframe trajectories).
    pub camera_gap_periods: f64,
    /// How the LiDAR trajectory is interpolated at the camera stamps.
    pub interpolation: Interpolation,
}

impl Default for AssociationSettings {
    fn default() -> Self {
        Self {
            max_gap_s: 0.5,
            pair_interval_s: 1.0,
            pairs_per_interval: 3,
            jump_factor: 20.0,
            camera_gap_periods: 10.0,
            interpolation: Interpolation::CubicHermite,
        }
    }
}

/// Which trajectory a gap belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// The reference (LiDAR) trajectory.
    Reference,
    /// The target (camera) trajectory.
    Target,
}

/// An interval without poses, in the reference clock.
#[derive(Clone, Debug, PartialEq)]
pub struct Gap {
    /// Whose gap.
    pub side: Side,
    /// Start, seconds (reference clock).
    pub start: f64,
    /// End, seconds (reference clock).
    pub end: f64,
}

/// Time-associated poses of the two trajectories, at the camera stamps.
#[derive(Clone, Debug, PartialEq)]
pub struct Associated {
    /// Sample times in the reference clock (`τ_k + δ`).
    pub stamps: Vec<f64>,
    /// The camera stamps `τ_k` of the samples (target clock).
    pub target_stamps: Vec<f64>,
    /// Reference poses at the samples (interpolated).
    pub reference: Vec<SE3>,
    /// Target poses at the samples (the camera poses as measured).
    pub target: Vec<SE3>,
    /// VO segment of each sample.
    pub segments: Vec<usize>,
    /// Whether the step from sample `k−1` to `k` is usable (no gap, no jump); `false` for `k = 0`.
    pub continuous: Vec<bool>,
    /// Gaps found in either trajectory.
    pub gaps: Vec<Gap>,
    /// Camera poses dropped because their LiDAR time fell in a LiDAR gap or outside the LiDAR
    /// trajectory.
    pub dropped: usize,
    /// Target steps detected as relocalization jumps (index of the pose after the jump).
    pub jumps: Vec<usize>,
}

/// The trajectories cannot be associated.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum AssociationError {
    /// A trajectory is too short.
    #[error("the {side:?} trajectory has {n} pose(s), at least 2 are needed")]
    TooShort {
        /// Which.
        side: Side,
        /// Its length.
        n: usize,
    },
    /// Stamps do not increase strictly.
    #[error("the {side:?} trajectory's stamp {stamp} (pose {index}) is not after the previous one, {previous}")]
    NotIncreasing {
        /// Which.
        side: Side,
        /// Pose index.
        index: usize,
        /// Its stamp.
        stamp: f64,
        /// The previous stamp.
        previous: f64,
    },
    /// A stamp or pose is not finite.
    #[error("the {side:?} trajectory's pose {index} is not finite")]
    NonFinite {
        /// Which.
        side: Side,
        /// Pose index.
        index: usize,
    },
    /// No common time.
    #[error("the trajectories do not overlap in time: the reference spans [{ref_start:.3}, {ref_end:.3}] s, the target [{tgt_start:.3}, {tgt_end:.3}] s + offset {offset} s")]
    NoOverlap {
        /// Reference start.
        ref_start: f64,
        /// Reference end.
        ref_end: f64,
        /// Target start (its clock).
        tgt_start: f64,
        /// Target end (its clock).
        tgt_end: f64,
        /// The offset used.
        offset: f64,
    },
    /// A setting is out of range.
    #[error("association: {0}")]
    BadSettings(String),
}

fn check(t: &Trajectory, side: Side) -> Result<(), AssociationError> {
    if t.len() < 2 || t.poses.len() != t.len() {
        return Err(AssociationError::TooShort { side, n: t.len().min(t.poses.len()) });
    }
    for (index, (s, p)) in t.stamps.iter().zip(&t.poses).enumerate() {
        let finite = s.is_finite()
            && p.translation.iter().all(|v| v.is_finite())
            && p.rotation.quaternion().coords.iter().all(|v| v.is_finite());
        if !finite {
            return Err(AssociationError::NonFinite { side, index });
        }
        if index > 0 && *s <= t.stamps[index - 1] {
            return Err(AssociationError::NotIncreasing { side, index, stamp: *s, previous: t.stamps[index - 1] });
        }
    }
    Ok(())
}

fn median_period(stamps: &[f64]) -> f64 {
    let mut d: Vec<f64> = stamps.windows(2).map(|w| w[1] - w[0]).collect();
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

fn gaps_of(stamps: &[f64], max_gap: f64, side: Side, shift: f64) -> Vec<Gap> {
    stamps
        .windows(2)
        .filter(|w| w[1] - w[0] > max_gap)
        .map(|w| Gap { side, start: w[0] + shift, end: w[1] + shift })
        .collect()
}

/// Indices `k` of target poses reached by a jump (step `k−1 → k` much faster than the median).
pub fn detect_jumps(target: &Trajectory, jump_factor: f64) -> Vec<usize> {
    let n = target.len();
    if n < 3 {
        return Vec::new();
    }
    let speeds: Vec<(f64, f64)> = (1..n)
        .map(|k| {
            let dt = (target.stamps[k] - target.stamps[k - 1]).max(1e-9);
            let d = target.poses[k - 1].between(&target.poses[k]);
            (d.translation.norm() / dt, d.rotation.log().norm() / dt)
        })
        .collect();
    let median = |f: &dyn Fn(&(f64, f64)) -> f64| {
        let mut v: Vec<f64> = speeds.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (mt, mr) = (median(&|s| s.0), median(&|s| s.1));
    // Floors: a still camera (median 0) must not make every small motion a jump.
    let (lt, lr) = (jump_factor * mt.max(1e-3), jump_factor * mr.max(1e-3));
    speeds.iter().enumerate().filter(|(_, (t, r))| *t > lt || *r > lr).map(|(k, _)| k + 1).collect()
}

/// Associates `target` (camera clock) with `reference` (LiDAR clock) under the offset
/// `offset` (`t_ref = τ_target + offset`); see the module documentation.
pub fn associate(
    reference: &Trajectory,
    target: &Trajectory,
    offset: f64,
    settings: &AssociationSettings,
) -> Result<Associated, AssociationError> {
    if !(settings.max_gap_s.is_finite() && settings.max_gap_s > 0.0) {
        return Err(AssociationError::BadSettings(format!("max_gap_s must be > 0, got {}", settings.max_gap_s)));
    }
    if !offset.is_finite() {
        return Err(AssociationError::BadSettings(format!("the time offset must be finite, got {offset}")));
    }
    check(reference, Side::Reference)?;
    check(target, Side::Target)?;
    let (rs, re) = (reference.stamps[0], reference.stamps[reference.len() - 1]);
    let (ts, te) = (target.stamps[0], target.stamps[target.len() - 1]);
    if ts + offset >= re || te + offset <= rs {
        return Err(AssociationError::NoOverlap { ref_start: rs, ref_end: re, tgt_start: ts, tgt_end: te, offset });
    }
    if !(settings.camera_gap_periods.is_finite() && settings.camera_gap_periods >= 0.0) {
        return Err(AssociationError::BadSettings(format!(
            "camera_gap_periods must be >= 0, got {}",
            settings.camera_gap_periods
        )));
    }
    let jumps = detect_jumps(target, settings.jump_factor);
    let camera_gap = settings.max_gap_s.max(settings.camera_gap_periods * median_period(&target.stamps));
    let mut gaps = gaps_of(&reference.stamps, settings.max_gap_s, Side::Reference, 0.0);
    gaps.extend(gaps_of(&target.stamps, camera_gap, Side::Target, offset));
    let lidar_gap_at = |t: f64| gaps.iter().any(|g| g.side == Side::Reference && t > g.start && t < g.end);
    // A step (t0, t1) of the samples crosses a gap of either trajectory.
    let crosses_gap = |t0: f64, t1: f64| gaps.iter().any(|g| g.start < t1 && g.end > t0);
    let ref_snippet = PoseSnippet::new(reference.stamps.clone(), reference.poses.clone())
        .map_err(|e| AssociationError::BadSettings(e.to_string()))?
        .with_interpolation(settings.interpolation);
    let mut out = Associated {
        stamps: Vec::new(),
        target_stamps: Vec::new(),
        reference: Vec::new(),
        target: Vec::new(),
        segments: Vec::new(),
        continuous: Vec::new(),
        gaps: Vec::new(),
        dropped: 0,
        jumps: jumps.clone(),
    };
    let mut previous: Option<(f64, usize)> = None;
    let mut segment = 0;
    for (k, (&tau, pose)) in target.stamps.iter().zip(&target.poses).enumerate() {
        if jumps.contains(&k) {
            segment += 1;
        }
        let t = tau + offset;
        if !ref_snippet.covers(t) || lidar_gap_at(t) {
            out.dropped += 1;
            previous = None;
            continue;
        }
        let r = ref_snippet.pose_at(t).map_err(|e| AssociationError::BadSettings(e.to_string()))?;
        out.continuous.push(previous.is_some_and(|(t0, s0)| s0 == segment && !crosses_gap(t0, t)));
        out.stamps.push(t);
        out.target_stamps.push(tau);
        out.reference.push(r);
        out.target.push(*pose);
        out.segments.push(segment);
        previous = Some((t, segment));
    }
    out.gaps = gaps;
    Ok(out)
}

/// The motion pairs of associated samples; see the module documentation. Also returns, per pair,
/// the sample indices `(k, k + m)`.
pub fn motion_pairs(associated: &Associated, settings: &AssociationSettings) -> (Vec<MotionPair>, Vec<(usize, usize)>) {
    // Stamps are compared with a tolerance so that a span of exactly the interval (30 camera
    // periods of 1/30 s) counts as reaching it despite rounding.
    const EPS: f64 = 1e-9;
    let n = associated.stamps.len();
    let stride = settings.pair_interval_s / settings.pairs_per_interval.max(1) as f64;
    let mut pairs = Vec::new();
    let mut index = Vec::new();
    let mut next_start = f64::NEG_INFINITY;
    let mut k = 0;
    while k < n {
        if associated.stamps[k] < next_start - EPS {
            k += 1;
            continue;
        }
        // The smallest m reaching the interval over continuous steps.
        let mut j = k;
        let mut ok = false;
        while j + 1 < n && associated.continuous[j + 1] {
            j += 1;
            if associated.stamps[j] - associated.stamps[k] >= settings.pair_interval_s - EPS {
                ok = true;
                break;
            }
        }
        if ok {
            pairs.push(MotionPair {
                lidar: associated.reference[k].between(&associated.reference[j]),
                camera: associated.target[k].between(&associated.target[j]),
                segment: associated.segments[k],
            });
            index.push((k, j));
            next_start = associated.stamps[k] + stride;
            k += 1;
        } else {
            // No pair from here to the end of this continuous run: skip to the next run.
            k = j + 1;
        }
    }
    (pairs, index)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use rigcal_engine::SO3;

    fn pose(t: f64) -> SE3 {
        SE3::new(
            SO3::exp(&Vector3::new(0.3 * (0.7 * t).sin(), 0.2 * (1.1 * t).cos(), 0.5 * t)),
            Vector3::new(t, (0.5 * t).sin(), 0.1 * t),
        )
    }

    fn traj(t0: f64, t1: f64, rate: f64, shift: f64) -> Trajectory {
        let n = ((t1 - t0) * rate) as usize;
        let stamps: Vec<f64> = (0..n).map(|k| t0 + k as f64 / rate).collect();
        let poses = stamps.iter().map(|&t| pose(t + shift)).collect();
        Trajectory { stamps, poses, ..Trajectory::default() }
    }

    #[test]
    fn samples_at_the_camera_stamps_with_the_lidar_interpolated() {
        let lidar = traj(0.0, 20.0, 10.0, 0.0);
        // camera at 30 Hz with δ = 0.05: camera time τ shows true time τ + δ
        let camera = traj(0.3, 19.7, 30.0, 0.05);
        let a = associate(&lidar, &camera, 0.05, &AssociationSettings::default()).unwrap();
        assert!(a.gaps.is_empty() && a.jumps.is_empty());
        assert_eq!(a.stamps.len() + a.dropped, camera.len());
        let geodesic = AssociationSettings { interpolation: Interpolation::Geodesic, ..AssociationSettings::default() };
        let g = associate(&lidar, &camera, 0.05, &geodesic).unwrap();
        let (mut worst_cubic, mut worst_geodesic) = (0.0f64, 0.0f64);
        for (k, &t) in a.stamps.iter().enumerate() {
            // the camera poses as measured, at their own stamps
            let j = camera.stamps.iter().position(|&s| s == a.target_stamps[k]).unwrap();
            assert_eq!(a.target[k], camera.poses[j]);
            assert!((t - a.target_stamps[k] - 0.05).abs() < 1e-12);
            worst_cubic = worst_cubic.max(a.reference[k].between(&pose(t)).log().norm());
            worst_geodesic = worst_geodesic.max(g.reference[k].between(&pose(t)).log().norm());
        }
        // the cubic interpolation of the 10 Hz LiDAR is far closer to the truth than the geodesic
        assert!(worst_geodesic > 5e-4 && worst_cubic < worst_geodesic / 10.0, "{worst_cubic} vs {worst_geodesic}");
        let (pairs, _) = motion_pairs(&a, &AssociationSettings::default());
        assert!(pairs.len() > 15);
        // A keyframe camera (irregular, up to 0.67 s apart: longer than max_gap_s) is not a
        // string of gaps.
        let mut keyframes = traj(0.3, 19.7, 30.0, 0.05);
        let keep: Vec<usize> = (0..keyframes.len()).filter(|k| [0, 5, 25].contains(&(k % 40))).collect();
        keyframes.stamps = keep.iter().map(|&k| keyframes.stamps[k]).collect();
        keyframes.poses = keep.iter().map(|&k| keyframes.poses[k]).collect();
        let a = associate(&lidar, &keyframes, 0.05, &AssociationSettings::default()).unwrap();
        assert!(a.gaps.is_empty(), "{:?}", a.gaps);
        assert!(motion_pairs(&a, &AssociationSettings::default()).0.len() > 10);
    }

    #[test]
    fn gaps_jumps_and_bad_stamps_are_reported() {
        let lidar = traj(0.0, 20.0, 10.0, 0.0);
        let mut camera = traj(0.0, 20.0, 30.0, 0.0);
        // tracking loss: remove 8–9.5 s
        let keep: Vec<usize> = (0..camera.len()).filter(|&k| !(8.0..9.5).contains(&camera.stamps[k])).collect();
        camera.stamps = keep.iter().map(|&k| camera.stamps[k]).collect();
        camera.poses = keep.iter().map(|&k| camera.poses[k]).collect();
        // relocalization into a new map at 14 s: everything after is moved far away
        let jump = SE3::new(SO3::exp(&Vector3::new(0.0, 0.0, 2.0)), Vector3::new(50.0, -20.0, 3.0));
        for k in 0..camera.len() {
            if camera.stamps[k] >= 14.0 {
                camera.poses[k] = jump.compose(&camera.poses[k]);
            }
        }
        let a = associate(&lidar, &camera, 0.0, &AssociationSettings::default()).unwrap();
        assert_eq!(a.gaps.len(), 1, "{:?}", a.gaps);
        assert_eq!(a.gaps[0].side, Side::Target);
        assert_eq!(a.jumps.len(), 1);
        assert!(a.segments.contains(&1));
        let (pairs, idx) = motion_pairs(&a, &AssociationSettings::default());
        for (p, (i, j)) in pairs.iter().zip(&idx) {
            assert!(!(a.stamps[*i] < 9.5 && a.stamps[*j] > 8.0), "pair spans the gap");
            assert_eq!(a.segments[*i], a.segments[*j]);
            assert!(p.camera.translation.norm() < 5.0, "pair spans the jump");
        }
        let mut bad = lidar.clone();
        bad.stamps[5] = bad.stamps[4];
        let e = associate(&bad, &camera, 0.0, &AssociationSettings::default()).unwrap_err();
        assert!(matches!(e, AssociationError::NotIncreasing { index: 5, .. }), "{e}");
        let far = traj(100.0, 120.0, 30.0, 0.0);
        assert!(matches!(
            associate(&lidar, &far, 0.0, &AssociationSettings::default()).unwrap_err(),
            AssociationError::NoOverlap { .. }
        ));
    }
}
