//! Scene texture: surface materials and their procedural albedo.
//!
//! Each primitive carries a [`Surface`] for its sides, top and bottom faces. The albedo at a hit
//! is a deterministic function of the point, the primitive index and the scene seed: value noise
//! (a few octaves between 1 m and 2 cm), sparse blobs (stains, scuffs), and painted structure
//! (parking-bay lines and aisle dashes on the garage floor, hazard stripes on pillars and wheel
//! stops, ceiling lights, floor tiles and ceiling tile grids, door frames, handles, notice
//! boards, tyres and number plates). Every surface has a nominal albedo `a₀`; the albedo returned
//! is `a = a₀ + c · (a_full − a₀)`, clamped to `[0.02, 0.98]`, with `c = texture_contrast` (1:
//! richly textured, 0.1: low-texture painted walls, 0: uniform). Noise is evaluated in the face's
//! plane (the two world axes most nearly orthogonal to the normal).

use super::geometry::{Face, Primitive, Shape};
use super::Scene;
use nalgebra::Vector3;

/// Surface materials: each names a procedural texture (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Surface {
    /// Rough concrete with nominal albedo `base`.
    Concrete {
        /// Nominal albedo.
        base: f64,
    },
    /// Garage wall: concrete with a dark painted dado and a white stripe.
    GarageWall,
    /// Garage floor: concrete with stains and painted bay lines and aisle dashes.
    GarageFloor,
    /// Garage ceiling: concrete with light strips over the aisles.
    GarageCeiling,
    /// Pillar: concrete with yellow-black hazard stripes at the bottom and a white band.
    Pillar,
    /// Car body paint with tyres, bumpers and number plates.
    CarPaint {
        /// Nominal albedo (the paint colour's brightness).
        base: f64,
    },
    /// Car windows.
    Glass,
    /// Wheel stop: yellow-black stripes.
    WheelStop,
    /// Painted wall with scuffs and stains.
    Paint {
        /// Nominal albedo.
        base: f64,
    },
    /// Floor tiles (0.4 m) with grout lines.
    TileFloor,
    /// Suspended ceiling tiles (0.6 m grid) with light panels.
    CeilingTiles,
    /// Wooden door leaf with grain and a handle.
    Wood {
        /// Nominal albedo.
        base: f64,
    },
    /// Dark door frame.
    DoorFrame,
    /// Furniture (painted or laminated).
    Furniture {
        /// Nominal albedo.
        base: f64,
    },
    /// Cork notice board with pinned sheets of text.
    NoticeBoard,
}

impl Surface {
    /// The surface's nominal albedo `a₀` (what a texture contrast of 0 shows).
    pub fn nominal_albedo(&self) -> f64 {
        match *self {
            Surface::Concrete { base }
            | Surface::CarPaint { base }
            | Surface::Paint { base }
            | Surface::Wood { base }
            | Surface::Furniture { base } => base,
            Surface::GarageWall => 0.55,
            Surface::GarageFloor => 0.36,
            Surface::GarageCeiling => 0.55,
            Surface::Pillar => 0.55,
            Surface::Glass => 0.12,
            Surface::WheelStop => 0.45,
            Surface::TileFloor => 0.45,
            Surface::CeilingTiles => 0.8,
            Surface::DoorFrame => 0.18,
            Surface::NoticeBoard => 0.45,
        }
    }
}

impl Scene {
    /// Albedo of primitive `i`'s `face` at world point `p` with normal `n`.
    pub(super) fn albedo(&self, i: usize, face: Face, p: &Vector3<f64>, n: &Vector3<f64>) -> f64 {
        let prim = &self.primitives[i];
        let surface = prim.surface(face);
        let seed = mix64(self.texture_seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        // In-plane coordinates: the two world axes most nearly orthogonal to the normal.
        let (u, v) = if n.z.abs() >= n.x.abs().max(n.y.abs()) {
            (p.x, p.y)
        } else if n.x.abs() >= n.y.abs() {
            (p.y, p.z)
        } else {
            (p.x, p.z)
        };
        let a0 = surface.nominal_albedo();
        let full = self.full_albedo(prim, surface, face, p, u, v, seed);
        (a0 + self.texture_contrast * (full - a0)).clamp(0.02, 0.98)
    }

    /// The full-contrast texture of a surface.
    #[allow(clippy::too_many_arguments)]
    fn full_albedo(
        &self,
        prim: &Primitive,
        surface: Surface,
        face: Face,
        p: &Vector3<f64>,
        u: f64,
        v: f64,
        seed: u64,
    ) -> f64 {
        let concrete = |base: f64| {
            base + 0.10 * fbm(u, v, 0.8, 2, seed)
                + 0.08 * fbm(u, v, 7.0, 2, seed ^ 1)
                + 0.05 * noise2(u * 40.0, v * 40.0, seed ^ 2)
                - 0.12 * spot(u, v, 0.7, 0.2, seed ^ 3)
        };
        match surface {
            Surface::Concrete { base } => concrete(base),
            Surface::GarageWall => {
                let mut a = concrete(0.6);
                if p.z < 1.0 {
                    a -= 0.3;
                } else if p.z < 1.1 {
                    a = 0.85 + 0.03 * noise2(u * 30.0, v * 30.0, seed);
                }
                a
            }
            Surface::GarageFloor => {
                let mut a = concrete(0.36) - 0.15 * spot(u, v, 1.3, 0.15, seed ^ 4);
                if self.floor_marks.find(p.x, p.y).is_some() {
                    a = 0.8 + 0.05 * noise2(u * 25.0, v * 25.0, seed ^ 5) - 0.1 * spot(u, v, 0.15, 0.2, seed ^ 6);
                }
                a
            }
            Surface::GarageCeiling => match self.ceiling_lights.find(p.x, p.y) {
                Some(_) => 0.97,
                None => concrete(0.55),
            },
            Surface::Pillar => {
                let mut a = concrete(0.55);
                if p.z < 1.0 {
                    let stripe = (((u + v) / 0.15).floor() as i64).rem_euclid(2);
                    a = if stripe == 0 { 0.75 } else { 0.08 } + 0.03 * noise2(u * 30.0, v * 30.0, seed);
                } else if (1.5..1.8).contains(&p.z) {
                    a = 0.85;
                    // A dark bay number on the band.
                    let l = prim.to_local(p);
                    let w = (l.x + l.y).abs();
                    if w < 0.12 && (1.55..1.75).contains(&p.z) && noise2(u * 25.0, v * 25.0, seed ^ 9) > -0.1 {
                        a = 0.1;
                    }
                }
                a
            }
            Surface::CarPaint { base } => {
                let mut a = base + 0.03 * fbm(u, v, 2.0, 2, seed) + 0.02 * noise2(u * 20.0, v * 20.0, seed ^ 1);
                if let Shape::Cuboid { half_extents: h, .. } = prim.shape {
                    let l = prim.to_local(p);
                    let along = l.y.abs() / h.y;
                    if face == Face::Side && p.z < 0.62 && (0.55..0.85).contains(&along) && l.x.abs() > h.x - 0.05 {
                        a = 0.05; // tyre
                    } else if face == Face::Side && l.y.abs() > h.y - 0.02 {
                        if (0.45..0.58).contains(&p.z) && l.x.abs() < 0.26 {
                            a = 0.9; // number plate
                        } else if p.z < 0.45 {
                            a = 0.12; // bumper
                        } else if (0.65..0.8).contains(&p.z) && l.x.abs() > h.x - 0.3 {
                            a = 0.85; // lamps
                        }
                    }
                }
                a
            }
            Surface::Glass => 0.12 + 0.05 * fbm(u, v, 1.5, 2, seed),
            Surface::WheelStop => {
                let stripe = (((u + v) / 0.3).floor() as i64).rem_euclid(2);
                (if stripe == 0 { 0.75 } else { 0.1 }) + 0.04 * noise2(u * 30.0, v * 30.0, seed)
            }
            Surface::Paint { base } => {
                if p.z < 0.1 {
                    // Skirting board.
                    return 0.25 + 0.03 * noise2(u * 30.0, v * 30.0, seed);
                }
                base + 0.06 * fbm(u, v, 0.5, 2, seed)
                    + 0.04 * fbm(u, v, 6.0, 2, seed ^ 1)
                    + 0.03 * noise2(u * 30.0, v * 30.0, seed ^ 2)
                    - 0.25 * spot(u, v, 1.5, 0.08, seed ^ 3)
                    - 0.2 * spot(u, v, 0.3, 0.06, seed ^ 4)
            }
            Surface::TileFloor => {
                let tile = 0.4;
                let (tu, tv) = ((u / tile).floor(), (v / tile).floor());
                let (fu, fv) = (u / tile - tu, v / tile - tv);
                let grout = 0.015 / tile;
                if fu < grout || fv < grout {
                    0.22
                } else {
                    let h = unit(hash2(tu as i64, tv as i64, seed));
                    0.37 + 0.16 * h + 0.05 * noise2(u * 50.0, v * 50.0, seed ^ 1)
                        - 0.15 * spot(u, v, 0.6, 0.06, seed ^ 2)
                }
            }
            Surface::CeilingTiles => {
                if self.ceiling_lights.find(p.x, p.y).is_some() {
                    return 0.98;
                }
                let tile = 0.6;
                let (fu, fv) = ((u / tile).rem_euclid(1.0), (v / tile).rem_euclid(1.0));
                let bar = 0.025 / tile;
                if fu < bar || fv < bar {
                    0.5
                } else {
                    0.8 + 0.04 * noise2(u * 60.0, v * 60.0, seed) - 0.1 * spot(u, v, 0.6, 0.05, seed ^ 1)
                }
            }
            Surface::Wood { base } => {
                let mut a = base + 0.08 * noise2(u * 25.0, v * 1.5, seed) + 0.04 * noise2(u * 80.0, v * 4.0, seed ^ 1);
                if let Shape::Cuboid { half_extents: h, .. } = prim.shape {
                    let l = prim.to_local(p);
                    if face == Face::Side && l.x > h.x - 0.16 && l.x < h.x - 0.04 && (l.z + h.z - 1.0).abs() < 0.06 {
                        a = 0.75; // handle
                    }
                }
                a
            }
            Surface::DoorFrame => 0.18 + 0.03 * noise2(u * 30.0, v * 30.0, seed),
            Surface::Furniture { base } => {
                base + 0.05 * fbm(u, v, 3.0, 2, seed) + 0.03 * noise2(u * 40.0, v * 40.0, seed ^ 1)
            }
            Surface::NoticeBoard => {
                let cell = 0.25;
                let (cu, cv) = ((u / cell).floor(), (v / cell).floor());
                let (fu, fv) = (u / cell - cu, v / cell - cv);
                let h = hash2(cu as i64, cv as i64, seed);
                if unit(h) < 0.6 && (0.1..0.9).contains(&fu) && (0.08..0.92).contains(&fv) {
                    // A sheet with lines of "text".
                    let line = ((fv * cell / 0.02).floor() as i64).rem_euclid(2) == 0;
                    let word = noise2(u * 40.0, v * 5.0, h) > -0.2;
                    if line && word && (0.15..0.85).contains(&fu) {
                        0.2
                    } else {
                        0.9
                    }
                } else {
                    0.45 + 0.08 * noise2(u * 60.0, v * 60.0, seed ^ 1)
                }
            }
        }
    }
}

/// SplitMix64 finalizer.
#[inline]
pub(super) fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[inline]
fn hash2(ix: i64, iy: i64, seed: u64) -> u64 {
    mix64(seed ^ (ix as u64).wrapping_mul(0xA24B_AED4_963E_E407) ^ (iy as u64).wrapping_mul(0x9FB2_1C65_1E98_DF25))
}

/// A hash as a number in `[0, 1)`.
#[inline]
fn unit(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// 2-D value noise with unit lattice spacing, in `[-1, 1]`.
#[inline]
fn noise2(u: f64, v: f64, seed: u64) -> f64 {
    let (fu, fv) = (u.floor(), v.floor());
    let (iu, iv) = (fu as i64, fv as i64);
    let (su, sv) = (u - fu, v - fv);
    let (su, sv) = (su * su * (3.0 - 2.0 * su), sv * sv * (3.0 - 2.0 * sv));
    let a = unit(hash2(iu, iv, seed));
    let b = unit(hash2(iu + 1, iv, seed));
    let c = unit(hash2(iu, iv + 1, seed));
    let d = unit(hash2(iu + 1, iv + 1, seed));
    let x0 = a + (b - a) * su;
    let x1 = c + (d - c) * su;
    2.0 * (x0 + (x1 - x0) * sv) - 1.0
}

/// Fractal sum of `octaves` value-noise octaves from `freq` cycles per metre, in about `[-1, 1]`.
fn fbm(u: f64, v: f64, freq: f64, octaves: u32, seed: u64) -> f64 {
    let (mut sum, mut norm, mut amp, mut f) = (0.0, 0.0, 1.0, freq);
    for o in 0..octaves {
        sum += amp * noise2(u * f, v * f, seed.wrapping_add(o as u64 * 0x51_7CC1));
        norm += amp;
        amp *= 0.5;
        f *= 2.03;
    }
    sum / norm
}

/// Sparse soft blobs: in each `cell × cell` square, with probability `density`, a blob of radius
/// 0.15–0.4 cells with a noisy outline and a random strength in `[0.4, 1]`; 0 outside blobs.
fn spot(u: f64, v: f64, cell: f64, density: f64, seed: u64) -> f64 {
    let (cu, cv) = ((u / cell).floor(), (v / cell).floor());
    let h = hash2(cu as i64, cv as i64, seed);
    if unit(h) >= density {
        return 0.0;
    }
    let r = 0.15 + 0.25 * unit(mix64(h ^ 1));
    let cx = r + (1.0 - 2.0 * r) * unit(mix64(h ^ 2));
    let cy = r + (1.0 - 2.0 * r) * unit(mix64(h ^ 3));
    let (lu, lv) = (u / cell - cu, v / cell - cv);
    let d = (lu - cx).hypot(lv - cy) * (1.0 + 0.35 * noise2(lu * 5.0, lv * 5.0, h));
    let strength = 0.4 + 0.6 * unit(mix64(h ^ 4));
    strength * ((r - d) / (0.5 * r)).clamp(0.0, 1.0)
}
