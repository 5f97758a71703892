//! Comparing a calibration with the ground truth of a simulated recording (`truth.json`, written
//! by `rigcal simulate`), so a demo or a test shows how far the estimate is from the truth.
//!
//! Errors: rotation `‖Log(R_trueᵀ R_est)‖` in degrees, translation `‖t_est − t_true‖` in metres
//! (both of `T_lidar_camera`), time offset `δ_est − δ_true` in seconds, and per VO map the
//! relative scale error `s_est / s_true − 1`. The estimate's VO segments are matched to the
//! truth's maps in order when their numbers agree (a tracking loss continues the same map; a
//! relocalization starts a new one); otherwise the scales are not compared and the report says
//! so.

use super::pipeline::PipelineResult;
use crate::evaluation::CalibrationError;
use rigcal_sim::rig::{pose_se3, SimulationTruth};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A `truth.json` that cannot be used.
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct TruthError {
    /// The truth file.
    pub path: PathBuf,
    /// What is wrong.
    pub message: String,
}

/// Reads a simulator `truth.json`.
pub fn load_truth(path: &Path) -> Result<SimulationTruth, TruthError> {
    let err = |message: String| TruthError { path: path.to_path_buf(), message };
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    let truth: SimulationTruth = serde_json::from_str(&text)
        .map_err(|e| err(format!("line {}: {e} (expected the truth.json of `rigcal simulate`)", e.line())))?;
    pose_se3(&truth.lidar_camera, "T_lidar_camera").map_err(|e| err(e.to_string()))?;
    Ok(truth)
}

/// The estimate's errors against the truth.
#[derive(Clone, Debug, PartialEq)]
pub struct TruthComparison {
    /// The truth file.
    pub path: PathBuf,
    /// Extrinsic error.
    pub extrinsic: CalibrationError,
    /// `δ_est − δ_true`, seconds.
    pub time_offset_error_s: f64,
    /// Per VO map: (true scale, relative error of the estimate); empty when metric or when
    /// the segments do not match the maps.
    pub scale_errors: Vec<(f64, f64)>,
    /// Why the scales were not compared, when they were not.
    pub scale_note: Option<String>,
}

/// Compares `result` with `truth` (read from `path`).
pub fn compare_with_truth(
    result: &PipelineResult,
    truth: &SimulationTruth,
    path: &Path,
) -> Result<TruthComparison, TruthError> {
    let x_true = pose_se3(&truth.lidar_camera, "T_lidar_camera")
        .map_err(|e| TruthError { path: path.to_path_buf(), message: e.to_string() })?;
    let extrinsic = CalibrationError::between(&x_true, &result.extrinsic);
    let mut maps: Vec<(usize, f64)> = Vec::new();
    for s in &truth.camera_scale {
        if !maps.iter().any(|m| m.0 == s.map_index) {
            maps.push((s.map_index, s.scale));
        }
    }
    let (scale_errors, scale_note) = if result.scale_std.is_empty() {
        (Vec::new(), None)
    } else if maps.len() == result.scales.len() {
        (maps.iter().zip(&result.scales).map(|(m, s)| (m.1, s / m.1 - 1.0)).collect(), None)
    } else {
        (
            Vec::new(),
            Some(format!(
                "{} estimated scale segments against {} VO maps in the truth: scales not compared",
                result.scales.len(),
                maps.len()
            )),
        )
    };
    Ok(TruthComparison {
        path: path.to_path_buf(),
        extrinsic,
        time_offset_error_s: result.time_offset - truth.time_offset_s,
        scale_errors,
        scale_note,
    })
}

impl TruthComparison {
    /// Lines for the summary and the report.
    pub fn summary(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "  against the truth ({}):", self.path.display());
        let _ = writeln!(
            s,
            "    extrinsic error: rotation {:.4}°, translation {:.2} mm",
            self.extrinsic.rotation_deg,
            self.extrinsic.translation_m * 1e3
        );
        let _ = writeln!(s, "    time offset error: {:+.2} ms", self.time_offset_error_s * 1e3);
        for (k, (truth, e)) in self.scale_errors.iter().enumerate() {
            let _ = writeln!(s, "    scale error (map {k}, true {truth:.5}): {:+.3} %", e * 100.0);
        }
        if let Some(n) = &self.scale_note {
            let _ = writeln!(s, "    {n}");
        }
        s
    }
}
