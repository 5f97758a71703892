//! The TOML calibration config: sensors and their data sources, what to calibrate (which
//! extrinsic, scale and time offset are unknown, with their initial values), noise settings,
//! solve mode and solver options, and the output folder.
//!
//! Every example in `configs/` is annotated; the schema in short:
//!
//! ```toml
//! description = "handheld Livox + camera"      # optional
//!
//! [output]
//! folder = "out/handheld"                      # relative to this file's folder
//! formats = ["json", "yaml", "urdf", "static-tf"]   # default: all four
//!
//! [solve]
//! mode = "two-stage"                           # two-stage | joint | sliding-window
//! robust_kernel = { kind = "huber", threshold = 1.345 }   # on hand-eye factors; kind none|huber|cauchy
//! observability_threshold = 1e-3               # relative information eigenvalue below which a
//!                                              # direction is reported weak
//! [solve.optimizer]
//! algorithm = "levenberg-marquardt"            # or gauss-newton, dogleg
//! max_iterations = 100
//! function_tolerance = 1e-10
//! threads = 0                                  # 0: all cores
//! [solve.sliding_window]                       # only with mode = "sliding-window"
//! window_s = 20.0
//! step_s = 2.0
//!
//! [[sensors]]                                  # one table per sensor, `type` picks the plugin
//! type = "lidar"
//! name = "lidar"
//! trajectory = { file = "lidar.tum" }
//!
//! [[sensors]]
//! type = "camera"
//! name = "cam0"
//! trajectory = { file = "vo.tum" }
//!
//! [[calibrate]]                                # one table per extrinsic T_reference_target
//! reference = "lidar"
//! target = "cam0"
//! initial = { q_xyzw = [0, 0, 0, 1], t_xyz_m = [0, 0, 0] }   # optional: closed form if absent
//! time_offset = { estimate = true, initial_s = 0.0, range_s = 0.2 }   # t_ref = t_target + offset
//!
//! [[calibrate]]                                # the same pair from a checkerboard recording
//! reference = "lidar"
//! target = "cam0"
//! method = "target"                            # default "trajectory"
//! board = { squares_x = 13, squares_y = 10, square_size_m = 0.05 }   # see [`board`]
//! ```
//!
//! A `method = "target"` pair uses only its `board` table, `truth` and `time_offset.initial_s`
//! (to pair images with LiDAR frames); `initial` and `prior` are refused there.
//!
//! Unknown keys, wrong types and impossible values (negative noise, a window of 0, a sensor
//! named twice, a pair naming a sensor that does not exist) are [`ConfigError`]s that name the
//! file, the line and the key, e.g. `demo.toml:14: sensors[1].vo_noise.k: expected a finite
//! value > 0, got 0`.

pub mod board;
pub mod location;

use crate::calibrate::pipeline::Mode;
use location::{format_path, line_of, parse_path, KeyLocator, Segment};
use rigcal_engine::SolverKind;
use rigcal_io::pose::QuaternionPose;
use rigcal_sensors::plugins::noise::PoseNoise;
use rigcal_sensors::{Sensor, SensorError, SensorKind};
use serde::{Deserialize, Deserializer, Serialize};
use std::fmt;
use std::path::{Path, PathBuf};

/// A config file could not be read or is wrong; names the file, line and key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The config file.
        path: PathBuf,
        /// The operating-system error.
        #[source]
        source: std::io::Error,
    },
    /// A key is unknown, has the wrong type or an impossible value.
    #[error("{}{}: {}{message}", path.display(), line.map(|l| format!(":{l}")).unwrap_or_default(), if key.is_empty() { String::new() } else { format!("{key}: ") })]
    Invalid {
        /// The config file.
        path: PathBuf,
        /// 1-based line, when known.
        line: Option<usize>,
        /// Key path, e.g. `sensors[1].vo_noise.k` (empty for the document as a whole).
        key: String,
        /// What is wrong and what was expected.
        message: String,
    },
}

/// A float that must be finite and `> 0`; rejected at parse time with the key's line.
#[derive(Clone, Copy, Debug, PartialEq, PartialOrd, Serialize)]
#[serde(transparent)]
pub struct Positive(pub f64);

impl<'de> Deserialize<'de> for Positive {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = f64::deserialize(d)?;
        if v.is_finite() && v > 0.0 {
            Ok(Positive(v))
        } else {
            Err(serde::de::Error::custom(format!("expected a finite value > 0, got {v}")))
        }
    }
}

/// A float that must be finite.
#[derive(Clone, Copy, Debug, PartialEq, PartialOrd, Serialize)]
#[serde(transparent)]
pub struct Finite(pub f64);

impl<'de> Deserialize<'de> for Finite {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = f64::deserialize(d)?;
        if v.is_finite() {
            Ok(Finite(v))
        } else {
            Err(serde::de::Error::custom(format!("expected a finite number, got {v}")))
        }
    }
}

/// Output file formats of a calibration.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OutputFormat {
    /// `calibration.json`.
    Json,
    /// `calibration.yaml`.
    Yaml,
    /// `calibration.urdf.xml`: one URDF `<joint>` per extrinsic.
    Urdf,
    /// `static_transform_publisher.txt`: `ros2 run tf2_ros static_transform_publisher` arguments.
    StaticTf,
}

impl OutputFormat {
    /// Every format.
    pub const ALL: [OutputFormat; 4] =
        [OutputFormat::Json, OutputFormat::Yaml, OutputFormat::Urdf, OutputFormat::StaticTf];
}

fn all_formats() -> Vec<OutputFormat> {
    OutputFormat::ALL.to_vec()
}

/// `[output]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSettings {
    /// Folder of the outputs, relative to the config file's folder.
    pub folder: PathBuf,
    /// Which files to write.
    #[serde(default = "all_formats")]
    pub formats: Vec<OutputFormat>,
}

/// The minimizer of `[solve.optimizer] algorithm`, by its config name: the engine's
/// [`SolverKind`] spelled `levenberg-marquardt`, `gauss-newton` or `dogleg` (serde adapter;
/// the compiler checks that it lists the same variants).
#[derive(Serialize, Deserialize)]
#[serde(remote = "SolverKind", rename = "Algorithm", rename_all = "kebab-case")]
enum AlgorithmName {
    LevenbergMarquardt,
    GaussNewton,
    Dogleg,
}

fn default_algorithm() -> SolverKind {
    SolverKind::LevenbergMarquardt
}
fn default_max_iterations() -> u32 {
    100
}
fn default_function_tolerance() -> Positive {
    Positive(1e-10)
}

/// `[solve.optimizer]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimizerSettings {
    /// The algorithm (`levenberg-marquardt`, `gauss-newton` or `dogleg`).
    #[serde(default = "default_algorithm", with = "AlgorithmName")]
    pub algorithm: SolverKind,
    /// Iteration limit (≥ 1).
    #[serde(default = "default_max_iterations")]
    pub max_iterations: u32,
    /// Relative cost decrease below which the solve stops.
    #[serde(default = "default_function_tolerance")]
    pub function_tolerance: Positive,
    /// Worker threads (0: all cores).
    #[serde(default)]
    pub threads: usize,
}

impl Default for OptimizerSettings {
    fn default() -> Self {
        Self {
            algorithm: default_algorithm(),
            max_iterations: default_max_iterations(),
            function_tolerance: default_function_tolerance(),
            threads: 0,
        }
    }
}

/// `[solve.sliding_window]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlidingWindowSettings {
    /// Window length, seconds.
    pub window_s: Positive,
    /// How far the window moves per update, seconds (≤ `window_s`).
    pub step_s: Positive,
}

/// Robust kernel family.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum KernelKind {
    /// Plain least squares.
    None,
    /// Huber.
    Huber,
    /// Cauchy.
    Cauchy,
}

/// A robust kernel setting; `threshold` in whitened units (standard deviations).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobustSettings {
    /// The kernel.
    pub kind: KernelKind,
    /// Its threshold.
    #[serde(default = "default_threshold")]
    pub threshold: Positive,
}

fn default_threshold() -> Positive {
    Positive(1.345)
}

impl Default for RobustSettings {
    fn default() -> Self {
        Self { kind: KernelKind::Huber, threshold: default_threshold() }
    }
}

fn default_observability_threshold() -> Positive {
    Positive(1e-3)
}

/// `[solve]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolveSettings {
    /// Two-stage, joint or sliding-window.
    pub mode: Mode,
    /// Solver options.
    #[serde(default)]
    pub optimizer: OptimizerSettings,
    /// Sliding-window settings (required for that mode, refused otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sliding_window: Option<SlidingWindowSettings>,
    /// Robust kernel on the hand-eye factors.
    #[serde(default)]
    pub robust_kernel: RobustSettings,
    /// Information eigenvalues below this fraction of the largest (per rotation / translation
    /// block) mark a weakly observable direction.
    #[serde(default = "default_observability_threshold")]
    pub observability_threshold: Positive,
}

/// Tolerance on `|‖q‖ − 1|` below which a quaternion is normalized silently.
pub use rigcal_io::pose::QUATERNION_NORM_TOLERANCE;

impl From<Finite> for f64 {
    fn from(v: Finite) -> f64 {
        v.0
    }
}

fn default_true() -> bool {
    true
}
fn default_range() -> Positive {
    Positive(0.2)
}

/// The time offset of a pair: `t_reference = t_target + offset` (docs/conventions.md).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeOffsetSettings {
    /// Whether the offset is estimated (else held at `initial_s`).
    #[serde(default = "default_true")]
    pub estimate: bool,
    /// Initial (or fixed) value, seconds; with `estimate`, the angular-speed cross-correlation
    /// searches around it.
    #[serde(default = "zero")]
    pub initial_s: Finite,
    /// Half-width of the search range, seconds.
    #[serde(default = "default_range")]
    pub range_s: Positive,
}

fn zero() -> Finite {
    Finite(0.0)
}

impl Default for TimeOffsetSettings {
    fn default() -> Self {
        Self { estimate: true, initial_s: zero(), range_s: default_range() }
    }
}

/// How a pair's extrinsic is estimated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// From the two sensors' trajectories (hand-eye, the `[solve]` mode).
    #[default]
    Trajectory,
    /// From a checkerboard seen by both at still poses ([`board::BoardSettings`]).
    Target,
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Method::Trajectory => "trajectory",
            Method::Target => "target",
        })
    }
}

fn is_default_method(m: &Method) -> bool {
    *m == Method::Trajectory
}

/// `[[calibrate]]`: one extrinsic `T_reference_target` to estimate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PairSettings {
    /// The sensor whose frame is the parent (e.g. the LiDAR).
    pub reference: String,
    /// The sensor whose pose in the reference frame is estimated (e.g. the camera).
    pub target: String,
    /// `trajectory` (default) or `target` (a checkerboard recording, needs `board`).
    #[serde(default, skip_serializing_if = "is_default_method")]
    pub method: Method,
    /// The checkerboard recording of a `method = "target"` pair.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub board: Option<board::BoardSettings>,
    /// Initial extrinsic `T_reference_target` (its numbers checked finite while parsing); when
    /// absent the closed-form hand-eye solution is used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial: Option<QuaternionPose<Finite>>,
    /// Prior on the extrinsic around `initial` (needed to hold weakly observable directions at
    /// a value the user chose).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prior: Option<PoseNoise>,
    /// Time offset settings.
    #[serde(default)]
    pub time_offset: TimeOffsetSettings,
    /// The `truth.json` of a simulated recording (`rigcal simulate`), relative to the config:
    /// the report then gives the estimate's error against it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<PathBuf>,
}

/// A whole calibration; see the module documentation.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationConfig {
    /// Free text shown in the report.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Outputs.
    pub output: OutputSettings,
    /// Solve settings.
    pub solve: SolveSettings,
    /// The sensors, each a plugin picked by its `type`.
    pub sensors: Vec<Box<dyn Sensor>>,
    /// The extrinsics to estimate.
    pub calibrate: Vec<PairSettings>,
}

impl CalibrationConfig {
    /// The sensor called `name`.
    pub fn sensor(&self, name: &str) -> Option<&dyn Sensor> {
        self.sensors.iter().find(|s| s.name() == name).map(|s| s.as_ref())
    }
}

/// A config with the folder its relative paths are taken from.
#[derive(Debug)]
pub struct LoadedConfig {
    /// The config file.
    pub path: PathBuf,
    /// Its folder (base of relative paths).
    pub base_dir: PathBuf,
    /// The settings.
    pub config: CalibrationConfig,
}

impl LoadedConfig {
    /// The output folder, resolved against the config's folder.
    pub fn output_folder(&self) -> PathBuf {
        self.resolve(&self.config.output.folder)
    }

    /// A path of the config resolved against the config's folder.
    pub fn resolve(&self, f: &Path) -> PathBuf {
        if f.is_absolute() {
            f.to_path_buf()
        } else {
            self.base_dir.join(f)
        }
    }
}

/// Reads and checks a config file.
pub fn load_config(path: &Path) -> Result<LoadedConfig, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { path: path.to_path_buf(), source })?;
    let config = parse_config(&text, path)?;
    let base_dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    Ok(LoadedConfig { path: path.to_path_buf(), base_dir, config })
}

/// Parses and checks config text; `path` names it in errors.
pub fn parse_config(text: &str, path: &Path) -> Result<CalibrationConfig, ConfigError> {
    let locator = KeyLocator::new(text);
    let invalid = |segments: &[Segment], message: String| ConfigError::Invalid {
        path: path.to_path_buf(),
        line: locator.line(segments),
        key: format_path(segments),
        message,
    };
    let config: CalibrationConfig = match toml::from_str(text) {
        Ok(c) => c,
        Err(e) => return Err(locate_parse_error(text, path, &locator, &e)),
    };
    check(&config, &|field: &str, message: String| invalid(&parse_path(field), message))?;
    Ok(config)
}

/// Turns a TOML / serde error into `file:line: key: message`. Errors raised inside a sensor
/// table (whose plugin is deserialized through `typetag`, which hides the inner key) are
/// narrowed to the offending key by re-deserializing that table with one key left out.
fn locate_parse_error(text: &str, path: &Path, locator: &KeyLocator, e: &toml::de::Error) -> ConfigError {
    let message = e.message().trim().to_string();
    let Some(span) = e.span() else {
        return ConfigError::Invalid { path: path.to_path_buf(), line: None, key: String::new(), message };
    };
    let mut segments = locator.path_at(span.start);
    if let [Segment::Key(k), Segment::Index(i)] = segments.as_slice() {
        if k == "sensors" {
            if let Some(key) = offending_sensor_key(text, *i, &message) {
                segments.push(Segment::Key(key));
            }
        }
    }
    let line =
        if segments.len() > 2 { locator.line(&segments) } else { None }.unwrap_or_else(|| line_of(text, span.start));
    ConfigError::Invalid { path: path.to_path_buf(), line: Some(line), key: format_path(&segments), message }
}

/// The key of sensor table `index` that causes `message`, found by name (`unknown field`) or
/// by leaving keys out one at a time.
fn offending_sensor_key(text: &str, index: usize, message: &str) -> Option<String> {
    if let Some(rest) = message.strip_prefix("unknown field `") {
        return rest.split('`').next().map(str::to_string);
    }
    if message.starts_with("missing field") {
        return None;
    }
    let doc: toml::Table = toml::from_str(text).ok()?;
    let table = doc.get("sensors")?.as_array()?.get(index)?.as_table()?;
    for key in table.keys().filter(|k| k.as_str() != "type") {
        let mut reduced = table.clone();
        reduced.remove(key);
        let still_same = match toml::Value::Table(reduced).try_into::<Box<dyn Sensor>>() {
            Ok(_) => false,
            Err(e) => e.message().trim() == message,
        };
        if !still_same {
            return Some(key.clone());
        }
    }
    None
}

type Complaint<'a> = dyn Fn(&str, String) -> ConfigError + 'a;

/// The checks serde cannot express: plugin settings, unique names, pairs naming sensors.
fn check(config: &CalibrationConfig, invalid: &Complaint) -> Result<(), ConfigError> {
    let solve = &config.solve;
    if solve.optimizer.max_iterations == 0 {
        return Err(invalid("solve.optimizer.max_iterations", "expected at least 1 iteration, got 0".into()));
    }
    match (solve.mode, &solve.sliding_window) {
        (Mode::SlidingWindow, None) => {
            return Err(invalid(
                "solve.mode",
                "mode = \"sliding-window\" needs a [solve.sliding_window] table with window_s and step_s".into(),
            ))
        }
        (Mode::SlidingWindow, Some(w)) if w.step_s.0 > w.window_s.0 => {
            return Err(invalid(
                "solve.sliding_window.step_s",
                format!("the step ({} s) must not exceed the window ({} s)", w.step_s.0, w.window_s.0),
            ))
        }
        (mode @ (Mode::TwoStage | Mode::Joint), Some(_)) => {
            return Err(invalid(
                "solve.sliding_window",
                format!("[solve.sliding_window] is only used with mode = \"sliding-window\", not \"{mode}\""),
            ))
        }
        _ => {}
    }
    if config.output.formats.is_empty() {
        return Err(invalid("output.formats", "expected at least one output format".into()));
    }
    if config.sensors.is_empty() {
        return Err(invalid("sensors", "expected at least one [[sensors]] table".into()));
    }
    for (i, sensor) in config.sensors.iter().enumerate() {
        let field = format!("sensors[{i}]");
        if sensor.name().trim().is_empty() {
            return Err(invalid(&format!("{field}.name"), "expected a non-empty sensor name".into()));
        }
        if let Some(j) = config.sensors[..i].iter().position(|s| s.name() == sensor.name()) {
            return Err(invalid(
                &format!("{field}.name"),
                format!("sensor name `{}` is already used by sensors[{j}]", sensor.name()),
            ));
        }
        sensor.check(&field).map_err(|e| match e {
            SensorError::Config { field, message } => invalid(&field, message),
            other => invalid(&field, other.to_string()),
        })?;
    }
    if config.calibrate.is_empty() {
        return Err(invalid(
            "calibrate",
            "expected at least one [[calibrate]] table naming reference and target".into(),
        ));
    }
    for (i, pair) in config.calibrate.iter().enumerate() {
        let field = format!("calibrate[{i}]");
        let names: Vec<&str> = config.sensors.iter().map(|s| s.name()).collect();
        for (key, name) in [("reference", &pair.reference), ("target", &pair.target)] {
            let Some(sensor) = config.sensor(name) else {
                return Err(invalid(
                    &format!("{field}.{key}"),
                    format!("no sensor is named `{name}`; the sensors are {names:?}"),
                ));
            };
            if sensor.kind() == SensorKind::Imu {
                return Err(invalid(
                    &format!("{field}.{key}"),
                    format!("`{name}` is an IMU; trajectory-based calibration pairs sensors with trajectories"),
                ));
            }
            let wanted = if key == "reference" { SensorKind::Lidar } else { SensorKind::Camera };
            if pair.method == Method::Target && sensor.kind() != wanted {
                return Err(invalid(
                    &format!("{field}.{key}"),
                    format!("method = \"target\" calibrates T_lidar_camera: the {key} must be a {wanted:?} sensor, `{name}` is a {:?}", sensor.kind()),
                ));
            }
        }
        match (pair.method, &pair.board) {
            (Method::Target, None) => {
                return Err(invalid(
                    &format!("{field}.method"),
                    "method = \"target\" needs a [calibrate.board] table (squares_x, squares_y, square_size_m)".into(),
                ))
            }
            (Method::Trajectory, Some(_)) => {
                return Err(invalid(
                    &format!("{field}.board"),
                    "a board table is only used with method = \"target\"".into(),
                ))
            }
            (Method::Target, Some(b)) => {
                b.check().map_err(|(key, m)| invalid(&format!("{field}.board.{key}"), m))?;
                for (key, set) in [("initial", pair.initial.is_some()), ("prior", pair.prior.is_some())] {
                    if set {
                        return Err(invalid(
                            &format!("{field}.{key}"),
                            format!("`{key}` is not used by method = \"target\" (the planes give the closed form)"),
                        ));
                    }
                }
            }
            (Method::Trajectory, None) => {}
        }
        if pair.reference == pair.target {
            return Err(invalid(&format!("{field}.target"), "reference and target must be different sensors".into()));
        }
        if let Some(j) = config.calibrate[..i]
            .iter()
            .position(|p| p.reference == pair.reference && p.target == pair.target && p.method == pair.method)
        {
            return Err(invalid(
                &format!("{field}.target"),
                format!("this pair is already calibrated by calibrate[{j}] with method = \"{}\"", pair.method),
            ));
        }
        if let Some(initial) = &pair.initial {
            initial.to_unit_se3().map_err(|e| invalid(&format!("{field}.initial.q_xyzw"), e.to_string()))?;
        }
        if let Some(prior) = &pair.prior {
            if pair.initial.is_none() {
                return Err(invalid(&format!("{field}.prior"), "a prior needs `initial`, the value it holds".into()));
            }
            prior.check(&format!("{field}.prior")).map_err(|e| match e {
                SensorError::Config { field, message } => invalid(&field, message),
                other => invalid(&format!("{field}.prior"), other.to_string()),
            })?;
        }
    }
    Ok(())
}
