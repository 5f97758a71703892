//! Degenerate directions of the LIO's scan-to-map registration (e.g. along a featureless
//! corridor), per frame and as a summary over a run, named by LiDAR axis.
//!
//! # Math
//!
//! The point-to-plane information of a frame's last update is `H = Σ w_i h_i h_iᵀ / σ²`
//! (6×6, over `[δθ; δp]` with `δθ` the right perturbation of `R_world_imu` and `δp` the world
//! position, see [`super::lio_odometry`]). Its translation block `H_p = Σ w_i n_i n_iᵀ / σ²` is
//! the information about the position from the plane normals `n_i` (m⁻²), its rotation block
//! `H_θ` that about the attitude (rad⁻²). Both are expressed in the LiDAR frame of the frame's
//! pose, `T_world_lidar = (R_wl, ·)`, `R_il` the extrinsic's rotation:
//!
//! ```text
//! H_p,lidar = R_wlᵀ H_p R_wl        H_θ,lidar = R_ilᵀ H_θ R_il
//! ```
//!
//! A block is degenerate when its smallest eigenvalue is below `ratio` times its largest; the
//! weak direction is the eigenvector of the smallest eigenvalue, named by its largest LiDAR-frame
//! component (`x`, `y` or `z`). Along it the pose comes from the IMU prediction alone: a
//! corridor's walls and floor fix the lateral and vertical position, nothing the position along
//! the corridor.
//!
//! The [`DegeneracySummary`] and its warnings use the position block only: the attitude
//! information of a point grows with its squared range, so the attitude block's eigenvalue ratio
//! mostly measures the scene's depth against its width (a narrow field of view looking down a
//! garage gives a roll ratio near 0.05, a corridor near 0.003) rather than a missing
//! constraint; it is kept per frame ([`FrameDegeneracy::rotation`]) for inspection.

use nalgebra::{Matrix3, Matrix6, SymmetricEigen, Vector3};
use rigcal_engine::SO3;

/// The relative eigenvalue below which a direction is reported weak (default of the options).
pub const DEFAULT_DEGENERACY_RATIO: f64 = 0.1;

/// The analysis of one 3×3 information block (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlockDegeneracy {
    /// Eigenvalues, ascending (m⁻² for translation, rad⁻² for rotation).
    pub eigenvalues: Vector3<f64>,
    /// Unit eigenvector of the smallest eigenvalue, LiDAR frame (sign: largest component > 0).
    pub weakest: Vector3<f64>,
}

impl BlockDegeneracy {
    /// The analysis of the symmetric block `m`.
    pub fn of(m: &Matrix3<f64>) -> Self {
        let eig = SymmetricEigen::new(0.5 * (m + m.transpose()));
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
        let eigenvalues = Vector3::new(eig.eigenvalues[order[0]], eig.eigenvalues[order[1]], eig.eigenvalues[order[2]]);
        let mut weakest: Vector3<f64> = eig.eigenvectors.column(order[0]).into_owned();
        if weakest[weakest.iamax()] < 0.0 {
            weakest = -weakest;
        }
        Self { eigenvalues, weakest }
    }

    /// Smallest over largest eigenvalue (0 when the block is zero).
    pub fn ratio(&self) -> f64 {
        if self.eigenvalues[2] > 0.0 {
            (self.eigenvalues[0] / self.eigenvalues[2]).max(0.0)
        } else {
            0.0
        }
    }

    /// The LiDAR axis (0 = x, 1 = y, 2 = z) the weak direction is closest to.
    pub fn axis(&self) -> usize {
        self.weakest.iamax()
    }
}

/// The degeneracy of one frame's registration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameDegeneracy {
    /// Position information, LiDAR frame.
    pub translation: BlockDegeneracy,
    /// Attitude information, LiDAR frame.
    pub rotation: BlockDegeneracy,
}

impl FrameDegeneracy {
    /// The analysis of `information` (6×6 over `[δθ_imu; δp_world]`) at `R_world_lidar` with
    /// the extrinsic rotation `R_imu_lidar`.
    pub fn of(information: &Matrix6<f64>, world_lidar: &SO3, imu_lidar: &SO3) -> Self {
        let r_wl = world_lidar.matrix();
        let r_il = imu_lidar.matrix();
        let h_t: Matrix3<f64> = information.fixed_view::<3, 3>(3, 3).into_owned();
        let h_r: Matrix3<f64> = information.fixed_view::<3, 3>(0, 0).into_owned();
        Self {
            translation: BlockDegeneracy::of(&(r_wl.transpose() * h_t * r_wl)),
            rotation: BlockDegeneracy::of(&(r_il.transpose() * h_r * r_il)),
        }
    }
}

/// Frames of a run whose position was weakly constrained, per LiDAR axis.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct DegeneracySummary {
    /// Frames analysed (those with a scan-to-map update).
    pub frames: usize,
    /// The relative eigenvalue threshold used.
    pub ratio: f64,
    /// Frames whose position was weak along LiDAR x, y, z.
    pub translation_weak: [usize; 3],
    /// Median smallest / largest eigenvalue of the position information.
    pub translation_ratio_median: f64,
}

const AXES: [&str; 3] = ["x", "y", "z"];

impl DegeneracySummary {
    /// The summary of `frames` with the threshold `ratio`.
    pub fn new(frames: &[FrameDegeneracy], ratio: f64) -> Self {
        let mut s = Self { frames: frames.len(), ratio, ..Self::default() };
        for f in frames {
            if f.translation.ratio() < ratio {
                s.translation_weak[f.translation.axis()] += 1;
            }
        }
        let mut ratios: Vec<f64> = frames.iter().map(|f| f.translation.ratio()).collect();
        ratios.sort_by(f64::total_cmp);
        s.translation_ratio_median = ratios.get(ratios.len() / 2).copied().unwrap_or(0.0);
        s
    }

    /// One warning per axis weak in at least `min_share` of the frames (e.g. 0.1), naming the
    /// axis, the share of frames and the threshold.
    pub fn warnings(&self, min_share: f64) -> Vec<String> {
        let mut out = Vec::new();
        if self.frames == 0 {
            return out;
        }
        let n = self.frames as f64;
        for (axis, &c) in self.translation_weak.iter().enumerate() {
            if c as f64 >= min_share * n {
                out.push(format!(
                    "LiDAR odometry: the position along LiDAR {} is weakly constrained by the scans in {c} of {} \
                     frames ({:.0} %; smallest / largest information eigenvalue below {}, median {:.3}): \
                     degenerate geometry such as a featureless corridor, the IMU carries that direction",
                    AXES[axis],
                    self.frames,
                    100.0 * c as f64 / n,
                    self.ratio,
                    self.translation_ratio_median
                ));
            }
        }
        out
    }
}
