//! Scenes as geometry: an underground parking garage and an office corridor built from boxes and
//! vertical cylinders, with exact ray casting and a procedural surface texture.
//!
//! One concept per file: [`geometry`](Primitive) (primitives and their ray intersections),
//! `grid` (the acceleration grid), [`texture`](Surface) (surface materials and their albedo),
//! `layout` (what a scene builder produces), the two scenes' settings and layouts
//! ([`GarageConfig`] in `garage`, [`CorridorConfig`] in `corridor`), and here the [`Scene`] that
//! casts rays through them.
//!
//! # Frames and units
//!
//! The world frame is z-up with the floor at `z = 0` (as [`super`]); lengths are metres. The
//! garage occupies `[0, length_m] × [0, width_m] × [0, height_m]`; the corridor scene occupies
//! `[0, 2·lobby_length_m + length_m] × [−Y, Y] × [0, height_m]` with its centre line on `y = 0`
//! (`Y = width_m/2 + wall_thickness_m + room_depth_m`).
//!
//! # Free space
//!
//! [`Scene::clearance`] is the horizontal distance from a floor point to the nearest obstacle:
//! a primitive reaching below [`BODY_HEIGHT_M`] (so ceiling beams and door lintels do not
//! count), or the room's walls. [`Scene::walk_path`] is a closed loop through free space: the
//! ring road of the garage's aisles (rounded corners), or for the corridor out along the centre
//! line, once round a circle in the far lobby, back, and round the near lobby.

mod corridor;
mod garage;
mod geometry;
mod grid;
mod layout;
mod texture;

pub use corridor::CorridorConfig;
pub use garage::{GarageConfig, PillarShape};
pub use geometry::{Aabb, Face, Primitive, PrimitiveHit, Shape};
pub use texture::Surface;

use crate::{RayCaster, SimulationError, SurfaceHit};
use corridor::build_corridor;
use garage::build_garage;
use grid::{Grid, RectSet};
use layout::Layout;
use nalgebra::{Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use texture::mix64;

/// A primitive blocks walking (see [`Scene::clearance`]) if it reaches below this height (m).
pub const BODY_HEIGHT_M: f64 = 2.0;

/// Smallest accepted ray parameter (m): hits closer than this to the origin are ignored.
const T_MIN: f64 = 1e-9;

/// Side of the acceleration grid's cells (m).
const CELL_M: f64 = 1.0;

// ---------------------------------------------------------------------------------------------
// Configuration
// ---------------------------------------------------------------------------------------------

/// Which scene to build, with its dimensions (serialized with `kind = "garage" | "corridor"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SceneConfig {
    /// An underground parking garage.
    Garage(GarageConfig),
    /// An office corridor with side rooms and a lobby at each end.
    Corridor(CorridorConfig),
}

impl Default for SceneConfig {
    fn default() -> Self {
        SceneConfig::Garage(GarageConfig::default())
    }
}

/// Checks `lo ≤ v ≤ hi` (and finite) for the setting `scene.<field>`.
fn check(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), SimulationError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(SimulationError::config(format!("scene.{field}"), format!("a number in [{lo}, {hi}]"), v))
    }
}

// ---------------------------------------------------------------------------------------------
// Scene
// ---------------------------------------------------------------------------------------------

/// Which kind of scene was built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SceneKind {
    /// [`GarageConfig`].
    Garage,
    /// [`CorridorConfig`].
    Corridor,
}

/// A built scene: primitives, acceleration grid, texture, and a walking loop. See the module
/// documentation for the frames, the intersection method and the texture.
#[derive(Debug, Clone)]
pub struct Scene {
    kind: SceneKind,
    primitives: Vec<Primitive>,
    /// Primitives tested by every ray (rooms).
    global: Vec<u32>,
    /// `(z_min, z_max)` of each primitive, to skip it in a cell the ray crosses above or below it.
    z_ranges: Vec<(f64, f64)>,
    grid: Grid,
    floor_marks: RectSet,
    ceiling_lights: RectSet,
    texture_contrast: f64,
    texture_seed: u64,
    bounds: Aabb,
    path: Vec<Vector2<f64>>,
}

impl Scene {
    /// Builds the scene described by `config`; `seed` fixes the random placement (cars, doors,
    /// furniture) and the texture. Every dimension is validated first
    /// ([`SimulationError::Config`] names the field, e.g. `scene.length_m`).
    pub fn build(config: &SceneConfig, seed: u64) -> Result<Scene, SimulationError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let layout = match config {
            SceneConfig::Garage(c) => build_garage(c, &mut rng)?,
            SceneConfig::Corridor(c) => build_corridor(c, &mut rng)?,
        };
        let texture_seed = mix64(seed ^ 0x5EED_7E87_u64);
        Ok(Scene::from_layout(layout, texture_seed))
    }

    fn from_layout(layout: Layout, texture_seed: u64) -> Scene {
        let Layout { kind, primitives, floor_marks, ceiling_lights, texture_contrast, path } = layout;
        let mut bounds = primitives[0].bounds();
        for p in &primitives {
            let b = p.bounds();
            bounds.min = bounds.min.inf(&b.min);
            bounds.max = bounds.max.sup(&b.max);
        }
        let (min2, max2) = (bounds.min.xy(), bounds.max.xy());
        let mut global = Vec::new();
        let mut rects = Vec::new();
        for (i, p) in primitives.iter().enumerate() {
            if matches!(p.shape, Shape::Room { .. }) {
                global.push(i as u32);
            } else {
                let b = p.bounds();
                rects.push((i as u32, [b.min.x, b.min.y, b.max.x, b.max.y]));
            }
        }
        let grid = Grid::new(min2, max2, CELL_M, &rects);
        let z_ranges = primitives.iter().map(|p| (p.bounds().min.z - 1e-9, p.bounds().max.z + 1e-9)).collect();
        Scene {
            kind,
            primitives,
            global,
            z_ranges,
            grid,
            floor_marks: RectSet::new(floor_marks, min2, max2),
            ceiling_lights: RectSet::new(ceiling_lights, min2, max2),
            texture_contrast,
            texture_seed,
            bounds,
            path,
        }
    }

    /// Which scene this is.
    pub fn kind(&self) -> SceneKind {
        self.kind
    }

    /// Axis-aligned bounds of all primitives (the room: floor to ceiling).
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Number of primitives.
    pub fn primitives_len(&self) -> usize {
        self.primitives.len()
    }

    /// The primitives (index = [`SurfaceHit::primitive`]).
    pub fn primitives(&self) -> &[Primitive] {
        &self.primitives
    }

    /// The texture contrast in `[0, 1]`.
    pub fn texture_contrast(&self) -> f64 {
        self.texture_contrast
    }

    /// A closed loop of floor waypoints `(x, y)` through free space (the last connects back to
    /// the first; consecutive waypoints are at most about 2 m apart).
    pub fn walk_path(&self) -> Vec<Vector2<f64>> {
        self.path.clone()
    }

    /// Unsigned distance from `p` to the nearest primitive surface (m; brute force).
    pub fn distance_to_surface(&self, p: &Vector3<f64>) -> f64 {
        self.primitives.iter().map(|q| q.distance_to_surface(p)).fold(f64::INFINITY, f64::min)
    }

    /// Horizontal distance from the floor point `p` to the nearest obstacle (a primitive reaching
    /// below [`BODY_HEIGHT_M`], or a wall of the room); 0 inside an obstacle or outside the room.
    pub fn clearance(&self, p: &Vector2<f64>) -> f64 {
        let mut best = f64::INFINITY;
        for q in &self.primitives {
            if let Some(d) = q.horizontal_clearance(p) {
                best = best.min(d);
            }
        }
        best
    }

    /// Whether a person can stand at floor point `p` with at least `clearance` metres to every
    /// obstacle ([`Scene::clearance`]).
    pub fn is_free(&self, p: &Vector2<f64>, clearance: f64) -> bool {
        self.clearance(p) >= clearance
    }

    /// The same as [`RayCaster::cast`] without the acceleration grid (every primitive is tested):
    /// the reference implementation for tests.
    pub fn cast_brute_force(
        &self,
        origin: &Vector3<f64>,
        direction: &Vector3<f64>,
        max_range: f64,
    ) -> Option<SurfaceHit> {
        let mut best: Option<(usize, PrimitiveHit)> = None;
        let mut best_t = max_range;
        for (i, p) in self.primitives.iter().enumerate() {
            if let Some(h) = p.intersect(origin, direction, best_t) {
                best_t = h.distance;
                best = Some((i, h));
            }
        }
        best.map(|(i, h)| self.surface_hit(origin, direction, i, &h))
    }

    fn surface_hit(&self, origin: &Vector3<f64>, direction: &Vector3<f64>, i: usize, h: &PrimitiveHit) -> SurfaceHit {
        let point = origin + direction * h.distance;
        SurfaceHit {
            distance: h.distance,
            point,
            normal: h.normal,
            albedo: self.albedo(i, h.face, &point, &h.normal),
            primitive: i,
        }
    }

    /// Nearest hit through the grid.
    fn cast_grid(&self, o: &Vector3<f64>, d: &Vector3<f64>, max_range: f64) -> Option<(usize, PrimitiveHit)> {
        let mut best: Option<(usize, PrimitiveHit)> = None;
        let mut best_t = max_range;
        for &i in &self.global {
            if let Some(h) = self.primitives[i as usize].intersect(o, d, best_t) {
                best_t = h.distance;
                best = Some((i as usize, h));
            }
        }
        let g = &self.grid;
        // Clip the ray to the grid's rectangle.
        let (gx1, gy1) = (g.x0 + g.nx as f64 * g.cell, g.y0 + g.ny as f64 * g.cell);
        let (mut t0, mut t1) = (0.0f64, best_t);
        for (oa, da, lo, hi) in [(o.x, d.x, g.x0, gx1), (o.y, d.y, g.y0, gy1)] {
            if da == 0.0 {
                if oa < lo || oa > hi {
                    return best;
                }
            } else {
                let (mut a, mut b) = ((lo - oa) / da, (hi - oa) / da);
                if a > b {
                    std::mem::swap(&mut a, &mut b);
                }
                t0 = t0.max(a);
                t1 = t1.min(b);
            }
        }
        if t0 > t1 {
            return best;
        }
        let (mut ix, mut iy) = g.cell_of(o.x + t0 * d.x, o.y + t0 * d.y);
        let (step_x, mut t_next_x, dt_x) = dda_axis(o.x, d.x, g.x0, g.cell, ix);
        let (step_y, mut t_next_y, dt_y) = dda_axis(o.y, d.y, g.y0, g.cell, iy);
        let mut t_enter = t0;
        loop {
            // The ray's height range inside this cell (up to the best hit so far).
            let t_exit = t_next_x.min(t_next_y);
            let (za, zb) = (o.z + t_enter * d.z, o.z + t_exit.min(best_t) * d.z);
            let (z_lo, z_hi) = if za < zb { (za, zb) } else { (zb, za) };
            for &i in g.cell_items(ix, iy) {
                let (p_lo, p_hi) = self.z_ranges[i as usize];
                if z_hi < p_lo || z_lo > p_hi {
                    continue;
                }
                if let Some(h) = self.primitives[i as usize].intersect(o, d, best_t) {
                    best_t = h.distance;
                    best = Some((i as usize, h));
                }
            }
            t_enter = t_exit;
            if best_t <= t_exit || t_exit > t1 {
                break;
            }
            if t_next_x < t_next_y {
                let n = ix as isize + step_x;
                if n < 0 || n >= g.nx as isize {
                    break;
                }
                ix = n as usize;
                t_next_x += dt_x;
            } else {
                let n = iy as isize + step_y;
                if n < 0 || n >= g.ny as isize {
                    break;
                }
                iy = n as usize;
                t_next_y += dt_y;
            }
        }
        best
    }
}

impl RayCaster for Scene {
    fn cast(&self, origin: &Vector3<f64>, direction: &Vector3<f64>, max_range: f64) -> Option<SurfaceHit> {
        self.cast_grid(origin, direction, max_range).map(|(i, h)| self.surface_hit(origin, direction, i, &h))
    }
}

/// One axis of the 2-D DDA: `(step, t of the next cell boundary, t between boundaries)`.
#[inline]
fn dda_axis(o: f64, d: f64, g0: f64, cell: f64, i: usize) -> (isize, f64, f64) {
    if d > 0.0 {
        (1, (g0 + (i + 1) as f64 * cell - o) / d, cell / d)
    } else if d < 0.0 {
        (-1, (g0 + i as f64 * cell - o) / d, -cell / d)
    } else {
        (0, f64::INFINITY, f64::INFINITY)
    }
}
