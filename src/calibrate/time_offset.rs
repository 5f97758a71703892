//! First estimate of the time offset between two trajectories by cross-correlating their
//! angular-speed magnitudes.
//!
//! # Why angular speed
//!
//! For a rigid rig, `‖ω_lidar(t)‖ = ‖ω_camera(t − δ)‖` whatever the extrinsic rotation (the
//! angular velocities differ only by the rotation `R_X`) and whatever the camera scale (rotation
//! has none): the magnitude is the one signal both trajectories share before anything is
//! calibrated. The convention is docs/conventions.md's `t_lidar = t_camera + δ`: an event at camera time
//! `τ` is seen by the LiDAR at `τ + δ`.
//!
//! # Method
//!
//! 1. Each trajectory's angular speed `‖Log(R_kᵀ R_{k+1})‖ / (t_{k+1} − t_k)` (rad/s) at the
//!    interval mid-times, resampled on a uniform grid of step `h` by linear interpolation and
//!    smoothed by a centred moving average of `smoothing_s` (VO rotations are noisy).
//!    Steps that are not a measurement of the motion are left out (no value on the grid near
//!    them, rather than an interpolated one): a gap (a step longer than `max_gap_s` and than
//!    `gap_periods` median steps), a jump (an angular speed above `jump_factor` times the
//!    median, as a relocalization into a new map gives; one such spike of tens of rad/s would
//!    otherwise dominate the correlation), and a repeated pose (frozen output).
//! 2. For each candidate `δ = j h`, `|δ| ≤ range`, the normalized (Pearson) correlation of
//!    `ω_L(t)` and `ω_C(t − δ)` over the grid points where both exist; candidates whose overlap
//!    is below `min_overlap_s` are skipped. The sums run over every `m`-th grid point,
//!    `m = ⌊smoothing_s / (5 h)⌋` (at least 1; 5 with the defaults): the moving average has
//!    removed what varies faster than `smoothing_s`, so points `smoothing_s / 5` apart sample
//!    the products well beyond their bandwidth (the correlation of 10-minute recordings is five
//!    times cheaper, its value unchanged to ~1e-4), while the candidates keep the step `h`.
//! 3. The best `δ` refined by a parabola through the peak and its neighbours.
//!
//! The result keeps the whole correlation curve (for the report's plot), the peak value and the
//! ratio of the best secondary peak (another local maximum of the curve, away from the main
//! one) to the main one (an ambiguity measure: periodic motion gives several similar peaks; a
//! broad single peak, as slow motion gives, does not count). A flat angular speed (too little rotation change) or too short an
//! overlap is an error, not a guess.

use rigcal_engine::SE3;

/// Settings of [`estimate_time_offset`].
#[derive(Clone, Debug, PartialEq)]
pub struct TimeOffsetSearch {
    /// Centre of the search, seconds (a prior guess).
    pub center_s: f64,
    /// Half-width of the search, seconds.
    pub range_s: f64,
    /// Grid step `h`, seconds.
    pub step_s: f64,
    /// Moving-average width, seconds.
    pub smoothing_s: f64,
    /// Minimum overlap of the two signals for a candidate, seconds.
    pub min_overlap_s: f64,
    /// A step longer than this (and than `gap_periods` median steps) is a gap, seconds.
    pub max_gap_s: f64,
    /// See `max_gap_s`.
    pub gap_periods: f64,
    /// A step whose angular speed exceeds this factor times the median is a jump.
    pub jump_factor: f64,
}

impl Default for TimeOffsetSearch {
    fn default() -> Self {
        Self {
            center_s: 0.0,
            range_s: 0.2,
            step_s: 0.002,
            smoothing_s: 0.05,
            min_overlap_s: 5.0,
            max_gap_s: 0.5,
            gap_periods: 10.0,
            jump_factor: 20.0,
        }
    }
}

/// The cross-correlation estimate.
#[derive(Clone, Debug, PartialEq)]
pub struct TimeOffsetEstimate {
    /// `δ` in seconds (`t_lidar = t_camera + δ`).
    pub offset_s: f64,
    /// Correlation at the peak (−1 … 1).
    pub peak_correlation: f64,
    /// The highest other local maximum of the curve, at least `4 · smoothing_s` away from the
    /// peak, relative to the peak (0 when there is none).
    pub secondary_peak_ratio: f64,
    /// The curve `(δ, correlation)`.
    pub curve: Vec<(f64, f64)>,
}

/// Why no time offset could be estimated.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TimeOffsetError {
    /// A setting is out of range.
    #[error("time-offset search: {0}")]
    BadSettings(String),
    /// A trajectory is too short to have an angular speed.
    #[error("the {0} trajectory has fewer than 3 poses")]
    TooShort(&'static str),
    /// The signals do not overlap long enough at any candidate offset.
    #[error("the trajectories overlap for less than {min_overlap_s} s at every offset in [{lo:.3}, {hi:.3}] s")]
    NoOverlap {
        /// Required overlap.
        min_overlap_s: f64,
        /// Search start.
        lo: f64,
        /// Search end.
        hi: f64,
    },
    /// The angular speed hardly changes: nothing to correlate.
    #[error("the {which} angular speed is nearly constant (std {std_deg_s:.4} °/s): too little rotation change to align the trajectories in time")]
    Flat {
        /// Which trajectory.
        which: &'static str,
        /// Standard deviation of its angular speed, °/s.
        std_deg_s: f64,
    },
}

/// Angular speed at interval mid-times: `(t_mid, ‖ω‖)`, NaN for a step that is a gap, a jump
/// or a repeated pose (module documentation).
fn angular_speed(stamps: &[f64], poses: &[SE3], search: &TimeOffsetSearch) -> Vec<(f64, f64)> {
    let steps: Vec<(f64, f64, f64, bool)> = stamps
        .windows(2)
        .zip(poses.windows(2))
        .filter_map(|(t, p)| {
            let dt = t[1] - t[0];
            (dt > 0.0).then(|| {
                let angle = p[0].rotation.inverse().compose(&p[1].rotation).log().norm();
                (0.5 * (t[0] + t[1]), angle / dt, dt, p[0] == p[1])
            })
        })
        .collect();
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    };
    let period = median(steps.iter().map(|s| s.2).collect());
    let speed = median(steps.iter().map(|s| s.1).collect());
    let max_dt = search.max_gap_s.max(search.gap_periods * period);
    // Floor: a nearly still trajectory (median ~0) must not make every small motion a jump.
    let max_speed = search.jump_factor * speed.max(1e-3);
    steps
        .into_iter()
        .map(|(t, w, dt, repeated)| (t, if dt > max_dt || w > max_speed || repeated { f64::NAN } else { w }))
        .collect()
}

/// A signal on the uniform grid `t0 + k h`.
struct Gridded {
    t0: f64,
    h: f64,
    values: Vec<f64>,
}

impl Gridded {
    fn new(samples: &[(f64, f64)], h: f64, smoothing: f64) -> Option<Self> {
        let (first, last) = (samples.first()?.0, samples.last()?.0);
        let n = ((last - first) / h).floor() as usize + 1;
        let mut values = Vec::with_capacity(n);
        let mut j = 0;
        for k in 0..n {
            let t = first + k as f64 * h;
            while j + 2 < samples.len() && samples[j + 1].0 < t {
                j += 1;
            }
            let (a, b) = (samples[j], samples[(j + 1).min(samples.len() - 1)]);
            let v = if b.0 > a.0 { a.1 + (b.1 - a.1) * ((t - a.0) / (b.0 - a.0)).clamp(0.0, 1.0) } else { a.1 };
            values.push(v);
        }
        let half = (smoothing / h / 2.0).round() as usize;
        if half > 0 && values.len() > 2 * half {
            // Moving average over the values present (NaN: missing); a missing value stays so.
            let mut prefix = vec![(0.0, 0usize); values.len() + 1];
            for (i, v) in values.iter().enumerate() {
                let (sum, count) = prefix[i];
                prefix[i + 1] = if v.is_nan() { (sum, count) } else { (sum + v, count + 1) };
            }
            values = (0..values.len())
                .map(|i| {
                    let lo = i.saturating_sub(half);
                    let hi = (i + half + 1).min(values.len());
                    let (sum, count) = (prefix[hi].0 - prefix[lo].0, prefix[hi].1 - prefix[lo].1);
                    if values[i].is_nan() || count == 0 {
                        f64::NAN
                    } else {
                        sum / count as f64
                    }
                })
                .collect();
        }
        Some(Self { t0: first, h, values })
    }

    /// Standard deviation of the values present.
    fn std(&self) -> f64 {
        let present: Vec<f64> = self.values.iter().copied().filter(|v| !v.is_nan()).collect();
        let n = present.len().max(1) as f64;
        let mean = present.iter().sum::<f64>() / n;
        (present.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt()
    }
}

/// The camera signal resampled for candidate offsets `δ_j = center + j h`: on the common grid
/// step `h`, the camera sample for LiDAR time `t_k = t0_L + k h` is at index
/// `u = (t_k − δ_j − t0_C) / h = k − j + base`, `base = (t0_L − center − t0_C) / h`, whose
/// fractional part `f` does not depend on `k` or `j`. So the camera signal is interpolated at
/// fraction `f` once (`shifted[i] = c[i] (1 − f) + c[i + 1] f`) and every candidate is an
/// integer shift `i = k − j + ⌊base⌋`: no per-sample division or rounding.
struct Shifted {
    values: Vec<f64>,
    /// `⌊base⌋`.
    origin: i64,
}

impl Shifted {
    fn new(lidar: &Gridded, camera: &Gridded, center: f64) -> Self {
        let base = (lidar.t0 - center - camera.t0) / lidar.h;
        let origin = base.floor();
        let f = base - origin;
        let values = camera.values.windows(2).map(|w| w[0] * (1.0 - f) + w[1] * f).collect();
        Self { values, origin: origin as i64 }
    }
}

/// Pearson correlation of `lidar(t)` and `camera(t − δ_j)` on the LiDAR grid (see [`Shifted`])
/// over the points where both are present; `None` when they cover less than `min_overlap`
/// seconds.
fn correlation(lidar: &Gridded, camera: &Shifted, j: i64, min_overlap: f64, stride: usize) -> Option<f64> {
    // Valid k: 0 ≤ k < len_L and 0 ≤ k − j + origin < len_C'.
    let shift = camera.origin - j;
    let k0 = (-shift).max(0);
    let k1 = (lidar.values.len() as i64).min(camera.values.len() as i64 - shift);
    if k1 - k0 < 3 || ((k1 - k0 - 1) as f64) * lidar.h < min_overlap {
        return None;
    }
    let (mut sx, mut sy, mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut count = 0usize;
    let xs = &lidar.values[k0 as usize..k1 as usize];
    let ys = &camera.values[(k0 + shift) as usize..(k1 + shift) as usize];
    for (&x, &y) in xs.iter().zip(ys).step_by(stride) {
        if x.is_nan() || y.is_nan() {
            continue;
        }
        count += 1;
        sx += x;
        sy += y;
        sxx += x * x;
        syy += y * y;
        sxy += x * y;
    }
    if count < 3 || ((count - 1) as f64) * lidar.h * (stride as f64) < min_overlap {
        return None;
    }
    let n = count as f64;
    let cov = sxy / n - sx / n * sy / n;
    let vx = sxx / n - (sx / n).powi(2);
    let vy = syy / n - (sy / n).powi(2);
    (vx > 0.0 && vy > 0.0).then(|| cov / (vx * vy).sqrt())
}

/// The highest other peak of the correlation curve: the best interior local maximum (at least
/// its two neighbours' value) more than `exclusion` seconds from the main peak at `d0`;
/// `−∞` when there is none. A curve that only falls away from the main peak (slow motion
/// gives a broad one) has no second peak, however high its values stay.
fn secondary_peak(curve: &[(f64, f64)], d0: f64, exclusion: f64) -> f64 {
    curve
        .windows(3)
        .filter(|w| (w[1].0 - d0).abs() > exclusion && w[1].1 >= w[0].1 && w[1].1 >= w[2].1)
        .map(|w| w[1].1)
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Estimates `δ` (`t_lidar = t_camera + δ`) from the two trajectories; see the module
/// documentation.
pub fn estimate_time_offset(
    lidar: (&[f64], &[SE3]),
    camera: (&[f64], &[SE3]),
    search: &TimeOffsetSearch,
) -> Result<TimeOffsetEstimate, TimeOffsetError> {
    for (name, v) in [
        ("range_s", search.range_s),
        ("step_s", search.step_s),
        ("min_overlap_s", search.min_overlap_s),
        ("max_gap_s", search.max_gap_s),
        ("jump_factor", search.jump_factor),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(TimeOffsetError::BadSettings(format!("{name} must be a finite value > 0, got {v}")));
        }
    }
    if !(search.center_s.is_finite() && search.smoothing_s.is_finite() && search.smoothing_s >= 0.0) {
        return Err(TimeOffsetError::BadSettings("center_s and smoothing_s must be finite".into()));
    }
    if search.range_s / search.step_s > 1e6 {
        return Err(TimeOffsetError::BadSettings("range_s / step_s exceeds 10⁶ candidates".into()));
    }
    if lidar.0.len() < 3 {
        return Err(TimeOffsetError::TooShort("LiDAR"));
    }
    if camera.0.len() < 3 {
        return Err(TimeOffsetError::TooShort("camera"));
    }
    let h = search.step_s;
    let gl = Gridded::new(&angular_speed(lidar.0, lidar.1, search), h, search.smoothing_s)
        .ok_or(TimeOffsetError::TooShort("LiDAR"))?;
    let gc = Gridded::new(&angular_speed(camera.0, camera.1, search), h, search.smoothing_s)
        .ok_or(TimeOffsetError::TooShort("camera"))?;
    for (which, g) in [("LiDAR", &gl), ("camera", &gc)] {
        let std = g.std();
        if std < 1e-3f64.to_radians() {
            return Err(TimeOffsetError::Flat { which, std_deg_s: std.to_degrees() });
        }
    }
    let steps = (search.range_s / h).round() as i64;
    let shifted = Shifted::new(&gl, &gc, search.center_s);
    let stride = ((search.smoothing_s / (5.0 * h)).floor() as usize).max(1);
    let curve: Vec<(f64, f64)> = {
        use rayon::prelude::*;
        (-steps..=steps)
            .into_par_iter()
            .filter_map(|j| {
                correlation(&gl, &shifted, j, search.min_overlap_s, stride).map(|c| (search.center_s + j as f64 * h, c))
            })
            .collect()
    };
    let Some(best) = (0..curve.len()).max_by(|&a, &b| curve[a].1.total_cmp(&curve[b].1)) else {
        return Err(TimeOffsetError::NoOverlap {
            min_overlap_s: search.min_overlap_s,
            lo: search.center_s - search.range_s,
            hi: search.center_s + search.range_s,
        });
    };
    let (d0, c0) = curve[best];
    let mut offset = d0;
    if best > 0 && best + 1 < curve.len() {
        let (cm, cp) = (curve[best - 1].1, curve[best + 1].1);
        let denom = cm - 2.0 * c0 + cp;
        if denom < 0.0 {
            offset = d0 + 0.5 * h * (cm - cp) / denom;
        }
    }
    let exclusion = (4.0 * search.smoothing_s).max(4.0 * h);
    let secondary = secondary_peak(&curve, d0, exclusion);
    let secondary_peak_ratio = if secondary.is_finite() && c0 > 0.0 { secondary / c0 } else { 0.0 };
    Ok(TimeOffsetEstimate { offset_s: offset, peak_correlation: c0, secondary_peak_ratio, curve })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use rigcal_engine::SO3;

    /// A rotation history with varying angular speed (sum of sines on three axes).
    fn attitude(t: f64) -> SO3 {
        SO3::exp(&Vector3::new(
            0.6 * (0.9 * t).sin() + 0.2 * (2.3 * t).sin(),
            0.4 * (1.3 * t + 0.5).sin(),
            0.8 * (0.5 * t).sin() + 0.1 * (3.1 * t).cos(),
        ))
    }

    fn sample(t0: f64, t1: f64, rate: f64, shift: f64, extrinsic: &SO3) -> (Vec<f64>, Vec<SE3>) {
        let n = ((t1 - t0) * rate) as usize;
        let stamps: Vec<f64> = (0..n).map(|k| t0 + k as f64 / rate).collect();
        // The camera at its time τ shows the attitude of true time τ + shift.
        let poses =
            stamps.iter().map(|&t| SE3::new(attitude(t + shift).compose(extrinsic), Vector3::zeros())).collect();
        (stamps, poses)
    }

    #[test]
    fn recovers_a_known_offset_across_rates_and_extrinsics() {
        let x = SO3::exp(&Vector3::new(0.3, 1.2, -0.4));
        for delta in [-0.093, -0.02, 0.0, 0.0137, 0.1] {
            let (tl, pl) = sample(0.0, 60.0, 10.0, 0.0, &SO3::identity());
            // t_lidar = t_camera + δ: camera time τ shows true time τ + δ.
            let (tc, pc) = sample(0.5, 59.5, 30.0, delta, &x);
            let search = TimeOffsetSearch { range_s: 0.15, ..TimeOffsetSearch::default() };
            let e = estimate_time_offset((&tl, &pl), (&tc, &pc), &search).unwrap();
            assert!((e.offset_s - delta).abs() < 2e-3, "δ = {delta}: got {}", e.offset_s);
            assert!(e.peak_correlation > 0.99, "{}", e.peak_correlation);
            assert!(e.secondary_peak_ratio < 1.0);
        }
    }

    #[test]
    fn a_broad_single_peak_has_no_secondary_peak_and_a_periodic_curve_has() {
        let grid: Vec<f64> = (-100..=100).map(|j| j as f64 * 0.002).collect();
        // Broad: falls slowly from 0.02 s, still 0.9 at the edges.
        let broad: Vec<(f64, f64)> = grid.iter().map(|&d| (d, 1.0 - 2.0 * (d - 0.02).powi(2))).collect();
        assert_eq!(secondary_peak(&broad, 0.02, 0.2), f64::NEG_INFINITY);
        // Periodic (0.25 s): a second maximum of nearly the same height 0.25 s away.
        let periodic: Vec<(f64, f64)> =
            grid.iter().map(|&d| (d, 0.95 * (std::f64::consts::TAU * (d + 0.1) / 0.25).cos() - 0.1 * d * d)).collect();
        let (d0, c0) = periodic.iter().copied().fold((0.0, f64::NEG_INFINITY), |a, b| if b.1 > a.1 { b } else { a });
        let second = secondary_peak(&periodic, d0, 0.2);
        assert!(second > 0.9 * c0, "main {c0} at {d0}, second {second}");
    }

    #[test]
    fn the_strided_sums_give_the_full_correlation_curve() {
        // Noisy camera rotations (VO-like), smoothed by the default 50 ms average: the curve
        // summed over every 5th grid point against the one summed over all of them.
        let x = SO3::exp(&Vector3::new(0.3, 1.2, -0.4));
        let (tl, pl) = sample(0.0, 120.0, 10.0, 0.0, &SO3::identity());
        let (tc, mut pc) = sample(0.5, 119.5, 30.0, 0.037, &x);
        let mut state = 7u64;
        let mut noise = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 4e-3
        };
        for p in pc.iter_mut() {
            *p = p.compose(&SE3::new(SO3::exp(&Vector3::new(noise(), noise(), noise())), Vector3::zeros()));
        }
        let search = TimeOffsetSearch::default();
        let h = search.step_s;
        let gl = Gridded::new(&angular_speed(&tl, &pl, &search), h, search.smoothing_s).unwrap();
        let gc = Gridded::new(&angular_speed(&tc, &pc, &search), h, search.smoothing_s).unwrap();
        let shifted = Shifted::new(&gl, &gc, 0.0);
        let stride = ((search.smoothing_s / (5.0 * h)).floor() as usize).max(1);
        assert_eq!(stride, 5);
        let steps = (search.range_s / h).round() as i64;
        let mut worst = 0.0f64;
        for j in -steps..=steps {
            let full = correlation(&gl, &shifted, j, search.min_overlap_s, 1).unwrap();
            let strided = correlation(&gl, &shifted, j, search.min_overlap_s, stride).unwrap();
            worst = worst.max((full - strided).abs());
        }
        assert!(worst < 2e-3, "largest difference {worst}");
        let e = estimate_time_offset((&tl, &pl), (&tc, &pc), &search).unwrap();
        assert!((e.offset_s - 0.037).abs() < 2e-3, "{}", e.offset_s);
    }

    #[test]
    fn relocalization_gap_and_frozen_output_do_not_move_the_peak() {
        let x = SO3::exp(&Vector3::new(0.3, 1.2, -0.4));
        let delta = 0.02;
        let (tl, pl) = sample(0.0, 60.0, 10.0, 0.0, &SO3::identity());
        let (mut tc, mut pc) = sample(0.5, 59.5, 30.0, delta, &x);
        // Relocalization at 35 s: every later pose in a new map rotated by 1.4 rad (a spike of
        // 40 rad/s in one step); frozen output over 15–18 s; no poses over 25–27 s.
        let map = SE3::new(SO3::exp(&Vector3::new(1.0, -0.8, 0.5)), Vector3::zeros());
        for k in 0..tc.len() {
            if tc[k] >= 35.0 {
                pc[k] = map.compose(&pc[k]);
            }
            if tc[k] > 15.0 && tc[k] < 18.0 {
                pc[k] = pc[k - 1];
            }
        }
        let keep: Vec<usize> = (0..tc.len()).filter(|&k| !(25.0..27.0).contains(&tc[k])).collect();
        tc = keep.iter().map(|&k| tc[k]).collect();
        pc = keep.iter().map(|&k| pc[k]).collect();
        let search = TimeOffsetSearch { range_s: 0.15, ..TimeOffsetSearch::default() };
        let e = estimate_time_offset((&tl, &pl), (&tc, &pc), &search).unwrap();
        assert!((e.offset_s - delta).abs() < 2e-3, "got {} (peak {})", e.offset_s, e.peak_correlation);
        assert!(e.peak_correlation > 0.95, "{}", e.peak_correlation);
        // Without leaving those steps out, the spike decides the correlation (regression guard:
        // the same data with a jump factor that lets the spike through).
        let lax = TimeOffsetSearch { jump_factor: 1e9, max_gap_s: 1e9, ..search };
        let e = estimate_time_offset((&tl, &pl), (&tc, &pc), &lax).unwrap();
        assert!(e.peak_correlation < 0.9, "{}", e.peak_correlation);
    }

    #[test]
    fn flat_motion_and_no_overlap_are_errors() {
        let stamps: Vec<f64> = (0..300).map(|k| k as f64 * 0.1).collect();
        let still: Vec<SE3> = stamps.iter().map(|_| SE3::identity()).collect();
        let (tl, pl) = sample(0.0, 30.0, 10.0, 0.0, &SO3::identity());
        let e = estimate_time_offset((&tl, &pl), (&stamps, &still), &TimeOffsetSearch::default()).unwrap_err();
        assert!(matches!(e, TimeOffsetError::Flat { which: "camera", .. }), "{e}");
        let (tc, pc) = sample(100.0, 130.0, 30.0, 0.0, &SO3::identity());
        let e = estimate_time_offset((&tl, &pl), (&tc, &pc), &TimeOffsetSearch::default()).unwrap_err();
        assert!(matches!(e, TimeOffsetError::NoOverlap { .. }), "{e}");
        let bad = TimeOffsetSearch { step_s: 0.0, ..TimeOffsetSearch::default() };
        assert!(matches!(
            estimate_time_offset((&tl, &pl), (&tl, &pl), &bad).unwrap_err(),
            TimeOffsetError::BadSettings(_)
        ));
    }
}
