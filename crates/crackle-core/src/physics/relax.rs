//! Stress relaxation (thesis §4.1, eqs. 4.1–4.7): passes over contiguous arrays.
//!
//! One explicit step, two passes: over the nodes, the node force F_n = Σ_j f_j summed over
//! the node's corners (CSR) with each corner force f_j = −A E σ b_j (eq. 3.1, reduced)
//! computed where it is summed — the gather formulation: no per-corner force array is
//! written and read back (144 of the 368 bytes per triangle-step the earlier scheme moved),
//! and no scattered adds, so the result is independent of the thread count — then the
//! virtual displacement Δp_n = Δt F_n (eq. 4.1; zero at fixed nodes); over the faces, the
//! stress update σ += ½(L + Lᵀ) with L = Eᵀ Σ_j Δp_j b_jᵀ, the linearised Green strain that
//! eq. 4.6 intends (stress = strain, constant 1). The corner forces and their order of
//! summation are those of the earlier scheme, so the results are the same bit for bit.

use super::element::Element;
use crate::math::Sym2;
use rayon::prelude::*;

/// Node → corner lists (corner c = 3f + j), rebuilt once per iteration after cracking.
#[derive(Clone, Debug, Default)]
pub struct Csr {
    pub start: Vec<u32>,
    pub corners: Vec<u32>,
}

impl Csr {
    pub fn build(face_vertices: &[u32], n_vertices: usize) -> Csr {
        let mut start = vec![0u32; n_vertices + 1];
        for &v in face_vertices {
            start[v as usize + 1] += 1;
        }
        for i in 0..n_vertices {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut corners = vec![0u32; face_vertices.len()];
        for (c, &v) in face_vertices.iter().enumerate() {
            corners[fill[v as usize] as usize] = c as u32;
            fill[v as usize] += 1;
        }
        Csr { start, corners }
    }
    #[inline]
    pub fn of(&self, v: usize) -> &[u32] {
        &self.corners[self.start[v] as usize..self.start[v + 1] as usize]
    }
    pub fn n_vertices(&self) -> usize {
        self.start.len() - 1
    }
}

const CHUNK: usize = 1024;

/// Node forces F_n = Σ over the node's corners of f_j (eq. 3.1, computed in place from the
/// corner's face), then Δp_n = Δt F_n (zero where fixed); also accumulates the widening
/// displacement D_n += γ F_n (eq. 6.2) when `disp` is given.
#[allow(clippy::too_many_arguments)]
pub fn gather(
    csr: &Csr,
    el: &[Element],
    sigma: &[Sym2],
    fixed: &[bool],
    dt: f64,
    gamma: f64,
    dp: &mut [[f64; 3]],
    disp: Option<&mut [[f64; 3]]>,
) {
    gather_constrained(csr, el, sigma, fixed, &[], dt, gamma, dp, disp);
}

/// `gather` with sliding nodes: node v's force loses its components along the unit
/// normals `slide[v]` (zero vectors: none), so it moves along the outline only (§4.1, a
/// roller); nodes past the end of `slide` are unconstrained.
#[allow(clippy::too_many_arguments)]
pub fn gather_constrained(
    csr: &Csr,
    el: &[Element],
    sigma: &[Sym2],
    fixed: &[bool],
    slide: &[[[f64; 3]; 2]],
    dt: f64,
    gamma: f64,
    dp: &mut [[f64; 3]],
    disp: Option<&mut [[f64; 3]]>,
) {
    let node_force = |v: usize| {
        let mut f = [0.0; 3];
        if !fixed[v] {
            for &c in csr.of(v) {
                let face = (c / 3) as usize;
                let x = super::stress::corner_force(&el[face], &sigma[face], (c % 3) as usize);
                f[0] += x[0];
                f[1] += x[1];
                f[2] += x[2];
            }
            if let Some(normals) = slide.get(v) {
                for m in normals {
                    let d = f[0] * m[0] + f[1] * m[1] + f[2] * m[2];
                    f[0] -= d * m[0];
                    f[1] -= d * m[1];
                    f[2] -= d * m[2];
                }
            }
        }
        f
    };
    match disp {
        Some(disp) => dp
            .par_chunks_mut(CHUNK)
            .zip(disp.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(ci, (dc, pc))| {
                for (k, (d, p)) in dc.iter_mut().zip(pc.iter_mut()).enumerate() {
                    let f = node_force(ci * CHUNK + k);
                    for i in 0..3 {
                        p[i] += gamma * f[i];
                        d[i] = dt * f[i];
                    }
                }
            }),
        None => dp.par_chunks_mut(CHUNK).enumerate().for_each(|(ci, dc)| {
            for (k, d) in dc.iter_mut().enumerate() {
                let f = node_force(ci * CHUNK + k);
                *d = [dt * f[0], dt * f[1], dt * f[2]];
            }
        }),
    }
}

/// σ += ½(L + Lᵀ), L = Σ_j (Eᵀ Δp_j) b_jᵀ (eqs. 4.5–4.7, linearised).
pub fn apply_strain(el: &[Element], face_vertices: &[u32], dp: &[[f64; 3]], sigma: &mut [Sym2]) {
    sigma
        .par_chunks_mut(CHUNK)
        .enumerate()
        .for_each(|(ci, chunk)| {
            for (k, s) in chunk.iter_mut().enumerate() {
                let f = ci * CHUNK + k;
                let e = &el[f];
                let (mut lxx, mut lxy, mut lyx, mut lyy) = (0.0, 0.0, 0.0, 0.0);
                for j in 0..3 {
                    let d = dp[face_vertices[3 * f + j] as usize];
                    let qx = e.u[0] * d[0] + e.u[1] * d[1] + e.u[2] * d[2];
                    let qy = e.v[0] * d[0] + e.v[1] * d[1] + e.v[2] * d[2];
                    let b = e.b[j];
                    lxx += qx * b[0];
                    lxy += qx * b[1];
                    lyx += qy * b[0];
                    lyy += qy * b[1];
                }
                s[0] += lxx;
                s[1] += 0.5 * (lxy + lyx);
                s[2] += lyy;
            }
        });
}

/// Why `Relaxer::run` stopped before its last step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RelaxStop {
    /// A stop was requested (`crate::error::request_stop`).
    Interrupted,
    /// max |σ| over the faces exceeded the bound (or became non-finite) after `step` steps.
    Diverged { step: u32, max_abs: f64 },
}

/// Steps between two checks of max |σ| against the divergence bound.
const CHECK_EVERY: u32 = 64;

/// The largest |component| of any face's stress (NaN if one is NaN).
pub fn max_abs(sigma: &[Sym2]) -> f64 {
    sigma
        .par_chunks(CHUNK)
        .map(|c| {
            c.iter().fold(0.0f64, |m, s| {
                let a = s[0].abs().max(s[1].abs()).max(s[2].abs());
                if a.is_nan() || m.is_nan() {
                    f64::NAN
                } else {
                    m.max(a)
                }
            })
        })
        .reduce(
            || 0.0,
            |a, b| {
                if a.is_nan() || b.is_nan() {
                    f64::NAN
                } else {
                    a.max(b)
                }
            },
        )
}

/// Faces per block of the packed layout: the lanes the face pass computes side by side (one
/// 256-bit vector of doubles).
pub const LANES: usize = 4;
const L: usize = LANES;
/// Blocks per tile (256 faces): a sweep computes a tile's corner forces, then sums the
/// forces of the nodes whose last face is in the tile while those forces are still in L1.
const TILE: usize = 64;
/// Blocks per parallel task of packing and unpacking.
const BLOCK_CHUNK: usize = 256;

/// `LANES` faces' elements and stress, component by component (structure of arrays within
/// the block), with their corner vertices and the CSR slots of their corners: all the face
/// pass reads and writes of a face but the displacements it gathers.
#[derive(Clone, Copy, Default)]
#[repr(C, align(64))]
struct Block {
    u: [[f64; L]; 3],
    v: [[f64; L]; 3],
    area: [f64; L],
    /// b[j][l][lane]
    b: [[[f64; L]; 2]; 3],
    /// σ[k][lane]
    s: [[f64; L]; 3],
    /// fv[j][lane]: corner j's vertex.
    fv: [[u32; L]; 3],
    /// slot[j][lane]: corner j's place in the corner forces, in its node's run
    /// (`Relaxer::run_at`) at the corner's rank in the node's CSR list (padding: slot 0).
    slot: [[u32; L]; 3],
}

/// The corner forces ([x, y, z] each, 24 B: the AVX2 pass stores its rows by a masked
/// write), one run of slots per node in its CSR order, written by the face pass at each
/// corner's own slot.
#[derive(Clone, Copy)]
struct ForceSlots(*mut [f64; 3]);
// SAFETY: every corner has its own slot (the nodes' runs do not overlap and a run holds its
// node's corners at their ranks; padding lanes share slot 0, which no run holds: padding is
// all in the last block, which one task handles), so concurrent tasks never write the same
// place, and nothing reads the slots while the face pass runs.
unsafe impl Send for ForceSlots {}
unsafe impl Sync for ForceSlots {}

/// Where the node pass writes: Δp (`Relaxer::dp_next`) and the widening displacement D.
#[derive(Clone, Copy)]
struct NodeOut(*mut [f64; 4], Option<*mut [f64; 3]>);
// SAFETY: each node is summed by exactly one task (`Relaxer::schedule`), which alone writes
// its two entries; nothing else reads them during the sweep.
unsafe impl Send for NodeOut {}
unsafe impl Sync for NodeOut {}

impl NodeOut {
    /// (A method, so that closures capture the whole `Sync` wrapper, not its raw fields.)
    fn get(self) -> (*mut [f64; 4], Option<*mut [f64; 3]>) {
        (self.0, self.1)
    }
}

impl ForceSlots {
    fn get(self) -> *mut [f64; 3] {
        self.0
    }
}

/// The face pass over one task's blocks, portable code: σ += ½(L + Lᵀ) from Δp (when
/// `strain`), then the corner forces f_j = −A E σ b_j of the new σ (when `forces`). Per lane
/// the operations and their order are exactly those of `apply_strain` and
/// `stress::corner_force`.
fn face_blocks_portable(
    blocks: &mut [Block],
    fc: ForceSlots,
    dp: &[[f64; 4]],
    strain: bool,
    forces: bool,
) {
    for e in blocks.iter_mut() {
        for l in 0..L {
            if strain {
                let (mut lxx, mut lxy, mut lyx, mut lyy) = (0.0, 0.0, 0.0, 0.0);
                for j in 0..3 {
                    let d = dp[e.fv[j][l] as usize];
                    let qx = e.u[0][l] * d[0] + e.u[1][l] * d[1] + e.u[2][l] * d[2];
                    let qy = e.v[0][l] * d[0] + e.v[1][l] * d[1] + e.v[2][l] * d[2];
                    let (b0, b1) = (e.b[j][0][l], e.b[j][1][l]);
                    lxx += qx * b0;
                    lxy += qx * b1;
                    lyx += qy * b0;
                    lyy += qy * b1;
                }
                e.s[0][l] += lxx;
                e.s[1][l] += 0.5 * (lxy + lyx);
                e.s[2][l] += lyy;
            }
            if forces {
                let a = -(e.area[l]);
                let (s0, s1, s2) = (e.s[0][l], e.s[1][l], e.s[2][l]);
                for j in 0..3 {
                    let (b0, b1) = (e.b[j][0][l], e.b[j][1][l]);
                    let x = a * (s0 * b0 + s1 * b1);
                    let y = a * (s1 * b0 + s2 * b1);
                    let f = [
                        e.u[0][l] * x + e.v[0][l] * y,
                        e.u[1][l] * x + e.v[1][l] * y,
                        e.u[2][l] * x + e.v[2][l] * y,
                    ];
                    // SAFETY: `pack` bounds every slot by the buffer; slots are disjoint
                    // between corners (`ForceSlots`).
                    unsafe { *fc.0.add(e.slot[j][l] as usize) = f };
                }
            }
        }
    }
}

/// `face_blocks_portable` in AVX2 intrinsics, one block per 256-bit vector: the same IEEE
/// operations in the same order per lane (multiplies and adds, no FMA, which would round once
/// where the portable code rounds twice), so the same results bit for bit.
///
/// # Safety
/// The CPU must have AVX2; `dp` must hold every vertex the blocks name, `fc` every slot.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn face_blocks_avx2(
    blocks: &mut [Block],
    fc: ForceSlots,
    dp: &[[f64; 4]],
    strain: bool,
    forces: bool,
) {
    use std::arch::x86_64::*;
    let ld = |x: &[f64; L]| _mm256_loadu_pd(x.as_ptr());
    let half = _mm256_set1_pd(0.5);
    let zero = _mm256_setzero_pd();
    let sign = _mm256_set1_pd(-0.0);
    let xyz = _mm256_set_epi64x(0, -1, -1, -1);
    let dpp = dp.as_ptr();
    for e in blocks.iter_mut() {
        let (u0, u1, u2) = (ld(&e.u[0]), ld(&e.u[1]), ld(&e.u[2]));
        let (v0, v1, v2) = (ld(&e.v[0]), ld(&e.v[1]), ld(&e.v[2]));
        let (mut s0, mut s1, mut s2) = (ld(&e.s[0]), ld(&e.s[1]), ld(&e.s[2]));
        if strain {
            let (mut lxx, mut lxy, mut lyx, mut lyy) = (zero, zero, zero, zero);
            for j in 0..3 {
                // rows [x, y, z, 0] of the corner's four vertices, transposed to x, y, z
                let fv = &e.fv[j];
                let r0 = _mm256_loadu_pd(dpp.add(fv[0] as usize) as *const f64);
                let r1 = _mm256_loadu_pd(dpp.add(fv[1] as usize) as *const f64);
                let r2 = _mm256_loadu_pd(dpp.add(fv[2] as usize) as *const f64);
                let r3 = _mm256_loadu_pd(dpp.add(fv[3] as usize) as *const f64);
                let t0 = _mm256_unpacklo_pd(r0, r1);
                let t1 = _mm256_unpackhi_pd(r0, r1);
                let t2 = _mm256_unpacklo_pd(r2, r3);
                let t3 = _mm256_unpackhi_pd(r2, r3);
                let dx = _mm256_permute2f128_pd(t0, t2, 0x20);
                let dy = _mm256_permute2f128_pd(t1, t3, 0x20);
                let dz = _mm256_permute2f128_pd(t0, t2, 0x31);
                let qx = _mm256_add_pd(
                    _mm256_add_pd(_mm256_mul_pd(u0, dx), _mm256_mul_pd(u1, dy)),
                    _mm256_mul_pd(u2, dz),
                );
                let qy = _mm256_add_pd(
                    _mm256_add_pd(_mm256_mul_pd(v0, dx), _mm256_mul_pd(v1, dy)),
                    _mm256_mul_pd(v2, dz),
                );
                let (b0, b1) = (ld(&e.b[j][0]), ld(&e.b[j][1]));
                lxx = _mm256_add_pd(lxx, _mm256_mul_pd(qx, b0));
                lxy = _mm256_add_pd(lxy, _mm256_mul_pd(qx, b1));
                lyx = _mm256_add_pd(lyx, _mm256_mul_pd(qy, b0));
                lyy = _mm256_add_pd(lyy, _mm256_mul_pd(qy, b1));
            }
            s0 = _mm256_add_pd(s0, lxx);
            s1 = _mm256_add_pd(s1, _mm256_mul_pd(half, _mm256_add_pd(lxy, lyx)));
            s2 = _mm256_add_pd(s2, lyy);
            _mm256_storeu_pd(e.s[0].as_mut_ptr(), s0);
            _mm256_storeu_pd(e.s[1].as_mut_ptr(), s1);
            _mm256_storeu_pd(e.s[2].as_mut_ptr(), s2);
        }
        if forces {
            let a = _mm256_xor_pd(ld(&e.area), sign);
            for j in 0..3 {
                let (b0, b1) = (ld(&e.b[j][0]), ld(&e.b[j][1]));
                let x = _mm256_mul_pd(
                    a,
                    _mm256_add_pd(_mm256_mul_pd(s0, b0), _mm256_mul_pd(s1, b1)),
                );
                let y = _mm256_mul_pd(
                    a,
                    _mm256_add_pd(_mm256_mul_pd(s1, b0), _mm256_mul_pd(s2, b1)),
                );
                let fx = _mm256_add_pd(_mm256_mul_pd(u0, x), _mm256_mul_pd(v0, y));
                let fy = _mm256_add_pd(_mm256_mul_pd(u1, x), _mm256_mul_pd(v1, y));
                let fz = _mm256_add_pd(_mm256_mul_pd(u2, x), _mm256_mul_pd(v2, y));
                // transpose to one [x, y, z, 0] row per lane
                let t0 = _mm256_unpacklo_pd(fx, fy);
                let t1 = _mm256_unpackhi_pd(fx, fy);
                let t2 = _mm256_unpacklo_pd(fz, zero);
                let t3 = _mm256_unpackhi_pd(fz, zero);
                let slot = &e.slot[j];
                let out = |k: usize| fc.0.add(slot[k] as usize) as *mut f64;
                // [x, y, z] of each row: its slot holds 3 doubles (24 B)
                _mm256_maskstore_pd(out(0), xyz, _mm256_permute2f128_pd(t0, t2, 0x20));
                _mm256_maskstore_pd(out(1), xyz, _mm256_permute2f128_pd(t1, t3, 0x20));
                _mm256_maskstore_pd(out(2), xyz, _mm256_permute2f128_pd(t0, t2, 0x31));
                _mm256_maskstore_pd(out(3), xyz, _mm256_permute2f128_pd(t1, t3, 0x31));
            }
        }
    }
}

/// Runs the face pass on one task's blocks with AVX2 where the CPU has it (checked at run
/// time: the same binary runs anywhere, with the same results).
fn face_blocks(
    blocks: &mut [Block],
    fc: ForceSlots,
    dp: &[[f64; 4]],
    strain: bool,
    forces: bool,
    simd: bool,
) {
    #[cfg(target_arch = "x86_64")]
    if simd && std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above); `pack` checked the vertices and
        // slots against `dp` and `fc`.
        return unsafe { face_blocks_avx2(blocks, fc, dp, strain, forces) };
    }
    let _ = simd;
    face_blocks_portable(blocks, fc, dp, strain, forces)
}

/// A sweep's order (`Relaxer::run`, and the separation refresh): faces in parts of whole
/// blocks, one per thread, each cut into tiles of `TILE` blocks (`TILE_FACES` faces); per
/// tile the nodes summed right after its faces, those whose last face (CSR corners ascend)
/// is in the tile and whose first face is in the same part; the nodes whose faces lie in two
/// parts are summed after the parts. No result depends on the cut: every node sums the same
/// corner terms in the same order wherever it is summed.
#[derive(Clone, Debug, Default)]
pub struct Schedule {
    part_blocks: usize,
    tiles_per_part: usize,
    /// `tile_nodes[tile_start[t]..tile_start[t + 1]]`: tile t's nodes; the last range: the
    /// nodes spanning two parts.
    tile_start: Vec<u32>,
    tile_nodes: Vec<u32>,
    key: Vec<u32>,
}

/// Faces per tile.
pub const TILE_FACES: usize = TILE * L;

impl Schedule {
    /// The schedule of `nf` faces on the CSR's nodes for `parts` threads.
    pub fn build(&mut self, csr: &Csr, nf: usize, parts: usize) {
        let nb = nf.div_ceil(L);
        let parts = parts.clamp(1, nb.max(1));
        let pb = nb.div_ceil(parts).max(1);
        let tpp = pb.div_ceil(TILE);
        let nparts = nb.div_ceil(pb);
        let ntiles = nparts * tpp;
        let tile_of = |f: usize| {
            let blk = f / L;
            (blk / pb) * tpp + (blk % pb) / TILE
        };
        let nv = csr.n_vertices();
        let mut key = std::mem::take(&mut self.key);
        key.clear();
        key.resize(nv, ntiles as u32);
        for (v, k) in key.iter_mut().enumerate() {
            let (a, b) = (csr.start[v] as usize, csr.start[v + 1] as usize);
            if a < b {
                let first = (csr.corners[a] / 3) as usize;
                let last = (csr.corners[b - 1] / 3) as usize;
                if first / L / pb == last / L / pb {
                    *k = tile_of(last) as u32;
                }
            }
        }
        self.tile_start.clear();
        self.tile_start.resize(ntiles + 2, 0);
        for &k in &key {
            self.tile_start[k as usize + 1] += 1;
        }
        for t in 0..=ntiles {
            self.tile_start[t + 1] += self.tile_start[t];
        }
        self.tile_nodes.resize(nv, 0);
        for (v, &k) in key.iter().enumerate() {
            let at = &mut self.tile_start[k as usize];
            self.tile_nodes[*at as usize] = v as u32;
            *at += 1;
        }
        // each start moved on to the next one's: shift back
        self.tile_start.copy_within(0..=ntiles, 1);
        self.tile_start[0] = 0;
        self.key = key;
        self.part_blocks = pb;
        self.tiles_per_part = tpp;
    }

    /// Faces per part (the last part may have fewer).
    pub fn part_faces(&self) -> usize {
        self.part_blocks * L
    }

    /// The tile number of part p's i-th tile.
    pub fn tile(&self, p: usize, i: usize) -> usize {
        p * self.tiles_per_part + i
    }

    /// The nodes tile t sums.
    pub fn tile_nodes(&self, t: usize) -> &[u32] {
        &self.tile_nodes[self.tile_start[t] as usize..self.tile_start[t + 1] as usize]
    }

    /// The "tile" of the nodes spanning two parts (`tile_nodes(spanning())`).
    pub fn spanning(&self) -> usize {
        self.tile_start.len() - 2
    }
}

/// What the first sweep of a run packs into the blocks, tile by tile (the tile is then in
/// cache for its face pass): everything (`el`: a fresh layout), or the stress alone (a kept
/// layout, whose elements, vertices and slots are up to date).
#[derive(Clone, Copy)]
struct Fill<'a> {
    el: Option<&'a [Element]>,
    face_vertices: &'a [u32],
    sigma: &'a [Sym2],
    slot_of: &'a [u32],
}

/// Face f's lane l of a block: its element, corner vertices and slots (not its stress).
#[inline]
fn fill_lane(b: &mut Block, l: usize, e: &Element, fv: [u32; 3], slot: [u32; 3]) {
    for i in 0..3 {
        b.u[i][l] = e.u[i];
        b.v[i][l] = e.v[i];
        b.fv[i][l] = fv[i];
        b.slot[i][l] = slot[i];
    }
    b.area[l] = e.area;
    for j in 0..3 {
        b.b[j][0][l] = e.b[j][0];
        b.b[j][1][l] = e.b[j][1];
    }
}

impl Fill<'_> {
    /// Block `blk`: the faces' stress, and for a fresh layout their elements, vertices and
    /// slots; a padded last block gets empty faces (zero area, gradients and stress, vertex
    /// 0, slot 0).
    #[inline]
    fn block(&self, b: &mut Block, blk: usize) {
        let nf = self.sigma.len();
        let f0 = blk * L;
        if let Some(el) = self.el {
            if f0 + L > nf {
                *b = Block::default();
            }
            for l in 0..L.min(nf - f0) {
                let f = f0 + l;
                let c = 3 * f;
                let fv = &self.face_vertices[c..c + 3];
                let slot = &self.slot_of[c..c + 3];
                fill_lane(
                    b,
                    l,
                    &el[f],
                    [fv[0], fv[1], fv[2]],
                    [slot[0], slot[1], slot[2]],
                );
            }
        }
        for l in 0..L.min(nf - f0) {
            for (i, &x) in self.sigma[f0 + l].iter().enumerate() {
                b.s[i][l] = x;
            }
        }
    }
}

/// The caller's stress, written back by the last sweep of a run, face by face.
#[derive(Clone, Copy)]
struct StressOut(*mut Sym2, usize);
// SAFETY: each face is written by the one task whose part holds it.
unsafe impl Send for StressOut {}
unsafe impl Sync for StressOut {}
impl StressOut {
    /// Writes back the first faces of `blocks`, block `blk0` on (faces past the end skipped).
    fn write(self, blocks: &[Block], blk0: usize) {
        let (ptr, nf) = (self.0, self.1);
        for (k, b) in blocks.iter().enumerate() {
            for l in 0..L {
                let f = (blk0 + k) * L + l;
                if f < nf {
                    // SAFETY: f < nf = the slice's length; faces are disjoint between tasks.
                    unsafe { *ptr.add(f) = [b.s[0][l], b.s[1][l], b.s[2][l]] };
                }
            }
        }
    }
}

/// Scratch buffers for relaxation, and the sliding nodes' constraints.
pub struct Relaxer {
    /// Per node, up to two unit normals its displacement must not have a component along
    /// (`gather_constrained`); empty: no node slides. Set by `set_slide`.
    slide: Vec<[[f64; 3]; 2]>,
    /// Use the AVX2 face pass where the CPU has it (the default; false: the portable code,
    /// for tests that both give the same bits).
    pub simd: bool,
    /// Runs of fewer steps than this use the scalar gather (`gather_constrained` and
    /// `apply_strain`: the same bits). Packing from scratch costs about a step, so a fresh
    /// layout only gains from 5 steps a call on (measured on a cracked 23k-face mesh: 3 steps
    /// 0.98×, 4 1.03×, 5 1.10×, 7 1.1–1.2×); a kept layout (`keep_layout`) from `KEPT_FROM`.
    pub packed_from: u32,
    /// Keep the packed layout between runs (`keep_layout`), and whether it matches the last
    /// run's mesh but for the changes noted since (`note_changes`).
    keep: bool,
    kept: bool,
    /// Changed since the last run: vertices whose CSR lists changed, faces whose elements
    /// or corners changed.
    pending_vertices: Vec<u32>,
    pending_faces: Vec<u32>,
    /// Faces in the layout, and the thread count its schedule was built for.
    packed_faces: usize,
    sched_threads: usize,
    /// Δp of the scalar path.
    gdp: Vec<[f64; 3]>,
    /// The packed copies `run` works on: elements with their stress, the corner forces (slot
    /// 0 for the padding, then a run per node: `run_at`, `run_cap`, `fc_used`), Δp per node
    /// ([x, y, z, 0]), and per node the index of its normals in `normals` (`NO_SLIDE`:
    /// none).
    blocks: Vec<Block>,
    fc: Vec<[f64; 3]>,
    /// Per node, where its run of corner-force slots starts and how many it holds (its CSR
    /// list's length, plus `SLACK` in a kept layout, so that a fan that gains a corner keeps
    /// its place; one that outgrows it moves to the end).
    run_at: Vec<u32>,
    run_cap: Vec<u32>,
    fc_used: usize,
    dp: Vec<[f64; 4]>,
    /// Δp of the step being summed (swapped with `dp` after each node pass).
    dp_next: Vec<[f64; 4]>,
    slide_of: Vec<u32>,
    normals: Vec<[[f64; 3]; 2]>,
    /// The sweep's schedule, and each corner's slot (scratch of a fresh packing).
    sched: Schedule,
    slot_of: Vec<u32>,
}

/// Spare slots per node's run in a kept layout (an edge split or a flip beside a node adds
/// one corner to its fan); a run that moves to the end gets twice as many.
const SLACK: u32 = 1;

const NO_SLIDE: u32 = u32::MAX;

/// The default `Relaxer::packed_from`.
pub const PACKED_FROM: u32 = 5;
/// `Relaxer::packed_from` with a kept layout. Its first sweep only reads the stress in, so
/// in isolation (`relax_packed`, the mesh unchanged between calls) it gains from 2 steps a
/// call on (2: 1.02–1.15×, 3: 1.17–1.18× at 20k–1M; 1.07× at 3 on a cracked mesh); in a
/// simulation, where separation and cracking run between the calls and find their own data
/// pushed out of cache by the packed copy, 3-step runs were 0.79–0.96× the scalar gather
/// (`relax_kept`: mud at 20k and 100k, 1 and 2 threads), so the kept layout takes the runs
/// that were packed already and saves their packing.
pub const KEPT_FROM: u32 = PACKED_FROM;

impl Default for Relaxer {
    fn default() -> Relaxer {
        Relaxer {
            slide: Vec::new(),
            simd: true,
            packed_from: PACKED_FROM,
            keep: false,
            kept: false,
            pending_vertices: Vec::new(),
            pending_faces: Vec::new(),
            packed_faces: 0,
            sched_threads: 0,
            gdp: Vec::new(),
            blocks: Vec::new(),
            fc: Vec::new(),
            run_at: Vec::new(),
            run_cap: Vec::new(),
            fc_used: 0,
            dp: Vec::new(),
            dp_next: Vec::new(),
            slide_of: Vec::new(),
            normals: Vec::new(),
            sched: Schedule::default(),
            slot_of: Vec::new(),
        }
    }
}

impl Relaxer {
    /// One explicit relaxation step.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        csr: &Csr,
        el: &[Element],
        face_vertices: &[u32],
        fixed: &[bool],
        dt: f64,
        gamma: f64,
        sigma: &mut [Sym2],
        disp: Option<&mut [[f64; 3]]>,
    ) {
        let _ = self.run(
            1,
            csr,
            el,
            face_vertices,
            fixed,
            dt,
            gamma,
            sigma,
            disp,
            f64::INFINITY,
        );
    }

    /// A relaxer that keeps its packed layout (`keep_layout`).
    pub fn kept() -> Relaxer {
        let mut r = Relaxer::default();
        r.keep_layout(true);
        r
    }

    /// Keeps the packed layout from one run to the next: a run then packs only what changed
    /// since the last (`note_changes`, `forget_layout`) and reads the stress in as its first
    /// sweep goes, so runs from `KEPT_FROM` steps on take the packed passes. The caller must
    /// note every change of the CSR and of the elements between runs.
    /// Off: every run packs from scratch, from `PACKED_FROM` steps on (the A/B reference).
    pub fn keep_layout(&mut self, on: bool) {
        self.keep = on;
        self.packed_from = if on { KEPT_FROM } else { PACKED_FROM };
        self.forget_layout();
    }

    /// Notes, for a kept layout, the vertices whose CSR lists changed (`attrs::patch_csr`'s
    /// vertices: every face with a corner there is packed again) and the faces whose
    /// elements changed since the last run.
    pub fn note_changes(&mut self, vertices: &[u32], faces: &[u32]) {
        if self.kept {
            self.pending_vertices.extend_from_slice(vertices);
            self.pending_faces.extend_from_slice(faces);
        }
    }

    /// The next run packs from scratch (the CSR was rebuilt: a fresh mesh, a renumbering).
    pub fn forget_layout(&mut self) {
        self.kept = false;
        self.pending_vertices.clear();
        self.pending_faces.clear();
    }

    /// Lays out the corner forces: slot 0 for the padding lanes, then per node a run of its
    /// CSR list's length plus `slack` slots.
    fn lay_out(&mut self, csr: &Csr, slack: u32) {
        let nv = csr.n_vertices();
        self.run_at.clear();
        self.run_cap.clear();
        let mut at = 1u32;
        for v in 0..nv {
            let n = csr.start[v + 1] - csr.start[v] + slack;
            self.run_at.push(at);
            self.run_cap.push(n);
            at += n;
        }
        self.fc_used = at as usize;
    }

    /// What every packed run needs first: the CSR, faces and stress agree, and Δp has room
    /// for every node.
    fn check(&mut self, csr: &Csr, el: &[Element], face_vertices: &[u32], sigma: &[Sym2]) {
        let nf = el.len();
        let nv = csr.n_vertices();
        assert!(
            csr.corners.len() == 3 * nf
                && face_vertices.len() >= 3 * nf
                && sigma.len() == nf
                && face_vertices[..3 * nf].iter().all(|&v| (v as usize) < nv),
            "the CSR, the faces and the stress do not match"
        );
        // Every entry is written before it is read: resizing needs no clearing.
        self.dp.resize(nv, [0.0; 4]);
        self.dp_next.resize(nv, [0.0; 4]);
    }

    /// Packs from scratch: blocks of `LANES` faces (filled by the first sweep, `Fill`; the
    /// last padded with empty faces), the corner-force runs (`lay_out`) and each corner's
    /// slot in its node's run, and the schedule.
    fn pack(&mut self, csr: &Csr, el: &[Element]) {
        let nf = el.len();
        let nv = csr.n_vertices();
        self.lay_out(csr, if self.keep { SLACK } else { 0 });
        self.blocks.resize(nf.div_ceil(L), Block::default());
        self.fc.resize(self.fc_used, [0.0; 3]);
        self.slot_of.resize(csr.corners.len(), 0);
        for v in 0..nv {
            let at = self.run_at[v];
            for (k, &c) in csr.of(v).iter().enumerate() {
                self.slot_of[c as usize] = at + k as u32;
            }
        }
        self.sched_threads = rayon::current_num_threads();
        self.sched.build(csr, nf, self.sched_threads);
        self.kept = self.keep;
        self.packed_faces = nf;
        self.pending_vertices.clear();
        self.pending_faces.clear();
    }

    /// Brings a kept layout up to the current mesh: the changed nodes' runs (in place where
    /// they fit, else moved to the end), every face with a corner at a changed node or a
    /// changed element packed again (elements, vertices, slots; the stress comes with the
    /// first sweep), appended faces in new blocks, and the schedule where anything moved.
    /// False where the layout must be packed from scratch instead (fewer faces or nodes than
    /// it holds, or the moved runs have doubled its corner forces).
    fn update(&mut self, csr: &Csr, el: &[Element], face_vertices: &[u32]) -> bool {
        let (nf, nv) = (el.len(), csr.n_vertices());
        let old_nv = self.run_at.len();
        if nf < self.packed_faces || nv < old_nv {
            return false;
        }
        let len = |v: usize| csr.start[v + 1] - csr.start[v];
        let mut verts = std::mem::take(&mut self.pending_vertices);
        verts.extend(old_nv as u32..nv as u32);
        verts.sort_unstable();
        verts.dedup();
        self.run_at.resize(nv, 0);
        self.run_cap.resize(nv, 0);
        for &v in &verts {
            let v = v as usize;
            if len(v) > self.run_cap[v] {
                self.run_at[v] = self.fc_used as u32;
                self.run_cap[v] = len(v) + 2 * SLACK;
                self.fc_used += self.run_cap[v] as usize;
            }
        }
        if self.fc_used > 2 * (csr.corners.len() + SLACK as usize * nv + 1) {
            return false;
        }
        self.fc.resize(self.fc_used, [0.0; 3]);
        let mut faces = std::mem::take(&mut self.pending_faces);
        for &v in &verts {
            faces.extend(csr.of(v as usize).iter().map(|&c| c / 3));
        }
        faces.extend(self.packed_faces as u32..nf as u32);
        faces.sort_unstable();
        faces.dedup();
        self.blocks.resize(nf.div_ceil(L), Block::default());
        for &f in faces.iter().take_while(|&&f| (f as usize) < nf) {
            let f = f as usize;
            let mut fv = [0u32; 3];
            let mut slot = [0u32; 3];
            for j in 0..3 {
                let c = (3 * f + j) as u32;
                let w = face_vertices[3 * f + j] as usize;
                let rank = csr
                    .of(w)
                    .binary_search(&c)
                    .expect("a corner missing from its list");
                fv[j] = w as u32;
                slot[j] = self.run_at[w] + rank as u32;
            }
            fill_lane(&mut self.blocks[f / L], f % L, &el[f], fv, slot);
        }
        let threads = rayon::current_num_threads();
        if !verts.is_empty() || nf != self.packed_faces || threads != self.sched_threads {
            self.sched.build(csr, nf, threads);
            self.sched_threads = threads;
        }
        self.packed_faces = nf;
        // the lists' buffers, for the next changes
        verts.clear();
        faces.clear();
        self.pending_vertices = verts;
        self.pending_faces = faces;
        true
    }

    /// Sets the sliding nodes' normals (see `slide`) and indexes them: nodes whose normals are
    /// zero share one entry (the same arithmetic as `gather_constrained`, 4 bytes a node).
    pub fn set_slide(&mut self, slide: Vec<[[f64; 3]; 2]>) {
        self.normals.clear();
        self.slide_of.clear();
        if !slide.is_empty() {
            self.normals.push([[0.0; 3]; 2]);
            for m in &slide {
                self.slide_of.push(if *m == [[0.0; 3]; 2] {
                    0
                } else {
                    self.normals.push(*m);
                    (self.normals.len() - 1) as u32
                });
            }
        }
        self.slide = slide;
    }

    /// Updates the normals of the nodes `changed` (new nodes up to `nv` start unconstrained)
    /// and their index entries, as `set_slide` of the whole updated table would index them:
    /// after crack events only the vertices whose fans changed are read again.
    pub fn patch_slide(
        &mut self,
        nv: usize,
        changed: &[u32],
        normals_of: impl Fn(u32) -> [[f64; 3]; 2],
    ) {
        if self.slide.is_empty() {
            self.normals.clear();
            self.normals.push([[0.0; 3]; 2]);
        }
        self.slide.resize(nv, [[0.0; 3]; 2]);
        self.slide_of.resize(nv, 0);
        for &v in changed {
            let m = normals_of(v);
            let v = v as usize;
            self.slide[v] = m;
            self.slide_of[v] = if m == [[0.0; 3]; 2] {
                0
            } else if self.slide_of[v] != 0 {
                self.normals[self.slide_of[v] as usize] = m;
                self.slide_of[v]
            } else {
                self.normals.push(m);
                (self.normals.len() - 1) as u32
            };
        }
    }

    /// Node v's normals as the packed passes read them (through the index; zero: none).
    pub fn indexed_slide(&self, v: usize) -> [[f64; 3]; 2] {
        match self.slide_of.get(v) {
            Some(&k) => self.normals[k as usize],
            None => [[0.0; 3]; 2],
        }
    }

    /// Per node, up to two unit normals its displacement must not have a component along
    /// (`gather_constrained`); empty: no node slides.
    pub fn slide(&self) -> &[[[f64; 3]; 2]] {
        &self.slide
    }

    /// Writes the packed stress back.
    fn unpack(&self, sigma: &mut [Sym2]) {
        sigma
            .par_chunks_mut(BLOCK_CHUNK * L)
            .enumerate()
            .for_each(|(ci, chunk)| {
                for (k, s) in chunk.iter_mut().enumerate() {
                    let f = ci * BLOCK_CHUNK * L + k;
                    let b = &self.blocks[f / L];
                    *s = [b.s[0][f % L], b.s[1][f % L], b.s[2][f % L]];
                }
            });
    }

    /// One sweep: per part in parallel, tile by tile, the face pass (σ += strain of Δp when
    /// `strain`, then the corner forces when `forces`) and, when `nodes`, the node pass of the
    /// tile's nodes (F_n = Σ of the node's corner forces in CSR order, as `gather` sums
    /// them; the sliding constraint; Δp_n = Δt F_n into `dp_next`; D_n += γ F_n); then the
    /// nodes that span two parts.
    #[allow(clippy::too_many_arguments)]
    fn sweep(
        &mut self,
        csr: &Csr,
        fixed: &[bool],
        dt: f64,
        gamma: f64,
        disp: Option<&mut [[f64; 3]]>,
        strain: bool,
        forces: bool,
        nodes: bool,
        fill: Option<Fill<'_>>,
        write_back: Option<StressOut>,
    ) {
        let nv = csr.n_vertices();
        assert!(fixed.len() >= nv && disp.as_ref().is_none_or(|d| d.len() >= nv));
        let (dp, simd, sched) = (&self.dp, self.simd, &self.sched);
        let (pb, tpp) = (sched.part_blocks, sched.tiles_per_part);
        let (slide_of, normals, run_at) = (&self.slide_of, &self.normals, &self.run_at);
        assert!(run_at.len() >= nv);
        let fc = ForceSlots(self.fc.as_mut_ptr());
        let out = NodeOut(self.dp_next.as_mut_ptr(), disp.map(|d| d.as_mut_ptr()));
        let node = move |v: usize| {
            let mut f = [0.0; 3];
            if !fixed[v] {
                let at = run_at[v] as usize;
                for k in at..at + (csr.start[v + 1] - csr.start[v]) as usize {
                    // SAFETY: k < fc.len() (`lay_out` and `update` give every run room for
                    // its list); this node's slots were written before this read (its faces
                    // are in this or earlier tiles of the part, or in a finished part) and
                    // nobody writes them during it.
                    let x = unsafe { *fc.get().add(k) };
                    f[0] += x[0];
                    f[1] += x[1];
                    f[2] += x[2];
                }
                if let Some(&k) = slide_of.get(v) {
                    // Zero normals (entry 0) leave a finite force as it is, exactly (f is
                    // never −0: its sum starts at +0), so only a non-finite one is projected.
                    let finite = f.iter().all(|x| x.is_finite());
                    if k != NO_SLIDE && (k != 0 || !finite) {
                        for m in &normals[k as usize] {
                            let d = f[0] * m[0] + f[1] * m[1] + f[2] * m[2];
                            f[0] -= d * m[0];
                            f[1] -= d * m[1];
                            f[2] -= d * m[2];
                        }
                    }
                }
            }
            // SAFETY: v < nv (checked above for both buffers); each node is in exactly one
            // list, so no two tasks write the same node.
            unsafe {
                let (dpn, dsp) = out.get();
                *dpn.add(v) = [dt * f[0], dt * f[1], dt * f[2], 0.0];
                if let Some(p) = dsp {
                    let p = &mut *p.add(v);
                    for i in 0..3 {
                        p[i] += gamma * f[i];
                    }
                }
            }
        };
        let run_tiles = |t: usize| {
            for &v in sched.tile_nodes(t) {
                node(v as usize);
            }
        };
        self.blocks
            .par_chunks_mut(pb)
            .enumerate()
            .for_each(|(p, part)| {
                for (i, tile) in part.chunks_mut(TILE).enumerate() {
                    let blk0 = p * pb + i * TILE;
                    if let Some(fill) = &fill {
                        for (k, b) in tile.iter_mut().enumerate() {
                            fill.block(b, blk0 + k);
                        }
                    }
                    face_blocks(tile, fc, dp, strain, forces, simd);
                    if nodes {
                        run_tiles(p * tpp + i);
                    }
                    if let Some(out) = write_back {
                        out.write(tile, blk0);
                    }
                }
            });
        if nodes {
            // cracks append faces and nodes: a crack's nodes often span two parts
            sched
                .tile_nodes(sched.spanning())
                .par_iter()
                .with_min_len(256)
                .for_each(|&v| node(v as usize));
            std::mem::swap(&mut self.dp, &mut self.dp_next);
        }
    }

    /// The largest |component| of the packed stress of the first `nf` faces (as `max_abs`).
    fn packed_max_abs(&self, nf: usize) -> f64 {
        let nan_max = |a: f64, b: f64| {
            if a.is_nan() || b.is_nan() {
                f64::NAN
            } else {
                a.max(b)
            }
        };
        self.blocks
            .par_chunks(BLOCK_CHUNK)
            .enumerate()
            .map(|(ci, bc)| {
                let mut m = 0.0f64;
                for (k, b) in bc.iter().enumerate() {
                    let first = (ci * BLOCK_CHUNK + k) * L;
                    for l in 0..L.min(nf - first) {
                        let a = b.s[0][l].abs().max(b.s[1][l].abs()).max(b.s[2][l].abs());
                        m = nan_max(m, a);
                    }
                }
                m
            })
            .reduce(|| 0.0, nan_max)
    }

    /// `steps` explicit relaxation steps (a node pass and a face pass each). Stops early on a
    /// stop request (checked every step) or when max |σ| exceeds `bound` or is not finite
    /// (checked every 64 steps and at the end; `bound` = ∞ checks nothing).
    ///
    /// The stress works in a packed copy (blocks of `LANES` faces, component by component,
    /// with their elements): the face pass updates σ from Δp and computes the next step's
    /// corner forces for a whole block at once, in vector registers, writing each force at
    /// its corner's place in the CSR; the node pass sums each node's forces from one
    /// contiguous run, in the CSR order `gather` uses. The arithmetic is that of
    /// `gather_constrained` and `apply_strain` operation for operation, so the results are
    /// the same bit for bit, and independent of the thread count (no sum crosses a task).
    #[allow(clippy::too_many_arguments)]
    pub fn run(
        &mut self,
        steps: u32,
        csr: &Csr,
        el: &[Element],
        face_vertices: &[u32],
        fixed: &[bool],
        dt: f64,
        gamma: f64,
        sigma: &mut [Sym2],
        mut disp: Option<&mut [[f64; 3]]>,
        bound: f64,
    ) -> Result<(), RelaxStop> {
        if steps == 0 || el.is_empty() {
            return Ok(());
        }
        let check = bound.is_finite();
        if steps < self.packed_from {
            // changes noted for a kept layout that only scalar runs follow would pile up
            if self.pending_vertices.len() + self.pending_faces.len() > csr.corners.len() {
                self.forget_layout();
            }
            self.gdp.resize(csr.n_vertices(), [0.0; 3]);
            for k in 0..steps {
                let (slide, dp) = (&self.slide, &mut self.gdp);
                gather_constrained(
                    csr,
                    el,
                    sigma,
                    fixed,
                    slide,
                    dt,
                    gamma,
                    dp,
                    disp.as_deref_mut(),
                );
                apply_strain(el, face_vertices, &self.gdp, sigma);
                if crate::error::stop_requested() {
                    return Err(RelaxStop::Interrupted);
                }
                if check && ((k + 1) % CHECK_EVERY == 0 || k + 1 == steps) {
                    let m = max_abs(sigma);
                    if !(m <= bound) {
                        return Err(RelaxStop::Diverged {
                            step: k + 1,
                            max_abs: m,
                        });
                    }
                }
            }
            return Ok(());
        }
        self.check(csr, el, face_vertices, sigma);
        let fresh = !(self.kept && self.update(csr, el, face_vertices));
        if fresh {
            self.pack(csr, el);
        }
        let slot_of = std::mem::take(&mut self.slot_of);
        let fill = Fill {
            el: fresh.then_some(el),
            face_vertices,
            sigma,
            slot_of: &slot_of,
        };
        self.sweep(
            csr,
            fixed,
            dt,
            gamma,
            disp.as_deref_mut(),
            false,
            true,
            true,
            Some(fill),
            None,
        );
        // a kept layout's slots stay in its blocks: the scratch is not kept
        self.slot_of = if self.keep { Vec::new() } else { slot_of };
        let out = StressOut(sigma.as_mut_ptr(), sigma.len());
        let mut outcome = Ok(());
        let mut written = false;
        for k in 0..steps {
            // Step k's strain, then (fused) step k+1's forces and node pass — unless the run
            // stops after step k: a stop request (seen before the sweep; one seen during it
            // stops the run a step later) or a divergence check, after which the node pass
            // runs on its own if the run goes on. So D holds the forces of the steps done.
            // The last step writes σ back as it goes.
            let last = k + 1 == steps;
            let stop = crate::error::stop_requested();
            let check_now = check && ((k + 1) % CHECK_EVERY == 0 || last);
            let fused = !last && !stop && !check_now;
            let back = (last || stop).then_some(out);
            written = back.is_some();
            self.sweep(
                csr,
                fixed,
                dt,
                gamma,
                disp.as_deref_mut(),
                true,
                !last,
                fused,
                None,
                back,
            );
            if stop {
                outcome = Err(RelaxStop::Interrupted);
                break;
            }
            if check_now {
                let m = self.packed_max_abs(el.len());
                if !(m <= bound) {
                    outcome = Err(RelaxStop::Diverged {
                        step: k + 1,
                        max_abs: m,
                    });
                    break;
                }
                if !last {
                    self.sweep(
                        csr,
                        fixed,
                        dt,
                        gamma,
                        disp.as_deref_mut(),
                        false,
                        false,
                        true,
                        None,
                        None,
                    );
                }
            }
        }
        if !written {
            self.unpack(sigma);
        }
        outcome
    }

    /// λ_max of the relaxation operator (σ ↦ −(strain of the displacement its forces
    /// cause), Δt = 1): self-adjoint and positive semi-definite in the area-weighted inner
    /// product, so Lanczos applies; explicit steps are stable for Δt < 2/λ_max. Lanczos
    /// (`iterations` steps, three vectors, no re-orthogonalisation: only the extreme Ritz
    /// value is used) converges far faster than power iteration on this dense spectrum.
    #[allow(clippy::too_many_arguments)]
    pub fn lambda_max(
        &mut self,
        csr: &Csr,
        el: &[Element],
        face_vertices: &[u32],
        fixed: &[bool],
        iterations: usize,
        seed: u64,
    ) -> f64 {
        use rand::{Rng, SeedableRng};
        let nf = el.len();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let dot = |a: &[Sym2], b: &[Sym2]| -> f64 {
            a.iter()
                .zip(b)
                .zip(el)
                .map(|((x, y), e)| e.area * (x[0] * y[0] + 2.0 * x[1] * y[1] + x[2] * y[2]))
                .sum::<f64>()
        };
        let axpy = |y: &mut [Sym2], a: f64, x: &[Sym2]| {
            for (yi, xi) in y.iter_mut().zip(x) {
                for c in 0..3 {
                    yi[c] += a * xi[c];
                }
            }
        };
        let mut q: Vec<Sym2> = (0..nf)
            .map(|_| {
                [
                    rng.gen::<f64>() - 0.5,
                    rng.gen::<f64>() - 0.5,
                    rng.gen::<f64>() - 0.5,
                ]
            })
            .collect();
        let n0 = dot(&q, &q).sqrt();
        if n0 == 0.0 {
            return 0.0;
        }
        q.iter_mut()
            .for_each(|s| s.iter_mut().for_each(|c| *c /= n0));
        let mut q_prev: Vec<Sym2> = vec![[0.0; 3]; nf];
        let (mut alphas, mut betas) = (Vec::new(), Vec::new());
        let mut beta_prev = 0.0;
        for _ in 0..iterations.max(1) {
            // w = Op q = q − step(q)
            let mut w = q.clone();
            self.step(csr, el, face_vertices, fixed, 1.0, 0.0, &mut w, None);
            for (wi, qi) in w.iter_mut().zip(&q) {
                for c in 0..3 {
                    wi[c] = qi[c] - wi[c];
                }
            }
            axpy(&mut w, -beta_prev, &q_prev);
            let alpha = dot(&w, &q);
            axpy(&mut w, -alpha, &q);
            let beta = dot(&w, &w).sqrt();
            alphas.push(alpha);
            if !(beta > 1e-12 * alpha.abs().max(1e-300)) {
                break;
            }
            betas.push(beta);
            w.iter_mut()
                .for_each(|s| s.iter_mut().for_each(|c| *c /= beta));
            q_prev = std::mem::replace(&mut q, w);
            beta_prev = beta;
        }
        let k = alphas.len();
        let t = nalgebra::DMatrix::from_fn(k, k, |i, j| {
            if i == j {
                alphas[i]
            } else if i + 1 == j || j + 1 == i {
                betas[i.min(j)]
            } else {
                0.0
            }
        });
        t.symmetric_eigenvalues().max()
    }
}
