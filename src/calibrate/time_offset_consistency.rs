//! Is the time offset determined? A split-half consistency test of `δ`.
//!
//! The hand-eye refinement's σ of `δ` (`t_lidar = t_camera + δ`, seconds) is right only if the
//! pairs' errors are what the noise model says. On real trajectories they are not always: on
//! KITTI 00 (car, 10 Hz, yaw-only driving) the estimators' poses and the ground truth share
//! their frame stamps (true `δ` = 0), yet `δ` comes out 32–72 ms at a σ of 3–5 ms, because
//! timing errors of the odometry (and the reference) that vary along the drive look like an
//! offset. A confident wrong number is what the tool must not give.
//!
//! # Test
//!
//! The refinement's inlier pairs, in time order, are split at the median start stamp into two
//! halves that share no pair. Each half is refined on its own (extrinsic, scales and `δ`,
//! starting at the whole recording's solution, the weak directions held as there), giving
//! `δ₁ ± σ₁` and `δ₂ ± σ₂` (each σ with its own variance and correlation factors). If `δ`
//! were determined by the data to its σ, the two would agree within their combined σ:
//!
//! `z = |δ₁ − δ₂| / √(σ₁² + σ₂²)`.
//!
//! When `z > threshold` (default 3: a 0.3 % false alarm rate for Gaussian errors), the data do
//! not determine `δ` to the precision the model claims. The pipeline then reports `δ` as not
//! consistently determined (a warning and `observability.time_offset_consistent = false` in
//! the output) and widens its σ to the spread the halves show: the whole recording's `δ` is
//! roughly their mean, whose error the halves' disagreement bounds, so
//! `σ_δ ← max(σ_δ, |δ₁ − δ₂| / 2, σ₁, σ₂)`. Its value is kept (no better one exists from the
//! data; a known offset should be given with `--time-offset`).
//!
//! Halves with fewer than [`MIN_PAIRS_PER_HALF`] pairs are not tested (`None`).
//!
//! # Stage agreement
//!
//! The joint and sliding-window modes estimate `δ` again, in the larger problem with every
//! camera pose, from the same motion as the hand-eye refinement. Two estimates of one quantity
//! from the same data that differ by more than `threshold` times their combined σ
//! (`√(σ_r² + σ_f²)`, conservative: their correlation would make it smaller) mean that at least
//! one of them is not determined to its σ. Seen on the synthetic ground robot (planar
//! motion, where `δ` trades against the lever arm along the direction of travel) and on the
//! low-excitation walk: the refinement gives `δ` within 1–7 ms of the truth, the joint problem
//! 43–46 ms off at a σ of 4.5 ms. The pipeline then solves the mode's problem again with `δ`
//! held at the refinement's value, reports `δ` as not consistently determined and widens its σ
//! to `max(σ_r, |δ_free − δ_refinement|)` ([`TimeOffsetConsistency::stages`]).

use super::refine::{refine, PairStamps, RefineError, RefineInput, RefineSettings, Refined};
use rigcal_engine::EngineError;

/// Fewest pairs in each half for the test to be made.
pub const MIN_PAIRS_PER_HALF: usize = 10;

/// The outcome of the split-half test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeOffsetConsistency {
    /// `δ` of the first half (seconds).
    pub first_s: f64,
    /// Its σ (seconds).
    pub first_std_s: f64,
    /// `δ` of the second half (seconds).
    pub second_s: f64,
    /// Its σ (seconds).
    pub second_std_s: f64,
    /// `|δ₁ − δ₂| / √(σ₁² + σ₂²)`.
    pub z: f64,
    /// The threshold `z` was tested against.
    pub threshold: f64,
    /// When the joint / sliding-window problem's own `δ` disagreed with the refinement's and
    /// was replaced by it: `(δ_refinement, σ_refinement, δ_free)`, seconds.
    pub stages: Option<(f64, f64, f64)>,
}

impl TimeOffsetConsistency {
    /// Whether the halves agree (`z ≤ threshold`).
    pub fn halves_agree(&self) -> bool {
        self.z <= self.threshold
    }

    /// Whether the joint / sliding-window problem's `δ` agreed with the refinement's (else it
    /// was held at the refinement's, and `stages` says what it had been).
    pub fn stages_agree(&self) -> bool {
        self.stages.is_none()
    }

    /// Both tests pass.
    pub fn consistent(&self) -> bool {
        self.halves_agree() && self.stages_agree()
    }

    /// The σ of the final `δ` that the tests support: `σ` itself when both pass; else widened
    /// to `|δ₁ − δ₂| / 2`, `σ₁`, `σ₂` (halves) and `|δ_final − δ_refinement|` (stages), as failed
    /// (module documentation).
    pub fn widened_std(&self, std_s: f64) -> f64 {
        let mut s = std_s;
        if !self.halves_agree() {
            s = s.max(0.5 * (self.first_s - self.second_s).abs()).max(self.first_std_s).max(self.second_std_s);
        }
        if let (false, Some((d_r, _, d_f))) = (self.stages_agree(), self.stages) {
            s = s.max((d_f - d_r).abs());
        }
        s
    }
}

/// The split-half test of `δ` on `input`'s pairs (those flagged in `inliers`), each half
/// refined from `whole`'s solution with `settings` (which must estimate `δ`).
/// `None` when `δ` is not estimated, or either half has fewer than [`MIN_PAIRS_PER_HALF`] pairs.
pub fn check_time_offset_consistency(
    input: &RefineInput,
    whole: &Refined,
    inliers: &[bool],
    settings: &RefineSettings,
    threshold: f64,
) -> Result<Option<TimeOffsetConsistency>, RefineError> {
    if !settings.estimate_time_offset {
        return Ok(None);
    }
    let mut kept: Vec<PairStamps> = input
        .pairs
        .iter()
        .zip(inliers.iter().chain(std::iter::repeat(&true)))
        .filter(|(_, &k)| k)
        .map(|(p, _)| *p)
        .collect();
    kept.sort_by(|a, b| a.tau_a.total_cmp(&b.tau_a));
    let half = kept.len() / 2;
    if half < MIN_PAIRS_PER_HALF {
        return Ok(None);
    }
    // The halves share no pair: the second starts after the first's last start.
    let (first, second) = kept.split_at(half);
    // The two halves are independent problems: solved side by side.
    let solve_half = |half_pairs: &[PairStamps]| -> Result<Option<(f64, f64)>, RefineError> {
        // The half's VO segments, renumbered from 0 (a segment the half does not see would be
        // an unconstrained scale), each starting at the whole recording's scale.
        let mut segments: Vec<usize> = half_pairs.iter().map(|p| p.segment).collect();
        segments.sort_unstable();
        segments.dedup();
        let pairs: Vec<PairStamps> = half_pairs
            .iter()
            .map(|p| PairStamps { segment: segments.binary_search(&p.segment).unwrap_or(0), ..*p })
            .collect();
        let scales: Vec<f64> = segments.iter().map(|&k| whole.scales.get(k).copied().unwrap_or(1.0)).collect();
        let refined = refine(
            &RefineInput {
                lidar: input.lidar,
                lidar_covariances: input.lidar_covariances,
                camera: input.camera,
                pairs: &pairs,
                extrinsic: whole.extrinsic,
                scales: &scales,
                time_offset: whole.time_offset,
                prior: input.prior,
                inherited_holds: &whole.holds,
            },
            settings,
        );
        match refined {
            Ok(r) => Ok(r.time_offset_std.filter(|_| r.time_offset.is_finite()).map(|std| (r.time_offset, std))),
            Err(RefineError::Engine(EngineError::Interrupted)) => Err(RefineError::Engine(EngineError::Interrupted)),
            // A half the solver cannot handle (too little motion in it) is no evidence either way.
            Err(_) => Ok(None),
        }
    };
    let (a, b) = rayon::join(|| solve_half(first), || solve_half(second));
    let (Some(a), Some(b)) = (a?, b?) else {
        return Ok(None);
    };
    let estimates = [a, b];
    let ((d1, s1), (d2, s2)) = (estimates[0], estimates[1]);
    let combined = (s1 * s1 + s2 * s2).sqrt();
    let z = if combined > 0.0 { (d1 - d2).abs() / combined } else { f64::INFINITY };
    Ok(Some(TimeOffsetConsistency {
        first_s: d1,
        first_std_s: s1,
        second_s: d2,
        second_std_s: s2,
        z,
        threshold,
        stages: None,
    }))
}
