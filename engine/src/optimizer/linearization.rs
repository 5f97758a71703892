//! Parallel linearization and deterministic assembly of the normal equations.
//!
//! For factor `f` with whitened, robust-corrected residual `r̃_f` and Jacobian
//! `J̃_f = [J̃_f1 .. J̃_fk]` (one column block per key), the contributions are
//! `H_ab += J̃_faᵀ J̃_fb` for every pair of free keys and `g_a += J̃_faᵀ r̃_f`. Each factor computes
//! its products into its own buffers in parallel; the buffers are then added into `H` and `g` in
//! factor order by one thread, so the sums are the same for any number of threads.

use crate::factor::whitened_cost;
use crate::graph::FactorGraph;
use crate::linear::structure::{BlockStructure, FactorSlots};
use crate::variable::Variable;
use nalgebra::DMatrixViewMut;
use rayon::prelude::*;
use smallvec::SmallVec;

type VarRefs<'a> = SmallVec<[&'a dyn Variable; 8]>;

/// Per-factor buffers, allocated once.
struct FactorWork {
    residual: Vec<f64>,
    jacobian: Vec<f64>,
    /// `J̃_aᵀ J̃_b` of every pair, column-major, in the order of `FactorSlots::pairs`.
    blocks: Vec<f64>,
    /// `J̃ᵀ r̃`, for all columns of the factor.
    grad: Vec<f64>,
    cost: f64,
}

pub(super) struct Linearization {
    factor_vars: Vec<Vec<usize>>,
    slots: Vec<FactorSlots>,
    work: Vec<FactorWork>,
    /// Values of `H` (upper CSC), damped when a step is computed.
    pub hessian: Vec<f64>,
    diag_undamped: Vec<f64>,
    /// The gradient `g = J̃ᵀ r̃`.
    pub gradient: Vec<f64>,
}

impl Linearization {
    pub fn new(
        graph: &FactorGraph,
        factor_vars: Vec<Vec<usize>>,
        slots: Vec<FactorSlots>,
        structure: &BlockStructure,
    ) -> Self {
        let work = graph
            .factors()
            .iter()
            .zip(&slots)
            .map(|(f, s)| {
                let m = f.residual_dim();
                let nf = s.jac_width;
                let nblocks: usize = s
                    .pairs
                    .iter()
                    .map(|p| dim_of(s, p.local_row as usize, structure) * dim_of(s, p.local_col as usize, structure))
                    .sum();
                FactorWork {
                    residual: vec![0.0; m],
                    jacobian: vec![0.0; m * nf],
                    blocks: vec![0.0; nblocks],
                    grad: vec![0.0; nf],
                    cost: 0.0,
                }
            })
            .collect();
        Self {
            factor_vars,
            slots,
            work,
            hessian: vec![0.0; structure.nnz()],
            diag_undamped: vec![0.0; structure.n],
            gradient: vec![0.0; structure.n],
        }
    }

    fn refs<'a>(&self, fi: usize, vars: &'a [Box<dyn Variable>]) -> VarRefs<'a> {
        self.factor_vars[fi].iter().map(|&i| vars[i].as_ref()).collect()
    }

    /// Evaluates, whitens and corrects every factor and computes its products.
    pub fn linearize(&mut self, graph: &FactorGraph, vars: &[Box<dyn Variable>]) {
        let factor_vars = &self.factor_vars;
        let slots = &self.slots;
        self.work.par_iter_mut().enumerate().with_min_len(32).for_each(|(fi, w)| {
            let f = graph.factors()[fi].as_ref();
            let refs: VarRefs = factor_vars[fi].iter().map(|&i| vars[i].as_ref()).collect();
            let m = w.residual.len();
            let nf = w.grad.len();
            let s = &slots[fi];
            let ok = {
                let jac = DMatrixViewMut::from_slice(&mut w.jacobian, m, nf);
                f.evaluate(&refs, &mut w.residual, Some(jac)).is_ok()
            };
            if !ok || w.residual.iter().chain(w.jacobian.iter()).any(|x| !x.is_finite()) {
                // Cannot happen at an accepted point (its cost was finite); contribute nothing.
                w.cost = f64::INFINITY;
                w.blocks.iter_mut().for_each(|x| *x = 0.0);
                w.grad.iter_mut().for_each(|x| *x = 0.0);
                return;
            }
            let noise = f.noise_model();
            noise.whiten(&mut w.residual);
            noise.whiten_jacobian(DMatrixViewMut::from_slice(&mut w.jacobian, m, nf));
            w.cost = match f.robust_kernel() {
                Some(k) => 0.5 * k.correct(&mut w.residual, Some(DMatrixViewMut::from_slice(&mut w.jacobian, m, nf))),
                None => 0.5 * w.residual.iter().map(|x| x * x).sum::<f64>(),
            };
            // g = J̃ᵀ r̃ and the pair products J̃_aᵀ J̃_b, from a row-major copy of J̃, as axpys
            // over contiguous rows (the blocks are tiny; a general GEMM's dispatch would
            // dominate). Each entry sums its rows k = 0..m in order.
            let mut jt: SmallVec<[f64; 256]> = SmallVec::from_elem(0.0, m * nf);
            for (c, col) in w.jacobian.chunks_exact(m).enumerate() {
                for (k, x) in col.iter().enumerate() {
                    jt[k * nf + c] = *x;
                }
            }
            w.grad.iter_mut().for_each(|g| *g = 0.0);
            for (row, rk) in jt.chunks_exact(nf).zip(&w.residual) {
                for (g, j) in w.grad.iter_mut().zip(row) {
                    *g += j * rk;
                }
            }
            w.blocks.iter_mut().for_each(|x| *x = 0.0);
            let mut off = 0;
            for p in &s.pairs {
                let (la, lb) = (p.local_row as usize, p.local_col as usize);
                let (ca, cb) = (s.jac_cols[la], s.jac_cols[lb]);
                let da = refs[la].dim();
                let db = refs[lb].dim();
                let out = &mut w.blocks[off..off + da * db];
                for row in jt.chunks_exact(nf) {
                    let ra = &row[ca..ca + da];
                    for (c, out_c) in out.chunks_exact_mut(da).enumerate() {
                        let a = row[cb + c];
                        let rows = if p.diagonal { c + 1 } else { da };
                        for (o, x) in out_c[..rows].iter_mut().zip(&ra[..rows]) {
                            *o += x * a;
                        }
                    }
                }
                off += da * db;
            }
        });
    }

    /// Adds the factor buffers into `H` and `g` in factor order; returns the total cost.
    pub fn assemble(&mut self, structure: &BlockStructure) -> f64 {
        self.hessian.iter_mut().for_each(|x| *x = 0.0);
        self.gradient.iter_mut().for_each(|x| *x = 0.0);
        let mut cost = 0.0;
        for (w, s) in self.work.iter().zip(&self.slots) {
            cost += w.cost;
            for (l, b) in s.blocks.iter().enumerate() {
                if let Some(b) = b {
                    let o = structure.block_offsets[*b as usize];
                    let d = structure.block_dims[*b as usize];
                    let c = s.jac_cols[l];
                    for r in 0..d {
                        self.gradient[o + r] += w.grad[c + r];
                    }
                }
            }
            let mut off = 0;
            for p in &s.pairs {
                let ra = s.blocks[p.local_row as usize].expect("pair of free blocks") as usize;
                let da = structure.block_dims[ra];
                let bj = p.block_col as usize;
                let db = structure.block_dims[bj];
                let oj = structure.block_offsets[bj];
                let blk = &w.blocks[off..off + da * db];
                for c in 0..db {
                    let base = structure.col_ptr[oj + c] + p.slot as usize;
                    let rows = if p.diagonal { c + 1 } else { da };
                    let src = &blk[c * da..c * da + rows];
                    for (dst, v) in self.hessian[base..base + rows].iter_mut().zip(src) {
                        *dst += v;
                    }
                }
                off += da * db;
            }
        }
        for (d, &i) in self.diag_undamped.iter_mut().zip(&structure.diag_index) {
            *d = self.hessian[i];
        }
        cost
    }

    /// Sets the diagonal of `H` to `diag(H) + μ clamp(diag(H), min_diag, 1e32)`.
    pub fn apply_damping(&mut self, structure: &BlockStructure, mu: f64, min_diag: f64) {
        for (&d, &i) in self.diag_undamped.iter().zip(&structure.diag_index) {
            self.hessian[i] = d + mu * d.clamp(min_diag, 1e32);
        }
    }

    /// The damping vector `D = clamp(diag(H), min_diag, 1e32)`.
    pub fn damping_diagonal(&self, min_diag: f64) -> impl Iterator<Item = f64> + '_ {
        self.diag_undamped.iter().map(move |d| d.clamp(min_diag, 1e32))
    }

    /// `y = H x` with the undamped `H` (symmetric, upper storage).
    pub fn hessian_times(&self, structure: &BlockStructure, x: &[f64], y: &mut [f64]) {
        y.iter_mut().for_each(|v| *v = 0.0);
        for j in 0..structure.n {
            for k in structure.col_ptr[j]..structure.col_ptr[j + 1] {
                let i = structure.row_idx[k];
                let v = if i == j { self.diag_undamped[j] } else { self.hessian[k] };
                y[i] += v * x[j];
                if i != j {
                    y[j] += v * x[i];
                }
            }
        }
    }

    /// Columns whose diagonal of the undamped `H` is zero (or below `1e-14` of the largest):
    /// no factor constrains them.
    pub fn unconstrained_columns(&self) -> Vec<usize> {
        let largest = self.diag_undamped.iter().fold(0.0f64, |m, d| m.max(d.abs()));
        self.diag_undamped
            .iter()
            .enumerate()
            .filter(|(_, d)| d.is_nan() || **d <= 1e-14 * largest)
            .map(|(i, _)| i)
            .collect()
    }

    /// The first factor whose last linearization was not finite.
    pub fn first_non_finite(&self) -> Option<usize> {
        self.work.iter().position(|w| !w.cost.is_finite())
    }

    /// The cost of every factor at `vars` (`+∞` where undefined), residuals only.
    pub fn costs(&self, graph: &FactorGraph, vars: &[Box<dyn Variable>]) -> Vec<f64> {
        (0..graph.len())
            .into_par_iter()
            .with_min_len(64)
            .map(|fi| {
                let f = graph.factors()[fi].as_ref();
                let refs = self.refs(fi, vars);
                let mut r: SmallVec<[f64; 16]> = SmallVec::from_elem(0.0, f.residual_dim());
                if f.evaluate(&refs, &mut r, None).is_err() {
                    return f64::INFINITY;
                }
                whitened_cost(f, &mut r)
            })
            .collect()
    }
}

fn dim_of(s: &FactorSlots, local: usize, structure: &BlockStructure) -> usize {
    structure.block_dims[s.blocks[local].expect("pair of free blocks") as usize]
}
