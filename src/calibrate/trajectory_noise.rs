//! The noise model of an odometry trajectory (LiDAR or visual), with both families real
//! odometry shows: white per-pose jitter and accumulating drift.
//!
//! # Model
//!
//! A trajectory's pose `k` is the truth perturbed on the right, `T̂_k = T_k Exp(n_k)`, with
//! `n_k` the sum of
//!
//! * **jitter** `j_k ~ N(0, Σ_j)`, independent per pose (`[ω; v]`, rad², m²): what a scan
//!   matcher or a feature tracker adds to each pose on its own;
//! * **random walk**: every relative increment carries its own error, so the error of a motion
//!   over `T` seconds grows like `q² T` (`q` rad/√s, m/√s): odometry drift in time;
//! * **drift per metre**: standard deviations `d` per metre the motion travels (rad/m, m/m),
//!   so `(d L)²` for `L` metres: scale drift and the distance-proportional error of visual
//!   odometry (KITTI's relative-error metric).
//!
//! The covariance of the measured motion `M = T̂_a⁻¹ T̂_b` (right perturbation of `M`) is then
//!
//! ```text
//! Σ_M = Ad(M⁻¹) Σ_j Ad(M⁻¹)ᵀ + Σ_j + T diag(q_ω² I, q_v² I) + L² diag(d_ω² I, d_v² I)
//! ```
//!
//! (two jitters, the walk over the `T` seconds and the drift over the `L` metres between the
//! poses). The walk and drift terms are taken isotropic and in the frame of the motion's end;
//! the lever-arm growth of translation error from earlier rotation errors over one motion
//! (`≈ q_ω √T L`) is left out, small against `q_v √T` for motions of a second or two. A motion
//! over `n` steps thus carries `n` increments of drift and two jitters: short motions are
//! dominated by the jitter, long ones by the drift, which is what lets the data tell the two
//! apart ([`super::noise_estimation`]).
//!
//! Translations are metric here; a camera trajectory in camera units (scale `s` camera units
//! per metre) has its translation terms multiplied by `s²` ([`TrajectoryNoise::motion_covariance`]
//! takes the units per metre).

use nalgebra::{Matrix3, Matrix6, Vector6};
use rigcal_engine::SE3;
use serde::{Deserialize, Serialize};

/// A rotation and a translation standard deviation of one noise term.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RotationTranslation {
    /// Rotation (radians, per the term's unit).
    pub rotation: f64,
    /// Translation (metres, per the term's unit).
    pub translation: f64,
}

/// The noise of one trajectory; see the module documentation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrajectoryNoise {
    /// Per-pose white jitter covariance `Σ_j` (`[ω; v]`, rad², m²).
    pub jitter: Matrix6<f64>,
    /// Random walk: σ per √s (rad/√s, m/√s).
    pub random_walk: RotationTranslation,
    /// Drift: σ per metre travelled (rad/m, m/m).
    pub drift_per_metre: RotationTranslation,
}

/// The six components of a [`TrajectoryNoise`] whose variances the data can estimate, in the
/// order of [`TrajectoryNoise::component_variances`].
pub const COMPONENT_NAMES: [&str; 6] = [
    "jitter rotation",
    "jitter translation",
    "walk rotation",
    "walk translation",
    "drift rotation",
    "drift translation",
];

/// `diag(a I, b I)`.
fn blocks(a: f64, b: f64) -> Matrix6<f64> {
    Matrix6::from_diagonal(&Vector6::new(a, a, a, b, b, b))
}

/// The rotation (`rotation = true`) or translation block of `m`, the rest zero.
fn block_of(m: &Matrix6<f64>, rotation: bool) -> Matrix6<f64> {
    let o = if rotation { 0 } else { 3 };
    let mut out = Matrix6::zeros();
    let b: Matrix3<f64> = m.fixed_view::<3, 3>(o, o).into_owned();
    out.fixed_view_mut::<3, 3>(o, o).copy_from(&b);
    out
}

/// The mean diagonal of the rotation or translation block of `m`.
fn mean_variance(m: &Matrix6<f64>, rotation: bool) -> f64 {
    let o = if rotation { 0 } else { 3 };
    (m[(o, o)] + m[(o + 1, o + 1)] + m[(o + 2, o + 2)]) / 3.0
}

impl TrajectoryNoise {
    /// Isotropic jitter of `rotation_rad` / `translation_m` per pose, no walk, no drift.
    pub fn jitter_only(rotation_rad: f64, translation_m: f64) -> Self {
        Self {
            jitter: blocks(rotation_rad * rotation_rad, translation_m * translation_m),
            random_walk: RotationTranslation { rotation: 0.0, translation: 0.0 },
            drift_per_metre: RotationTranslation { rotation: 0.0, translation: 0.0 },
        }
    }

    /// The covariance of a measured motion `motion` over `duration_s` seconds and `distance_m`
    /// metres, its translation in units of `units_per_metre` (1 for metric trajectories, the
    /// scale for a monocular camera); see the module documentation.
    pub fn motion_covariance(
        &self,
        motion: &SE3,
        duration_s: f64,
        distance_m: f64,
        units_per_metre: f64,
    ) -> Matrix6<f64> {
        let shapes = Self::component_shapes(&self.jitter, motion, duration_s, distance_m, units_per_metre);
        let v = self.component_variances();
        let mut c = Matrix6::zeros();
        for (shape, var) in shapes.iter().zip(v) {
            c += shape * var;
        }
        (c + c.transpose()) * 0.5
    }

    /// The variances of the six components ([`COMPONENT_NAMES`]): the mean rotation and
    /// translation jitter variance, `q_ω²`, `q_v²`, `d_ω²`, `d_v²`.
    pub fn component_variances(&self) -> [f64; 6] {
        [
            mean_variance(&self.jitter, true),
            mean_variance(&self.jitter, false),
            self.random_walk.rotation.powi(2),
            self.random_walk.translation.powi(2),
            self.drift_per_metre.rotation.powi(2),
            self.drift_per_metre.translation.powi(2),
        ]
    }

    /// The noise with the six component variances replaced by `v`; the jitter keeps the shape
    /// of `self.jitter` (its rotation and translation blocks are rescaled to the new means).
    pub fn with_component_variances(&self, v: &[f64; 6]) -> Self {
        let old = self.component_variances();
        let scale = |new: f64, old: f64| if old > 0.0 { new / old } else { 0.0 };
        let mut jitter =
            block_of(&self.jitter, true) * scale(v[0], old[0]) + block_of(&self.jitter, false) * scale(v[1], old[1]);
        // A jitter block that was zero gets the isotropic shape.
        for (k, rotation) in [(0, true), (1, false)] {
            if old[k] <= 0.0 {
                jitter += if rotation { blocks(v[0], 0.0) } else { blocks(0.0, v[1]) };
            }
        }
        Self {
            jitter,
            random_walk: RotationTranslation { rotation: v[2].max(0.0).sqrt(), translation: v[3].max(0.0).sqrt() },
            drift_per_metre: RotationTranslation { rotation: v[4].max(0.0).sqrt(), translation: v[5].max(0.0).sqrt() },
        }
    }

    /// The unit shapes of the six components for one motion: multiplied by
    /// [`TrajectoryNoise::component_variances`] and summed they give
    /// [`TrajectoryNoise::motion_covariance`]. `jitter` gives the jitter's shape (its blocks are
    /// normalized to a unit mean variance; an empty block is taken isotropic).
    pub fn component_shapes(
        jitter: &Matrix6<f64>,
        motion: &SE3,
        duration_s: f64,
        distance_m: f64,
        units_per_metre: f64,
    ) -> [Matrix6<f64>; 6] {
        let u2 = units_per_metre * units_per_metre;
        let ad = motion.inverse().adjoint();
        let two_poses = |per_pose: Matrix6<f64>| {
            let c = ad * per_pose * ad.transpose() + per_pose;
            (c + c.transpose()) * 0.5
        };
        let unit_block = |rotation: bool| {
            let mean = mean_variance(jitter, rotation);
            if mean > 0.0 {
                block_of(jitter, rotation) / mean
            } else if rotation {
                blocks(1.0, 0.0)
            } else {
                blocks(0.0, 1.0)
            }
        };
        let t = duration_s.max(0.0);
        let l2 = distance_m.max(0.0).powi(2);
        [
            two_poses(unit_block(true)),
            two_poses(unit_block(false) * u2),
            blocks(t, 0.0),
            blocks(0.0, t * u2),
            blocks(l2, 0.0),
            blocks(0.0, l2 * u2),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluation::synthetic::gauss;
    use nalgebra::Vector3;
    use rand::{rngs::StdRng, SeedableRng};
    use rigcal_engine::SO3;

    /// Monte-Carlo of the definition: jitter on both poses, a walk of `n` increments of `dt`
    /// between them, against the closed form.
    #[test]
    fn motion_covariance_matches_its_definition() {
        let noise = TrajectoryNoise {
            jitter: blocks(0.002f64.powi(2), 0.004f64.powi(2)),
            random_walk: RotationTranslation { rotation: 0.003, translation: 0.01 },
            drift_per_metre: RotationTranslation { rotation: 0.0, translation: 0.0 },
        };
        let ta = SE3::new(SO3::exp(&Vector3::new(0.2, -0.1, 0.4)), Vector3::new(1.0, 2.0, 0.5));
        let m = SE3::new(SO3::exp(&Vector3::new(-0.3, 0.5, 0.2)), Vector3::new(0.8, -0.4, 0.3));
        let (steps, dt) = (20, 0.05f64);
        let step = SE3::exp(&(m.log() / steps as f64));
        let mut rng = StdRng::seed_from_u64(5);
        let n = 40000;
        let mut acc = Matrix6::zeros();
        for _ in 0..n {
            let jitter =
                |rng: &mut StdRng| SE3::exp(&Vector6::from_fn(|i, _| gauss(rng) * if i < 3 { 0.002 } else { 0.004 }));
            // The walk: every increment perturbed, then re-integrated from a.
            let mut walked = ta;
            for _ in 0..steps {
                let w =
                    SE3::exp(&Vector6::from_fn(|i, _| gauss(&mut rng) * dt.sqrt() * if i < 3 { 0.003 } else { 0.01 }));
                walked = walked.compose(&step).compose(&w);
            }
            let a_hat = ta.compose(&jitter(&mut rng));
            let b_hat = walked.compose(&jitter(&mut rng));
            let e = m.inverse().compose(&a_hat.between(&b_hat)).log();
            acc += e * e.transpose();
        }
        let mc = acc / n as f64;
        let closed = noise.motion_covariance(&m, steps as f64 * dt, 0.0, 1.0);
        // The walk is transported along the motion, which the closed form leaves out: compare
        // the diagonal (within 3 % Monte-Carlo error plus the lever-arm term).
        for i in 0..6 {
            let rel = mc[(i, i)] / closed[(i, i)] - 1.0;
            assert!(rel.abs() < 0.12, "{i}: MC {} vs {}", mc[(i, i)], closed[(i, i)]);
        }
    }

    #[test]
    fn shapes_times_variances_are_the_covariance_and_round_trip() {
        let noise = TrajectoryNoise {
            jitter: Matrix6::from_diagonal(&Vector6::new(1e-6, 2e-6, 3e-6, 4e-4, 5e-4, 6e-4)),
            random_walk: RotationTranslation { rotation: 0.001, translation: 0.02 },
            drift_per_metre: RotationTranslation { rotation: 0.0005, translation: 0.01 },
        };
        let m = SE3::new(SO3::exp(&Vector3::new(0.1, 0.2, -0.3)), Vector3::new(0.5, 0.1, -0.2));
        let c = noise.motion_covariance(&m, 1.5, 2.0, 3.0);
        let shapes = TrajectoryNoise::component_shapes(&noise.jitter, &m, 1.5, 2.0, 3.0);
        let v = noise.component_variances();
        let sum: Matrix6<f64> = shapes.iter().zip(v).map(|(s, x)| s * x).sum();
        assert!((c - sum).norm() < 1e-15);
        let back = noise.with_component_variances(&v);
        assert!((back.jitter - noise.jitter).norm() < 1e-18);
        assert!((back.random_walk.translation - 0.02).abs() < 1e-15);
        // Doubling the jitter variances doubles the jitter, keeping its shape.
        let mut v2 = v;
        v2[0] *= 2.0;
        v2[1] *= 2.0;
        assert!((noise.with_component_variances(&v2).jitter - noise.jitter * 2.0).norm() < 1e-18);
        // Camera units: the translation terms scale with s² (the rotation jitter's lever-arm
        // share in the translation comes with the motion's own units, so it is left out here).
        let no_rotation_jitter =
            TrajectoryNoise { jitter: Matrix6::from_diagonal(&Vector6::new(0.0, 0.0, 0.0, 4e-4, 5e-4, 6e-4)), ..noise };
        let scaled = no_rotation_jitter.motion_covariance(&m, 1.5, 2.0, 3.0);
        let metric = no_rotation_jitter.motion_covariance(&m, 1.5, 2.0, 1.0);
        assert!((scaled[(4, 4)] / metric[(4, 4)] - 9.0).abs() < 1e-9, "{scaled} {metric}");
        assert!((scaled[(1, 1)] - metric[(1, 1)]).abs() < 1e-15);
    }
}
