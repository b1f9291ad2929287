//! v⁺ per node: the largest eigenvalue of the effective separation tensor s_n ς_n + ρ_n
//! (thesis eq. 3.3, with the residual of eq. 5.3 and the scale of §4.2.4), refreshed over the
//! whole mesh between iterations and locally after each crack event; the refresh feeds the
//! queue.

use super::queue::{safe_bound, EXACT};
use super::Simulation;
use crate::math::{add3, eigenvalue_bound, max_eigenvalue, Sym3};
use crate::physics::stress::{self, SeparationAcc};
use rayon::prelude::*;
use std::time::Instant;

/// A face whose stress components all moved less than this since the last refresh keeps
/// its nodes' cached v⁺ (the change in v⁺ is of the same order: far below any τ).
const SIGMA_EPS: f64 = 1e-13;
/// How many times an iteration's attempt cap of failing nodes the queue keeps.
const QUEUE_KEEP: usize = 4;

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
        let (split, changed, snap) = (&mut c.split, &mut c.changed, &mut c.sigma_snap);
        let vplus = &mut c.vplus;
        let pending = &mut self.queue.pending;
        pending.resize(vplus.len(), [EXACT; 6]);
        self.pool.install(|| {
            // The snapshot of a changed face is taken here: the node pass reads only
            // `changed` and `split`.
            split
                .par_iter_mut()
                .zip(changed.par_iter_mut())
                .zip(snap.par_iter_mut())
                .enumerate()
                .for_each(|(f, ((sp, ch), sn))| {
                    let s = &sigma[f];
                    *ch = match sn {
                        None => true,
                        Some(o) => {
                            (s[0] - o[0]).abs() > SIGMA_EPS
                                || (s[1] - o[1]).abs() > SIGMA_EPS
                                || (s[2] - o[2]).abs() > SIGMA_EPS
                        }
                    };
                    if *ch {
                        *sp = stress::split(s);
                        *sn = Some(*s);
                    }
                });
            vplus
                .par_iter_mut()
                .zip(pending.par_iter_mut())
                .enumerate()
                .for_each(|(v, (out, pend))| {
                    let corners = csr.of(v);
                    if !corners.iter().any(|&c| changed[(c / 3) as usize]) {
                        return;
                    }
                    let mut acc = SeparationAcc::default();
                    for &c in corners {
                        let f = (c / 3) as usize;
                        acc.add_split_corner(&el[f], &split[f].0, &split[f].1, (c % 3) as usize);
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
            self.at.el[f as usize] =
                crate::physics::element::build(&self.mesh.face_pos(f), e.u, e.v, self.zeta);
            self.at.touched.extend(self.mesh.face(f));
        }
        self.relaxer.note_changes(&[], &dirty);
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
