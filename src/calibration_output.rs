//! The calibration result files: `calibration.json` (and the same content as
//! `calibration.yaml`), a URDF joint snippet and the `static_transform_publisher` arguments.
//!
//! # `calibration.json`
//!
//! ```json
//! {
//!   "rigcal_version": "0.1.0",
//!   "T_lidar_camera": { "q_xyzw": [x, y, z, w], "t_xyz_m": [x, y, z], "matrix": [[4x4 rows]] },
//!   "parent_frame": "lidar", "child_frame": "cam0",
//!   "time_offset_s": 0.012,            // t_lidar = t_camera + offset (docs/conventions.md); null if not estimated
//!   "time_offset_std_s": 0.0004,
//!   "camera_scale": 2.31,              // camera units per metre; 1 for a metric camera
//!   "camera_scale_std": 0.004,
//!   "covariance": { "order": "...", "matrix": [[6x6]], "std_rotation_deg": [3], "std_translation_m": [3] },
//!   "observability": { "translation_weakly_observable": false, "rotation_weakly_observable": false,
//!                      "threshold": 0.001, "weak_directions": [] },
//!   "extrinsics": [ { "parent_frame": ..., "child_frame": ..., "transform": {...}, ... } ]
//! }
//! ```
//!
//! The top-level fields describe the first extrinsic (the LiDAR-camera pair of a two-sensor rig);
//! `extrinsics` lists every estimated pair with the same fields. `T_lidar_camera` maps points of
//! the camera frame into the LiDAR frame. The covariance is that of a right perturbation
//! `T = T̂ · Exp(δ)`, `δ = [ω; v]` in radians and metres, expressed in the child (camera) frame;
//! the standard deviations are its square-rooted diagonal in degrees and metres. A weak direction
//! is a unit axis in the parent (LiDAR) frame.
//!
//! # Atomic writing
//!
//! [`write_outputs`] renders every file in memory first, writes each to a temporary file in the
//! output folder and renames them into place only when all were written, so a failure leaves no
//! partial file. Should a rename fail part-way (a target that is a folder, say), the files of
//! this run already renamed are removed again: no mixed set of old and new results is left.

use crate::config::OutputFormat;
use nalgebra::{Matrix6, Rotation3};
use rigcal_io::pose::QuaternionPose;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The extrinsic's covariance and per-axis standard deviations.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CovarianceOutput {
    /// What the matrix means.
    pub order: String,
    /// 6x6, row by row.
    pub matrix: [[f64; 6]; 6],
    /// √diag of the rotation block, degrees.
    pub std_rotation_deg: [f64; 3],
    /// √diag of the translation block, metres.
    pub std_translation_m: [f64; 3],
}

impl CovarianceOutput {
    /// From a 6x6 covariance in `[ω; v]` order.
    pub fn from_matrix(cov: &Matrix6<f64>) -> Self {
        let mut matrix = [[0.0; 6]; 6];
        for (r, row) in matrix.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = cov[(r, c)];
            }
        }
        let sd = |i: usize| cov[(i, i)].max(0.0).sqrt();
        Self {
            order: "[omega_x, omega_y, omega_z, v_x, v_y, v_z]: right perturbation T = T_hat * Exp(delta) in the child frame; rad and m".into(),
            matrix,
            std_rotation_deg: [sd(0).to_degrees(), sd(1).to_degrees(), sd(2).to_degrees()],
            std_translation_m: [sd(3), sd(4), sd(5)],
        }
    }
}

/// A direction the data do not determine.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WeakDirection {
    /// `rotation` or `translation`.
    pub kind: String,
    /// Unit axis in the parent (LiDAR) frame.
    pub axis_parent: [f64; 3],
    /// The information eigenvalue along it, relative to the largest of its block.
    pub relative_information: f64,
    /// Whether the estimate along it was held at its prior / initial value.
    pub held_at_prior: bool,
}

/// Observability of one extrinsic.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ObservabilityOutput {
    /// Whether some translation direction is weak (e.g. along the rotation axis of planar motion).
    pub translation_weakly_observable: bool,
    /// Whether some rotation direction is weak (too little rotation).
    pub rotation_weakly_observable: bool,
    /// The relative information threshold used.
    pub threshold: f64,
    /// The weak directions.
    pub weak_directions: Vec<WeakDirection>,
    /// The split-half consistency test of the time offset, when it was estimated and the
    /// recording had enough motion pairs for it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_offset: Option<TimeOffsetObservability>,
}

/// The time offset estimated on each half of the recording: whether the data determine it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimeOffsetObservability {
    /// The two halves agree within `threshold_sigma` of their combined σ, and (joint and
    /// sliding-window modes) the mode's own δ agreed with the hand-eye refinement's. When
    /// `false`, the reported `time_offset_std_s` is widened to the disagreement, and
    /// `estimation.warnings` says which test failed.
    pub consistent: bool,
    /// `δ` of the first half and of the second, seconds.
    pub halves_s: [f64; 2],
    /// Their σ, seconds.
    pub halves_std_s: [f64; 2],
    /// `|δ₁ − δ₂| / √(σ₁² + σ₂²)`.
    pub disagreement_sigma: f64,
    /// The threshold on `disagreement_sigma`.
    pub threshold_sigma: f64,
}

/// One estimated extrinsic `T_parent_child` with its time offset and scale.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExtrinsicOutput {
    /// Parent frame (the reference sensor, e.g. the LiDAR).
    pub parent_frame: String,
    /// Child frame (the target sensor, e.g. the camera).
    pub child_frame: String,
    /// `T_parent_child`.
    pub transform: QuaternionPose,
    /// `t_parent = t_child + offset`, seconds; `None` when not estimated.
    pub time_offset_s: Option<f64>,
    /// Its standard deviation, seconds.
    pub time_offset_std_s: Option<f64>,
    /// Camera scale (child units per metre); 1 for a metric child.
    pub camera_scale: f64,
    /// Its standard deviation.
    pub camera_scale_std: Option<f64>,
    /// Covariance of the transform.
    pub covariance: CovarianceOutput,
    /// Observability.
    pub observability: ObservabilityOutput,
    /// How the estimate was obtained (mode, pairs, inliers, warnings), when it comes from the
    /// trajectory pipeline.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimation: Option<EstimationOutput>,
    /// How the estimate was obtained when it comes from a checkerboard session
    /// (`method = "target"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<TargetEstimationOutput>,
}

/// How a target-based (checkerboard) extrinsic was estimated.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TargetEstimationOutput {
    /// Always `target`.
    pub method: String,
    /// Board views read from the recording.
    pub views: usize,
    /// Views with the board found in the image and the cloud.
    pub used_views: usize,
    /// `λ_min / λ_max` of the board normals' scatter (the observability of the extrinsic).
    pub normal_spread: f64,
    /// Corner noise estimated from the residuals, pixels.
    pub pixel_sigma: f64,
    /// LiDAR range noise estimated from the residuals, metres.
    pub range_sigma_m: f64,
    /// The closed-form initial value from the planes.
    pub initial_transform: QuaternionPose,
    /// Warnings (skipped views, weak normal spread).
    pub warnings: Vec<String>,
}

/// How an extrinsic was estimated: the mode, the evidence used and what was doubtful.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EstimationOutput {
    /// `two-stage` or `joint`.
    pub mode: String,
    /// Whether the time offset was estimated (else it was given).
    pub time_offset_estimated: bool,
    /// Camera scale per VO segment (a relocalization into a new map starts one).
    pub segment_scales: Vec<f64>,
    /// σ per segment scale (empty for a metric camera).
    pub segment_scale_std: Vec<f64>,
    /// Motion pairs formed.
    pub motion_pairs: usize,
    /// Pairs kept by RANSAC (screw invariant and closed-form residuals).
    pub ransac_inliers: usize,
    /// Pairs consistent with the final estimate (χ² test).
    pub inliers: usize,
    /// `motion_pairs − inliers`.
    pub outliers: usize,
    /// VO steps in the trajectory fusion.
    pub vo_steps: usize,
    /// VO steps inconsistent with the LiDAR trajectory at the solution.
    pub vo_outliers: usize,
    /// The closed-form initial value.
    pub initial_transform: QuaternionPose,
    /// The SDP global-optimality certificate of the closed form (feature `certify`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub certificate: Option<CertificateOutput>,
    /// The trajectories' noise estimated from the data (absent when the configured noise was
    /// used).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseOutput>,
    /// Warnings (gaps, jumps, weak directions, weak time correlation).
    pub warnings: Vec<String>,
}

/// The noise of both trajectories as estimated from the data
/// (`rigcal::calibrate::noise_estimation`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseOutput {
    /// The LiDAR trajectory's.
    pub lidar: TrajectoryNoiseOutput,
    /// The camera trajectory's (translations metric).
    pub camera: TrajectoryNoiseOutput,
    /// Motion pairs (of several lengths) the estimate used, and those left out as outliers.
    pub pairs_used: usize,
    /// See `pairs_used`.
    pub pairs_rejected: usize,
    /// Components the data do not determine separately (their sum with the other trajectory's
    /// is determined; their split is the configured one).
    pub undetermined: Vec<String>,
}

/// One trajectory's noise: per-pose jitter, random walk, drift per metre (standard deviations).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryNoiseOutput {
    /// Jitter per pose, rotation (RMS over the axes), degrees.
    pub jitter_rotation_deg: f64,
    /// Jitter per pose, translation (RMS over the axes), metres.
    pub jitter_translation_m: f64,
    /// Random walk, degrees per √s.
    pub random_walk_rotation_deg_per_sqrt_s: f64,
    /// Random walk, metres per √s.
    pub random_walk_translation_m_per_sqrt_s: f64,
    /// Drift, degrees per metre travelled.
    pub drift_rotation_deg_per_m: f64,
    /// Drift, metres per metre travelled.
    pub drift_translation_per_m: f64,
}

/// The globally optimal closed form by SDP relaxation and its duality-gap certificate
/// (`rigcal_solvers::hand_eye_certify`), computed on the RANSAC inliers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CertificateOutput {
    /// Whether the relaxation is tight (relative gap and rank-1 test passed): the closed form's
    /// extrinsic and scale are the global minimum of its cost.
    pub certified: bool,
    /// `(f(x̂) − d*) / f(x̂)`.
    pub relative_gap: f64,
    /// λ₂/λ₁ of the relaxation's solution (0 for a rank-1, tight relaxation).
    pub eigenvalue_ratio: f64,
    /// Rotation between the certified optimum and the final estimate, degrees.
    pub rotation_to_final_deg: f64,
    /// Translation between the certified optimum and the final estimate, metres.
    pub translation_to_final_m: f64,
    /// The certified optimum's scale.
    pub scale: f64,
}

/// The content of `calibration.json`; see the module documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationOutput {
    /// The version of rigcal that wrote it.
    pub rigcal_version: String,
    /// The first extrinsic's transform.
    #[serde(rename = "T_lidar_camera")]
    pub t_lidar_camera: QuaternionPose,
    /// Its parent frame.
    pub parent_frame: String,
    /// Its child frame.
    pub child_frame: String,
    /// Its time offset.
    pub time_offset_s: Option<f64>,
    /// Its time offset's standard deviation.
    pub time_offset_std_s: Option<f64>,
    /// Its camera scale.
    pub camera_scale: f64,
    /// Its scale's standard deviation.
    pub camera_scale_std: Option<f64>,
    /// Its covariance.
    pub covariance: CovarianceOutput,
    /// Its observability.
    pub observability: ObservabilityOutput,
    /// Every extrinsic.
    pub extrinsics: Vec<ExtrinsicOutput>,
}

/// Writing the result files failed.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// There is no extrinsic to write.
    #[error("no extrinsic to write")]
    Empty,
    /// Rendering a format failed.
    #[error("cannot render {format}: {message}")]
    Render {
        /// The format.
        format: &'static str,
        /// Why.
        message: String,
    },
    /// The folder or a file could not be written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operating-system error.
        #[source]
        source: std::io::Error,
    },
}

impl CalibrationOutput {
    /// The output for `extrinsics` (the first is the top-level one).
    pub fn new(extrinsics: Vec<ExtrinsicOutput>) -> Result<Self, OutputError> {
        let first = extrinsics.first().ok_or(OutputError::Empty)?.clone();
        Ok(Self {
            rigcal_version: env!("CARGO_PKG_VERSION").to_string(),
            t_lidar_camera: first.transform,
            parent_frame: first.parent_frame,
            child_frame: first.child_frame,
            time_offset_s: first.time_offset_s,
            time_offset_std_s: first.time_offset_std_s,
            camera_scale: first.camera_scale,
            camera_scale_std: first.camera_scale_std,
            covariance: first.covariance,
            observability: first.observability,
            extrinsics,
        })
    }

    /// `calibration.json` text.
    pub fn to_json(&self) -> Result<String, OutputError> {
        serde_json::to_string_pretty(self)
            .map(|s| s + "\n")
            .map_err(|e| OutputError::Render { format: "json", message: e.to_string() })
    }

    /// `calibration.yaml` text (the same fields as the JSON).
    pub fn to_yaml(&self) -> Result<String, OutputError> {
        serde_yaml_ng::to_string(self).map_err(|e| OutputError::Render { format: "yaml", message: e.to_string() })
    }

    /// URDF `<joint>` elements, one per extrinsic (fixed joints, `rpy` as URDF defines it:
    /// `R = Rz(yaw) Ry(pitch) Rx(roll)`).
    pub fn to_urdf(&self) -> Result<String, OutputError> {
        let mut s = String::from("<!-- rigcal calibration: paste into the robot's URDF -->\n");
        for e in &self.extrinsics {
            let pose = e.transform.to_se3().ok_or(OutputError::Render {
                format: "urdf",
                message: format!("the transform {} -> {} is not a rotation", e.parent_frame, e.child_frame),
            })?;
            let (roll, pitch, yaw) = Rotation3::from_matrix_unchecked(pose.rotation.matrix()).euler_angles();
            let t = pose.translation;
            s.push_str(&format!(
                "<joint name=\"{p}_to_{c}\" type=\"fixed\">\n  <parent link=\"{p}\"/>\n  <child link=\"{c}\"/>\n  <origin xyz=\"{} {} {}\" rpy=\"{roll} {pitch} {yaw}\"/>\n</joint>\n",
                t.x,
                t.y,
                t.z,
                p = xml_escape(&e.parent_frame),
                c = xml_escape(&e.child_frame),
            ));
        }
        Ok(s)
    }

    /// `ros2 run tf2_ros static_transform_publisher` command lines, one per extrinsic.
    pub fn to_static_transform_publisher(&self) -> String {
        let mut s = String::new();
        for e in &self.extrinsics {
            let [qx, qy, qz, qw] = e.transform.q_xyzw;
            let [x, y, z] = e.transform.t_xyz_m;
            s.push_str(&format!(
                "ros2 run tf2_ros static_transform_publisher --x {x} --y {y} --z {z} --qx {qx} --qy {qy} --qz {qz} --qw {qw} --frame-id {} --child-frame-id {}\n",
                shell_quote(&e.parent_frame),
                shell_quote(&e.child_frame)
            ));
        }
        s
    }

    /// The file name and content of `format`.
    pub fn render(&self, format: OutputFormat) -> Result<(&'static str, String), OutputError> {
        Ok(match format {
            OutputFormat::Json => ("calibration.json", self.to_json()?),
            OutputFormat::Yaml => ("calibration.yaml", self.to_yaml()?),
            OutputFormat::Urdf => ("calibration.urdf.xml", self.to_urdf()?),
            OutputFormat::StaticTf => ("static_transform_publisher.txt", self.to_static_transform_publisher()),
        })
    }
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;").replace('\'', "&apos;")
}

fn shell_quote(s: &str) -> String {
    if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "_-./:".contains(c)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// Writes `files` (name, content) into `folder` all-or-nothing; see the module documentation.
/// Returns the written paths.
pub fn write_files_atomically(folder: &Path, files: &[(String, Vec<u8>)]) -> Result<Vec<PathBuf>, OutputError> {
    let mut set = crate::output::StagedFiles::new(folder)
        .map_err(|source| OutputError::Io { path: folder.to_path_buf(), source })?;
    for (name, content) in files {
        set.write(name, content).map_err(|source| OutputError::Io { path: folder.join(name), source })?;
    }
    set.commit().map_err(|(path, source)| OutputError::Io { path, source })
}

/// Renders `formats` of `output` and writes them into `folder` atomically.
pub fn write_outputs(
    folder: &Path,
    output: &CalibrationOutput,
    formats: &[OutputFormat],
) -> Result<Vec<PathBuf>, OutputError> {
    let mut files = Vec::new();
    for f in formats {
        let (name, content) = output.render(*f)?;
        files.push((name.to_string(), content.into_bytes()));
    }
    write_files_atomically(folder, &files)
}
