//! Checkerboard inner-corner detection in a mono8 image, ordered into the board's grid.
//!
//! # Method
//!
//! 1. Corners: the ChESS X-junction detector of the `chess-corners` crate (ring
//!    difference response, non-maximum suppression, sub-pixel refinement), through
//!    `calib-targets-chessboard`'s front end ([`calib_targets_chessboard::detect_corners`]).
//!    Pixel coordinates follow the OpenCV convention of [`rigcal_factors::camera_model`]: the
//!    centre of pixel `(col, row)` is `(col, row)`.
//! 2. Grid: `calib-targets-chessboard`'s labelled-grid detector (Delaunay + axis-driven cell
//!    test, geometry checks) labels the corners `(u, v)`, `u` along image right and `v` down,
//!    rebased so the visual top-left corner is `(0, 0)`.
//! 3. Board order. A board of `rows × cols` inner corners is accepted only when all of its
//!    `rows · cols` corners are labelled (a partly visible board is an error, counted by the
//!    caller). The labels map onto board indices `(j, i)` (corner `k = i·cols + j`, board frame
//!    as [`rigcal_factors::board_pnp::BoardTarget`]) by one of the four rotations of the grid
//!    whose extent matches `cols × rows`: `(u, v)`, `(U − u, V − v)`, `(v, U − u)`,
//!    `(V − v, u)` (`U`, `V` the largest labels; mirror images would mean seeing the plate
//!    from behind and are not considered). Between the two candidates of a non-square board the
//!    square colours decide: the square diagonally outside inner corner 0 is black and, for
//!    `rows + cols` odd, the one outside the last corner is white (the simulator's
//!    `rigcal_sim::board` convention, as printed boards are made), so the candidate
//!    with the larger `I(outside last) − I(outside first)` wins, `I` the bilinear image value
//!    at `p₀ + (p₀ − p_diag)/2` (`p_diag` the next corner along the diagonal). For
//!    `rows + cols` even the pattern is symmetric under 180° and the visual top-left is
//!    corner 0.
//!
//! 4. Refinement: each corner is refined by the gradient-orthogonality condition of OpenCV's
//!    `cornerSubPix` (see `refine_saddle`) over a window of a third of the smallest corner
//!    spacing (2–8 pixels half-width), which is markedly more accurate on noisy images than
//!    the ChESS response peak alone (simulated boards: 0.31 → see `BENCHMARKS.md`); a corner
//!    whose refinement fails (window outside the image, flat window) keeps its ChESS position.
//!
//! Errors ([`CheckerboardError`]) say which step failed and with how many corners.

use calib_targets_chessboard::{
    default_chess_config, detect_corners, ChessboardDetector, ChessboardParams, GrayImageView,
};
use nalgebra::Vector2;
use thiserror::Error;

/// Why an image gave no board.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CheckerboardError {
    /// The image buffer does not match its size.
    #[error("image of {width}x{height} pixels has {len} bytes (expected width·height)")]
    BadImage {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
        /// Bytes given.
        len: usize,
    },
    /// The board dimensions are invalid.
    #[error("a checkerboard needs at least 2x2 inner corners, got {rows}x{cols}")]
    BadBoard {
        /// Inner-corner rows.
        rows: usize,
        /// Inner-corner columns.
        cols: usize,
    },
    /// No chessboard grid was found among the X-junctions.
    #[error("no checkerboard found ({junctions} X-junctions in the image)")]
    NotFound {
        /// X-junctions the corner detector found.
        junctions: usize,
    },
    /// Only part of the board was labelled (occluded, out of the image, or blurred).
    #[error("board only partly detected: {found} of {expected} inner corners ({grid_cols}x{grid_rows} grid, expected {cols}x{rows})")]
    Partial {
        /// Corners labelled.
        found: usize,
        /// `rows · cols`.
        expected: usize,
        /// Extent of the labelled grid along `u` (columns).
        grid_cols: usize,
        /// Extent along `v` (rows).
        grid_rows: usize,
        /// Expected columns.
        cols: usize,
        /// Expected rows.
        rows: usize,
    },
}

/// The inner corners of one detected board.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckerboardDetection {
    /// Pixel of inner corner `k = i·cols + j`.
    pub corners: Vec<Vector2<f64>>,
    /// X-junctions the corner detector found in the whole image.
    pub junctions: usize,
    /// Which rotation of the detector's grid was taken (0, 90, 180 or 270 degrees).
    pub rotation_deg: u32,
}

/// Bilinear image value at `p` (pixel centres at integers), `None` outside.
fn sample(data: &[u8], width: usize, height: usize, p: &Vector2<f64>) -> Option<f64> {
    let (x0, y0) = (p.x.floor(), p.y.floor());
    if !(x0 >= 0.0 && y0 >= 0.0 && x0 + 1.0 < width as f64 && y0 + 1.0 < height as f64) {
        return None;
    }
    let (fx, fy) = (p.x - x0, p.y - y0);
    let (x, y) = (x0 as usize, y0 as usize);
    let v = |xx: usize, yy: usize| f64::from(data[yy * width + xx]);
    Some(
        v(x, y) * (1.0 - fx) * (1.0 - fy)
            + v(x + 1, y) * fx * (1.0 - fy)
            + v(x, y + 1) * (1.0 - fx) * fy
            + v(x + 1, y + 1) * fx * fy,
    )
}

/// Refines a saddle point by the gradient-orthogonality condition (OpenCV's `cornerSubPix`):
/// at the corner `c`, every image gradient `g_q` in a window around it is orthogonal to
/// `q − c`, so `c = (Σ w_q g_q g_qᵀ)⁻¹ Σ w_q g_q g_qᵀ q`, iterated from `c₀` (Gaussian weights
/// `w_q` of σ = half / 2 over a `(2·half + 1)²` window, central-difference gradients). Returns
/// `None` when the window leaves the image or the system is singular.
fn refine_saddle(data: &[u8], width: usize, height: usize, c0: Vector2<f64>, half: usize) -> Option<Vector2<f64>> {
    let mut c = c0;
    let h = half as i64;
    let sigma2 = (half as f64 / 2.0).max(1.0).powi(2);
    for _ in 0..20 {
        let (cx, cy) = (c.x.round() as i64, c.y.round() as i64);
        if cx - h - 1 < 0 || cy - h - 1 < 0 || cx + h + 1 >= width as i64 || cy + h + 1 >= height as i64 {
            return None;
        }
        let px = |x: i64, y: i64| f64::from(data[y as usize * width + x as usize]);
        let mut a = nalgebra::Matrix2::<f64>::zeros();
        let mut b = Vector2::<f64>::zeros();
        for y in cy - h..=cy + h {
            for x in cx - h..=cx + h {
                let g = Vector2::new(px(x + 1, y) - px(x - 1, y), px(x, y + 1) - px(x, y - 1)) / 2.0;
                let q = Vector2::new(x as f64, y as f64);
                let w = (-(q - c).norm_squared() / (2.0 * sigma2)).exp();
                let ggt = g * g.transpose() * w;
                a += ggt;
                b += ggt * q;
            }
        }
        let next = a.try_inverse()? * b;
        if !(next.x.is_finite() && next.y.is_finite()) || (next - c0).norm() > half as f64 {
            return None;
        }
        let step = (next - c).norm();
        c = next;
        if step < 1e-3 {
            break;
        }
    }
    Some(c)
}

/// Detects the `rows × cols` inner corners of a checkerboard in a mono8 image (`data` row-major,
/// `width · height` bytes). See the module documentation.
pub fn detect_checkerboard(
    data: &[u8],
    width: u32,
    height: u32,
    rows: usize,
    cols: usize,
) -> Result<CheckerboardDetection, CheckerboardError> {
    if data.len() != width as usize * height as usize || width == 0 || height == 0 {
        return Err(CheckerboardError::BadImage { width, height, len: data.len() });
    }
    if rows < 2 || cols < 2 {
        return Err(CheckerboardError::BadBoard { rows, cols });
    }
    let (w, h) = (width as usize, height as usize);
    let view = GrayImageView { width: w, height: h, data };
    let junctions = detect_corners(&view, &default_chess_config());
    let detector = ChessboardDetector::new(ChessboardParams::default())
        .map_err(|_| CheckerboardError::NotFound { junctions: junctions.len() })?;
    let detection = detector.detect(&junctions).ok_or(CheckerboardError::NotFound { junctions: junctions.len() })?;
    let labels: Vec<(i64, i64, Vector2<f64>)> = detection
        .corners
        .iter()
        .map(|c| {
            (i64::from(c.grid.u), i64::from(c.grid.v), Vector2::new(f64::from(c.position.x), f64::from(c.position.y)))
        })
        .collect();
    let (u_min, u_max) = labels.iter().fold((i64::MAX, i64::MIN), |(a, b), l| (a.min(l.0), b.max(l.0)));
    let (v_min, v_max) = labels.iter().fold((i64::MAX, i64::MIN), |(a, b), l| (a.min(l.1), b.max(l.1)));
    let (gu, gv) = ((u_max - u_min + 1).max(0) as usize, (v_max - v_min + 1).max(0) as usize);
    let expected = rows * cols;
    let partial =
        || CheckerboardError::Partial { found: labels.len(), expected, grid_cols: gu, grid_rows: gv, cols, rows };
    if labels.len() != expected {
        return Err(partial());
    }
    let (big_u, big_v) = (u_max - u_min, v_max - v_min);
    // Candidate rotations: (degrees, (u, v) -> (j, i)).
    type Map = fn(i64, i64, i64, i64) -> (i64, i64);
    let candidates: [(u32, Map); 4] = [
        (0, |u, v, _, _| (u, v)),
        (180, |u, v, bu, bv| (bu - u, bv - v)),
        (90, |u, v, bu, _| (v, bu - u)),
        (270, |u, v, _, bv| (bv - v, u)),
    ];
    let mut best: Option<(f64, u32, Vec<Vector2<f64>>)> = None;
    for (deg, map) in candidates {
        let mut grid = vec![None; expected];
        let mut ok = true;
        for &(u, v, p) in &labels {
            let (j, i) = map(u - u_min, v - v_min, big_u, big_v);
            if j < 0 || i < 0 || j >= cols as i64 || i >= rows as i64 {
                ok = false;
                break;
            }
            let slot = &mut grid[i as usize * cols + j as usize];
            if slot.is_some() {
                ok = false;
                break;
            }
            *slot = Some(p);
        }
        if !ok || grid.iter().any(Option::is_none) {
            continue;
        }
        let corners: Vec<Vector2<f64>> = grid.into_iter().flatten().collect();
        let first = corners[0] + (corners[0] - corners[cols + 1]) / 2.0;
        let last_k = expected - 1;
        let last = corners[last_k] + (corners[last_k] - corners[last_k - cols - 1]) / 2.0;
        let score = if (rows + cols) % 2 == 1 {
            match (sample(data, w, h, &first), sample(data, w, h, &last)) {
                (Some(a), Some(b)) => b - a,
                // Outside the image: the visual top-left order is preferred.
                _ => -f64::from(deg),
            }
        } else {
            -f64::from(deg)
        };
        if best.as_ref().is_none_or(|(s, _, _)| score > *s) {
            best = Some((score, deg, corners));
        }
    }
    let (_, rotation_deg, mut corners) = best.ok_or_else(partial)?;
    // Refinement window: a third of the smallest corner spacing (staying inside the squares).
    let spacing = (0..expected)
        .flat_map(|k| {
            let (i, j) = (k / cols, k % cols);
            let right = (j + 1 < cols).then(|| (corners[k + 1] - corners[k]).norm());
            let down = (i + 1 < rows).then(|| (corners[k + cols] - corners[k]).norm());
            right.into_iter().chain(down)
        })
        .fold(f64::INFINITY, f64::min);
    let half = ((spacing / 3.0).floor() as usize).clamp(2, 8);
    for c in corners.iter_mut() {
        if let Some(r) = refine_saddle(data, w, h, *c, half) {
            *c = r;
        }
    }
    Ok(CheckerboardDetection { corners, junctions: junctions.len(), rotation_deg })
}
