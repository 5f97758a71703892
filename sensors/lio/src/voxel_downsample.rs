//! Voxel-grid downsampling of a point cloud: one point (the centroid) per occupied cubic voxel.
//!
//! # Math
//!
//! A point `p` (m) falls in voxel `k = ⌊p / s⌋` (component-wise, voxel edge `s` metres); each
//! occupied voxel yields the mean of its points. The order of the output follows the first
//! point of each voxel, so the result is deterministic.

use nalgebra::Vector3;
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// A voxel index.
pub type VoxelKey = [i32; 3];

/// The voxel of `p` for edge `size` (m).
pub fn voxel_key(p: &Vector3<f64>, size: f64) -> VoxelKey {
    [(p.x / size).floor() as i32, (p.y / size).floor() as i32, (p.z / size).floor() as i32]
}

/// A fast multiplicative (Fibonacci) hasher for [`VoxelKey`]s; not for untrusted keys.
#[derive(Default, Clone, Copy)]
pub struct VoxelHasher(u64);

impl Hasher for VoxelHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        let mut chunks = bytes.chunks_exact(4);
        for c in &mut chunks {
            let v = u32::from_le_bytes([c[0], c[1], c[2], c[3]]);
            self.0 = (self.0.rotate_left(21) ^ u64::from(v)).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        }
        for &b in chunks.remainder() {
            self.0 = (self.0.rotate_left(21) ^ u64::from(b)).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        }
    }

    fn write_i32(&mut self, v: i32) {
        self.0 = (self.0.rotate_left(21) ^ (v as u32 as u64)).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }

    fn write_usize(&mut self, v: usize) {
        self.0 = (self.0.rotate_left(21) ^ (v as u64)).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
}

/// A hash map keyed by voxel with [`VoxelHasher`].
pub type VoxelMap<V> = HashMap<VoxelKey, V, BuildHasherDefault<VoxelHasher>>;

/// The centroids of the occupied voxels of edge `size` (m, > 0) of `points`.
pub fn voxel_downsample(points: &[Vector3<f64>], size: f64) -> Vec<Vector3<f64>> {
    let mut index: VoxelMap<usize> = VoxelMap::default();
    index.reserve(points.len() / 4);
    let mut sums: Vec<(Vector3<f64>, u32)> = Vec::new();
    for p in points {
        let k = voxel_key(p, size);
        let i = *index.entry(k).or_insert_with(|| {
            sums.push((Vector3::zeros(), 0));
            sums.len() - 1
        });
        sums[i].0 += p;
        sums[i].1 += 1;
    }
    sums.into_iter().map(|(s, n)| s / f64::from(n)).collect()
}
