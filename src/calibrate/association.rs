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
//! A relocalization into a new map shows as a jump of the target trajectory, and a jump is
//! judged against what the LiDAR did over the same interval, never against the camera's own
//! speed (on a car the camera's median step is a straight, and every turn would look like a
//! jump). For the camera step `k−1 → k`, `B` the camera motion and `A` the LiDAR motion
//! interpolated at `τ_{k−1} + δ`, `τ_k + δ`:
//!
//! * **rotation**: conjugate rotations have equal angles (`R_B = R_Xᵀ R_A R_X`), so
//!   `e_r = |θ_B − θ_A|` needs neither `X` nor the scale;
//! * **translation**: `‖t_B‖ = s ‖R_Xᵀ(t_A + (R_A − I) t_X)‖`, so with the scale `s` of the
//!   step's neighbourhood (the median of `‖t_B‖ / ‖t_A‖` over the moving steps among the
//!   `JUMP_WINDOW` judged steps before it, and separately after it),
//!   `e_t = |‖t_B‖ / s − ‖t_A‖|` metres, which the lever arm can make as large as
//!   `θ_A ‖t_X‖`.
//!
//! A step is a jump when `e_r > max(jump_factor · median e_r, JUMP_MIN_ROTATION_RAD)`, or when `e_t` exceeds
//! `jump_factor · max(median e_t, 1 mm) + θ_A · JUMP_LEVER_ARM_M + JUMP_SCALE_SHARE · ‖t_A‖`
//! with the scales of both sides (a step at the border of two segments with different scales
//! agrees with one of them; a jump with neither). Steps the LiDAR does not cover (outside its
//! trajectory or across one of its gaps) fall back to the camera's own speeds: translation or
//! rotation speed above `jump_factor` times the median (floored at 1e-3). Each jump starts a
//! new segment, which gets its own scale; the pair that would span it is not formed.
//! [`number_segments`] renumbers the segments so that those with motion pairs come first, in
//! order (what the closed form and the refinement expect), and the others after.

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
    /// VO segment of every target pose, associated or not (the numbering of `segments`).
    pub pose_segments: Vec<usize>,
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
    median_of(stamps.windows(2).map(|w| w[1] - w[0]).collect()).unwrap_or(0.0)
}

fn gaps_of(stamps: &[f64], max_gap: f64, side: Side, shift: f64) -> Vec<Gap> {
    stamps
        .windows(2)
        .filter(|w| w[1] - w[0] > max_gap)
        .map(|w| Gap { side, start: w[0] + shift, end: w[1] + shift })
        .collect()
}

/// Judged camera steps on each side of a step whose median `‖t_B‖ / ‖t_A‖` is its scale
/// (module documentation).
pub const JUMP_WINDOW: usize = 30;
/// The smallest rotation disagreement of one step that is a jump, radians (3°): the LiDAR
/// interpolated at 10 Hz misses part of a sudden change of the turn rate (a car entering a
/// curve at 1 rad/s: 30 mrad in one camera step), which is not the camera's fault.
pub const JUMP_MIN_ROTATION_RAD: f64 = 0.05;
/// The lever arm (metres) a rotating step's translation disagreement is allowed per radian.
pub const JUMP_LEVER_ARM_M: f64 = 2.0;
/// The share of the LiDAR step a translation disagreement is allowed (scale drift).
pub const JUMP_SCALE_SHARE: f64 = 0.25;

/// One camera step judged against the LiDAR motion over the same interval.
#[derive(Clone, Copy, Debug)]
struct JudgedStep {
    /// The index of the pose after the step.
    k: usize,
    /// `θ_A`, radians.
    lidar_angle: f64,
    /// `‖t_A‖`, metres.
    lidar_distance: f64,
    /// `‖t_B‖`, camera units.
    camera_distance: f64,
    /// `|θ_B − θ_A|`, radians.
    rotation_disagreement: f64,
}

fn median_of(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// Indices `k` of target poses reached by a jump: the step `k−1 → k` disagrees with the
/// reference motion over the same interval (reference clock `t = τ + offset`), or, where the
/// reference does not cover the step, is far faster than the target's median step (module
/// documentation).
pub fn detect_jumps(reference: &Trajectory, target: &Trajectory, offset: f64, jump_factor: f64) -> Vec<usize> {
    let n = target.len().min(target.poses.len());
    if n < 3 {
        return Vec::new();
    }
    let snippet = PoseSnippet::new(reference.stamps.clone(), reference.poses.clone()).ok();
    let max_lidar_step = 0.5f64.max(5.0 * if reference.len() > 1 { median_period(&reference.stamps) } else { 0.0 });
    // The reference over [t0, t1], when it covers both ends without a gap in between.
    let reference_motion = |t0: f64, t1: f64| -> Option<SE3> {
        let s = snippet.as_ref()?;
        if !(s.covers(t0) && s.covers(t1)) {
            return None;
        }
        let i0 = reference.stamps.partition_point(|&t| t <= t0);
        let i1 = reference.stamps.partition_point(|&t| t < t1);
        let lo = i0.saturating_sub(1);
        let hi = (i1 + 1).min(reference.len());
        if reference.stamps[lo..hi].windows(2).any(|w| w[1] - w[0] > max_lidar_step) {
            return None;
        }
        Some(s.pose_at(t0).ok()?.between(&s.pose_at(t1).ok()?))
    };
    let mut judged = Vec::new();
    let mut unjudged = Vec::new();
    for k in 1..n {
        let b = target.poses[k - 1].between(&target.poses[k]);
        match reference_motion(target.stamps[k - 1] + offset, target.stamps[k] + offset) {
            Some(a) => {
                let lidar_angle = a.rotation.log().norm();
                judged.push(JudgedStep {
                    k,
                    lidar_angle,
                    lidar_distance: a.translation.norm(),
                    camera_distance: b.translation.norm(),
                    rotation_disagreement: (b.rotation.log().norm() - lidar_angle).abs(),
                });
            }
            None => unjudged.push(k),
        }
    }
    let mut jumps = Vec::new();
    if !judged.is_empty() {
        let rotation_threshold = (jump_factor
            * median_of(judged.iter().map(|j| j.rotation_disagreement).collect()).unwrap_or(0.0))
        .max(JUMP_MIN_ROTATION_RAD);
        let typical_distance = median_of(judged.iter().map(|j| j.lidar_distance).collect()).unwrap_or(0.0);
        let moving = |j: &JudgedStep| j.lidar_distance > (0.1 * typical_distance).max(1e-4) && j.camera_distance > 0.0;
        // The scale of the moving steps in judged[range], excluding the step itself.
        let local_scale = |range: std::ops::Range<usize>| {
            median_of(
                judged[range].iter().filter(|j| moving(j)).map(|j| j.camera_distance / j.lidar_distance).collect(),
            )
        };
        let disagreement = |j: &JudgedStep, s: f64| (j.camera_distance / s - j.lidar_distance).abs();
        let scales: Vec<(Option<f64>, Option<f64>)> = (0..judged.len())
            .map(|i| {
                let before = local_scale(i.saturating_sub(JUMP_WINDOW)..i);
                let after = local_scale(i + 1..(i + 1 + JUMP_WINDOW).min(judged.len()));
                (before, after)
            })
            .collect();
        let own: Vec<f64> = judged
            .iter()
            .zip(&scales)
            .filter_map(|(j, &(b, a))| {
                let s = b.or(a)?;
                moving(j).then(|| disagreement(j, s))
            })
            .collect();
        let translation_floor = jump_factor * median_of(own).unwrap_or(0.0).max(1e-3);
        for (j, &(before, after)) in judged.iter().zip(&scales) {
            let rotation_jump = j.rotation_disagreement > rotation_threshold;
            let allowed = translation_floor + j.lidar_angle * JUMP_LEVER_ARM_M + JUMP_SCALE_SHARE * j.lidar_distance;
            let sides: Vec<f64> = [before, after].into_iter().flatten().collect();
            let translation_jump = !sides.is_empty() && sides.iter().all(|&s| disagreement(j, s) > allowed);
            if rotation_jump || translation_jump {
                jumps.push(j.k);
            }
        }
    }
    if !unjudged.is_empty() {
        let speeds: Vec<(usize, f64, f64)> = (1..n)
            .map(|k| {
                let dt = (target.stamps[k] - target.stamps[k - 1]).max(1e-9);
                let d = target.poses[k - 1].between(&target.poses[k]);
                (k, d.translation.norm() / dt, d.rotation.log().norm() / dt)
            })
            .collect();
        let mt = median_of(speeds.iter().map(|s| s.1).collect()).unwrap_or(0.0);
        let mr = median_of(speeds.iter().map(|s| s.2).collect()).unwrap_or(0.0);
        // Floors: a still camera (median 0) must not make every small motion a jump.
        let (lt, lr) = (jump_factor * mt.max(1e-3), jump_factor * mr.max(1e-3));
        jumps.extend(unjudged.iter().filter(|&&k| speeds[k - 1].1 > lt || speeds[k - 1].2 > lr));
        jumps.sort_unstable();
    }
    jumps
}

/// The VO segments as the estimation numbers them: those with motion pairs first, `0..paired`
/// in time order (the closed form and the refinement expect consecutive numbers), then the
/// segments without pairs, `paired..total`.
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentNumbering {
    /// The segment of every target pose, renumbered.
    pub pose_segments: Vec<usize>,
    /// Segments with at least one motion pair.
    pub paired: usize,
    /// All segments.
    pub total: usize,
    /// The new number of each segment of [`Associated::segments`].
    pub renumbered: Vec<usize>,
}

/// Renumbers the segments of `associated` and of `pairs` (module documentation).
pub fn number_segments(associated: &Associated, pairs: &mut [MotionPair]) -> SegmentNumbering {
    let raw_total = associated.pose_segments.iter().copied().max().map_or(1, |m| m + 1);
    let mut map: Vec<Option<usize>> = vec![None; raw_total];
    let mut next = 0;
    for p in pairs.iter() {
        if map[p.segment].is_none() {
            map[p.segment] = Some(next);
            next += 1;
        }
    }
    let paired = next;
    for m in map.iter_mut().filter(|m| m.is_none()) {
        *m = Some(next);
        next += 1;
    }
    let map: Vec<usize> = map.into_iter().map(|m| m.unwrap_or(0)).collect();
    for p in pairs.iter_mut() {
        p.segment = map[p.segment];
    }
    SegmentNumbering {
        pose_segments: associated.pose_segments.iter().map(|&s| map[s]).collect(),
        paired,
        total: next,
        renumbered: map,
    }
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
    let jumps = detect_jumps(reference, target, offset, settings.jump_factor);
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
        pose_segments: Vec::with_capacity(target.len()),
    };
    let mut previous: Option<(f64, usize)> = None;
    let mut segment = 0;
    for (k, (&tau, pose)) in target.stamps.iter().zip(&target.poses).enumerate() {
        if jumps.contains(&k) {
            segment += 1;
        }
        out.pose_segments.push(segment);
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
    use crate::evaluation::synthetic::road_course_pose;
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

    /// A car at 15 m/s on the road course, at `rate`, the body moved by `x` and scaled, in the
    /// frame of its first pose (as a VO would give it).
    fn vehicle(duration: f64, rate: f64, scale: f64, x: &SE3) -> Trajectory {
        let n = (duration * rate) as usize;
        let stamps: Vec<f64> = (0..n).map(|i| i as f64 / rate).collect();
        let c0 = road_course_pose(0.0).compose(x).inverse();
        let poses = stamps
            .iter()
            .map(|t| {
                let c = c0.compose(&road_course_pose(15.0 * t).compose(x));
                SE3::new(c.rotation, c.translation * scale)
            })
            .collect();
        Trajectory { stamps, poses, ..Trajectory::default() }
    }

    #[test]
    fn a_car_turning_after_a_straight_is_not_a_relocalization() {
        let x = SE3::new(SO3::exp(&Vector3::new(1.2, -0.3, 0.4)), Vector3::new(0.4, -0.2, 0.3));
        let lidar = vehicle(60.0, 10.0, 1.0, &SE3::identity());
        let mut camera = vehicle(60.0, 30.0, 0.5, &x);
        let s = AssociationSettings::default();
        let a = associate(&lidar, &camera, 0.0, &s).unwrap();
        assert!(a.jumps.is_empty(), "turns taken for jumps at {:?}", a.jumps);
        // The camera's own median speed would call every turn a jump.
        let turning = (1..camera.len())
            .filter(|&k| camera.poses[k - 1].between(&camera.poses[k]).rotation.log().norm() * 30.0 > 20.0 * 1e-3)
            .count();
        assert!(turning > 50, "{turning}");
        // A relocalization in the middle of a straight is found, and only it.
        let jump = SE3::new(SO3::exp(&Vector3::new(0.0, 0.3, 0.0)), Vector3::new(-3.0, 1.0, 0.5));
        let at = camera.stamps.iter().position(|&t| t >= 5.0).unwrap();
        for p in &mut camera.poses[at..] {
            *p = jump.compose(p);
        }
        let a = associate(&lidar, &camera, 0.0, &s).unwrap();
        assert_eq!(a.jumps, vec![at]);
        // Also when the new map has a different scale (only a translation jump): the steps on
        // both sides agree with their own side's scale.
        let mut rescaled = vehicle(60.0, 30.0, 0.5, &x);
        let base = rescaled.poses[at - 1];
        for k in at..rescaled.len() {
            let step = base.between(&rescaled.poses[k]);
            let moved = SE3::new(step.rotation, step.translation * 2.5 + Vector3::new(4.0, 0.0, 0.0));
            rescaled.poses[k] = base.compose(&moved);
        }
        let a = associate(&lidar, &rescaled, 0.0, &s).unwrap();
        assert_eq!(a.jumps, vec![at]);
    }

    #[test]
    fn segments_with_pairs_are_numbered_first_and_consecutively() {
        let lidar = traj(0.0, 30.0, 10.0, 0.0);
        let mut camera = traj(0.0, 30.0, 30.0, 0.0);
        // Two relocalizations 0.5 s apart: the segment between them is too short for a pair.
        for (at, j) in [(10.0, Vector3::new(40.0, 0.0, 0.0)), (10.5, Vector3::new(0.0, 30.0, 2.0))] {
            let jump = SE3::new(SO3::exp(&Vector3::new(0.0, 0.0, 1.0)), j);
            for k in 0..camera.len() {
                if camera.stamps[k] >= at {
                    camera.poses[k] = jump.compose(&camera.poses[k]);
                }
            }
        }
        let a = associate(&lidar, &camera, 0.0, &AssociationSettings::default()).unwrap();
        assert_eq!(a.jumps.len(), 2, "{:?}", a.jumps);
        let (mut pairs, _) = motion_pairs(&a, &AssociationSettings::default());
        assert!(pairs.iter().all(|p| p.segment != 1), "the short segment has no pair");
        let numbering = number_segments(&a, &mut pairs);
        assert_eq!((numbering.paired, numbering.total), (2, 3));
        let mut seen: Vec<usize> = pairs.iter().map(|p| p.segment).collect();
        seen.dedup();
        assert_eq!(seen, vec![0, 1]);
        // The short segment's poses come last in the numbering.
        let k = camera.stamps.iter().position(|&t| t >= 10.2).unwrap();
        assert_eq!(numbering.pose_segments[k], 2);
        assert_eq!(numbering.pose_segments.len(), camera.len());
        assert_eq!(*numbering.pose_segments.last().unwrap(), 1);
    }
}
