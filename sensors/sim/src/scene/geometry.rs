//! Scene geometry: primitives (boxes, vertical cylinders, rooms), their exact ray
//! intersections, bounds and distances.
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

use super::texture::Surface;
use super::{BODY_HEIGHT_M, T_MIN};
use nalgebra::{Vector2, Vector3};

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

/// One piece of scene geometry with its surface materials.
#[derive(Debug, Clone, PartialEq)]
pub struct Primitive {
    pub(super) shape: Shape,
    pub(super) cos_yaw: f64,
    pub(super) sin_yaw: f64,
    pub(super) side: Surface,
    pub(super) top: Surface,
    pub(super) bottom: Surface,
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
    pub(super) fn horizontal_clearance(&self, p: &Vector2<f64>) -> Option<f64> {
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
