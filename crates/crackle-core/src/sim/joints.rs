//! Cross-cutting joint sets (thesis Chapter 7, Figs. 7.1–7.6).
//!
//! A multi-set run is one `Simulation` that runs one joint set after another (§7.1):
//!
//! 1. set 0 runs as usual;
//! 2. [`Simulation::merge_sets`] merges its cracks (§7.3): every crack edge becomes an interior
//!    edge again with the set recorded in its [`JointMark`] (a bitmask, since a later set can
//!    crack along the same edge), the vertex copies of each origin are joined into one, and the
//!    displacement D each copy had accumulated is kept **per corner** (`Attrs::corner_disp`)
//!    instead of the thesis's ordered duplicate-vertex lists (§7.2);
//! 3. [`Simulation::begin_set`] starts the next set on the whole mesh with its own parameters
//!    and (from Python) its own heuristics. A split of an annotated edge gives the mark to both
//!    halves, and the new vertex's corners on each side get that side's displacement
//!    interpolated along the edge (`MeshObserver::corner_split`), as §7.2 interpolates saved
//!    forces. A set that should *end* on the ones before (Fig. 4.7, interacting sets) simply
//!    skips the merge and runs on the cracked mesh;
//! 4. after the last set, [`Simulation::reopen_sets`] re-opens every annotated edge (§7.4) by
//!    the same mark–split-by-fans–open mechanism that makes every crack, and adds to each vertex
//!    copy the displacement its corners carried: the final D of a copy is the earlier sets'
//!    (from the side of each earlier crack it lies on) plus the later sets' (per copy), so
//!    widening (§6.2) moves every side of every set the right way (Fig. 7.6).
//!
//! Why corners: after re-opening, every fan of a vertex copy lies inside one fan of the copy
//! it was merged from (later cracks only subdivide fans), so all its corners carry the same
//! earlier displacement. [`ReopenReport::corner_spread`] measures that (zero up to rounding).

use super::{growth_room, Simulation};
use crate::error::Error;
use crate::math::{add, norm, scale, sub};
use crate::mesh::{CrackTag, JointMark, NONE};
use crate::params::Params;
use std::collections::BTreeMap;

/// Sets are recorded as bits of a `u32` mask.
pub const MAX_SETS: u32 = 32;

/// What [`Simulation::merge_sets`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MergeReport {
    /// Crack edges merged (now annotated interior edges).
    pub edges: usize,
    /// Vertex copies removed (joined into their origin's first copy).
    pub vertices_joined: usize,
}

/// What [`Simulation::reopen_sets`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReopenReport {
    /// Annotated edges opened again.
    pub edges: usize,
    /// Crack edges of a later set along an earlier set's edge (tagged with the earlier set).
    pub shared: usize,
    /// Vertex copies made.
    pub copies: usize,
    /// Largest difference between the saved displacements of two corners of one vertex copy
    /// (simulation units): 0 up to rounding when the bookkeeping is right.
    pub corner_spread: f64,
}

impl Simulation {
    /// Merges every open crack (§7.1 step 3, §7.3) so that the next set runs on the whole
    /// mesh: crack edges become interior edges annotated with their set, copies of each origin
    /// are joined, and each corner keeps the displacement D its copy had accumulated (added to
    /// what earlier merges saved); the per-vertex D restarts from zero for the next set.
    ///
    /// Postconditions: `mesh.validate()` holds, no crack sides remain, the mesh has the input's
    /// genus and outline; per-vertex attributes follow the renumbering.
    pub fn merge_sets(&mut self) -> MergeReport {
        let nh = self.mesh.n_halfedges();
        if self.at.corner_disp.len() != nh {
            self.at.corner_disp = vec![[0.0; 3]; nh];
        }
        for h in 0..nh {
            let v = self.mesh.vert(h as u32) as usize;
            self.at.corner_disp[h] = add(&self.at.corner_disp[h], &self.at.disp[v]);
        }
        self.at.disp.iter_mut().for_each(|d| *d = [0.0; 3]);
        let edges = (0..nh as u32).filter(|&h| self.mesh.is_crack(h)).count() / 2;
        let before = self.mesh.n_vertices();
        self.mesh.merge_cracks(&mut self.at);
        let report = MergeReport {
            edges,
            vertices_joined: before - self.mesh.n_vertices(),
        };
        self.topology_changed();
        report
    }

    /// Cuts the given edges (pairs of current vertex ids, each with its joint-set bitmask and
    /// iteration) as cracks: a network carried from a proxy simulation onto this mesh
    /// (docs/scale.md). The edges are annotated like merged joint sets and opened by
    /// `reopen_sets`, so the one surgery path serves both. Outline edges are skipped.
    /// Returns the number of edges cut.
    pub fn carry_cracks(
        &mut self,
        pairs: &[[u32; 2]],
        masks: &[u32],
        iterations: &[u32],
    ) -> Result<usize, Error> {
        let nv = self.mesh.n_vertices() as u32;
        for (k, &[a, b]) in pairs.iter().enumerate() {
            if a >= nv || b >= nv || a == b {
                return Err(Error::Input(format!(
                    "carried crack edge {k} ({a}, {b}) is not an edge of the mesh ({nv} vertices)"
                )));
            }
            let h = self
                .mesh
                .find_halfedge(a, b)
                .or_else(|| self.mesh.find_halfedge(b, a));
            let Some(h) = h else {
                return Err(Error::Input(format!(
                    "carried crack edge {k} ({a}, {b}) is not an edge of the mesh"
                )));
            };
            if self.mesh.twin(h) == NONE {
                continue;
            }
            let old = self.mesh.joint(h);
            let (mask, it) = (masks[k].max(1), iterations[k]);
            let iteration = if old.is_some() {
                old.iteration.min(it)
            } else {
                it
            };
            self.mesh.set_joint(
                h,
                JointMark {
                    mask: old.mask | mask,
                    iteration,
                },
            );
        }
        Ok(self.reopen_sets().edges)
    }

    /// Re-opens the edges of every merged set (§7.4) and combines displacements: each vertex
    /// copy's D becomes its own (accumulated since the last merge) plus the displacement saved
    /// at its corners. A crack of a later set that runs along an earlier set's edge keeps both
    /// sets in its mark and is tagged with the lowest. Call once, after the last set.
    ///
    /// Postconditions: `mesh.validate()` holds; every annotated edge is a crack edge tagged
    /// with its mark's lowest set; `corner_disp` is empty again.
    pub fn reopen_sets(&mut self) -> ReopenReport {
        let mut report = ReopenReport::default();
        let nh = self.mesh.n_halfedges() as u32;
        // Live cracks along annotated edges: record their own set too, tag with the lowest.
        for h in 0..nh {
            let m = self.mesh.mate(h);
            if m == NONE || m < h {
                continue;
            }
            let j = self.mesh.joint(h);
            if !j.is_some() {
                continue;
            }
            let tag = self.mesh.tag(h);
            let j2 = j.with(tag);
            self.mesh.set_joint(h, j2);
            if j2.tag() != tag {
                self.mesh.set_crack_tag(h, j2.tag());
            }
            report.shared += 1;
        }
        // Annotated interior edges: mark them all, split their ends by fans, open by tag.
        let edges = self.mesh.joint_edges();
        report.edges = edges.len();
        let mut groups: BTreeMap<(u32, u32), Vec<u32>> = BTreeMap::new();
        let mut ends = Vec::with_capacity(2 * edges.len());
        for &h in &edges {
            let t = self.mesh.joint(h).tag();
            groups.entry((t.set, t.iteration)).or_default().push(h);
            self.mesh.mark_crack(h);
            ends.push(self.mesh.vert(h));
            ends.push(self.mesh.head(h));
        }
        ends.sort_unstable();
        ends.dedup();
        for v in ends {
            report.copies += self.mesh.split_vertex_by_fans(v, &mut self.at).len();
        }
        for ((set, iteration), hs) in &groups {
            self.mesh.open_marked(
                hs,
                CrackTag {
                    set: *set,
                    iteration: *iteration,
                },
            );
        }
        // Displacement: the copy's own D plus what its corners saved.
        if self.at.corner_disp.len() == self.mesh.n_halfedges() {
            let nv = self.mesh.n_vertices();
            let mut sum = vec![[0.0; 3]; nv];
            let mut first = vec![[f64::NAN; 3]; nv];
            let mut count = vec![0u32; nv];
            for h in 0..self.mesh.n_halfedges() {
                let v = self.mesh.vert(h as u32) as usize;
                let c = self.at.corner_disp[h];
                if count[v] == 0 {
                    first[v] = c;
                } else {
                    report.corner_spread = report.corner_spread.max(norm(&sub(&c, &first[v])));
                }
                sum[v] = add(&sum[v], &c);
                count[v] += 1;
            }
            for v in 0..nv {
                let k = 1.0 / count[v].max(1) as f64;
                self.at.disp[v] = add(&self.at.disp[v], &scale(&sum[v], k));
            }
        }
        self.at.corner_disp = Vec::new();
        self.topology_changed();
        report
    }

    /// Starts the next joint set (§7.1 step 4) on the current mesh, cracked or merged: the
    /// set number goes up, `params` are the new set's, stress and residuals start from zero,
    /// the new set's initial shrinkage (with its noise) is applied and the queue rebuilt. The
    /// iteration counter runs on (crack tags stay in time order); the new set runs its own
    /// `params.iterations` from here. Displacement D keeps accumulating per vertex copy.
    pub fn begin_set(&mut self, params: Params) -> Result<(), Error> {
        params.validate()?;
        if self.set + 1 >= MAX_SETS {
            return Err(Error::Input(format!(
                "at most {} joint sets are supported (edges record their sets as a 32-bit mask)",
                MAX_SETS
            )));
        }
        if params.relax_rate > self.stability_dt {
            self.warnings.push(format!(
                "set {}: relax_rate Δt = {} is above the stability limit ≈ {:.4}; lower relax_rate",
                self.set + 1,
                params.relax_rate,
                self.stability_dt
            ));
        }
        // Room for this set's growth, as at the start of a run.
        let (grow_f, grow_v) = growth_room(&self.mesh);
        self.mesh.reserve(grow_f, grow_v);
        self.at.reserve(grow_f, grow_v);
        if !self.at.corner_disp.is_empty() {
            self.at.corner_disp.reserve(3 * grow_f);
        }
        self.set += 1;
        self.set_start = self.iteration;
        self.params = params;
        self.done = false;
        self.quiet = 0;
        self.at.sigma.iter_mut().for_each(|s| *s = [0.0; 3]);
        self.at.rho.iter_mut().for_each(|r| *r = [0.0; 6]);
        self.at
            .cache
            .dormant
            .iter_mut()
            .for_each(|d| *d = f64::NEG_INFINITY);
        let c0 = self.params.initial_shrinkage;
        self.add_shrinkage(c0);
        self.external_stress = true;
        self.refresh_all();
        Ok(())
    }

    /// After a renumbering of vertices (`Mesh::merge_cracks`) or a re-opening: every derived
    /// value is recomputed and every face counts as changed at the next refresh.
    pub(crate) fn topology_changed(&mut self) {
        self.at.cache.invalidate();
        self.queue.clear();
        self.at.dirty.clear();
        self.at.touched.clear();
        self.refresh_all();
    }
}
