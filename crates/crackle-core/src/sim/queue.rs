//! The max-queue of failing nodes (thesis §3.1: the most stressed node cracks first).
//!
//! Entries are (v⁺, node), largest v⁺ first, ties to the lower node id. Entries go stale when
//! a node's v⁺ changes; the reader skips an entry whose value is no longer the node's.
//!
//! v⁺ (eq. 3.6, the largest eigenvalue of the tensor of eq. 3.3) of most failing nodes is
//! never needed: only the top `keep` enter the heap. The refresh may therefore leave a node
//! *pending*: its v⁺ slot holds an upper bound and `pending` its tensor, whose eigenvalue is
//! taken when a rebuild can reach it (`exact`). The bound is only an ordering aid: every
//! value the heap holds or compares is the exact one, so the queue is the one exact
//! evaluation of every node gives.

use crate::math::{max_eigenvalue, Sym3};
use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;

#[derive(Clone, Copy, PartialEq)]
struct Key(f64, Reverse<u32>);
impl Eq for Key {}
impl PartialOrd for Key {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Key {
    fn cmp(&self, o: &Self) -> Ordering {
        self.0.total_cmp(&o.0).then(self.1.cmp(&o.1))
    }
}

/// `pending[v][0]` of a node whose v⁺ slot is exact.
pub(crate) const EXACT: f64 = f64::NAN;

/// An upper bound of `max_eigenvalue(a)` (the computed value, rounding included), or `None`
/// where `a` is too large or not finite to vouch for it. min(Gershgorin, q + 2p): with the
/// mean q of the diagonal and p² = ‖a − qI‖²/6, the eigenvalues of a − qI sum to 0 and their
/// squares to 6p², so none exceeds 2p (the closed form is q + 2p cos φ). The margin, 1e-6 of
/// Σ|a_ij|, covers the rounding of both sides (the acos of the closed form loses ~√ε·p).
#[inline]
pub(crate) fn safe_bound(a: &Sym3) -> Option<f64> {
    let [xx, xy, xz, yy, yz, zz] = *a;
    let s = xx.abs() + yy.abs() + zz.abs() + xy.abs() + xz.abs() + yz.abs();
    if s.is_nan() || s >= 1e100 {
        return None; // NaN or huge: the caller takes the exact value
    }
    let g = (xx + xy.abs() + xz.abs())
        .max(yy + xy.abs() + yz.abs())
        .max(zz + xz.abs() + yz.abs());
    let q = (xx + yy + zz) / 3.0;
    let p2 = (xx - q) * (xx - q)
        + (yy - q) * (yy - q)
        + (zz - q) * (zz - q)
        + 2.0 * (xy * xy + xz * xz + yz * yz);
    let d = q + (p2 * (2.0 / 3.0)).sqrt();
    Some(g.min(d) + (1e-6 * s + 1e-300))
}

/// v⁺ of node v made exact: a pending node's eigenvalue (eq. 3.6) into its slot, once.
#[inline]
fn take_exact(pending: &mut [Sym3], vplus: &mut [f64], v: usize) -> f64 {
    if let Some(t) = pending.get_mut(v) {
        if !t[0].is_nan() {
            vplus[v] = max_eigenvalue(t);
            t[0] = EXACT;
        }
    }
    vplus[v]
}

/// A heap that may hold only the top of the failing nodes (see `rebuild`).
#[derive(Default)]
pub(crate) struct Queue {
    heap: BinaryHeap<Key>,
    /// The heap holds only the top `keep` of the failing nodes.
    truncated: bool,
    /// Per vertex (up to the length at the last refresh; later vertices are exact): the
    /// effective tensor of a pending node, `[EXACT, ..]` where v⁺ is exact.
    pub(crate) pending: Vec<Sym3>,
}

impl Queue {
    /// Queues the nodes with v⁺ > τ that are awake (v⁺ more than 5% past the value they
    /// went dormant at). Only the `keep` most stressed enter the heap; if it runs dry while
    /// more were failing, `needs_rebuild` says so.
    ///
    /// Candidates go in descending order of their slot (exact v⁺, or the bound of a pending
    /// node, which is then made exact); the scan stops once more than `keep` fail and the
    /// next slot is below the keep-th exact v⁺ (a node at that value could still win its tie).
    pub fn rebuild(&mut self, vplus: &mut [f64], dormant: &[f64], tau: f64, keep: usize) {
        let pending = &mut self.pending;
        let mut cand: Vec<Key> = (0..vplus.len())
            .filter(|&v| vplus[v] > tau && vplus[v] > 1.05 * dormant[v])
            .map(|v| Key(vplus[v], Reverse(v as u32)))
            .collect();
        let mut top: BinaryHeap<Reverse<Key>> = BinaryHeap::with_capacity(keep + 1);
        let mut failing = 0usize;
        let mut rest = &mut cand[..];
        // Four times the top: the scan rarely needs a second selection over the rest.
        let mut batch = 4 * (keep + 1);
        'scan: while !rest.is_empty() {
            let take = batch.min(rest.len());
            if take < rest.len() {
                rest.select_nth_unstable_by(take - 1, |a, b| b.cmp(a));
            }
            let (head, tail) = rest.split_at_mut(take);
            head.sort_unstable_by(|a, b| b.cmp(a));
            for k in head.iter() {
                if failing > keep && top.peek().is_none_or(|Reverse(t)| k.0 < t.0) {
                    break 'scan;
                }
                let v = k.1 .0 as usize;
                let x = take_exact(pending, vplus, v);
                if x > tau && x > 1.05 * dormant[v] {
                    failing += 1;
                    if keep > 0 {
                        top.push(Reverse(Key(x, k.1)));
                        if top.len() > keep {
                            top.pop();
                        }
                    }
                }
            }
            rest = tail;
            batch *= 2;
        }
        self.truncated = failing > keep;
        self.heap = top.into_iter().map(|Reverse(k)| k).collect();
    }

    /// v⁺ of node v, exact (taking the eigenvalue of a pending node).
    pub fn exact(&mut self, vplus: &mut [f64], v: u32) -> f64 {
        take_exact(&mut self.pending, vplus, v as usize)
    }

    /// Node v's v⁺ slot was just set exactly.
    #[inline]
    pub fn set_exact(&mut self, v: u32) {
        if let Some(t) = self.pending.get_mut(v as usize) {
            t[0] = EXACT;
        }
    }

    /// The heap ran dry but more nodes were failing when it was built.
    pub fn needs_rebuild(&self) -> bool {
        self.heap.is_empty() && self.truncated
    }

    pub fn push(&mut self, vplus: f64, v: u32) {
        self.heap.push(Key(vplus, Reverse(v)));
    }

    /// The most stressed entry (v⁺, node), possibly stale.
    pub fn pop(&mut self) -> Option<(f64, u32)> {
        self.heap.pop().map(|Key(val, Reverse(v))| (val, v))
    }

    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }

    /// Empties the heap and forgets pending tensors (after a renumbering every v⁺ is
    /// recomputed).
    pub fn clear(&mut self) {
        self.heap.clear();
        self.pending.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The queue before pending nodes: every v⁺ exact, the top `keep` by (v⁺, lower id).
    fn reference(vplus: &[f64], dormant: &[f64], tau: f64, keep: usize) -> (Vec<(f64, u32)>, bool) {
        let mut failing: Vec<Key> = (0..vplus.len())
            .filter(|&v| vplus[v] > tau && vplus[v] > 1.05 * dormant[v])
            .map(|v| Key(vplus[v], Reverse(v as u32)))
            .collect();
        let truncated = failing.len() > keep;
        failing.sort_unstable_by(|a, b| b.cmp(a));
        failing.truncate(keep);
        (failing.iter().map(|k| (k.0, k.1 .0)).collect(), truncated)
    }

    /// Random symmetric tensors: general, diagonal, with a repeated eigenvalue (rotated), zero.
    fn tensor(rng: &mut impl Rng) -> Sym3 {
        let mut t = [0.0; 6];
        match rng.gen_range(0..5) {
            0 => t.iter_mut().for_each(|x| *x = rng.gen_range(-1.0..1.0)),
            1 => [0, 3, 5]
                .iter()
                .for_each(|&i| t[i] = rng.gen_range(-1.0..1.0)),
            2 | 3 => {
                // a·I + b·nnᵀ: eigenvalues a+b, a, a (b > 0: a simple top, else a double one).
                let (a, b) = (rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
                let n: [f64; 3] = [rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), 0.3];
                let k = 1.0 / (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
                let o = crate::math::outer(&n);
                for i in 0..6 {
                    t[i] = b * k * o[i];
                }
                for i in [0, 3, 5] {
                    t[i] += a;
                }
            }
            _ => {}
        }
        let s = [1e-8, 1.0, 1e6][rng.gen_range(0..3)];
        t.iter_mut().for_each(|x| *x *= s);
        t
    }

    #[test]
    fn safe_bound_is_above_the_computed_eigenvalue() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        for _ in 0..200_000 {
            let t = tensor(&mut rng);
            let b = safe_bound(&t).unwrap();
            assert!(max_eigenvalue(&t) <= b, "{t:?}");
        }
        assert!(safe_bound(&[f64::NAN, 0.0, 0.0, 1.0, 0.0, 1.0]).is_none());
        assert!(safe_bound(&[1e200, 0.0, 0.0, 1.0, 0.0, 1.0]).is_none());
    }

    /// Pending nodes (bound in the slot, tensor aside) give the queue — order, truncation,
    /// and every value popped — of exact evaluation of every node, with ties at the cut,
    /// exact and pending nodes mixed, dormant nodes, and rebuilds after the first.
    #[test]
    fn pending_selection_gives_the_exact_queue() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        for case in 0..400 {
            let n = rng.gen_range(1..400);
            // Few distinct tensors in some cases: many equal v⁺ (ties broken by id).
            let distinct = if case % 3 == 0 {
                rng.gen_range(1..6)
            } else {
                n
            };
            let pool: Vec<Sym3> = (0..distinct).map(|_| tensor(&mut rng)).collect();
            let ts: Vec<Sym3> = (0..n).map(|_| pool[rng.gen_range(0..distinct)]).collect();
            let exact: Vec<f64> = ts.iter().map(max_eigenvalue).collect();
            let dormant: Vec<f64> = (0..n)
                .map(|v| {
                    if rng.gen_bool(0.1) {
                        exact[v] * rng.gen_range(0.9..1.0)
                    } else {
                        f64::NEG_INFINITY
                    }
                })
                .collect();
            let tau = if rng.gen_bool(0.5) {
                0.0
            } else {
                exact[rng.gen_range(0..n)]
            };
            let keep = [0, 1, 2, 7, 50, 1000][rng.gen_range(0..6)];
            let mut q = Queue::default();
            let mut vplus = exact.clone();
            q.pending = vec![[EXACT; 6]; n];
            for v in 0..n {
                if rng.gen_bool(0.8) {
                    if let Some(b) = safe_bound(&ts[v]) {
                        vplus[v] = b;
                        q.pending[v] = ts[v];
                    }
                }
            }
            // A shorter table: the nodes past it are exact.
            q.pending.truncate(n - rng.gen_range(0..n.min(5)));
            for v in q.pending.len()..n {
                vplus[v] = exact[v];
            }
            for round in 0..2 {
                let (want, want_trunc) = reference(&exact, &dormant, tau, keep);
                q.rebuild(&mut vplus, &dormant, tau, keep);
                assert_eq!(q.truncated, want_trunc, "case {case} round {round}");
                let mut got = Vec::new();
                while let Some(e) = q.pop() {
                    got.push(e);
                }
                assert!(got.len() == want.len(), "case {case} round {round}");
                for (g, w) in got.iter().zip(&want) {
                    assert!(g.0.to_bits() == w.0.to_bits() && g.1 == w.1, "case {case}");
                }
                for v in 0..n {
                    let x = q.exact(&mut vplus, v as u32);
                    assert_eq!(x.to_bits(), exact[v].to_bits());
                }
                if round == 0 {
                    // Some nodes pending again (as after another refresh).
                    for v in 0..q.pending.len() {
                        if rng.gen_bool(0.5) {
                            vplus[v] = safe_bound(&ts[v]).unwrap();
                            q.pending[v] = ts[v];
                        }
                    }
                }
            }
        }
    }
}
