//! The study grid: a TOML file with one `[[cell]]` table per generator setting.
//!
//! ```toml
//! [[cell]]
//! name = "handheld-white"          # unique
//! held_out = false                 # held-out cells are never used for tuning
//! motion = "handheld"              # handheld | vehicle | drone | slow | planar
//! duration_s = 60.0                # 10–600 s
//! seed = 1                         # the motion's phases and the extrinsic's directions
//! lidar_rate_hz = 10.0             # 10–20 Hz
//! camera_rate_hz = 20.0            # 5–30 Hz
//! camera_stamp_jitter_ms = 1.0     # Gaussian σ of the camera stamps, 0–10 ms
//! camera_metric = false            # metric camera: scale 1, no drift
//! scale = 0.8                      # camera units per metre, 0.3–3
//! scale_drift = 0.01               # relative scale change over the recording, |·| ≤ 0.2
//! time_offset_s = 0.03             # t_lidar = t_camera + δ, |δ| ≤ 0.1 s
//! extrinsic = { lever_arm_m = 0.25, rotation_deg = 30.0 }
//! lidar_noise = { family = "white", rotation_deg = 0.05, translation_mm = 5.0 }
//! camera_noise = { family = "random-walk", rotation_deg = 0.05, translation_mm = 3.0, step_percent = 1.0 }
//! failures = [{ kind = "relocalization", at_s = 30.0, gap_s = 1.0, scale = 1.4 }]
//! ```
//!
//! Noise (per frame of the trajectory): `family` is `white` (per-pose jitter) or `random-walk`
//! (every increment perturbed, re-integrated); `rotation_deg` and `translation_mm` are the σ
//! per frame, `step_percent` adds `σ_t += step_percent/100 · d` and `drift_deg_per_m` adds
//! `σ_r += drift_deg_per_m · d` for a frame that moves `d` metres (see [`super::generator`]).
//! Failures: `relocalization` (no poses for `gap_s`, then a new map with scale `scale`) and
//! `gap` (no poses for `gap_s`, same map); `at_s` in seconds from the start.
//!
//! Unknown keys and wrong types are errors naming the file, line and key (serde with
//! `deny_unknown_fields`); values out of range name the file and the field:
//! `study.toml: cell[2] (vehicle).camera_rate_hz: expected 5–30 Hz, got 100`.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Why a grid file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum GridError {
    /// The file cannot be read.
    #[error("{}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not a grid (TOML syntax, unknown key, wrong type).
    #[error("{}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message (line, key).
        message: String,
    },
    /// A value is out of range.
    #[error("{}: {field}: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The field, e.g. `cell[2] (vehicle).camera_rate_hz`.
        field: String,
        /// What was expected and what was found.
        message: String,
    },
}

/// The grid file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    /// The cells, in file order.
    pub cell: Vec<Cell>,
}

/// The rig's motion model ([`super::generator`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MotionKind {
    /// Walking at ~1.2 m/s with sway, bob and 3-axis head rotation.
    Handheld,
    /// A road course: straights at up to 5–20 m/s joined by 90° turns; yaw mostly.
    Vehicle,
    /// 3D figure-eights with yaw and thrust tilt.
    Drone,
    /// 0.2 m/s with gentle rotation.
    Slow,
    /// A ground robot: yaw only, constant height.
    Planar,
}

/// A noise family ([`super::generator`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Family {
    /// Independent per-pose jitter, right perturbation.
    White,
    /// Every relative increment perturbed and re-integrated: the error accumulates.
    RandomWalk,
}

/// A trajectory's noise.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    /// White or random walk.
    pub family: Family,
    /// Rotation σ per frame, degrees.
    pub rotation_deg: f64,
    /// Translation σ per frame, millimetres (metric).
    pub translation_mm: f64,
    /// Translation σ added per metre of the frame's step, percent.
    #[serde(default)]
    pub step_percent: f64,
    /// Rotation σ added per metre of the frame's step, degrees per metre.
    #[serde(default)]
    pub drift_deg_per_m: f64,
}

/// The true extrinsic's size; its directions come from the cell's seed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtrinsicSpec {
    /// Length of the translation (lever arm), metres.
    pub lever_arm_m: f64,
    /// Rotation angle away from the forward-looking mount, degrees.
    pub rotation_deg: f64,
}

/// What kind of VO failure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FailureKind {
    /// Tracking lost for `gap_s`, then a new map with a new scale.
    Relocalization,
    /// No poses for `gap_s`, the map continues.
    Gap,
}

/// A VO failure.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Failure {
    /// Relocalization or gap.
    pub kind: FailureKind,
    /// When, seconds from the start (LiDAR clock).
    pub at_s: f64,
    /// How long no camera pose is reported, seconds.
    #[serde(default)]
    pub gap_s: f64,
    /// The new map's scale (relocalization of a monocular camera only).
    #[serde(default)]
    pub scale: Option<f64>,
}

fn default_scale() -> f64 {
    1.0
}

/// One cell of the grid: a generator setting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cell {
    /// Unique name.
    pub name: String,
    /// A held-out cell (never used for tuning).
    #[serde(default)]
    pub held_out: bool,
    /// Motion model.
    pub motion: MotionKind,
    /// Duration, seconds.
    pub duration_s: f64,
    /// Seed of the motion's phases and of the extrinsic's directions.
    #[serde(default)]
    pub seed: u64,
    /// LiDAR odometry rate, Hz.
    pub lidar_rate_hz: f64,
    /// Camera rate, Hz.
    pub camera_rate_hz: f64,
    /// σ of the camera stamps, milliseconds.
    #[serde(default)]
    pub camera_stamp_jitter_ms: f64,
    /// Metric camera (scale 1, not estimated).
    #[serde(default)]
    pub camera_metric: bool,
    /// Camera scale of the first map, camera units per metre.
    #[serde(default = "default_scale")]
    pub scale: f64,
    /// Relative scale change over the recording.
    #[serde(default)]
    pub scale_drift: f64,
    /// True time offset, seconds (`t_lidar = t_camera + δ`).
    #[serde(default)]
    pub time_offset_s: f64,
    /// The true extrinsic's size.
    pub extrinsic: ExtrinsicSpec,
    /// LiDAR trajectory noise.
    pub lidar_noise: NoiseSpec,
    /// Camera trajectory noise.
    pub camera_noise: NoiseSpec,
    /// VO failures.
    #[serde(default)]
    pub failures: Vec<Failure>,
}

impl Grid {
    /// Reads and checks the grid file `path`.
    pub fn load(path: &Path) -> Result<Grid, GridError> {
        let text = std::fs::read_to_string(path).map_err(|source| GridError::Read { path: path.into(), source })?;
        Self::parse(path, &text)
    }

    /// Parses and checks `text` (named `path` in errors).
    pub fn parse(path: &Path, text: &str) -> Result<Grid, GridError> {
        let grid: Grid = toml::from_str(text)
            .map_err(|e| GridError::Parse { path: path.into(), message: e.to_string().trim_end().to_string() })?;
        grid.check(path)?;
        Ok(grid)
    }

    /// The range checks (module documentation).
    pub fn check(&self, path: &Path) -> Result<(), GridError> {
        let bad = |field: String, message: String| GridError::Invalid { path: path.into(), field, message };
        if self.cell.is_empty() {
            return Err(bad("cell".into(), "expected at least one [[cell]] table".into()));
        }
        for (i, c) in self.cell.iter().enumerate() {
            let f = |name: &str| format!("cell[{i}] ({}).{name}", c.name);
            let range = |name: &str, v: f64, lo: f64, hi: f64, unit: &str| {
                if v.is_finite() && v >= lo && v <= hi {
                    Ok(())
                } else {
                    Err(bad(f(name), format!("expected {lo}–{hi}{unit}, got {v}")))
                }
            };
            if c.name.trim().is_empty() {
                return Err(bad(format!("cell[{i}].name"), "expected a non-empty name".into()));
            }
            if self.cell[..i].iter().any(|o| o.name == c.name) {
                return Err(bad(f("name"), format!("`{}` names two cells", c.name)));
            }
            range("duration_s", c.duration_s, 10.0, 600.0, " s")?;
            range("lidar_rate_hz", c.lidar_rate_hz, 10.0, 20.0, " Hz")?;
            range("camera_rate_hz", c.camera_rate_hz, 5.0, 30.0, " Hz")?;
            range("camera_stamp_jitter_ms", c.camera_stamp_jitter_ms, 0.0, 10.0, " ms")?;
            range("scale", c.scale, 0.3, 3.0, " camera units per metre")?;
            range("scale_drift", c.scale_drift, -0.2, 0.2, "")?;
            range("time_offset_s", c.time_offset_s, -0.1, 0.1, " s")?;
            range("extrinsic.lever_arm_m", c.extrinsic.lever_arm_m, 0.0, 2.0, " m")?;
            range("extrinsic.rotation_deg", c.extrinsic.rotation_deg, 0.0, 180.0, "°")?;
            if c.camera_metric && (c.scale != 1.0 || c.scale_drift != 0.0) {
                return Err(bad(f("scale"), "a metric camera has scale 1 and no scale drift".into()));
            }
            for (which, n) in [("lidar_noise", &c.lidar_noise), ("camera_noise", &c.camera_noise)] {
                range(&format!("{which}.rotation_deg"), n.rotation_deg, 0.0, 5.0, "°")?;
                range(&format!("{which}.translation_mm"), n.translation_mm, 0.0, 500.0, " mm")?;
                range(&format!("{which}.step_percent"), n.step_percent, 0.0, 20.0, " %")?;
                range(&format!("{which}.drift_deg_per_m"), n.drift_deg_per_m, 0.0, 5.0, "°/m")?;
                if (n.rotation_deg == 0.0 && n.drift_deg_per_m == 0.0)
                    || (n.translation_mm == 0.0 && n.step_percent == 0.0)
                {
                    return Err(bad(
                        f(which),
                        "expected some rotation and some translation noise (the bound needs positive σ)".into(),
                    ));
                }
            }
            let mut last_end = 2.0;
            for (k, x) in c.failures.iter().enumerate() {
                let name = |s: &str| format!("failures[{k}].{s}");
                range(
                    &name("at_s"),
                    x.at_s,
                    last_end,
                    c.duration_s - 10.0,
                    " s (after the previous failure, 10 s before the end)",
                )?;
                range(&name("gap_s"), x.gap_s, 0.0, 10.0, " s")?;
                match (x.kind, x.scale) {
                    (FailureKind::Relocalization, Some(s)) if !c.camera_metric => {
                        range(&name("scale"), s, 0.3, 3.0, " camera units per metre")?
                    }
                    (FailureKind::Relocalization, None) if c.camera_metric => {}
                    (FailureKind::Relocalization, _) => {
                        return Err(bad(
                            f(&name("scale")),
                            if c.camera_metric {
                                "a metric camera's new map keeps scale 1: leave `scale` out".into()
                            } else {
                                "a relocalization of a monocular camera needs the new map's `scale`".into()
                            },
                        ))
                    }
                    (FailureKind::Gap, None) => {}
                    (FailureKind::Gap, Some(_)) => {
                        return Err(bad(
                            f(&name("scale")),
                            "a gap keeps the map: `scale` is for relocalizations".into(),
                        ))
                    }
                }
                last_end = x.at_s + x.gap_s + 5.0;
            }
        }
        Ok(())
    }

    /// The cells of one set: held-out ones or the tuning ones.
    pub fn cells(&self, held_out: bool) -> Vec<&Cell> {
        self.cell.iter().filter(|c| c.held_out == held_out).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CELL: &str = r#"
[[cell]]
name = "a"
motion = "handheld"
duration_s = 30.0
lidar_rate_hz = 10.0
camera_rate_hz = 20.0
extrinsic = { lever_arm_m = 0.2, rotation_deg = 20.0 }
lidar_noise = { family = "white", rotation_deg = 0.05, translation_mm = 5.0 }
camera_noise = { family = "random-walk", rotation_deg = 0.05, translation_mm = 3.0, step_percent = 1.0 }
"#;

    #[test]
    fn a_cell_parses_with_defaults() {
        let g = Grid::parse(Path::new("g.toml"), CELL).unwrap();
        assert_eq!(g.cell[0].scale, 1.0);
        assert!(!g.cell[0].held_out);
        assert_eq!(g.cells(false).len(), 1);
    }

    #[test]
    fn unknown_fields_and_bad_values_name_the_file_and_field() {
        let e = Grid::parse(Path::new("g.toml"), &CELL.replace("duration_s = 30.0", "duration_s = 30.0\nspeed = 3"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("g.toml:") && e.contains("speed"), "{e}");
        let e = Grid::parse(Path::new("g.toml"), &CELL.replace("camera_rate_hz = 20.0", "camera_rate_hz = 100.0"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("g.toml: cell[0] (a).camera_rate_hz: expected 5–30 Hz, got 100"), "{e}");
        let e = Grid::parse(Path::new("g.toml"), &CELL.replace("\"white\"", "\"pink\"")).unwrap_err().to_string();
        assert!(e.contains("pink") && e.contains("family"), "{e}");
    }
}
