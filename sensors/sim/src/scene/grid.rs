//! The acceleration grid of a scene: a uniform 2-D grid over `(x, y)` listing the primitives
//! each cell touches, and sets of axis-aligned floor / ceiling rectangles found by point.

use super::CELL_M;
use nalgebra::Vector2;

/// A uniform 2-D grid over `(x, y)` whose cells list item indices (compressed rows).
#[derive(Debug, Clone)]
pub(super) struct Grid {
    pub(super) x0: f64,
    pub(super) y0: f64,
    pub(super) cell: f64,
    pub(super) nx: usize,
    pub(super) ny: usize,
    pub(super) offsets: Vec<u32>,
    pub(super) items: Vec<u32>,
}

impl Grid {
    /// A grid over `[min, max]` holding each item `(index, [x0, y0, x1, y1])` in every cell its
    /// rectangle touches (clamped to the grid).
    pub(super) fn new(min: Vector2<f64>, max: Vector2<f64>, cell: f64, rects: &[(u32, [f64; 4])]) -> Self {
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
    pub(super) fn cell_of(&self, x: f64, y: f64) -> (usize, usize) {
        let ix = ((x - self.x0) / self.cell).floor().clamp(0.0, (self.nx - 1) as f64) as usize;
        let iy = ((y - self.y0) / self.cell).floor().clamp(0.0, (self.ny - 1) as f64) as usize;
        (ix, iy)
    }

    #[inline]
    pub(super) fn cell_items(&self, ix: usize, iy: usize) -> &[u32] {
        let k = iy * self.nx + ix;
        &self.items[self.offsets[k] as usize..self.offsets[k + 1] as usize]
    }
}

/// Painted rectangles on a floor or ceiling (`[x0, y0, x1, y1]`) with a lookup grid.
#[derive(Debug, Clone)]
pub(super) struct RectSet {
    pub(super) rects: Vec<[f64; 4]>,
    pub(super) grid: Grid,
}

impl RectSet {
    pub(super) fn new(rects: Vec<[f64; 4]>, min: Vector2<f64>, max: Vector2<f64>) -> Self {
        let items: Vec<(u32, [f64; 4])> = rects.iter().enumerate().map(|(i, r)| (i as u32, *r)).collect();
        let grid = Grid::new(min, max, CELL_M, &items);
        Self { rects, grid }
    }

    /// Index of a rectangle containing `(x, y)`.
    pub(super) fn find(&self, x: f64, y: f64) -> Option<usize> {
        let (ix, iy) = self.grid.cell_of(x, y);
        self.grid.cell_items(ix, iy).iter().map(|&i| i as usize).find(|&i| {
            let r = &self.rects[i];
            x >= r[0] && x <= r[2] && y >= r[1] && y <= r[3]
        })
    }
}
