//! Where a sensor's trajectory comes from: a trajectory file (TUM, KITTI, EuRoC, CSV), a pose
//! topic of a bag (`geometry_msgs/PoseStamped`, `PoseWithCovarianceStamped`, `nav_msgs/Odometry`)
//! or a frame chain of a bag's `/tf` and `/tf_static`.
//!
//! In a TOML config it is one table, e.g.
//!
//! ```toml
//! trajectory = { file = "lidar.tum", format = "tum" }
//! trajectory = { bag = "run.mcap", topic = "/odom", start_s = 10.0, end_s = 70.0 }
//! trajectory = { bag = "run.mcap", tf_parent = "odom", tf_child = "base_link" }
//! ```
//!
//! Relative paths are relative to the config file's folder. Exactly one of `file` and `bag` is
//! given; with `bag`, either `topic` or both `tf_parent` and `tf_child`. `start_s` / `end_s`
//! (seconds, the recording's clock) cut the trajectory to a time range.

use crate::SensorError;
use rigcal_io::bag::{Bag, TimeRange};
use rigcal_io::error::ReadError;
use rigcal_io::trajectory::{self, DuplicateStamps, ReadOptions, Trajectory, TrajectoryFormat};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Handling of repeated stamps in trajectory files.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DuplicatePolicy {
    /// A repeated stamp is an error naming both lines.
    #[default]
    Error,
    /// Repeats are dropped, the first pose kept.
    KeepFirst,
    /// Repeats with exactly the same pose are dropped; one with a different pose is an error.
    DropIdentical,
}

/// A trajectory source; see the module documentation.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectorySource {
    /// A trajectory file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<PathBuf>,
    /// Its format (`tum`, `kitti`, `euroc`, `csv`); detected from the file when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub format: Option<String>,
    /// The stamps file of a KITTI trajectory (default: `<stem>_times.txt` or `times.txt`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub times: Option<PathBuf>,
    /// A recording (`.mcap`, `.db3`, a rosbag2 folder, or a ROS 1 `.bag`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bag: Option<PathBuf>,
    /// The pose topic of `bag`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub topic: Option<String>,
    /// Parent frame of a TF chain in `bag` (the trajectory is `T_parent_child`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tf_parent: Option<String>,
    /// Child frame of a TF chain in `bag`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tf_child: Option<String>,
    /// What a file whose stamp repeats on consecutive lines gets: an error (default) or the
    /// first of the repeated poses kept (`keep-first`; real logs such as TUM fr2/desk's ground
    /// truth and EuRoC estimates have a few such lines).
    #[serde(default)]
    pub duplicate_stamps: DuplicatePolicy,
    /// Keep poses from this time on (seconds; header stamps for bag topics).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_s: Option<f64>,
    /// Keep poses up to this time (seconds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_s: Option<f64>,
}

impl TrajectorySource {
    /// A source reading `file` in the detected format.
    pub fn file(file: impl Into<PathBuf>) -> Self {
        Self { file: Some(file.into()), ..Self::default() }
    }

    /// Checks that the combination of keys makes sense; `field` names this table in errors
    /// (e.g. `sensors[1].trajectory`).
    pub fn check(&self, field: &str) -> Result<(), SensorError> {
        let bad = |key: &str, message: String| SensorError::Config { field: format!("{field}.{key}"), message };
        match (&self.file, &self.bag) {
            (Some(_), Some(_)) => return Err(bad("bag", "give either `file` or `bag`, not both".into())),
            (None, None) => {
                return Err(SensorError::Config {
                    field: field.to_string(),
                    message: "expected `file = \"…\"` or `bag = \"…\"`".into(),
                })
            }
            (Some(_), None) => {
                for (key, present) in [
                    ("topic", self.topic.is_some()),
                    ("tf_parent", self.tf_parent.is_some()),
                    ("tf_child", self.tf_child.is_some()),
                ] {
                    if present {
                        return Err(bad(key, format!("`{key}` needs `bag`, not `file`")));
                    }
                }
                if let Some(format) = &self.format {
                    format.parse::<TrajectoryFormat>().map_err(|e| bad("format", e.to_string()))?;
                }
            }
            (None, Some(_)) => {
                if self.format.is_some() || self.times.is_some() || self.duplicate_stamps != DuplicatePolicy::Error {
                    return Err(bad(
                        "format",
                        "`format`, `times` and `duplicate_stamps` are for `file` sources".into(),
                    ));
                }
                match (&self.topic, &self.tf_parent, &self.tf_child) {
                    (Some(_), None, None) | (None, Some(_), Some(_)) => {}
                    (Some(_), _, _) => {
                        return Err(bad("topic", "give either `topic` or `tf_parent` + `tf_child`".into()))
                    }
                    _ => {
                        return Err(bad(
                            "topic",
                            "a bag source needs `topic = \"/pose\"` or both `tf_parent` and `tf_child`".into(),
                        ))
                    }
                }
            }
        }
        for (key, v) in [("start_s", self.start_s), ("end_s", self.end_s)] {
            if let Some(v) = v {
                if !v.is_finite() {
                    return Err(bad(key, format!("expected a finite time in seconds, got {v}")));
                }
            }
        }
        if let (Some(a), Some(b)) = (self.start_s, self.end_s) {
            if b <= a {
                return Err(bad("end_s", format!("must be after start_s = {a}, got {b}")));
            }
        }
        Ok(())
    }

    /// The `[start_s, end_s]` range, `None` when neither is given.
    pub fn time_range(&self) -> Option<TimeRange> {
        if self.start_s.is_none() && self.end_s.is_none() {
            return None;
        }
        Some(TimeRange::new(self.start_s.unwrap_or(f64::NEG_INFINITY), self.end_s.unwrap_or(f64::INFINITY)))
    }

    fn resolve(base_dir: &Path, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            base_dir.join(p)
        }
    }

    /// Reads the trajectory; relative paths are taken from `base_dir`.
    pub fn load(&self, base_dir: &Path) -> Result<Trajectory, SensorError> {
        let range = self.time_range();
        let trajectory = if let Some(file) = &self.file {
            let path = Self::resolve(base_dir, file);
            let format = match &self.format {
                Some(f) => Some(
                    f.parse::<TrajectoryFormat>()
                        .map_err(|e| SensorError::Config { field: "format".into(), message: e.to_string() })?,
                ),
                None => None,
            };
            let options = ReadOptions {
                duplicate_stamps: match self.duplicate_stamps {
                    DuplicatePolicy::Error => DuplicateStamps::Error,
                    DuplicatePolicy::KeepFirst => DuplicateStamps::KeepFirst,
                    DuplicatePolicy::DropIdentical => DuplicateStamps::DropIdentical,
                },
                ..ReadOptions::default()
            };
            let t = match (format, &self.times) {
                (Some(TrajectoryFormat::Kitti), Some(times)) | (None, Some(times)) => {
                    trajectory::read_kitti_with(&path, Some(&Self::resolve(base_dir, times)), &options)?
                }
                _ => trajectory::read_trajectory_with(&path, format, &options)?,
            };
            cut(t, &range, &path)?
        } else if let Some(bag) = &self.bag {
            let path = Self::resolve(base_dir, bag);
            let bag = Bag::open(&path)?;
            match (&self.topic, &self.tf_parent, &self.tf_child) {
                (Some(topic), _, _) => bag.read_trajectory(topic, range)?,
                (None, Some(parent), Some(child)) => bag.read_tf_trajectory(parent, child, range)?,
                _ => return Err(SensorError::Config { field: "topic".into(), message: "missing".into() }),
            }
        } else {
            return Err(SensorError::Config { field: "file".into(), message: "missing".into() });
        };
        Ok(trajectory)
    }
}

/// Cuts a file trajectory to `range`; an empty result is an error naming the file.
fn cut(t: Trajectory, range: &Option<TimeRange>, path: &Path) -> Result<Trajectory, ReadError> {
    let Some(range) = range else {
        return Ok(t);
    };
    let keep: Vec<usize> = (0..t.len()).filter(|&i| t.stamps[i] >= range.start && t.stamps[i] <= range.end).collect();
    if keep.is_empty() {
        let (a, b) = t.time_range().unwrap_or((f64::NAN, f64::NAN));
        return Err(ReadError::in_file(
            path,
            format!("no pose inside the time range [{}, {}] s (the file spans {a} .. {b} s)", range.start, range.end),
        ));
    }
    Ok(Trajectory {
        stamps: keep.iter().map(|&i| t.stamps[i]).collect(),
        poses: keep.iter().map(|&i| t.poses[i]).collect(),
        covariances: t.covariances.as_ref().map(|c| keep.iter().map(|&i| c[i]).collect()),
        frame_id: t.frame_id,
        child_frame_id: t.child_frame_id,
    })
}
