//! Schur complement elimination of landmark blocks (bundle adjustment's "points first").
//!
//! Split the free blocks into *eliminated* blocks `p` (landmarks: no factor touches two of
//! them, so `H_pp` is block diagonal) and *kept* blocks `c` (cameras, poses, calibration):
//!
//! ```text
//! [ H_cc  H_cp ] [δc]   [r_c]
//! [ H_pc  H_pp ] [δp] = [r_p]
//!
//! S  = H_cc − Σ_p H_cp D_p⁻¹ H_pc          (the reduced camera system, D_p = H_pp block p)
//! S δc = r_c − Σ_p H_cp D_p⁻¹ r_p
//! δp = D_p⁻¹ (r_p − Σ_c H_pc δc)            (back-substitution, point by point)
//! ```
//!
//! `S` has one block per kept variable and a non-zero block `(c1, c2)` when a factor couples
//! them or they observe a common landmark. It is factorized either *dense* (column-major,
//! faer's blocked dense Cholesky; best while the kept dimension is small, as for a few hundred
//! cameras) or *sparse* (the same [`SparseCholesky`] as the full system, with its own block-AMD
//! ordering and symbolic analysis done once). The damping of LM is already on the diagonal
//! of the `H` this module reads, so a damped system reduces to a damped Schur complement.
//!
//! Work per factorization: per landmark `D_p⁻¹` (a `d × d` Cholesky inverse) and
//! `W_cp = H_cp D_p⁻¹` for each of its cameras, in parallel over landmarks; then every block
//! of `S` sums its landmark contributions `W_c1p H_pc2` in landmark order, in parallel over
//! the blocks of `S`. Each sum has one fixed order, so results are bit-identical for any
//! thread count.

use super::cholesky::SparseCholesky;
use super::structure::BlockStructure;
use crate::error::EngineError;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch, LltRegularization};
use faer::linalg::cholesky::llt::solve::solve_in_place_with_conj;
use faer::{Conj, MatMut, MatRef, Par};
use nalgebra::DMatrix;
use rayon::prelude::*;

/// How the reduced camera system is factorized.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReducedSystemKind {
    /// Dense Cholesky of the whole reduced matrix.
    Dense,
    /// Sparse Cholesky with a fill-reducing ordering.
    Sparse,
}

/// One kept neighbour `c` of an eliminated block `p`, with a dense copy of `H_cp`.
#[derive(Clone, Debug)]
struct Link {
    /// Reduced block index of `c`.
    kept: usize,
    /// Where `H_cp` is stored in the full upper CSC (see [`BlockLoc`]).
    loc: BlockLoc,
}

/// Location of block `(a, b)` of the full matrix, read as a `d_a × d_b` block.
#[derive(Clone, Copy, Debug)]
struct BlockLoc {
    /// Scalar column offset of the block column where it is stored.
    col0: usize,
    /// Row offset of the block inside each of those columns.
    slot: usize,
    /// `true` if the block is stored as `(b, a)` (so entry `(r, c)` is stored at `(c, r)`).
    transposed: bool,
}

/// Per eliminated block: its place and its work buffers.
#[derive(Clone, Debug)]
struct Eliminated {
    offset: usize,
    dim: usize,
    /// Slot of the diagonal block inside its columns.
    diag_slot: usize,
    links: Vec<Link>,
    /// `D_p⁻¹`, column-major `d × d`.
    dinv: Vec<f64>,
    /// `H_cp` of each link, column-major `d_c × d`, concatenated.
    hcp: Vec<f64>,
    /// `W_cp = H_cp D_p⁻¹` of each link, column-major `d_c × d`, concatenated.
    w: Vec<f64>,
    /// Offsets of each link's block in `hcp` / `w`.
    link_off: Vec<usize>,
    /// `false` if `D_p` was not positive definite at the last factorization.
    ok: bool,
}

/// One non-zero block `(r1, r2)`, `r1 ≤ r2`, of the reduced system and what sums into it.
#[derive(Clone, Debug)]
struct ReducedBlock {
    r1: usize,
    r2: usize,
    /// Row offset inside the reduced columns of block column `r2`.
    slot: usize,
    /// Where the `H_c1c2` block is in the full matrix, if the full matrix has it.
    full: Option<BlockLoc>,
    /// Contributions `(eliminated index, link of c1, link of c2)`, in eliminated order.
    terms: Vec<(u32, u16, u16)>,
}

/// The Schur complement solver: set up once per problem, refactorized every iteration.
pub struct SchurComplement {
    n: usize,
    kind: ReducedSystemKind,
    /// Kept full block of each reduced block, its reduced offset and dim.
    kept_full_offset: Vec<usize>,
    kept_offset: Vec<usize>,
    kept_dim: Vec<usize>,
    nr: usize,
    eliminated: Vec<Eliminated>,
    blocks: Vec<ReducedBlock>,
    /// Column pointers of the reduced storage (dense: `j · nr`).
    col_ptr: Vec<usize>,
    values: Vec<f64>,
    /// One buffer per reduced block for phase 2 (allocated once).
    sums: Vec<Vec<f64>>,
    sparse: Option<(BlockStructure, SparseCholesky)>,
    dense_mem: MemBuffer,
    reduced_rhs: Vec<f64>,
    factorized: bool,
}

impl SchurComplement {
    /// Sets up the elimination of the blocks flagged in `eliminate` (no two of them may share
    /// a block of `H`) from the full pattern `full`.
    pub fn new(full: &BlockStructure, eliminate: &[bool], kind: ReducedSystemKind) -> Result<Self, EngineError> {
        let nb = full.block_dims.len();
        let mut reduced_index = vec![usize::MAX; nb];
        let (mut kept_full_offset, mut kept_offset, mut kept_dim) = (Vec::new(), Vec::new(), Vec::new());
        let mut nr = 0;
        for b in 0..nb {
            if !eliminate[b] {
                reduced_index[b] = kept_dim.len();
                kept_full_offset.push(full.block_offsets[b]);
                kept_offset.push(nr);
                kept_dim.push(full.block_dims[b]);
                nr += full.block_dims[b];
            }
        }
        let slot_in_column = |i: usize, j: usize| -> usize {
            let rows = &full.block_rows[full.block_col_ptr[j]..full.block_col_ptr[j + 1]];
            let mut s = 0;
            for &r in rows {
                if r == i {
                    return s;
                }
                s += full.block_dims[r];
            }
            unreachable!("block ({i}, {j}) not in the pattern")
        };
        // Links of every eliminated block, from the block columns (upper pattern: (i, j), i ≤ j).
        let mut elim_index = vec![usize::MAX; nb];
        let mut eliminated: Vec<Eliminated> = Vec::new();
        for b in 0..nb {
            if eliminate[b] {
                elim_index[b] = eliminated.len();
                eliminated.push(Eliminated {
                    offset: full.block_offsets[b],
                    dim: full.block_dims[b],
                    diag_slot: slot_in_column(b, b),
                    links: Vec::new(),
                    dinv: Vec::new(),
                    hcp: Vec::new(),
                    w: Vec::new(),
                    link_off: Vec::new(),
                    ok: true,
                });
            }
        }
        for j in 0..nb {
            for &i in &full.block_rows[full.block_col_ptr[j]..full.block_col_ptr[j + 1]] {
                if i == j {
                    continue;
                }
                match (eliminate[i], eliminate[j]) {
                    (true, true) => {
                        return Err(EngineError::Linear(format!(
                            "Schur elimination: eliminated blocks {i} and {j} are coupled by a factor"
                        )))
                    }
                    (false, false) => {}
                    (false, true) => {
                        // Block (c = i, p = j) stored in column j: H_cp(r, c) at (r, c). Direct.
                        let loc =
                            BlockLoc { col0: full.block_offsets[j], slot: slot_in_column(i, j), transposed: false };
                        eliminated[elim_index[j]].links.push(Link { kept: reduced_index[i], loc });
                    }
                    (true, false) => {
                        // Block (p = i, c = j) stored in column j: H_cp(r, c) = H_pc(c, r).
                        let loc =
                            BlockLoc { col0: full.block_offsets[j], slot: slot_in_column(i, j), transposed: true };
                        eliminated[elim_index[i]].links.push(Link { kept: reduced_index[j], loc });
                    }
                }
            }
        }
        for e in &mut eliminated {
            e.links.sort_by_key(|l| l.kept);
            let mut off = 0;
            for l in &e.links {
                e.link_off.push(off);
                off += kept_dim[l.kept] * e.dim;
            }
            e.hcp = vec![0.0; off];
            e.w = vec![0.0; off];
            e.dinv = vec![0.0; e.dim * e.dim];
        }
        // Reduced pattern: kept pairs of the full pattern, plus pairs sharing a landmark.
        let mut pairs: std::collections::BTreeMap<(usize, usize), ReducedBlock> = Default::default();
        for j in 0..nb {
            if eliminate[j] {
                continue;
            }
            for &i in &full.block_rows[full.block_col_ptr[j]..full.block_col_ptr[j + 1]] {
                if !eliminate[i] {
                    let (r1, r2) = (reduced_index[i], reduced_index[j]);
                    let loc = BlockLoc { col0: full.block_offsets[j], slot: slot_in_column(i, j), transposed: false };
                    pairs.insert((r2, r1), ReducedBlock { r1, r2, slot: 0, full: Some(loc), terms: Vec::new() });
                }
            }
        }
        for (ei, e) in eliminated.iter().enumerate() {
            for (a, la) in e.links.iter().enumerate() {
                for (b, lb) in e.links.iter().enumerate().skip(a) {
                    let (r1, r2) = (la.kept, lb.kept); // r1 ≤ r2 (links sorted)
                    pairs
                        .entry((r2, r1))
                        .or_insert_with(|| ReducedBlock { r1, r2, slot: 0, full: None, terms: Vec::new() })
                        .terms
                        .push((ei as u32, a as u16, b as u16));
                }
            }
        }
        let (col_ptr, sparse) = match kind {
            ReducedSystemKind::Dense => ((0..=nr).map(|j| j * nr).collect::<Vec<_>>(), None),
            ReducedSystemKind::Sparse => {
                let blocks: Vec<Vec<Option<u32>>> =
                    pairs.keys().map(|&(r2, r1)| vec![Some(r1 as u32), Some(r2 as u32)]).collect();
                let dims: Vec<Vec<usize>> = pairs.keys().map(|&(r2, r1)| vec![kept_dim[r1], kept_dim[r2]]).collect();
                let (structure, _) = BlockStructure::new(kept_dim.clone(), &blocks, &dims);
                let chol = SparseCholesky::new(&structure)?;
                (structure.col_ptr.clone(), Some((structure, chol)))
            }
        };
        // Slots in the reduced storage.
        let mut blocks: Vec<ReducedBlock> = pairs.into_values().collect();
        match &sparse {
            None => blocks.iter_mut().for_each(|b| b.slot = kept_offset[b.r1]),
            Some((s, _)) => {
                for b in &mut blocks {
                    let rows = &s.block_rows[s.block_col_ptr[b.r2]..s.block_col_ptr[b.r2 + 1]];
                    let mut off = 0;
                    for &r in rows {
                        if r == b.r1 {
                            break;
                        }
                        off += kept_dim[r];
                    }
                    b.slot = off;
                }
            }
        }
        let nvalues = match &sparse {
            None => nr * nr,
            Some((s, _)) => s.nnz(),
        };
        let dense_mem = MemBuffer::try_new(match kind {
            ReducedSystemKind::Dense => cholesky_in_place_scratch::<f64>(nr, Par::Seq, Default::default()),
            ReducedSystemKind::Sparse => faer::dyn_stack::StackReq::EMPTY,
        })
        .map_err(|_| EngineError::Linear("out of memory for the reduced system".into()))?;
        let sums = blocks.iter().map(|b| vec![0.0; kept_dim[b.r1] * kept_dim[b.r2]]).collect();
        Ok(Self {
            n: full.n,
            kind,
            kept_full_offset,
            kept_offset,
            kept_dim,
            nr,
            eliminated,
            blocks,
            col_ptr,
            values: vec![0.0; nvalues],
            sums,
            sparse,
            dense_mem,
            reduced_rhs: vec![0.0; nr],
            factorized: false,
        })
    }

    /// Scalar dimension of the reduced system.
    pub fn reduced_dimension(&self) -> usize {
        self.nr
    }

    /// Number of eliminated blocks.
    pub fn eliminated_blocks(&self) -> usize {
        self.eliminated.len()
    }

    /// How the reduced system is factorized.
    pub fn kind(&self) -> ReducedSystemKind {
        self.kind
    }

    /// Stored values of the reduced system's factor (dense: `nr²`; sparse: non-zeros of `L`).
    pub fn factor_nnz(&self) -> usize {
        match &self.sparse {
            Some((_, c)) => c.factor_nnz(),
            None => self.nr * self.nr,
        }
    }

    /// Forms and factorizes the Schur complement of the (damped) full matrix whose upper-CSC
    /// values are `h` in the pattern `full`. `Err(column)` names a scalar column of the full
    /// system where positive definiteness failed.
    pub fn factorize(&mut self, full: &BlockStructure, h: &[f64]) -> Result<(), usize> {
        self.factorized = false;
        let cp = &full.col_ptr;
        // Phase 1, per landmark: D⁻¹, H_cp copies, W = H_cp D⁻¹.
        let kept_dim = &self.kept_dim;
        self.eliminated.par_iter_mut().with_min_len(64).for_each(|e| {
            let d = e.dim;
            e.ok = false;
            let read = |r: usize, c: usize| h[cp[e.offset + c.max(r)] + e.diag_slot + c.min(r)];
            if d == 3 {
                let dm = nalgebra::Matrix3::from_fn(read);
                let Some(chol) = dm.cholesky() else { return };
                let inv = chol.inverse();
                if inv.iter().any(|x| !x.is_finite()) {
                    return;
                }
                e.dinv.copy_from_slice(inv.as_slice());
            } else {
                let dm = DMatrix::<f64>::from_fn(d, d, read);
                let Some(chol) = dm.cholesky() else { return };
                let inv = chol.inverse();
                if inv.iter().any(|x| !x.is_finite()) {
                    return;
                }
                e.dinv.copy_from_slice(inv.as_slice());
            }
            for (li, l) in e.links.iter().enumerate() {
                let dc = kept_dim[l.kept];
                let off = e.link_off[li];
                let hcp = &mut e.hcp[off..off + dc * d];
                if l.loc.transposed {
                    // Stored as H_pc: column r of it holds H_cp(r, 0..d) contiguously.
                    for r in 0..dc {
                        let base = cp[l.loc.col0 + r] + l.loc.slot;
                        for (c, x) in h[base..base + d].iter().enumerate() {
                            hcp[c * dc + r] = *x;
                        }
                    }
                } else {
                    for (c, col) in hcp.chunks_exact_mut(dc).enumerate() {
                        let base = cp[l.loc.col0 + c] + l.loc.slot;
                        col.copy_from_slice(&h[base..base + dc]);
                    }
                }
                // W = H_cp D⁻¹, column by column: W(:, c) = Σ_q H_cp(:, q) D⁻¹(q, c).
                let w = &mut e.w[off..off + dc * d];
                w.iter_mut().for_each(|x| *x = 0.0);
                for (c, w_c) in w.chunks_exact_mut(dc).enumerate() {
                    for (q, h_q) in hcp.chunks_exact(dc).enumerate() {
                        let a = e.dinv[c * d + q];
                        for (o, x) in w_c.iter_mut().zip(h_q) {
                            *o += x * a;
                        }
                    }
                }
            }
            e.ok = true;
        });
        if let Some(e) = self.eliminated.iter().find(|e| !e.ok) {
            return Err(e.offset);
        }
        // Phase 2, per reduced block: H_c1c2 − Σ_p W_c1p H_pc2 (upper part of diagonal blocks).
        let (eliminated, kept_dim) = (&self.eliminated, &self.kept_dim);
        self.blocks.par_iter().zip(self.sums.par_iter_mut()).with_min_len(4).for_each(|(b, out)| {
            let (d1, d2) = (kept_dim[b.r1], kept_dim[b.r2]);
            out.iter_mut().for_each(|x| *x = 0.0);
            if let Some(loc) = b.full {
                for c in 0..d2 {
                    let rows = if b.r1 == b.r2 { c + 1 } else { d1 };
                    for r in 0..rows {
                        out[c * d1 + r] = read_block(cp, h, loc, r, c);
                    }
                }
            }
            for &(ei, la, lb) in &b.terms {
                let e = &eliminated[ei as usize];
                let d = e.dim;
                let w = &e.w[e.link_off[la as usize]..e.link_off[la as usize] + d1 * d];
                let hb = &e.hcp[e.link_off[lb as usize]..e.link_off[lb as usize] + d2 * d];
                subtract_w_ht(out, w, hb, d1, d2, d);
            }
        });
        if self.kind == ReducedSystemKind::Dense {
            self.values.iter_mut().for_each(|x| *x = 0.0);
        }
        for (b, s) in self.blocks.iter().zip(&self.sums) {
            let (d1, d2) = (self.kept_dim[b.r1], self.kept_dim[b.r2]);
            let o2 = self.kept_offset[b.r2];
            for c in 0..d2 {
                let rows = if b.r1 == b.r2 { c + 1 } else { d1 };
                let base = self.col_ptr[o2 + c] + b.slot;
                self.values[base..base + rows].copy_from_slice(&s[c * d1..c * d1 + rows]);
            }
        }
        // Phase 3: factorize S.
        let reduced_col = match self.kind {
            ReducedSystemKind::Sparse => {
                let (s, chol) = self.sparse.as_mut().expect("sparse reduced system");
                chol.factorize(s, &self.values).err()
            }
            ReducedSystemKind::Dense => {
                let nr = self.nr;
                // The upper triangle in column-major order is the lower triangle of the
                // row-major view, which is what faer's dense LLT reads and writes.
                let a = MatMut::from_column_major_slice_mut(&mut self.values, nr, nr).transpose_mut();
                match cholesky_in_place(
                    a,
                    LltRegularization::default(),
                    Par::Seq,
                    MemStack::new(&mut self.dense_mem),
                    Default::default(),
                ) {
                    Ok(_) => None,
                    Err(faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index }) => Some(index),
                }
            }
        };
        if let Some(col) = reduced_col {
            // Map a reduced scalar column back to the full system.
            let rb = self.kept_offset.partition_point(|&o| o <= col).saturating_sub(1);
            return Err(self.kept_full_offset[rb] + (col - self.kept_offset[rb]).min(self.kept_dim[rb] - 1));
        }
        self.factorized = true;
        Ok(())
    }

    /// Solves `H x = rhs` in place (full ordering) with the last factorization.
    pub fn solve_in_place(&mut self, rhs: &mut [f64]) {
        assert!(self.factorized, "solve before a successful factorization");
        debug_assert_eq!(rhs.len(), self.n);
        // Reduced right-hand side: r_c − Σ_p W_cp r_p.
        for (rb, (&fo, &d)) in self.kept_full_offset.iter().zip(&self.kept_dim).enumerate() {
            let o = self.kept_offset[rb];
            self.reduced_rhs[o..o + d].copy_from_slice(&rhs[fo..fo + d]);
        }
        for e in &self.eliminated {
            let d = e.dim;
            let rp = &rhs[e.offset..e.offset + d];
            for (li, l) in e.links.iter().enumerate() {
                let dc = self.kept_dim[l.kept];
                let o = self.kept_offset[l.kept];
                let w = &e.w[e.link_off[li]..e.link_off[li] + dc * d];
                for (q, rq) in rp.iter().enumerate() {
                    for r in 0..dc {
                        self.reduced_rhs[o + r] -= w[q * dc + r] * rq;
                    }
                }
            }
        }
        match self.kind {
            ReducedSystemKind::Sparse => {
                let (_, chol) = self.sparse.as_mut().expect("sparse reduced system");
                chol.solve_in_place(&mut self.reduced_rhs);
            }
            ReducedSystemKind::Dense => {
                let nr = self.nr;
                let l = MatRef::from_column_major_slice(&self.values, nr, nr).transpose();
                let x = MatMut::from_column_major_slice_mut(&mut self.reduced_rhs, nr, 1);
                solve_in_place_with_conj(l, Conj::No, x, Par::Seq, MemStack::new(&mut []));
            }
        }
        // Back-substitution, landmark by landmark: δp = D⁻¹ (r_p − Σ_c H_pc δc).
        let (kept_offset, kept_dim, dc_sol) = (&self.kept_offset, &self.kept_dim, &self.reduced_rhs);
        let mut tmp = [0.0f64; 16];
        for e in &self.eliminated {
            let d = e.dim;
            let mut t: Vec<f64>;
            let buf: &mut [f64] = if d <= 16 {
                &mut tmp[..d]
            } else {
                t = vec![0.0; d];
                &mut t
            };
            buf.copy_from_slice(&rhs[e.offset..e.offset + d]);
            for (li, l) in e.links.iter().enumerate() {
                let dc = kept_dim[l.kept];
                let o = kept_offset[l.kept];
                let hcp = &e.hcp[e.link_off[li]..e.link_off[li] + dc * d];
                for (q, bq) in buf.iter_mut().enumerate() {
                    let col = &hcp[q * dc..(q + 1) * dc];
                    *bq -= col.iter().zip(&dc_sol[o..o + dc]).map(|(a, b)| a * b).sum::<f64>();
                }
            }
            for r in 0..d {
                let mut s = 0.0;
                for (q, bq) in buf.iter().enumerate() {
                    s += e.dinv[q * d + r] * bq;
                }
                rhs[e.offset + r] = s;
            }
        }
        for (rb, (&fo, &d)) in self.kept_full_offset.iter().zip(&self.kept_dim).enumerate() {
            let o = self.kept_offset[rb];
            rhs[fo..fo + d].copy_from_slice(&self.reduced_rhs[o..o + d]);
        }
    }

    /// Solves for `k` right-hand sides stored column-major in `rhs` (`n × k`).
    pub fn solve_many_in_place(&mut self, rhs: &mut [f64], k: usize) {
        let n = self.n;
        for j in 0..k {
            self.solve_in_place(&mut rhs[j * n..(j + 1) * n]);
        }
    }
}

/// `out (d1 × d2) −= W (d1 × d) · Hᵀ` with `H` stored `d2 × d`, all column-major. Whole
/// blocks (also on the diagonal, where only the upper part is kept afterwards), so that the
/// inner loops have fixed lengths and vectorize; `d = 3` (points) has its own kernel.
#[inline]
fn subtract_w_ht(out: &mut [f64], w: &[f64], h: &[f64], d1: usize, d2: usize, d: usize) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        let done = unsafe { subtract_w_ht_fixed_avx2(out, w, h, d1, d2, d) };
        if done {
            return;
        }
    }
    match (d1, d2, d) {
        (9, 9, 3) => return subtract_w_ht_fixed::<9, 9, 3>(out, w, h),
        (6, 6, 3) => return subtract_w_ht_fixed::<6, 6, 3>(out, w, h),
        (9, 6, 3) => return subtract_w_ht_fixed::<9, 6, 3>(out, w, h),
        (6, 9, 3) => return subtract_w_ht_fixed::<6, 9, 3>(out, w, h),
        _ => {}
    }
    if d == 3 {
        let (w0, rest) = w.split_at(d1);
        let (w1, w2) = rest.split_at(d1);
        let (h0, rest) = h.split_at(d2);
        let (h1, h2) = rest.split_at(d2);
        for (c, out_c) in out.chunks_exact_mut(d1).enumerate() {
            let (a0, a1, a2) = (h0[c], h1[c], h2[c]);
            for (((o, x0), x1), x2) in out_c.iter_mut().zip(w0).zip(w1).zip(&w2[..d1]) {
                *o -= x0 * a0 + x1 * a1 + x2 * a2;
            }
        }
    } else {
        for (c, out_c) in out.chunks_exact_mut(d1).enumerate() {
            for (w_q, h_q) in w.chunks_exact(d1).zip(h.chunks_exact(d2)) {
                let a = h_q[c];
                for (o, x) in out_c.iter_mut().zip(w_q) {
                    *o -= x * a;
                }
            }
        }
    }
}

/// The fixed-size kernels compiled for AVX2 (the same operations in the same order, so the
/// results are bit-identical to the portable build; the compiler only packs independent
/// entries into wider registers). Returns `false` for sizes without a fixed kernel.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn subtract_w_ht_fixed_avx2(out: &mut [f64], w: &[f64], h: &[f64], d1: usize, d2: usize, d: usize) -> bool {
    match (d1, d2, d) {
        (9, 9, 3) => subtract_w_ht_fixed::<9, 9, 3>(out, w, h),
        (6, 6, 3) => subtract_w_ht_fixed::<6, 6, 3>(out, w, h),
        (9, 6, 3) => subtract_w_ht_fixed::<9, 6, 3>(out, w, h),
        (6, 9, 3) => subtract_w_ht_fixed::<6, 9, 3>(out, w, h),
        _ => return false,
    }
    true
}

/// [`subtract_w_ht`] for sizes known at compile time (cameras of 9 or poses of 6 against
/// points of 3): constant loop bounds, which the compiler unrolls and vectorizes.
#[inline(always)]
fn subtract_w_ht_fixed<const D1: usize, const D2: usize, const D: usize>(out: &mut [f64], w: &[f64], h: &[f64]) {
    let out = &mut out[..D1 * D2];
    let w = &w[..D1 * D];
    let h = &h[..D2 * D];
    if D == 3 {
        let (w0, w1, w2) = (&w[..D1], &w[D1..2 * D1], &w[2 * D1..3 * D1]);
        for c in 0..D2 {
            let (a0, a1, a2) = (h[c], h[D2 + c], h[2 * D2 + c]);
            let o = &mut out[c * D1..c * D1 + D1];
            for r in 0..D1 {
                o[r] -= w0[r] * a0 + w1[r] * a1 + w2[r] * a2;
            }
        }
        return;
    }
    for c in 0..D2 {
        let mut col = [0.0f64; D1];
        for q in 0..D {
            let a = h[q * D2 + c];
            let wq = &w[q * D1..q * D1 + D1];
            for r in 0..D1 {
                col[r] += wq[r] * a;
            }
        }
        let o = &mut out[c * D1..c * D1 + D1];
        for r in 0..D1 {
            o[r] -= col[r];
        }
    }
}

/// Entry `(r, c)` of the block at `loc` of the upper-CSC matrix `h`.
#[inline]
fn read_block(col_ptr: &[usize], h: &[f64], loc: BlockLoc, r: usize, c: usize) -> f64 {
    if loc.transposed {
        h[col_ptr[loc.col0 + r] + loc.slot + c]
    } else {
        h[col_ptr[loc.col0 + c] + loc.slot + r]
    }
}
