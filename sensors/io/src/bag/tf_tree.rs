//! A TF tree built from `/tf` and `/tf_static` messages, and the resolution of frame chains
//! through it.
//!
//! # Model
//!
//! Every transform `T_parent_child` is an edge from `child` to its single `parent` (as in tf2: a
//! frame has at most one parent). Static edges (`/tf_static`) hold for all time; dynamic edges
//! (`/tf`) are time series, interpolated between samples (rotation by slerp, translation
//! linearly, [`SE3::interpolate`]) and never extrapolated.
//!
//! # Frame chains
//!
//! `T_a_b` is found through the common ancestor `c` of `a` and `b`:
//! `T_a_b = T_c_a⁻¹ · T_c_b`, each factor the product of the edges down the tree. For a chain
//! with dynamic links, the poses are evaluated at the stamps of the chain's *fastest* dynamic
//! link (the one with the most samples) where every dynamic link can be interpolated; so a
//! chain with a single dynamic link yields exactly that link's stamps.

use rigcal_engine::lie::SE3;
use std::collections::BTreeMap;

use crate::trajectory::Trajectory;

/// A transform edge `T_parent_child`.
#[derive(Clone, Debug, Default)]
struct Edge {
    parent: String,
    /// The static transform and its stamp (ns), if any.
    fixed: Option<(i64, SE3)>,
    /// Dynamic samples `(stamp ns, T_parent_child)`, sorted by stamp after [`TfBuffer::finish`].
    samples: Vec<(i64, SE3)>,
}

impl Edge {
    fn is_dynamic(&self) -> bool {
        !self.samples.is_empty()
    }

    fn span(&self) -> Option<(i64, i64)> {
        Some((self.samples.first()?.0, self.samples.last()?.0))
    }

    /// The transform at `t` (ns): the static one, or the interpolated dynamic one (`None`
    /// outside the samples' span).
    fn at(&self, t: i64) -> Option<SE3> {
        if !self.is_dynamic() {
            return self.fixed.map(|(_, x)| x);
        }
        let i = self.samples.partition_point(|(s, _)| *s < t);
        let (s1, x1) = self.samples.get(i)?;
        if *s1 == t {
            return Some(*x1);
        }
        let (s0, x0) = self.samples.get(i.checked_sub(1)?)?;
        let alpha = (t - s0) as f64 / (s1 - s0) as f64;
        Some(x0.interpolate(x1, alpha))
    }
}

/// One link of a resolved chain: `T_parent_child`, walked forwards or inverted.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChainLink {
    /// Parent frame of the edge.
    pub parent: String,
    /// Child frame of the edge.
    pub child: String,
    /// Whether the edge comes from `/tf` (time-varying) rather than `/tf_static`.
    pub dynamic: bool,
    /// Whether the chain uses the edge inverted (walking from child to parent).
    pub inverted: bool,
}

/// Why a transform cannot be added to a [`TfBuffer`] or a chain of frames cannot be followed.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TfError {
    /// A transform from a frame to itself.
    #[error("transform from frame {frame:?} to itself")]
    SelfTransform {
        /// The frame.
        frame: String,
    },
    /// A frame with two parents.
    #[error("frame {child:?} has two parents: {first:?} and {second:?}")]
    TwoParents {
        /// The child frame.
        child: String,
        /// Its parent so far.
        first: String,
        /// The other parent.
        second: String,
    },
    /// A frame that no transform names.
    #[error("frame {frame:?} appears in no transform; frames: {}", .known.join(", "))]
    UnknownFrame {
        /// The frame asked for.
        frame: String,
        /// Every frame of the buffer, sorted.
        known: Vec<String>,
    },
    /// Two frames in different trees.
    #[error("{0}")]
    NotConnected(Box<DisconnectedFrames>),
    /// A chain without dynamic links where one was expected.
    #[error("no dynamic link")]
    NoDynamicLink,
    /// The dynamic links of a chain do not overlap in time within the requested range.
    #[error(
        "no stamp in the requested range where all dynamic links of {parent} -> {child} can be interpolated: {}",
        .spans.join("; ")
    )]
    NoCommonStamp {
        /// The parent frame.
        parent: String,
        /// The child frame.
        child: String,
        /// Each dynamic link and its time span, `a -> b [t0, t1] s`.
        spans: Vec<String>,
    },
}

/// Two frames of a [`TfBuffer`] in different trees, and the way up from each to its root.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DisconnectedFrames {
    /// The parent frame asked for.
    pub parent: String,
    /// The child frame asked for.
    pub child: String,
    /// `parent` and its ancestors up to its root.
    pub parent_ancestry: Vec<String>,
    /// `child` and its ancestors up to its root.
    pub child_ancestry: Vec<String>,
}

impl std::fmt::Display for DisconnectedFrames {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (parent, child) = (&self.parent, &self.child);
        let ra = self.parent_ancestry.last().cloned().unwrap_or_default();
        let rb = self.child_ancestry.last().cloned().unwrap_or_default();
        write!(
            f,
            "frames {parent:?} and {child:?} are not connected: {parent:?} leads up to root {ra:?} ({}), \
             {child:?} to root {rb:?} ({}); missing a transform between the two trees (e.g. {ra:?} -> {rb:?})",
            self.parent_ancestry.join(" -> "),
            self.child_ancestry.join(" -> ")
        )
    }
}

/// All transforms of a bag, by child frame.
#[derive(Clone, Debug, Default)]
pub struct TfBuffer {
    edges: BTreeMap<String, Edge>,
}

impl TfBuffer {
    /// An empty buffer.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds `T_parent_child` at `stamp_ns` (static or dynamic). Errors when `child` already has
    /// another parent, or is its own parent.
    pub fn insert(&mut self, parent: &str, child: &str, stamp_ns: i64, t: SE3, is_static: bool) -> Result<(), TfError> {
        if parent == child {
            return Err(TfError::SelfTransform { frame: parent.to_string() });
        }
        let e = self
            .edges
            .entry(child.to_string())
            .or_insert_with(|| Edge { parent: parent.to_string(), ..Edge::default() });
        if e.parent != parent {
            return Err(TfError::TwoParents {
                child: child.to_string(),
                first: e.parent.clone(),
                second: parent.to_string(),
            });
        }
        if is_static {
            e.fixed = Some((stamp_ns, t));
        } else {
            e.samples.push((stamp_ns, t));
        }
        Ok(())
    }

    /// Sorts the dynamic samples by stamp (keeping the last of equal stamps).
    pub fn finish(&mut self) {
        for e in self.edges.values_mut() {
            e.samples.sort_by_key(|(s, _)| *s);
            let mut out: Vec<(i64, SE3)> = Vec::with_capacity(e.samples.len());
            for s in e.samples.drain(..) {
                match out.last_mut() {
                    Some(last) if last.0 == s.0 => *last = s,
                    _ => out.push(s),
                }
            }
            e.samples = out;
        }
    }

    /// All frames named by some transform, sorted.
    pub fn frames(&self) -> Vec<String> {
        let mut f: Vec<String> =
            self.edges.keys().cloned().chain(self.edges.values().map(|e| e.parent.clone())).collect();
        f.sort();
        f.dedup();
        f
    }

    /// `(parent, child, dynamic, sample count)` of every edge.
    pub fn edges(&self) -> Vec<(String, String, bool, usize)> {
        self.edges.iter().map(|(c, e)| (e.parent.clone(), c.clone(), e.is_dynamic(), e.samples.len())).collect()
    }

    /// `frame` and its ancestors up to the root.
    fn ancestry(&self, frame: &str) -> Vec<String> {
        let mut out = vec![frame.to_string()];
        let mut cur = frame;
        while let Some(e) = self.edges.get(cur) {
            if out.contains(&e.parent) || out.len() > self.edges.len() + 1 {
                break; // a cycle: stop (insert prevents self-loops; longer cycles end here)
            }
            out.push(e.parent.clone());
            cur = &e.parent;
        }
        out
    }

    /// The edges from `parent` to `child`: first up from `parent` to the common ancestor
    /// (inverted), then down to `child`. Errors name the missing link.
    pub fn chain(&self, parent: &str, child: &str) -> Result<Vec<ChainLink>, TfError> {
        let known = self.frames();
        for f in [parent, child] {
            if !known.iter().any(|k| k == f) {
                return Err(TfError::UnknownFrame { frame: f.to_string(), known });
            }
        }
        let up_a = self.ancestry(parent);
        let up_b = self.ancestry(child);
        let Some((ib, common)) = up_b.iter().enumerate().find(|(_, f)| up_a.contains(f)) else {
            return Err(TfError::NotConnected(Box::new(DisconnectedFrames {
                parent: parent.to_string(),
                child: child.to_string(),
                parent_ancestry: up_a.clone(),
                child_ancestry: up_b.clone(),
            })));
        };
        let ia = up_a.iter().position(|f| f == common).unwrap_or(0);
        let mut links = Vec::new();
        for f in up_a.iter().take(ia) {
            if let Some(e) = self.edges.get(f) {
                links.push(ChainLink {
                    parent: e.parent.clone(),
                    child: f.clone(),
                    dynamic: e.is_dynamic(),
                    inverted: true,
                });
            }
        }
        for f in up_b.iter().take(ib).rev() {
            if let Some(e) = self.edges.get(f) {
                links.push(ChainLink {
                    parent: e.parent.clone(),
                    child: f.clone(),
                    dynamic: e.is_dynamic(),
                    inverted: false,
                });
            }
        }
        Ok(links)
    }

    /// `T_parent_child` at `stamp_ns`, `None` where a dynamic link cannot be interpolated.
    pub fn lookup(&self, parent: &str, child: &str, stamp_ns: i64) -> Result<Option<SE3>, TfError> {
        let links = self.chain(parent, child)?;
        Ok(self.compose(&links, stamp_ns))
    }

    fn compose(&self, links: &[ChainLink], t: i64) -> Option<SE3> {
        let mut acc = SE3::identity();
        for l in links {
            let x = self.edges.get(&l.child)?.at(t)?;
            acc = if l.inverted { acc.compose(&x.inverse()) } else { acc.compose(&x) };
        }
        Some(acc)
    }

    /// The trajectory `T_parent_child(t)` at the stamps of the chain's fastest dynamic link where
    /// all its dynamic links overlap, restricted to stamps in `[start, end]` ns. A purely static
    /// chain gives one pose at the latest static stamp.
    pub fn trajectory(&self, parent: &str, child: &str, start: i64, end: i64) -> Result<Trajectory, TfError> {
        let links = self.chain(parent, child)?;
        let dynamic: Vec<&Edge> = links.iter().filter(|l| l.dynamic).filter_map(|l| self.edges.get(&l.child)).collect();
        let mut traj = Trajectory {
            frame_id: Some(parent.to_string()),
            child_frame_id: Some(child.to_string()),
            ..Trajectory::default()
        };
        if dynamic.is_empty() {
            let stamp = links.iter().filter_map(|l| self.edges.get(&l.child)?.fixed.map(|(s, _)| s)).max().unwrap_or(0);
            if let Some(x) = self.compose(&links, stamp) {
                traj.stamps.push(stamp as f64 * 1e-9);
                traj.poses.push(x);
            }
            return Ok(traj);
        }
        let mut lo = i64::MIN;
        let mut hi = i64::MAX;
        for e in &dynamic {
            if let Some((a, b)) = e.span() {
                lo = lo.max(a);
                hi = hi.min(b);
            }
        }
        let fastest = dynamic.iter().max_by_key(|e| e.samples.len()).ok_or(TfError::NoDynamicLink)?;
        for (s, _) in &fastest.samples {
            if *s < lo || *s > hi || *s < start || *s > end {
                continue;
            }
            if let Some(x) = self.compose(&links, *s) {
                traj.stamps.push(*s as f64 * 1e-9);
                traj.poses.push(x);
            }
        }
        if traj.is_empty() {
            let spans: Vec<String> = links
                .iter()
                .filter(|l| l.dynamic)
                .filter_map(|l| {
                    let (a, b) = self.edges.get(&l.child)?.span()?;
                    Some(format!("{} -> {} [{:.3}, {:.3}] s", l.parent, l.child, a as f64 * 1e-9, b as f64 * 1e-9))
                })
                .collect();
            return Err(TfError::NoCommonStamp { parent: parent.to_string(), child: child.to_string(), spans });
        }
        Ok(traj)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use rigcal_engine::lie::SO3;

    fn tr(x: f64) -> SE3 {
        SE3::new(SO3::identity(), Vector3::new(x, 0.0, 0.0))
    }

    #[test]
    fn chain_through_static_and_dynamic_links() {
        let mut b = TfBuffer::new();
        b.insert("map", "odom", 0, tr(10.0), true).unwrap();
        for k in 0..5 {
            b.insert("odom", "base", k * 100, tr(k as f64), false).unwrap();
        }
        b.insert("base", "lidar", 0, tr(0.5), true).unwrap();
        b.insert("base", "cam", 0, tr(0.25), true).unwrap();
        b.finish();
        let t = b.trajectory("map", "lidar", i64::MIN, i64::MAX).unwrap();
        assert_eq!(t.len(), 5);
        assert!((t.poses[2].translation.x - 12.5).abs() < 1e-12);
        // Sibling frames: lidar -> cam goes through the common ancestor base.
        let x = b.lookup("lidar", "cam", 0).unwrap().unwrap();
        assert!((x.translation.x + 0.25).abs() < 1e-12);
        // Interpolation between samples.
        let y = b.lookup("odom", "base", 150).unwrap().unwrap();
        assert!((y.translation.x - 1.5).abs() < 1e-12);
        assert!(b.lookup("odom", "base", 1000).unwrap().is_none());
        assert!(b.insert("other", "base", 0, tr(0.0), false).unwrap_err().to_string().contains("two parents"));
        b.insert("world", "gps", 0, tr(0.0), true).unwrap();
        let e = b.chain("map", "gps").unwrap_err().to_string();
        assert!(e.contains("not connected") && e.contains("\"map\" -> \"world\""), "{e}");
    }
}
