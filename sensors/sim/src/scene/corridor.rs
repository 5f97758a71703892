//! The office corridor between two lobbies: its settings and its layout.

use super::geometry::Primitive;
use super::layout::{push_arc, push_segment, Layout};
use super::texture::Surface;
use super::{check, SceneKind};
use crate::SimulationError;
use nalgebra::{Vector2, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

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

pub(super) fn build_corridor(c: &CorridorConfig, rng: &mut ChaCha8Rng) -> Result<Layout, SimulationError> {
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
