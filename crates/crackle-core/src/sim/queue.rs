//! The max-queue of failing nodes (thesis §3.1: the most stressed node cracks first).
//!
//! Entries are (v⁺, node), largest v⁺ first, ties to the lower node id. Entries go stale when
//! a node's v⁺ changes; the reader skips an entry whose value is no longer the node's.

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

/// A heap that may hold only the top of the failing nodes (see `rebuild`).
#[derive(Default)]
pub(crate) struct Queue {
    heap: BinaryHeap<Key>,
    /// The heap holds only the top `keep` of the failing nodes.
    truncated: bool,
}

impl Queue {
    /// Queues the nodes with v⁺ > τ that are awake (v⁺ more than 5% past the value they
    /// went dormant at). Only the `keep` most stressed enter the heap; if it runs dry while
    /// more were failing, `needs_rebuild` says so.
    pub fn rebuild(&mut self, vplus: &[f64], dormant: &[f64], tau: f64, keep: usize) {
        let mut failing: Vec<Key> = (0..vplus.len())
            .filter(|&v| vplus[v] > tau && vplus[v] > 1.05 * dormant[v])
            .map(|v| Key(vplus[v], Reverse(v as u32)))
            .collect();
        self.truncated = failing.len() > keep;
        if self.truncated {
            failing.select_nth_unstable_by(keep, |a, b| b.cmp(a));
            failing.truncate(keep);
        }
        self.heap = BinaryHeap::from(failing);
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

    pub fn clear(&mut self) {
        self.heap.clear();
    }
}
