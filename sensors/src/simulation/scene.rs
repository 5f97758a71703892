//! Scenes as geometry: an underground parking garage and an office corridor built from boxes and
//! vertical cylinders, with exact ray casting and a procedural surface texture.
//!
//! # Frames and units
//!
//! The world frame is z-up with the floor at `z = 0` (as [`super`]); lengths are metres. The
//! garage occupies `[0, length_m] × [0, width_m] × [0, height_m]`; the corridor scene occupies
//! `[0, 2·lobby_length_m + length_m] × [−Y, Y] × [0, height_m]` with its centre line on `y = 0`
//! (`Y = width_m/2 + wall_thickness_m + room_depth_m`).
//!
//! # Geometry
//!
//! A scene is a list of [`Primitive`]s, each a [`Shape`]:
//!
//! * [`Shape::Cuboid`]: a solid box `|R_z(−yaw)(p − c)| ≤ h` (componentwise), yawed about z;
//! * [`Shape::Cylinder`]: a solid vertical cylinder `|p_xy − c| ≤ r`, `z_min ≤ z ≤ z_max`;
//! * [`Shape::Room`]: an axis-aligned box seen from inside (the floor, walls and ceiling).
//!
//! The surface of a primitive is its boundary, so a ray meets a box at its entry parameter
//! `t_near` (slab method: `t_near = max_i min(t_i⁻, t_i⁺)`, `t_far = min_i max(t_i⁻, t_i⁺)`,
//! `t_i^± = (±h_i − o_i)/d_i` in the box frame) if `t_near > 0`, else at its exit `t_far` (the
//! room, or an origin inside a solid). A cylinder's side solves
//! `|o_xy + t d_xy − c|² = r²` (a quadratic in `t`) with `z_min ≤ z(t) ≤ z_max`; its caps are
//! the planes `z = z_min, z_max` inside the disk. Normals are flipped to face the ray origin
//! (`n · d < 0`). Hits are accepted for `T_MIN = 1e-9 m < t ≤ max_range`.
//!
//! Rays are traced through a uniform 2-D grid over the scene's `(x, y)` extent (1 m cells,
//! Amanatides–Woo traversal): each cell lists the primitives whose `(x, y)` bounding box touches
//! it; the traversal stops once the nearest hit lies before the current cell's exit. The room is
//! tested first, so every ray from inside a scene ends on a surface. [`Scene::cast_brute_force`]
//! tests every primitive (the reference for tests).
//!
//! # Texture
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
//!
//! # Free space
//!
//! [`Scene::clearance`] is the horizontal distance from a floor point to the nearest obstacle:
//! a primitive reaching below [`BODY_HEIGHT_M`] (so ceiling beams and door lintels do not
//! count), or the room's walls. [`Scene::walk_path`] is a closed loop through free space: the
//! ring road of the garage's aisles (rounded corners), or for the corridor out along the centre
//! line, once round a circle in the far lobby, back, and round the near lobby.

use super::{RayCaster, SimulationError, SurfaceHit};
use nalgebra::{Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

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

/// Cross-section of the garage's pillars.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PillarShape {
    /// Square pillars (`pillar_size_m` is the side).
    #[default]
    Square,
    /// Round pillars (`pillar_size_m` is the diameter).
    Round,
}

/// An underground parking garage: a room with four rows of perpendicular parking bays (one along
/// each long wall and a back-to-back double row in the middle), two aisles between them joined
/// by a cross aisle at each end, pillars between groups of bays, ceiling beams over the pillar
/// lines, seeded random cars in the bays (some bays empty) and wheel stops.
///
/// The aisle width is `(width_m − 4·bay_depth_m)/2` and must be at least 4 m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GarageConfig {
    /// Extent along x (m).
    pub length_m: f64,
    /// Extent along y (m).
    pub width_m: f64,
    /// Floor-to-ceiling height (m).
    pub height_m: f64,
    /// Width of a parking bay (m, along x).
    pub bay_width_m: f64,
    /// Depth of a parking bay (m, along y).
    pub bay_depth_m: f64,
    /// Bays between two pillars.
    pub bays_per_span: usize,
    /// Pillar side (square) or diameter (round), m.
    pub pillar_size_m: f64,
    /// Pillar cross-section.
    pub pillar_shape: PillarShape,
    /// Probability that a bay holds a car, in `[0, 1]`.
    pub occupancy: f64,
    /// Depth of the ceiling beams below the ceiling (m; 0 = no beams).
    pub beam_depth_m: f64,
    /// Width of the ceiling beams (m).
    pub beam_width_m: f64,
    /// Put a wheel stop at the back of every bay.
    pub wheel_stops: bool,
    /// Texture contrast in `[0, 1]` (1 = richly textured, 0.1 = low texture).
    pub texture_contrast: f64,
}

impl Default for GarageConfig {
    fn default() -> Self {
        Self {
            length_m: 48.0,
            width_m: 32.0,
            height_m: 2.8,
            bay_width_m: 2.5,
            bay_depth_m: 5.0,
            bays_per_span: 3,
            pillar_size_m: 0.6,
            pillar_shape: PillarShape::Square,
            occupancy: 0.7,
            beam_depth_m: 0.45,
            beam_width_m: 0.4,
            wheel_stops: true,
            texture_contrast: 1.0,
        }
    }
}

/// An office corridor along x between two lobbies, with a row of rooms on each side. Every room
/// has a door (recessed when closed, swung into the room when open) with a darker frame; rooms
/// may hold a desk, a chair and a cabinet; notice boards hang between some doors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CorridorConfig {
    /// Length of the corridor between the lobbies (m, along x).
    pub length_m: f64,
    /// Clear width of the corridor (m).
    pub width_m: f64,
    /// Floor-to-ceiling height (m).
    pub height_m: f64,
    /// Width of a side room along the corridor (m; rounded so rooms tile the corridor).
    pub room_width_m: f64,
    /// Depth of a side room (m).
    pub room_depth_m: f64,
    /// Door opening width (m).
    pub door_width_m: f64,
    /// Door opening height (m).
    pub door_height_m: f64,
    /// Probability that a door is open, in `[0, 1]`.
    pub open_door_fraction: f64,
    /// Length of each end lobby (m, along x; it spans the whole scene width).
    pub lobby_length_m: f64,
    /// Thickness of the walls (m).
    pub wall_thickness_m: f64,
    /// Put furniture (desk, chair, cabinet) in the rooms and benches / plants in the lobbies.
    pub furniture: bool,
    /// Texture contrast in `[0, 1]` (1 = richly textured, 0.1 = low-texture painted walls).
    pub texture_contrast: f64,
}

impl Default for CorridorConfig {
    fn default() -> Self {
        Self {
            length_m: 32.0,
            width_m: 2.2,
            height_m: 2.7,
            room_width_m: 4.0,
            room_depth_m: 4.0,
            door_width_m: 0.9,
            door_height_m: 2.1,
            open_door_fraction: 0.5,
            lobby_length_m: 6.0,
            wall_thickness_m: 0.12,
            furniture: true,
            texture_contrast: 1.0,
        }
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
// Primitives
// ---------------------------------------------------------------------------------------------

/// The geometry of a [`Primitive`] (world frame, metres, radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A solid box with centre `center` and half extents `half_extents` along its own axes,
    /// which are the world axes turned by `yaw` about z.
    Cuboid {
        /// Centre (m).
        center: Vector3<f64>,
        /// Half extents along the box's axes (m, all > 0).
        half_extents: Vector3<f64>,
        /// Rotation about z (rad).
        yaw: f64,
    },
    /// A solid vertical cylinder.
    Cylinder {
        /// Axis position `(x, y)` (m).
        center: Vector2<f64>,
        /// Radius (m).
        radius: f64,
        /// Bottom (m).
        z_min: f64,
        /// Top (m).
        z_max: f64,
    },
    /// An axis-aligned room seen from inside: its six faces are the surface and its interior is
    /// free space.
    Room {
        /// Lower corner (m).
        min: Vector3<f64>,
        /// Upper corner (m).
        max: Vector3<f64>,
    },
}

/// Which face of a primitive a ray met (selects its [`Surface`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Face {
    /// A vertical face (box side, cylinder side, room wall).
    Side,
    /// The top face (box top, cylinder cap, room ceiling).
    Top,
    /// The bottom face (box bottom, cylinder base, room floor).
    Bottom,
}

/// The nearest intersection of a ray with one [`Primitive`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrimitiveHit {
    /// Ray parameter (m along the unit direction).
    pub distance: f64,
    /// Unit normal facing the ray origin (world frame).
    pub normal: Vector3<f64>,
    /// The face that was hit.
    pub face: Face,
}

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

/// One piece of scene geometry with its surface materials.
#[derive(Debug, Clone, PartialEq)]
pub struct Primitive {
    shape: Shape,
    cos_yaw: f64,
    sin_yaw: f64,
    side: Surface,
    top: Surface,
    bottom: Surface,
}

impl Primitive {
    /// A primitive with the same surface on every face.
    pub fn new(shape: Shape, surface: Surface) -> Self {
        let yaw = if let Shape::Cuboid { yaw, .. } = shape { yaw } else { 0.0 };
        Self { shape, cos_yaw: yaw.cos(), sin_yaw: yaw.sin(), side: surface, top: surface, bottom: surface }
    }

    /// A solid yawed box.
    pub fn cuboid(center: Vector3<f64>, half_extents: Vector3<f64>, yaw: f64, surface: Surface) -> Self {
        Self::new(Shape::Cuboid { center, half_extents, yaw }, surface)
    }

    /// A solid axis-aligned box between two corners.
    pub fn aabb(min: Vector3<f64>, max: Vector3<f64>, surface: Surface) -> Self {
        Self::cuboid((min + max) * 0.5, (max - min) * 0.5, 0.0, surface)
    }

    /// A solid vertical cylinder.
    pub fn cylinder(center: Vector2<f64>, radius: f64, z_min: f64, z_max: f64, surface: Surface) -> Self {
        Self::new(Shape::Cylinder { center, radius, z_min, z_max }, surface)
    }

    /// A room seen from inside.
    pub fn room(min: Vector3<f64>, max: Vector3<f64>, surface: Surface) -> Self {
        Self::new(Shape::Room { min, max }, surface)
    }

    /// The same primitive with another surface on its top face.
    pub fn with_top(mut self, surface: Surface) -> Self {
        self.top = surface;
        self
    }

    /// The same primitive with another surface on its bottom face.
    pub fn with_bottom(mut self, surface: Surface) -> Self {
        self.bottom = surface;
        self
    }

    /// The geometry.
    pub fn shape(&self) -> &Shape {
        &self.shape
    }

    /// The surface material of a face.
    pub fn surface(&self, face: Face) -> Surface {
        match face {
            Face::Side => self.side,
            Face::Top => self.top,
            Face::Bottom => self.bottom,
        }
    }

    /// A world point in the primitive's own axes (relative to its centre; for a room, to its
    /// lower corner; for a cylinder, to its axis at `z = 0`).
    pub fn to_local(&self, p: &Vector3<f64>) -> Vector3<f64> {
        match &self.shape {
            Shape::Cuboid { center, .. } => {
                let q = p - center;
                Vector3::new(self.cos_yaw * q.x + self.sin_yaw * q.y, -self.sin_yaw * q.x + self.cos_yaw * q.y, q.z)
            }
            Shape::Cylinder { center, .. } => Vector3::new(p.x - center.x, p.y - center.y, p.z),
            Shape::Room { min, .. } => p - min,
        }
    }

    /// World-frame axis-aligned bounds.
    pub fn bounds(&self) -> Aabb {
        match &self.shape {
            Shape::Cuboid { center, half_extents: h, .. } => {
                let (c, s) = (self.cos_yaw.abs(), self.sin_yaw.abs());
                let e = Vector3::new(c * h.x + s * h.y, s * h.x + c * h.y, h.z);
                Aabb { min: center - e, max: center + e }
            }
            Shape::Cylinder { center, radius, z_min, z_max } => Aabb {
                min: Vector3::new(center.x - radius, center.y - radius, *z_min),
                max: Vector3::new(center.x + radius, center.y + radius, *z_max),
            },
            Shape::Room { min, max } => Aabb { min: *min, max: *max },
        }
    }

    /// The nearest intersection of `origin + t·direction` (`direction` a unit vector) with the
    /// primitive's surface for `T_MIN < t ≤ max_distance`.
    pub fn intersect(
        &self,
        origin: &Vector3<f64>,
        direction: &Vector3<f64>,
        max_distance: f64,
    ) -> Option<PrimitiveHit> {
        match &self.shape {
            Shape::Cuboid { center, half_extents: h, .. } => {
                let q = origin - center;
                let (c, s) = (self.cos_yaw, self.sin_yaw);
                let o = [c * q.x + s * q.y, -s * q.x + c * q.y, q.z];
                let d = [c * direction.x + s * direction.y, -s * direction.x + c * direction.y, direction.z];
                let (t, axis, face) = slab(&o, &d, &[-h.x, -h.y, -h.z], &[h.x, h.y, h.z], max_distance)?;
                let mut n = [0.0; 3];
                n[axis] = -d[axis].signum();
                let normal = Vector3::new(c * n[0] - s * n[1], s * n[0] + c * n[1], n[2]);
                Some(PrimitiveHit { distance: t, normal, face })
            }
            Shape::Room { min, max } => {
                let o = [origin.x, origin.y, origin.z];
                let d = [direction.x, direction.y, direction.z];
                let (t, axis, face) = slab(&o, &d, &[min.x, min.y, min.z], &[max.x, max.y, max.z], max_distance)?;
                let mut normal = Vector3::zeros();
                normal[axis] = -d[axis].signum();
                Some(PrimitiveHit { distance: t, normal, face })
            }
            Shape::Cylinder { center, radius, z_min, z_max } => {
                cylinder_hit(origin, direction, center, *radius, *z_min, *z_max, max_distance)
            }
        }
    }

    /// Unsigned distance from `p` to the primitive's surface (m).
    pub fn distance_to_surface(&self, p: &Vector3<f64>) -> f64 {
        match &self.shape {
            Shape::Cuboid { half_extents: h, .. } => {
                let l = self.to_local(p);
                box_surface_distance(&l, h)
            }
            Shape::Room { min, max } => {
                let h = (max - min) * 0.5;
                box_surface_distance(&(p - (min + max) * 0.5), &h)
            }
            Shape::Cylinder { center, radius, z_min, z_max } => {
                let dr = (p.x - center.x).hypot(p.y - center.y) - radius;
                let dz = (p.z - 0.5 * (z_min + z_max)).abs() - 0.5 * (z_max - z_min);
                if dr > 0.0 || dz > 0.0 {
                    dr.max(0.0).hypot(dz.max(0.0))
                } else {
                    -dr.max(dz)
                }
            }
        }
    }

    /// Whether the primitive blocks walking at floor point `p` within `BODY_HEIGHT_M`, as the
    /// horizontal distance from `p` to its footprint (0 inside it); `None` if it stays above
    /// [`BODY_HEIGHT_M`] or below the floor. For a room: the distance to its nearest wall from
    /// inside, 0 outside.
    fn horizontal_clearance(&self, p: &Vector2<f64>) -> Option<f64> {
        match &self.shape {
            Shape::Room { min, max } => {
                let d = (p.x - min.x).min(max.x - p.x).min(p.y - min.y).min(max.y - p.y);
                Some(d.max(0.0))
            }
            _ => {
                let b = self.bounds();
                if b.min.z >= BODY_HEIGHT_M || b.max.z <= 0.0 {
                    return None;
                }
                Some(match &self.shape {
                    Shape::Cuboid { half_extents: h, .. } => {
                        let l = self.to_local(&Vector3::new(p.x, p.y, 0.0));
                        (l.x.abs() - h.x).max(0.0).hypot((l.y.abs() - h.y).max(0.0))
                    }
                    Shape::Cylinder { center, radius, .. } => ((p - center).norm() - radius).max(0.0),
                    Shape::Room { .. } => unreachable!("handled above"),
                })
            }
        }
    }
}

/// Slab test of a ray against the box `[lo, hi]`: `(t, axis, face)` of the entry (if in front of
/// the origin) or else the exit, if `T_MIN < t ≤ t_max`.
#[inline]
fn slab(o: &[f64; 3], d: &[f64; 3], lo: &[f64; 3], hi: &[f64; 3], t_max: f64) -> Option<(f64, usize, Face)> {
    let mut t_near = f64::NEG_INFINITY;
    let mut t_far = f64::INFINITY;
    let (mut near_axis, mut far_axis) = (0, 0);
    for i in 0..3 {
        if d[i] == 0.0 {
            if o[i] < lo[i] || o[i] > hi[i] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / d[i];
        let (mut t0, mut t1) = ((lo[i] - o[i]) * inv, (hi[i] - o[i]) * inv);
        if t0 > t1 {
            std::mem::swap(&mut t0, &mut t1);
        }
        if t0 > t_near {
            t_near = t0;
            near_axis = i;
        }
        if t1 < t_far {
            t_far = t1;
            far_axis = i;
        }
    }
    if t_near > t_far {
        return None;
    }
    // Entry through the face on the side the ray comes from; exit through the other one.
    let (t, axis, upper) = if t_near > T_MIN {
        (t_near, near_axis, d[near_axis] < 0.0)
    } else if t_far > T_MIN {
        (t_far, far_axis, d[far_axis] > 0.0)
    } else {
        return None;
    };
    if t > t_max {
        return None;
    }
    let face = match (axis, upper) {
        (2, true) => Face::Top,
        (2, false) => Face::Bottom,
        _ => Face::Side,
    };
    Some((t, axis, face))
}

/// Ray against a solid vertical cylinder's surface (side and caps).
fn cylinder_hit(
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    center: &Vector2<f64>,
    radius: f64,
    z_min: f64,
    z_max: f64,
    t_max: f64,
) -> Option<PrimitiveHit> {
    let (ox, oy) = (o.x - center.x, o.y - center.y);
    let mut best: Option<PrimitiveHit> = None;
    let mut best_t = t_max;
    let a = d.x * d.x + d.y * d.y;
    if a > 1e-18 {
        let b = ox * d.x + oy * d.y;
        let c = ox * ox + oy * oy - radius * radius;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            // Stable roots of a t² + 2 b t + c = 0.
            let q = -(b + b.signum() * disc.sqrt());
            let (r0, r1) = if q == 0.0 { (0.0, 0.0) } else { (q / a, c / q) };
            let (t0, t1) = if r0 < r1 { (r0, r1) } else { (r1, r0) };
            for t in [t0, t1] {
                if t > T_MIN && t <= best_t {
                    let z = o.z + t * d.z;
                    if (z_min..=z_max).contains(&z) {
                        let mut n = Vector3::new(ox + t * d.x, oy + t * d.y, 0.0) / radius;
                        if n.dot(d) > 0.0 {
                            n = -n;
                        }
                        best_t = t;
                        best = Some(PrimitiveHit { distance: t, normal: n, face: Face::Side });
                        break;
                    }
                }
            }
        }
    }
    if d.z != 0.0 {
        for (zc, face) in [(z_min, Face::Bottom), (z_max, Face::Top)] {
            let t = (zc - o.z) / d.z;
            if t > T_MIN && t < best_t {
                let (x, y) = (ox + t * d.x, oy + t * d.y);
                if x * x + y * y <= radius * radius {
                    best_t = t;
                    best = Some(PrimitiveHit { distance: t, normal: Vector3::new(0.0, 0.0, -d.z.signum()), face });
                }
            }
        }
    }
    best
}

/// Unsigned distance from a point `l` (box frame) to the surface of the box `|x| ≤ h`.
fn box_surface_distance(l: &Vector3<f64>, h: &Vector3<f64>) -> f64 {
    let q = l.abs() - h;
    if q.x > 0.0 || q.y > 0.0 || q.z > 0.0 {
        q.sup(&Vector3::zeros()).norm()
    } else {
        -q.max()
    }
}

/// An axis-aligned box (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub min: Vector3<f64>,
    /// Upper corner.
    pub max: Vector3<f64>,
}

impl Aabb {
    /// Whether `p` lies inside or on the box.
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }
}

// ---------------------------------------------------------------------------------------------
// Acceleration grid
// ---------------------------------------------------------------------------------------------

/// A uniform 2-D grid over `(x, y)` whose cells list item indices (compressed rows).
#[derive(Debug, Clone)]
struct Grid {
    x0: f64,
    y0: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    offsets: Vec<u32>,
    items: Vec<u32>,
}

impl Grid {
    /// A grid over `[min, max]` holding each item `(index, [x0, y0, x1, y1])` in every cell its
    /// rectangle touches (clamped to the grid).
    fn new(min: Vector2<f64>, max: Vector2<f64>, cell: f64, rects: &[(u32, [f64; 4])]) -> Self {
        let nx = (((max.x - min.x) / cell).ceil() as usize).max(1);
        let ny = (((max.y - min.y) / cell).ceil() as usize).max(1);
        let mut g = Grid { x0: min.x, y0: min.y, cell, nx, ny, offsets: vec![0; nx * ny + 1], items: Vec::new() };
        let ranges: Vec<(u32, usize, usize, usize, usize)> = rects
            .iter()
            .map(|&(i, r)| {
                let (ax, ay) = g.cell_of(r[0], r[1]);
                let (bx, by) = g.cell_of(r[2], r[3]);
                (i, ax, ay, bx, by)
            })
            .collect();
        let mut counts = vec![0u32; nx * ny];
        for &(_, ax, ay, bx, by) in &ranges {
            for iy in ay..=by {
                for ix in ax..=bx {
                    counts[iy * nx + ix] += 1;
                }
            }
        }
        for (k, count) in counts.iter().enumerate().take(nx * ny) {
            g.offsets[k + 1] = g.offsets[k] + count;
        }
        g.items = vec![0; g.offsets[nx * ny] as usize];
        let mut fill = g.offsets.clone();
        for &(i, ax, ay, bx, by) in &ranges {
            for iy in ay..=by {
                for ix in ax..=bx {
                    let k = iy * nx + ix;
                    g.items[fill[k] as usize] = i;
                    fill[k] += 1;
                }
            }
        }
        g
    }

    /// The (clamped) cell holding `(x, y)`.
    #[inline]
    fn cell_of(&self, x: f64, y: f64) -> (usize, usize) {
        let ix = ((x - self.x0) / self.cell).floor().clamp(0.0, (self.nx - 1) as f64) as usize;
        let iy = ((y - self.y0) / self.cell).floor().clamp(0.0, (self.ny - 1) as f64) as usize;
        (ix, iy)
    }

    #[inline]
    fn cell_items(&self, ix: usize, iy: usize) -> &[u32] {
        let k = iy * self.nx + ix;
        &self.items[self.offsets[k] as usize..self.offsets[k + 1] as usize]
    }
}

/// Painted rectangles on a floor or ceiling (`[x0, y0, x1, y1]`) with a lookup grid.
#[derive(Debug, Clone)]
struct RectSet {
    rects: Vec<[f64; 4]>,
    grid: Grid,
}

impl RectSet {
    fn new(rects: Vec<[f64; 4]>, min: Vector2<f64>, max: Vector2<f64>) -> Self {
        let items: Vec<(u32, [f64; 4])> = rects.iter().enumerate().map(|(i, r)| (i as u32, *r)).collect();
        let grid = Grid::new(min, max, CELL_M, &items);
        Self { rects, grid }
    }

    /// Index of a rectangle containing `(x, y)`.
    fn find(&self, x: f64, y: f64) -> Option<usize> {
        let (ix, iy) = self.grid.cell_of(x, y);
        self.grid.cell_items(ix, iy).iter().map(|&i| i as usize).find(|&i| {
            let r = &self.rects[i];
            x >= r[0] && x <= r[2] && y >= r[1] && y <= r[3]
        })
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

    /// Albedo of primitive `i`'s `face` at world point `p` with normal `n`.
    fn albedo(&self, i: usize, face: Face, p: &Vector3<f64>, n: &Vector3<f64>) -> f64 {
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

// ---------------------------------------------------------------------------------------------
// Procedural noise
// ---------------------------------------------------------------------------------------------

/// SplitMix64 finalizer.
#[inline]
fn mix64(mut z: u64) -> u64 {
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

// ---------------------------------------------------------------------------------------------
// Scene layouts
// ---------------------------------------------------------------------------------------------

/// What a scene builder produces.
struct Layout {
    kind: SceneKind,
    primitives: Vec<Primitive>,
    floor_marks: Vec<[f64; 4]>,
    ceiling_lights: Vec<[f64; 4]>,
    texture_contrast: f64,
    path: Vec<Vector2<f64>>,
}

/// Appends the points of the segment `a → b` (excluding `b`) at most `step` apart.
fn push_segment(path: &mut Vec<Vector2<f64>>, a: Vector2<f64>, b: Vector2<f64>, step: f64) {
    let n = (((b - a).norm() / step).ceil() as usize).max(1);
    for k in 0..n {
        path.push(a + (b - a) * (k as f64 / n as f64));
    }
}

/// Appends `n` points of the arc of `center`, `radius` from angle `a0` to `a1` (excluding `a1`).
fn push_arc(path: &mut Vec<Vector2<f64>>, center: Vector2<f64>, radius: f64, a0: f64, a1: f64, n: usize) {
    for k in 0..n {
        let a = a0 + (a1 - a0) * (k as f64 / n as f64);
        path.push(center + Vector2::new(a.cos(), a.sin()) * radius);
    }
}

fn build_garage(c: &GarageConfig, rng: &mut ChaCha8Rng) -> Result<Layout, SimulationError> {
    check("length_m", c.length_m, 10.0, 1000.0)?;
    check("height_m", c.height_m, 2.2, 10.0)?;
    check("bay_width_m", c.bay_width_m, 2.2, 5.0)?;
    check("bay_depth_m", c.bay_depth_m, 4.0, 8.0)?;
    check("width_m", c.width_m, 4.0 * c.bay_depth_m + 8.0, 1000.0).map_err(|_| {
        SimulationError::config(
            "scene.width_m",
            format!("at least 4 · bay_depth_m + 8 = {} (two aisles ≥ 4 m) and at most 1000", 4.0 * c.bay_depth_m + 8.0),
            c.width_m,
        )
    })?;
    if c.bays_per_span == 0 || c.bays_per_span > 20 {
        return Err(SimulationError::config("scene.bays_per_span", "an integer in [1, 20]", c.bays_per_span));
    }
    check("pillar_size_m", c.pillar_size_m, 0.15, 1.2)?;
    check("occupancy", c.occupancy, 0.0, 1.0)?;
    check("beam_depth_m", c.beam_depth_m, 0.0, c.height_m - BODY_HEIGHT_M - 0.05)?;
    check("beam_width_m", c.beam_width_m, 0.05, 2.0)?;
    check("texture_contrast", c.texture_contrast, 0.0, 1.0)?;

    let (l, w, h) = (c.length_m, c.width_m, c.height_m);
    let (bw, d, ps) = (c.bay_width_m, c.bay_depth_m, c.pillar_size_m);
    let a = (w - 4.0 * d) / 2.0; // aisle width
    let strip = ps + 0.4; // pillar strip between bay groups
    let span = c.bays_per_span as f64 * bw + strip;
    let avail = l - 2.0 * a;
    let groups = ((avail - strip) / span).floor();
    if groups < 1.0 {
        return Err(SimulationError::config(
            "scene.length_m",
            format!("at least {} (two cross aisles and one group of bays)", 2.0 * a + strip + span),
            l,
        ));
    }
    let groups = groups as usize;
    let x_start = a + (avail - (groups as f64 * span + strip)) / 2.0;
    let pillar_x: Vec<f64> = (0..=groups).map(|k| x_start + strip / 2.0 + k as f64 * span).collect();

    // Rows: (back y, front y).
    let rows = [(0.0, d), (2.0 * d + a, d + a), (2.0 * d + a, 3.0 * d + a), (w, 3.0 * d + 2.0 * a)];
    let pillar_y = [d - 1.0, 2.0 * d + a, w - d + 1.0];

    let mut prims = vec![Primitive::room(Vector3::zeros(), Vector3::new(l, w, h), Surface::GarageWall)
        .with_top(Surface::GarageCeiling)
        .with_bottom(Surface::GarageFloor)];
    for &x in &pillar_x {
        for &y in &pillar_y {
            prims.push(match c.pillar_shape {
                PillarShape::Square => Primitive::cuboid(
                    Vector3::new(x, y, h / 2.0),
                    Vector3::new(ps / 2.0, ps / 2.0, h / 2.0),
                    0.0,
                    Surface::Pillar,
                ),
                PillarShape::Round => Primitive::cylinder(Vector2::new(x, y), ps / 2.0, 0.0, h, Surface::Pillar),
            });
        }
    }
    if c.beam_depth_m > 0.0 {
        let bd = c.beam_depth_m;
        let beam = Surface::Concrete { base: 0.5 };
        for &x in &pillar_x {
            prims.push(Primitive::cuboid(
                Vector3::new(x, w / 2.0, h - bd / 2.0),
                Vector3::new(c.beam_width_m / 2.0, w / 2.0, bd / 2.0),
                0.0,
                beam,
            ));
        }
        for &y in &pillar_y {
            prims.push(Primitive::cuboid(
                Vector3::new(l / 2.0, y, h - bd / 2.0),
                Vector3::new(l / 2.0, c.beam_width_m / 2.0, bd / 2.0),
                0.0,
                beam,
            ));
        }
    }

    let mut marks = Vec::new();
    let line = 0.1;
    for &(back, front) in &rows {
        let (y0, y1) = if back < front { (back + 0.3, front) } else { (front, back - 0.3) };
        let dir = if front > back { 1.0 } else { -1.0 };
        let row_mid = 0.5 * (back + front);
        for g in 0..groups {
            let gx = x_start + strip + g as f64 * span;
            for k in 0..=c.bays_per_span {
                let x = gx + k as f64 * bw;
                marks.push([x - line / 2.0, y0, x + line / 2.0, y1]);
            }
            for k in 0..c.bays_per_span {
                let xc = gx + (k as f64 + 0.5) * bw;
                if c.wheel_stops {
                    let ys = back + dir * 0.75;
                    prims.push(Primitive::cuboid(
                        Vector3::new(xc, ys, 0.06),
                        Vector3::new(0.8, 0.075, 0.06),
                        0.0,
                        Surface::WheelStop,
                    ));
                }
                if rng.random::<f64>() < c.occupancy {
                    prims.extend(car(rng, xc, row_mid, bw, d));
                }
            }
        }
    }
    // Dashed centre lines of the aisles and cross aisles.
    let ya = [d + a / 2.0, 3.0 * d + 1.5 * a];
    for &y in &ya {
        let mut x = a / 2.0 + 1.0;
        while x + 1.0 < l - a / 2.0 {
            marks.push([x, y - line / 2.0, x + 1.0, y + line / 2.0]);
            x += 3.0;
        }
    }
    for &x in &[a / 2.0, l - a / 2.0] {
        let mut y = ya[0] + 1.0;
        while y + 1.0 < ya[1] {
            marks.push([x - line / 2.0, y, x + line / 2.0, y + 1.0]);
            y += 3.0;
        }
    }
    // Light strips over the aisle centres.
    let mut lights = Vec::new();
    for &y in &ya {
        let mut x = a / 2.0;
        while x + 1.5 < l - a / 2.0 {
            lights.push([x, y - 0.1, x + 1.5, y + 0.1]);
            x += 4.0;
        }
    }

    // The ring road: aisle centres joined through the cross aisles, corners rounded.
    let rc = (a / 2.0 - 0.5).max(0.5);
    let (xa, xb, ya0, ya1) = (a / 2.0, l - a / 2.0, ya[0], ya[1]);
    let mut path = Vec::new();
    let pi = std::f64::consts::PI;
    push_segment(&mut path, Vector2::new(xa + rc, ya0), Vector2::new(xb - rc, ya0), 2.0);
    push_arc(&mut path, Vector2::new(xb - rc, ya0 + rc), rc, -pi / 2.0, 0.0, 4);
    push_segment(&mut path, Vector2::new(xb, ya0 + rc), Vector2::new(xb, ya1 - rc), 2.0);
    push_arc(&mut path, Vector2::new(xb - rc, ya1 - rc), rc, 0.0, pi / 2.0, 4);
    push_segment(&mut path, Vector2::new(xb - rc, ya1), Vector2::new(xa + rc, ya1), 2.0);
    push_arc(&mut path, Vector2::new(xa + rc, ya1 - rc), rc, pi / 2.0, pi, 4);
    push_segment(&mut path, Vector2::new(xa, ya1 - rc), Vector2::new(xa, ya0 + rc), 2.0);
    push_arc(&mut path, Vector2::new(xa + rc, ya0 + rc), rc, pi, 1.5 * pi, 4);

    Ok(Layout {
        kind: SceneKind::Garage,
        primitives: prims,
        floor_marks: marks,
        ceiling_lights: lights,
        texture_contrast: c.texture_contrast,
        path,
    })
}

/// A parked car in the bay centred at `(xc, yc)`: a body box and a cabin box (yawed slightly).
fn car(rng: &mut ChaCha8Rng, xc: f64, yc: f64, bay_w: f64, bay_d: f64) -> [Primitive; 2] {
    let len = rng.random_range(4.1..4.8f64).min(bay_d - 0.4);
    let wid = rng.random_range(1.72..1.92f64).min(bay_w - 0.35);
    let (hx, hy) = (wid / 2.0, len / 2.0);
    let mut yaw = rng.random_range(-0.04..0.04f64);
    let extents = |yaw: f64| {
        let (c, s) = (yaw.cos().abs(), yaw.sin().abs());
        (c * hx + s * hy, s * hx + c * hy)
    };
    let (mut ex, mut ey) = extents(yaw);
    if ex > bay_w / 2.0 - 0.1 || ey > bay_d / 2.0 - 0.1 {
        yaw = 0.0;
        (ex, ey) = extents(0.0);
    }
    let jx = (bay_w / 2.0 - 0.1 - ex).max(0.0);
    let jy = (bay_d / 2.0 - 0.1 - ey).max(0.0);
    let cx = xc + if jx > 0.0 { rng.random_range(-jx..jx) } else { 0.0 };
    let cy = yc + if jy > 0.0 { rng.random_range(-jy..jy) } else { 0.0 };
    let body_h = rng.random_range(0.8..1.0f64);
    let cabin_h = rng.random_range(0.42..0.62f64);
    let cabin_len = rng.random_range(0.45..0.58f64) * len;
    let cabin_off = rng.random_range(-0.12..0.05f64) * len;
    // Paint: black, dark grey, silver, white, red, blue.
    let base = [0.06, 0.2, 0.5, 0.8, 0.3, 0.15][rng.random_range(0..6usize)];
    let paint = Surface::CarPaint { base };
    let (c, s) = (yaw.cos(), yaw.sin());
    let body = Primitive::cuboid(Vector3::new(cx, cy, body_h / 2.0), Vector3::new(hx, hy, body_h / 2.0), yaw, paint);
    let cabin = Primitive::cuboid(
        Vector3::new(cx - s * cabin_off, cy + c * cabin_off, body_h + cabin_h / 2.0),
        Vector3::new(hx - 0.08, cabin_len / 2.0, cabin_h / 2.0),
        yaw,
        Surface::Glass,
    )
    .with_top(paint);
    [body, cabin]
}

fn build_corridor(c: &CorridorConfig, rng: &mut ChaCha8Rng) -> Result<Layout, SimulationError> {
    check("length_m", c.length_m, 4.0, 1000.0)?;
    check("width_m", c.width_m, 1.0, 6.0)?;
    check("height_m", c.height_m, 2.2, 10.0)?;
    check("door_width_m", c.door_width_m, 0.6, 2.0)?;
    check("door_height_m", c.door_height_m, 1.8, c.height_m - 0.1)?;
    check("room_width_m", c.room_width_m, c.door_width_m + 0.8, 50.0)?;
    check("room_width_m", c.room_width_m, 0.0, c.length_m)?;
    check("room_depth_m", c.room_depth_m, 1.5, 30.0)?;
    check("open_door_fraction", c.open_door_fraction, 0.0, 1.0)?;
    check("lobby_length_m", c.lobby_length_m, 5.0, 50.0)?;
    check("wall_thickness_m", c.wall_thickness_m, 0.05, 0.5)?;
    check("texture_contrast", c.texture_contrast, 0.0, 1.0)?;

    let (lb, l, h, t) = (c.lobby_length_m, c.length_m, c.height_m, c.wall_thickness_m);
    let hw = c.width_m / 2.0;
    let depth = c.room_depth_m;
    let ymax = hw + t + depth;
    let xmax = 2.0 * lb + l;
    let (dw, dh) = (c.door_width_m, c.door_height_m);
    let n_rooms = ((l / c.room_width_m).round() as usize).max(1);
    let rw = l / n_rooms as f64;
    let wall = Surface::Paint { base: 0.72 };
    let frame_w = 0.06;
    let frame_out = 0.015;

    let mut prims = vec![Primitive::room(Vector3::new(0.0, -ymax, 0.0), Vector3::new(xmax, ymax, h), wall)
        .with_top(Surface::CeilingTiles)
        .with_bottom(Surface::TileFloor)];
    let mut lights = Vec::new();
    for side in [1.0f64, -1.0] {
        // Room-side face of the corridor wall is at |y| = hw + t.
        let y_wall = side * (hw + t / 2.0);
        let mut doors = Vec::new();
        for k in 0..n_rooms {
            let x0 = lb + k as f64 * rw;
            let jitter = (rw / 2.0 - dw / 2.0 - 0.3 - t / 2.0).max(0.0);
            let xd = x0 + rw / 2.0 + if jitter > 0.0 { rng.random_range(-jitter..jitter) } else { 0.0 };
            doors.push(xd);
            // Door leaf: recessed in the opening when closed, swung into the room when open.
            let wood = Surface::Wood { base: rng.random_range(0.25..0.45) };
            if rng.random::<f64>() < c.open_door_fraction {
                let alpha = rng.random_range(0.5..1.75f64);
                let phi = side * alpha;
                let hinge = Vector2::new(xd - dw / 2.0, side * (hw + t));
                let ctr = hinge + Vector2::new(phi.cos(), phi.sin()) * (dw / 2.0);
                prims.push(Primitive::cuboid(
                    Vector3::new(ctr.x, ctr.y, dh / 2.0),
                    Vector3::new(dw / 2.0 - 0.005, 0.02, dh / 2.0 - 0.005),
                    phi,
                    wood,
                ));
            } else {
                prims.push(Primitive::cuboid(
                    Vector3::new(xd, side * (hw + t - 0.02), dh / 2.0),
                    Vector3::new(dw / 2.0, 0.02, dh / 2.0),
                    0.0,
                    wood,
                ));
            }
            // Frame on the corridor side: two jambs and a head, proud of the wall by frame_out.
            let fy0 = hw - frame_out;
            let fy1 = hw + t;
            let (ya, yb) = if side > 0.0 { (fy0, fy1) } else { (-fy1, -fy0) };
            for (xa, xb) in [(xd - dw / 2.0 - frame_w, xd - dw / 2.0), (xd + dw / 2.0, xd + dw / 2.0 + frame_w)] {
                prims.push(Primitive::aabb(
                    Vector3::new(xa, ya, 0.0),
                    Vector3::new(xb, yb, dh + frame_w),
                    Surface::DoorFrame,
                ));
            }
            prims.push(Primitive::aabb(
                Vector3::new(xd - dw / 2.0 - frame_w, ya, dh),
                Vector3::new(xd + dw / 2.0 + frame_w, yb, dh + frame_w),
                Surface::DoorFrame,
            ));
            // Lintel above the opening.
            prims.push(Primitive::cuboid(
                Vector3::new(xd, y_wall, (dh + h) / 2.0),
                Vector3::new(dw / 2.0, t / 2.0, (h - dh) / 2.0),
                0.0,
                wall,
            ));
            // Furniture: desk and chair at the back, cabinet in the other back corner.
            let back = side * (hw + t + depth);
            let xr0 = x0 + t / 2.0;
            let xr1 = x0 + rw - t / 2.0;
            if c.furniture {
                let desk_left = rng.random::<bool>();
                let (dx, cx) = if desk_left {
                    (xr0 + 0.05 + 0.75, xr1 - 0.05 - 0.5)
                } else {
                    (xr1 - 0.05 - 0.75, xr0 + 0.05 + 0.5)
                };
                let desk_y = back - side * 0.4;
                prims.push(Primitive::cuboid(
                    Vector3::new(dx, desk_y, 0.375),
                    Vector3::new(0.7, 0.35, 0.375),
                    0.0,
                    Surface::Furniture { base: rng.random_range(0.3..0.7) },
                ));
                prims.push(Primitive::cylinder(
                    Vector2::new(dx + rng.random_range(-0.3..0.3), desk_y - side * 0.75),
                    0.25,
                    0.0,
                    0.9,
                    Surface::Furniture { base: 0.15 },
                ));
                prims.push(Primitive::cuboid(
                    Vector3::new(cx, back - side * 0.25, 0.95),
                    Vector3::new(0.45, 0.22, 0.95),
                    0.0,
                    Surface::Furniture { base: rng.random_range(0.5..0.8) },
                ));
            }
            // A light panel in the middle of the room.
            let ym = side * (hw + t + depth / 2.0);
            lights.push([x0 + rw / 2.0 - 0.3, ym - 0.6, x0 + rw / 2.0 + 0.3, ym + 0.6]);
        }
        // Corridor wall segments between the door openings.
        let mut x = lb - t / 2.0;
        for &xd in &doors {
            let x_end = xd - dw / 2.0;
            prims.push(Primitive::cuboid(
                Vector3::new((x + x_end) / 2.0, y_wall, h / 2.0),
                Vector3::new((x_end - x) / 2.0, t / 2.0, h / 2.0),
                0.0,
                wall,
            ));
            x = xd + dw / 2.0;
        }
        let x_end = lb + l + t / 2.0;
        prims.push(Primitive::cuboid(
            Vector3::new((x + x_end) / 2.0, y_wall, h / 2.0),
            Vector3::new((x_end - x) / 2.0, t / 2.0, h / 2.0),
            0.0,
            wall,
        ));
        // Notice boards between some doors, on the corridor face.
        for pair in doors.windows(2) {
            let gap = pair[1] - pair[0] - dw - 2.0 * frame_w;
            if gap > 1.4 && rng.random::<f64>() < 0.5 {
                prims.push(Primitive::cuboid(
                    Vector3::new(0.5 * (pair[0] + pair[1]), side * (hw - 0.005), 1.5),
                    Vector3::new(0.5, 0.005, 0.4),
                    0.0,
                    Surface::NoticeBoard,
                ));
            }
        }
        // Cross walls between the rooms and at the lobbies.
        for k in 0..=n_rooms {
            let xk = lb + k as f64 * rw;
            let yc = side * (hw + t + depth / 2.0);
            prims.push(Primitive::cuboid(
                Vector3::new(xk, yc, h / 2.0),
                Vector3::new(t / 2.0, depth / 2.0, h / 2.0),
                0.0,
                Surface::Paint { base: 0.7 },
            ));
        }
    }
    // Corridor light panels on the centre line.
    let mut x = lb + 1.2;
    while x + 1.2 < lb + l {
        lights.push([x - 0.6, -0.3, x + 0.6, 0.3]);
        x += 2.4;
    }
    // Lobbies: turn-around circles for the walk, benches and plants along the side walls.
    let radius = (lb / 2.0 - 1.5).clamp(0.8, 1.6);
    let centres = [Vector2::new(lb / 2.0, 0.0), Vector2::new(lb + l + lb / 2.0, 0.0)];
    for (k, ctr) in centres.iter().enumerate() {
        lights.push([ctr.x - 0.6, -0.6, ctr.x + 0.6, 0.6]);
        if c.furniture {
            let side = if k == 0 { 1.0 } else { -1.0 };
            prims.push(Primitive::cuboid(
                Vector3::new(ctr.x, side * (ymax - 0.3), 0.225),
                Vector3::new(0.8, 0.225, 0.225),
                0.0,
                Surface::Furniture { base: 0.35 },
            ));
            let xe = if k == 0 { 0.5 } else { xmax - 0.5 };
            prims.push(Primitive::cylinder(
                Vector2::new(xe, -side * (ymax - 0.5)),
                0.3,
                0.0,
                1.1,
                Surface::Furniture { base: 0.25 },
            ));
        }
    }

    let pi = std::f64::consts::PI;
    let (near, far) = (centres[0], centres[1]);
    let mut path = Vec::new();
    push_segment(&mut path, near + Vector2::new(radius, 0.0), far - Vector2::new(radius, 0.0), 2.0);
    push_arc(&mut path, far, radius, pi, -pi, 12);
    push_segment(&mut path, far - Vector2::new(radius, 0.0), near + Vector2::new(radius, 0.0), 2.0);
    push_arc(&mut path, near, radius, 0.0, 2.0 * pi, 12);
    // The arcs start where the straight segments end: drop the consecutive duplicates.
    path.dedup_by(|a, b| (*a - *b).norm() < 1e-9);

    Ok(Layout {
        kind: SceneKind::Corridor,
        primitives: prims,
        floor_marks: Vec::new(),
        ceiling_lights: lights,
        texture_contrast: c.texture_contrast,
        path,
    })
}
