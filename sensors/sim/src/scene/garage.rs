//! The underground parking garage: its settings and its layout.

use super::geometry::Primitive;
use super::layout::{push_arc, push_segment, Layout};
use super::texture::Surface;
use super::{check, SceneKind, BODY_HEIGHT_M};
use crate::SimulationError;
use nalgebra::{Vector2, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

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

pub(super) fn build_garage(c: &GarageConfig, rng: &mut ChaCha8Rng) -> Result<Layout, SimulationError> {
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
