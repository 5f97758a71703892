//! The fields a writer emits for a [`PointCloud`]: `x y z`, then one per channel, each with the
//! narrowest type that stores its values exactly.

#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use super::scalar::Scalar;
use super::PointCloud;

/// A field chosen for writing.
pub(crate) struct OutputField {
    /// Field name (whitespace replaced by `_`).
    pub name: String,
    /// Type written.
    pub scalar: Scalar,
    /// Channel index, `None` for a position axis.
    channel: Option<usize>,
    /// Position axis (0, 1, 2) when `channel` is `None`.
    axis: usize,
}

impl OutputField {
    /// The value of point `i` (NaN when a channel is shorter than the cloud).
    pub(crate) fn value(&self, cloud: &PointCloud, i: usize) -> f64 {
        let v = match self.channel {
            None => cloud.points.get(i).and_then(|p| p.get(self.axis)).copied(),
            Some(k) => cloud.channels.get(k).and_then(|c| c.values.get(i)).copied(),
        };
        v.unwrap_or(f64::NAN)
    }
}

/// The fields of `cloud`: `x y z` (`F32` if every coordinate is exactly an f32, else `F64`),
/// then each channel, renamed `channel_k` when its name is empty or `_`, left out when its name
/// repeats an earlier field. `integer` picks an integer type for a channel from its name and
/// values (e.g. `rgb` → `U32`); otherwise the channel is `F32` when exact, else `F64`.
pub(crate) fn output_fields(cloud: &PointCloud, integer: impl Fn(&str, &[f64]) -> Option<Scalar>) -> Vec<OutputField> {
    let xyz = Scalar::narrowest_float(cloud.points.iter().flat_map(|p| p.iter().copied()));
    let mut out: Vec<OutputField> = ["x", "y", "z"]
        .iter()
        .enumerate()
        .map(|(axis, n)| OutputField { name: (*n).into(), scalar: xyz, channel: None, axis })
        .collect();
    for (k, c) in cloud.channels.iter().enumerate() {
        let mut name: String = c.name.chars().map(|ch| if ch.is_whitespace() { '_' } else { ch }).collect();
        if name.is_empty() || name == "_" {
            name = format!("channel_{k}");
        }
        if out.iter().any(|f| f.name == name) {
            continue;
        }
        let scalar = integer(&name, &c.values).unwrap_or_else(|| Scalar::narrowest_float(c.values.iter().copied()));
        out.push(OutputField { name, scalar, channel: Some(k), axis: 0 });
    }
    out
}

/// `U32` for `rgb` / `rgba` channels whose values are all integers in `u32` range.
pub(crate) fn packed_rgb_type(name: &str, values: &[f64]) -> Option<Scalar> {
    let packed =
        matches!(name, "rgb" | "rgba") && Scalar::all_integers_in(values.iter().copied(), 0.0, f64::from(u32::MAX));
    packed.then_some(Scalar::U32)
}
