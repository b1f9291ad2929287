//! v⁺ per node: the largest eigenvalue of the effective separation tensor s_n ς_n + ρ_n
//! (thesis eq. 3.3, with the residual of eq. 5.3 and the scale of §4.2.4), refreshed over the
//! whole mesh between iterations and locally after each crack event; the refresh feeds the
//! queue.

use super::queue::{safe_bound, EXACT};
use super::Simulation;
use crate::math::{add3, eigenvalue_bound, max_eigenvalue, Sym2, Sym3};
use crate::physics::element::Element;
use crate::physics::stress::{self, corner_term, has_minus, CornerTerm, SeparationAcc};
use rayon::prelude::*;
use std::time::Instant;

/// A face whose stress components all moved less than this since the last refresh keeps
/// its nodes' cached v⁺ (the change in v⁺ is of the same order: far below any τ).
const SIGMA_EPS: f64 = 1e-13;
/// How many times an iteration's attempt cap of failing nodes the queue keeps.
const QUEUE_KEEP: usize = 4;

/// What a face's cached corner terms hold (`face_terms`).
const TENSILE: u8 = 0;
/// The f⁻ terms; the f⁺ are exactly zero, and adding them would change no bit.
const COMPRESSIVE: u8 = 1;
/// No terms but σ's split (`pack_split`): the node pass sums such a corner from its element
/// as the refresh did before the face pass. Caching both f⁺ and f⁻ (192 B a face written and
/// read back) made glaze, where most faces have both parts, 1.2-1.45× slower than that.
const MIXED: u8 = 2;

/// The terms of eq. 3.3 a face's corners add to their nodes, from σ's split (eqs. 3.4–3.5),
/// into `out`: f⁺ where σ⁻ = 0 (a corner adds no f⁻ then), f⁻ where every f⁺ is zero, else
/// the split itself. Returns what `out` holds. (Written in place: an array `map` here cost 3×
/// the pass.)
#[inline]
fn face_terms(e: &Element, s: &Sym2, out: &mut [CornerTerm; 3]) -> u8 {
    let (p, m) = stress::split(s);
    let tensile = !has_minus(&m);
    if tensile || p.iter().all(|&x| x == 0.0) {
        for (j, t) in out.iter_mut().enumerate() {
            *t = corner_term(e, &p, j);
        }
        if tensile {
            return TENSILE;
        }
        if out
            .iter()
            .all(|t| t[0] == 0.0 && t[1] == 0.0 && t[2] == 0.0)
        {
            for (j, t) in out.iter_mut().enumerate() {
                *t = corner_term(e, &m, j);
            }
            return COMPRESSIVE;
        }
    }
    pack_split(&p, &m, out);
    MIXED
}

/// σ⁺ and σ⁻ in a face's term slot (a `MIXED` face's; the rest of the slot is left as it is).
#[inline(always)]
fn pack_split(p: &Sym2, m: &Sym2, out: &mut [CornerTerm; 3]) {
    out[0] = [p[0], p[1], p[2], m[0]];
    out[1][0] = m[1];
    out[1][1] = m[2];
}

/// The split `pack_split` stored.
#[inline(always)]
fn unpack_split(t: &[CornerTerm; 3]) -> (Sym2, Sym2) {
    ([t[0][0], t[0][1], t[0][2]], [t[0][3], t[1][0], t[1][1]])
}

/// Faces per task of the face pass (a multiple of 4).
const FACE_CHUNK: usize = 256;

/// Whether the face pass takes tensile faces four at a time in AVX2 (checked once per
/// process by the standard library; the same bits either way).
#[inline]
fn simd_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// `face_terms` of four faces in AVX2, one face per lane, for the faces in pure tension
/// (λ₂ ≥ 0 in `stress::split`: σ⁺ = σ, σ⁻ = 0, so `TENSILE`); returns the mask of faces
/// written, all four or none (then all take the scalar path). Per lane the same IEEE operations in the same
/// order as `split`'s test and `corner_term` (multiplies and adds, no FMA, which would round
/// once where the scalar code rounds twice; a correctly rounded square root and division),
/// so the same bits.
///
/// # Safety
/// The CPU must have AVX2; `el`, `sigma` and `out` hold four faces.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::needless_range_loop)] // j indexes the elements' b and the output alike
unsafe fn tensile_terms_avx2(el: &[Element], sigma: &[Sym2], out: &mut [[CornerTerm; 3]]) -> u8 {
    use std::arch::x86_64::*;
    let (e, s) = (&el[..4], &sigma[..4]);
    let ld = |x: [f64; 4]| _mm256_loadu_pd(x.as_ptr());
    // a vector of lanes l = 0..4 of an expression in l
    macro_rules! lanes {
        (|$l:ident| $x:expr) => {
            ld([
                {
                    let $l = 0;
                    $x
                },
                {
                    let $l = 1;
                    $x
                },
                {
                    let $l = 2;
                    $x
                },
                {
                    let $l = 3;
                    $x
                },
            ])
        };
    }
    let (a, b, c) = (
        lanes!(|l| s[l][0]),
        lanes!(|l| s[l][1]),
        lanes!(|l| s[l][2]),
    );
    // split's λ₂ = mean − r, r = √(¼(a−c)(a−c) + b²)
    let mean = _mm256_mul_pd(_mm256_set1_pd(0.5), _mm256_add_pd(a, c));
    let d = _mm256_sub_pd(a, c);
    let q = _mm256_mul_pd(_mm256_mul_pd(_mm256_set1_pd(0.25), d), d);
    let r = _mm256_sqrt_pd(_mm256_add_pd(q, _mm256_mul_pd(b, b)));
    let l2 = _mm256_sub_pd(mean, r);
    let mask = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(l2, _mm256_setzero_pd())) as u8;
    if mask != 0b1111 {
        // some face with a compressive part: all four take the scalar path (mixed quads are
        // most of a glaze's, where lane work for a few tensile faces cost more than it saved)
        return 0;
    }
    let area = lanes!(|l| -(e[l].area));
    let u = [
        lanes!(|l| e[l].u[0]),
        lanes!(|l| e[l].u[1]),
        lanes!(|l| e[l].u[2]),
    ];
    let v = [
        lanes!(|l| e[l].v[0]),
        lanes!(|l| e[l].v[1]),
        lanes!(|l| e[l].v[2]),
    ];
    let zero = _mm256_setzero_pd();
    for j in 0..3 {
        let b0 = lanes!(|l| e[l].b[j][0]);
        let b1 = lanes!(|l| e[l].b[j][1]);
        // corner_force
        let x = _mm256_mul_pd(
            area,
            _mm256_add_pd(_mm256_mul_pd(a, b0), _mm256_mul_pd(b, b1)),
        );
        let y = _mm256_mul_pd(
            area,
            _mm256_add_pd(_mm256_mul_pd(b, b0), _mm256_mul_pd(c, b1)),
        );
        let fi = |i: usize| _mm256_add_pd(_mm256_mul_pd(u[i], x), _mm256_mul_pd(v[i], y));
        let f = [fi(0), fi(1), fi(2)];
        // corner_term: k = 1/|f|, 0 where |f| = 0
        let n2 = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(f[0], f[0]), _mm256_mul_pd(f[1], f[1])),
            _mm256_mul_pd(f[2], f[2]),
        );
        let n = _mm256_sqrt_pd(n2);
        let k = _mm256_blendv_pd(
            _mm256_div_pd(_mm256_set1_pd(1.0), n),
            zero,
            _mm256_cmp_pd::<_CMP_EQ_OQ>(n, zero),
        );
        // one [fx, fy, fz, k] row per lane
        let t0 = _mm256_unpacklo_pd(f[0], f[1]);
        let t1 = _mm256_unpackhi_pd(f[0], f[1]);
        let t2 = _mm256_unpacklo_pd(f[2], k);
        let t3 = _mm256_unpackhi_pd(f[2], k);
        let rows = [
            _mm256_permute2f128_pd::<0x20>(t0, t2),
            _mm256_permute2f128_pd::<0x20>(t1, t3),
            _mm256_permute2f128_pd::<0x31>(t0, t2),
            _mm256_permute2f128_pd::<0x31>(t1, t3),
        ];
        for (l, row) in rows.iter().enumerate() {
            if mask & (1 << l) != 0 {
                _mm256_storeu_pd(out[l][j].as_mut_ptr(), *row);
            }
        }
    }
    mask
}

impl Simulation {
    /// Effective separation tensor s_n ς_n + ρ_n of vertex v, from its fan (eq. 3.3).
    pub fn effective_tensor(&self, v: u32) -> Sym3 {
        let mut acc = SeparationAcc::default();
        for h in self.mesh.outgoing(v) {
            let f = (h / 3) as usize;
            acc.add_element_corner(&self.at.el[f], &self.at.sigma[f], (h % 3) as usize);
        }
        let mut t = acc.finish();
        let s = self.at.sep_scale[v as usize];
        for x in t.iter_mut() {
            *x *= s;
        }
        add3(&mut t, &self.at.rho[v as usize], 1.0);
        t
    }

    /// Recomputes v⁺ where the stress changed since the last full refresh (CSR gather over
    /// faces whose σ moved by more than `SIGMA_EPS`; the rest cannot have changed) and
    /// rebuilds the queue. Above τ a node is left pending (a bound in its slot, the tensor in
    /// `queue.pending`): the rebuild takes the eigenvalue only where it can reach the top.
    pub fn refresh_all(&mut self) {
        let t0 = Instant::now();
        self.ensure_csr();
        let tau = self.params.toughness;
        let csr = &self.csr;
        let at = &mut self.at;
        let (sigma, el, sep_scale, rho) = (&at.sigma, &at.el, &at.sep_scale, &at.rho);
        let c = &mut at.cache;
        let (terms, kind) = (&mut c.terms, &mut c.term_kind);
        let (changed, snap) = (&mut c.changed, &mut c.sigma_snap);
        let vplus = &mut c.vplus;
        let pending = &mut self.queue.pending;
        pending.resize(vplus.len(), [EXACT; 6]);
        self.pool.install(|| {
            // Face pass: the snapshot and corner terms of a changed face (each corner's square
            // root and division once); the node pass reads `changed`, the terms and, at mixed
            // faces, the snapshot.
            let simd = simd_available();
            terms
                .par_chunks_mut(FACE_CHUNK)
                .zip(kind.par_chunks_mut(FACE_CHUNK))
                .zip(changed.par_chunks_mut(FACE_CHUNK))
                .zip(snap.par_chunks_mut(FACE_CHUNK))
                .enumerate()
                .for_each(|(q, (((te, k), ch), sn))| {
                    let f0 = q * FACE_CHUNK;
                    let mut moved = 0usize;
                    for (i, (ch, sn)) in ch.iter_mut().zip(sn.iter_mut()).enumerate() {
                        let s = &sigma[f0 + i];
                        *ch = match sn {
                            None => true,
                            Some(o) => {
                                (s[0] - o[0]).abs() > SIGMA_EPS
                                    || (s[1] - o[1]).abs() > SIGMA_EPS
                                    || (s[2] - o[2]).abs() > SIGMA_EPS
                            }
                        };
                        if *ch {
                            *sn = Some(*s);
                            moved += 1;
                        }
                    }
                    if moved == 0 {
                        return;
                    }
                    let quads = te
                        .chunks_mut(4)
                        .zip(k.chunks_mut(4))
                        .zip(ch.chunks(4))
                        .enumerate();
                    for (g, ((te, k), ch)) in quads {
                        let f = f0 + 4 * g;
                        // Four changed faces: the tensile ones in AVX2, the rest below.
                        let mut done = 0u8;
                        #[cfg(target_arch = "x86_64")]
                        if simd && ch.len() == 4 && ch.iter().all(|&c| c) {
                            // SAFETY: the CPU has AVX2 (`simd_available`); four faces.
                            done =
                                unsafe { tensile_terms_avx2(&el[f..f + 4], &sigma[f..f + 4], te) };
                        }
                        for (i, (te, k)) in te.iter_mut().zip(k.iter_mut()).enumerate() {
                            if done & (1 << i) != 0 {
                                *k = TENSILE;
                            } else if ch[i] {
                                *k = face_terms(&el[f + i], &sigma[f + i], te);
                            }
                        }
                    }
                });
            let (terms, kind, changed) = (&*terms, &*kind, &*changed);
            vplus
                .par_iter_mut()
                .zip(pending.par_iter_mut())
                .enumerate()
                .for_each(|(v, (out, pend))| {
                    let corners = csr.of(v);
                    if !corners.iter().any(|&c| changed[(c / 3) as usize]) {
                        return;
                    }
                    // Corners in CSR order (ascending), as `add_split_corner` would sum them.
                    let mut acc = SeparationAcc::default();
                    for &c in corners {
                        let (f, j) = ((c / 3) as usize, (c % 3) as usize);
                        match kind[f] {
                            TENSILE => acc.add_plus(&terms[f][j]),
                            COMPRESSIVE => acc.add_minus(&terms[f][j]),
                            _ => {
                                let (p, m) = unpack_split(&terms[f]);
                                acc.add_split_corner(&el[f], &p, &m, j);
                            }
                        }
                    }
                    let mut t = acc.finish();
                    let s = sep_scale[v];
                    for x in t.iter_mut() {
                        *x *= s;
                    }
                    add3(&mut t, &rho[v], 1.0);
                    // Below τ the exact value is never used (only nodes above τ are queued);
                    // above it, only the queue's top needs it: the node is left pending.
                    let bound = eigenvalue_bound(&t);
                    pend[0] = EXACT;
                    *out = if bound <= tau {
                        bound
                    } else if let Some(b) = safe_bound(&t) {
                        *pend = t;
                        b
                    } else {
                        max_eigenvalue(&t)
                    };
                });
        });
        self.rebuild_queue();
        self.timings.separation += t0.elapsed().as_secs_f64();
    }

    /// Queues the failing nodes. Only the most stressed `QUEUE_KEEP`·(attempt cap) enter the
    /// heap (an iteration pops no more than its cap plus stale entries); if the heap runs dry
    /// while more were failing, `crack_phase` rebuilds it.
    pub(super) fn rebuild_queue(&mut self) {
        let keep = QUEUE_KEEP * self.attempt_cap() as usize;
        let c = &mut self.at.cache;
        self.queue
            .rebuild(&mut c.vplus, &c.dormant, self.params.toughness, keep);
    }

    /// Rebuilds elements of dirty faces and refreshes v⁺ of touched vertices.
    pub(super) fn refresh_local(&mut self) {
        let mut dirty = std::mem::take(&mut self.at.dirty);
        dirty.sort_unstable();
        dirty.dedup();
        for &f in &dirty {
            let e = self.at.el[f as usize];
            let e = crate::physics::element::build(&self.mesh.face_pos(f), e.u, e.v, self.zeta);
            self.at.el[f as usize] = e;
            // The cached corner terms follow the element (a face without a snapshot takes
            // them at the next refresh).
            let c = &mut self.at.cache;
            if let Some(s) = &c.sigma_snap[f as usize] {
                c.term_kind[f as usize] = face_terms(&e, s, &mut c.terms[f as usize]);
            }
            self.at.touched.extend(self.mesh.face(f));
        }
        let mut touched = std::mem::take(&mut self.at.touched);
        touched.sort_unstable();
        touched.dedup();
        let tau = self.params.toughness;
        for v in touched {
            let t = self.effective_tensor(v);
            let vp = max_eigenvalue(&t);
            self.at.cache.vplus[v as usize] = vp;
            self.queue.set_exact(v);
            self.at.cache.dormant[v as usize] = f64::NEG_INFINITY;
            if vp > tau {
                self.queue.push(vp, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Inputs, Simulation};
    use crate::math::{add3, eigenvalue_bound, max_eigenvalue, Sym2, Sym3};
    use crate::physics::stress::{split, SeparationAcc};
    use crate::testing;
    use rand::{Rng, SeedableRng};

    /// Node v's effective tensor (eq. 3.3) straight from the elements: every corner split
    /// on the fly from the σ the refreshes took for its face (its snapshot), in CSR order —
    /// the refresh before its face pass.
    fn reference(s: &Simulation, v: usize) -> Sym3 {
        let mut acc = SeparationAcc::default();
        for &c in s.csr.of(v) {
            let f = (c / 3) as usize;
            let (p, m) = split(&s.at.cache.sigma_snap[f].expect("a snapshot"));
            acc.add_split_corner(&s.at.el[f], &p, &m, (c % 3) as usize);
        }
        let mut t = acc.finish();
        t.iter_mut().for_each(|x| *x *= s.at.sep_scale[v]);
        add3(&mut t, &s.at.rho[v], 1.0);
        t
    }

    /// Every node the last refresh recomputed (a face of it changed) holds the reference's
    /// v⁺ bit for bit: the bound below τ, the exact eigenvalue above (pending or not).
    /// Returns how many were checked.
    fn check(s: &mut Simulation, when: &str) -> usize {
        let tau = s.params.toughness;
        let mut n = 0;
        for v in 0..s.mesh.n_vertices() {
            let changed = &s.at.cache.changed;
            if !s.csr.of(v).iter().any(|&c| changed[(c / 3) as usize]) {
                continue;
            }
            n += 1;
            let t = reference(s, v);
            let b = eigenvalue_bound(&t);
            let (got, want) = if b <= tau {
                (s.at.cache.vplus[v], b)
            } else {
                (
                    s.queue.exact(&mut s.at.cache.vplus, v as u32),
                    max_eigenvalue(&t),
                )
            };
            assert_eq!(
                got.to_bits(),
                want.to_bits(),
                "node {v} {when}: {got} vs {want}"
            );
        }
        n
    }

    /// A random stress: tension, compression, mixed, zero, one zero entry.
    fn stress(rng: &mut impl Rng) -> Sym2 {
        let mut s: Sym2 = [0.0; 3].map(|_: f64| rng.gen_range(-1.0..1.0));
        match rng.gen_range(0..6) {
            0 => s = [s[0].abs() + 1.0, 0.1 * s[1], s[2].abs() + 1.0],
            1 => s = [-s[0].abs() - 1.0, 0.1 * s[1], -s[2].abs() - 1.0],
            2 => s = [0.0; 3],
            3 => s[rng.gen_range(0..3)] = 0.0,
            _ => {}
        }
        s
    }

    /// The refresh (face pass, cached corner terms, node sums) against the reference on a
    /// plane and on a periodic tile: on random stress fields, residuals and separation
    /// scales, τ at the median (nodes below, pending and exact above), then after crack
    /// events (elements rebuilt under unchanged σ) with only some faces' σ moved, so that
    /// recomputed nodes read cached terms of faces whose elements changed.
    #[test]
    fn refresh_matches_the_element_gather() {
        let (pv, pf) = testing::grid_plane(14, 0.4, 3);
        let tile = testing::periodic_grid(14, 0.4, 3);
        let (tv, tf) = testing::unwrapped(&tile);
        let p = testing::mud_params(50, 6);
        let sims = [
            Simulation::new(&pv, &pf, p.clone(), 1, None, 1).unwrap(),
            Simulation::periodic(&tv, &tf, Some(tile.3), p, 1, Inputs::default(), 2).unwrap(),
        ];
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        for (k, mut s) in sims.into_iter().enumerate() {
            for _ in 0..4 {
                s.step().unwrap();
            }
            assert!(s.crack_events > 0, "mesh {k}: cracked before the fields");
            for round in 0..4 {
                let when = format!("mesh {k} round {round}");
                for x in s.at.sigma.iter_mut() {
                    *x = stress(&mut rng);
                }
                for r in s.at.rho.iter_mut() {
                    *r = [0.0; 6].map(|_: f64| 0.01 * rng.gen_range(-1.0..1.0));
                }
                for x in s.at.sep_scale.iter_mut() {
                    *x = rng.gen_range(0.5..2.0);
                }
                s.refresh_all();
                let mut b: Vec<f64> = (0..s.mesh.n_vertices())
                    .map(|v| eigenvalue_bound(&reference(&s, v)))
                    .collect();
                b.sort_by(f64::total_cmp);
                s.params.toughness = b[b.len() / 2];
                // Every face moved: every node recomputed against the new τ.
                s.at.sigma.iter_mut().for_each(|x| x[0] += 1e-9);
                s.refresh_all();
                assert_eq!(check(&mut s, &when), s.mesh.n_vertices(), "{when}");
                let mixed = (0..s.mesh.n_faces())
                    .filter(|&f| {
                        let (p, m) = split(&s.at.cache.sigma_snap[f].unwrap());
                        p.iter().any(|&x| x != 0.0) && m.iter().any(|&x| x != 0.0)
                    })
                    .count();
                assert!(mixed > 0 && mixed < s.mesh.n_faces(), "{when}: mixed faces");
                // Events: split faces and rebuilt elements, σ as it was.
                let (e0, f0) = (s.crack_events, s.mesh.n_faces());
                s.crack_phase();
                assert!(
                    s.crack_events > e0 && s.mesh.n_faces() > f0,
                    "{when}: events"
                );
                for x in s.at.sigma.iter_mut() {
                    if rng.gen_bool(0.3) {
                        x[1] += 1e-6;
                    }
                }
                s.refresh_all();
                let n = check(&mut s, &format!("{when}, after events"));
                assert!(
                    n > 0 && n < s.mesh.n_vertices(),
                    "{when}: some nodes recomputed"
                );
            }
        }
    }
}
