//! Crack insertion at a failing node (thesis Chapter 5, Figs. 5.1–5.3, eqs. 5.2–5.3).
//!
//! The crack plane through the node, with normal n̂⁺ projected into the tangent plane, cuts
//! the node's fan in up to two branches. Each branch follows an existing edge within θ₁,
//! is dropped within θ₂ of an existing crack (no back-cracking), snaps to the nearer end of
//! the crossed edge when the crossing lies within `edge_snap` of it, and otherwise splits
//! the crossed edge. The branch edges then become crack edges in one `crack_edges` call.
//!
//! A split never puts a vertex within a tolerance of another one (docs/thesis-notes.md,
//! "Crack insertion (§5, Figs. 5.1–5.2)"): where the crossing lies within `cap_fraction` of
//! the crossed edge's length of the node itself or of the vertex across the edge, or a new
//! triangle would have an altitude under `min_height`, the crossed edge is flipped first (the
//! local remeshing of Fig. 5.1, right) and the branches are planned again; where it cannot be
//! flipped the branch is dropped. Without this, a tip running straight on (finishing, §6.4)
//! towards a nearby tip splits ever closer to itself, a geometric regress that stacks vertex
//! ids 1e-11 apart.
//!
//! `Simulation::crack_phase` pops the queue and cracks up to η failing nodes per iteration.

use super::{Attrs, Simulation};
use crate::math::{
    add3, cross, dot, lerp, max_eigenpair, max_eigenvalue, norm, normalize, outer, scale, sub,
};
use crate::mesh::{
    altitude_and_normal, id_map, next, prev, vertex_normal, CrackTag, IdHashSet, IdMap, Mesh, NONE,
};
use crate::params::Params;
use std::time::Instant;

/// Angles and factors of a crack event.
#[derive(Clone, Copy, Debug)]
pub struct CrackSettings {
    pub tau: f64,
    pub alpha: f64,
    pub boost: f64,
    pub cos_snap: f64,
    pub cos_back: f64,
    pub edge_snap: f64,
    /// A split point closer than this fraction of the crossed edge's length to the node or
    /// to the vertex across the edge would leave a cap (an angle near 180°): flip instead.
    pub cap_fraction: f64,
    /// The smallest altitude a triangle made by a split may have (simulation units).
    pub min_height: f64,
}

/// Default `CrackSettings::cap_fraction`: below every split of a run proper (the smallest
/// measured on mud is 0.09 of the crossed edge), above the regress of finishing.
pub const CAP_FRACTION: f64 = 0.05;
/// Default `CrackSettings::min_height`, as a fraction of the simulation's mean edge.
pub const MIN_HEIGHT_FRACTION: f64 = 1e-3;
/// Flips one crack event may make before it drops a branch it cannot split cleanly.
const MAX_FLIPS: usize = 2;

impl From<&Params> for CrackSettings {
    /// The settings a run's parameters give (τ, α, boost, θ₁, θ₂, far-end snap).
    fn from(p: &Params) -> Self {
        CrackSettings {
            tau: p.toughness,
            alpha: p.propagation,
            boost: p.residual_boost,
            cos_snap: p.snap_angle.to_radians().cos(),
            cos_back: p.backcrack_angle.to_radians().cos(),
            edge_snap: p.edge_snap,
            cap_fraction: CAP_FRACTION,
            min_height: MIN_HEIGHT_FRACTION * super::SIM_MEAN_EDGE,
        }
    }
}

/// What a crack event did.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// Branch ends that became crack tips, and ends that became junctions.
    Cracked { tips: Vec<u32>, junctions: Vec<u32> },
    /// No branch survived (all dropped, or the plane misses the open fan).
    NoOp,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Branch {
    /// Crack the existing edge from the node to this ring vertex.
    Follow(u32),
    /// Split this link half-edge (opposite the node) at t, crack node → new vertex.
    Split(u32, f64),
}

/// The branches of a crack through node n whose crack plane has (tangent) normal d.
/// With `only`, just the branch on that side of n (a crack going one way).
fn branches(
    mesh: &Mesh,
    n: u32,
    d: &[f64; 3],
    c: &[f64; 3],
    s: &CrackSettings,
    only: Option<&[f64; 3]>,
) -> Vec<Branch> {
    let ring: Vec<u32> = mesh.outgoing(n).collect();
    // Positions relative to the node are read in each face's own corners (a periodic mesh
    // places a vertex differently across a seam).
    let rel = |h: u32, corner: u32| sub(&mesh.corner_pos(corner), &mesh.corner_pos(h));
    // Spokes: (ring vertex, edge is boundary).
    let mut spokes: Vec<(u32, bool)> = ring
        .iter()
        .map(|&h| (mesh.head(h), mesh.is_boundary(h)))
        .collect();
    let mut spoke_dirs: Vec<[f64; 3]> = ring.iter().map(|&h| normalize(&rel(h, next(h)))).collect();
    if mesh.is_boundary(ring[0]) {
        let last = *ring.last().unwrap();
        spokes.push((mesh.vert(prev(last)), true));
        spoke_dirs.push(normalize(&rel(last, prev(last))));
    }
    // Best crossing per side of the node along c.
    let mut best: [Option<(f64, u32, f64, [f64; 3])>; 2] = [None, None];
    for &h in &ring {
        let link = next(h);
        let (px, py) = (rel(h, link), rel(h, prev(h)));
        let sx = dot(d, &px);
        let sy = dot(d, &py);
        if sx == sy || (sx > 0.0 && sy > 0.0) || (sx < 0.0 && sy < 0.0) {
            continue;
        }
        let t = sx / (sx - sy);
        let w = normalize(&lerp(&px, &py, t));
        let a = dot(c, &w);
        if only.is_some_and(|o| dot(o, &w) <= 0.0) {
            continue;
        }
        let side = usize::from(a < 0.0);
        if best[side].map_or(true, |b| a.abs() > b.0) {
            best[side] = Some((a.abs(), link, t, w));
        }
    }
    let mut out: Vec<Branch> = Vec::new();
    for (_, link, t, w) in best.into_iter().flatten() {
        // No back-cracking: too close to a crack (or the outline) at n.
        let near_crack = spokes
            .iter()
            .zip(&spoke_dirs)
            .any(|(&(_, bnd), sd)| bnd && dot(&w, sd) > s.cos_back);
        if near_crack {
            continue;
        }
        let spoke_of = |v: u32| spokes.iter().position(|&(r, _)| r == v);
        let follow = |v: u32| -> Option<Branch> {
            let i = spoke_of(v)?;
            (!spokes[i].1).then_some(Branch::Follow(v))
        };
        let (bi, bc) = spoke_dirs
            .iter()
            .enumerate()
            .map(|(i, sd)| (i, dot(&w, sd)))
            .fold((0, f64::NEG_INFINITY), |a, b| if b.1 > a.1 { b } else { a });
        // A junction (three crack edges or more) is never snapped to: a fourth would make a
        // crossing; the branch splits the crossed edge beside it instead, a T on its crack.
        let open = |v: u32| mesh.crack_degree(v) < 3;
        let (x, y) = (mesh.vert(link), mesh.head(link));
        let b = if bc > s.cos_snap && open(spokes[bi].0) {
            follow(spokes[bi].0)
        } else if t < s.edge_snap && open(x) {
            follow(x)
        } else if t > 1.0 - s.edge_snap && open(y) {
            follow(y)
        } else if mesh.is_crack(link) {
            // Landing on a crack: at least half an edge from a junction at either end, so that
            // the new T does not sit against it (a picture reads the two as one crossing).
            let (lo, hi) = (
                if open(x) { s.edge_snap } else { 0.5 },
                if open(y) { 1.0 - s.edge_snap } else { 0.5 },
            );
            Some(Branch::Split(link, t.clamp(lo.min(hi), hi.max(lo))))
        } else {
            Some(Branch::Split(link, t.clamp(s.edge_snap, 1.0 - s.edge_snap)))
        };
        if let Some(b) = b {
            if !out.contains(&b) {
                out.push(b);
            }
        }
    }
    out
}

/// True if splitting link half-edge `link` (opposite node n) at t leaves no vertex within
/// `cap_fraction` × the edge's length of n or of the vertex across the edge (or across its
/// crack mate), and no new triangle with an altitude under `min_height`.
fn split_is_clean(mesh: &Mesh, n: u32, link: u32, t: f64, s: &CrackSettings) -> bool {
    // Positions in link's face; apexes across the edge brought over from their faces
    // (a periodic mesh places a vertex differently across a seam).
    let _ = n;
    let (px, py) = (mesh.corner_pos(link), mesh.corner_pos(next(link)));
    let pos = |v: u32| if v == mesh.vert(link) { px } else { py };
    let (x, y) = (mesh.vert(link), mesh.head(link));
    let p = lerp(&pos(x), &pos(y), t);
    let tol = s.cap_fraction * norm(&sub(&pos(y), &pos(x)));
    let mut apexes = vec![mesh.corner_pos(prev(link))];
    for other in [mesh.twin(link), mesh.mate(link)] {
        if other != NONE {
            let rel = sub(&mesh.corner_pos(prev(other)), &mesh.corner_pos(other));
            apexes.push([py[0] + rel[0], py[1] + rel[1], py[2] + rel[2]]);
        }
    }
    apexes.iter().all(|&pz| {
        norm(&sub(&p, &pz)) >= tol
            && altitude_and_normal(&pz, &pos(x), &p).0 >= s.min_height
            && altitude_and_normal(&pz, &p, &pos(y)).0 >= s.min_height
    })
}

/// The branches of a crack through n, with the crossed edges of unclean splits flipped
/// first (at most `MAX_FLIPS`); splits that stay unclean are dropped.
fn clean_branches(
    mesh: &mut Mesh,
    at: &mut Attrs,
    n: u32,
    d: &[f64; 3],
    c: &[f64; 3],
    s: &CrackSettings,
    only: Option<&[f64; 3]>,
) -> Vec<Branch> {
    let mut flips = 0;
    loop {
        let plan = branches(mesh, n, d, c, s, only);
        let unclean = |b: &Branch| match *b {
            Branch::Split(link, t) => !split_is_clean(mesh, n, link, t, s),
            Branch::Follow(_) => false,
        };
        let Some(&Branch::Split(link, _)) = plan.iter().find(|b| unclean(b)) else {
            return plan;
        };
        if flips < MAX_FLIPS && mesh.can_flip_edge(link, s.min_height) {
            mesh.flip_edge(link, at);
            flips += 1;
            continue;
        }
        return plan.into_iter().filter(|b| !unclean(b)).collect();
    }
}

/// Cracks node n (Fig. 5.1) whose effective separation tensor has largest eigenvalue
/// `vplus` with unit eigenvector `nplus`. Hands α·v*·n̂⁺n̂⁺ᵀ (eqs. 5.2–5.3, v* = v⁺ − τ +
/// boost) to each new tip, clears the residual of every vertex the crack splits, and
/// records touched faces in `at.dirty`.
pub fn crack_node(
    mesh: &mut Mesh,
    at: &mut Attrs,
    n: u32,
    vplus: f64,
    nplus: [f64; 3],
    s: &CrackSettings,
    tag: CrackTag,
) -> Event {
    crack_node_towards(mesh, at, n, vplus, nplus, None, s, tag)
}

/// `crack_node` with, given `forward`, only the branch on its side of n: a crack going on
/// one way (finishing turns a tip towards a crack beside it, §6.4).
#[allow(clippy::too_many_arguments)]
pub fn crack_node_towards(
    mesh: &mut Mesh,
    at: &mut Attrs,
    n: u32,
    vplus: f64,
    nplus: [f64; 3],
    forward: Option<[f64; 3]>,
    s: &CrackSettings,
    tag: CrackTag,
) -> Event {
    let normal = vertex_normal(mesh, n);
    let d = sub(&nplus, &scale(&normal, dot(&nplus, &normal)));
    if norm(&d) < 1e-6 {
        return Event::NoOp;
    }
    let d = normalize(&d);
    let c = cross(&normal, &d);
    let plan = clean_branches(mesh, at, n, &d, &c, s, forward.as_ref());
    if plan.is_empty() {
        return Event::NoOp;
    }
    let mut edges = Vec::with_capacity(2);
    let mut ends = Vec::with_capacity(2);
    for b in plan {
        let (end, was_interior) = match b {
            Branch::Follow(r) => (r, !mesh.is_boundary_vertex(r)),
            Branch::Split(link, t) => {
                let on_boundary = mesh.is_boundary(link);
                (mesh.split_edge(link, t, at), !on_boundary)
            }
        };
        match mesh.find_halfedge(n, end) {
            Some(h) if mesh.can_mark_crack(h) => {
                edges.push(h);
                ends.push((end, was_interior));
            }
            _ => {}
        }
    }
    if edges.is_empty() {
        return Event::NoOp;
    }
    at.touched.push(n);
    at.touched.extend(ends.iter().map(|&(e, _)| e));
    mesh.crack_edges(&edges, tag, at);
    let vstar = (vplus - s.tau + s.boost).max(0.0);
    let res = outer(&nplus);
    at.rho[n as usize] = [0.0; 6];
    let mut tips = Vec::new();
    let mut junctions = Vec::new();
    for (e, was_interior) in ends {
        if was_interior {
            add3(&mut at.rho[e as usize], &res, s.alpha * vstar);
            tips.push(e);
        } else {
            at.rho[e as usize] = [0.0; 6];
            junctions.push(e);
        }
    }
    Event::Cracked { tips, junctions }
}

/// The nodes cracked so far in one batch, for the relief test (`near`). A small batch is
/// scanned; past `RELIEF_SCAN` nodes they are hashed into cells (x, y) at least the relief
/// radius wide and `near` reads the 9 cells around a node instead of every node of the batch
/// (η grows with the mesh: a scan would make each event cost O(η)). Distances are the nearest
/// image's on a periodic domain (`Mesh::delta_between`), the same test either way.
struct Relief {
    r2: f64,
    points: Vec<[f64; 3]>,
    /// Cell size in x and y, and on a periodic axis the number of cells per period (0: not
    /// periodic; 1: the period is under three cells, every node in one cell along it).
    size: [f64; 2],
    wrap: [i64; 2],
    period: [f64; 2],
    cells: IdMap<[i64; 2], Vec<u32>>,
}

/// Batches up to this many cracked nodes are scanned (cheaper than 9 cell look-ups).
const RELIEF_SCAN: usize = 64;

impl Relief {
    fn new(mesh: &Mesh, r: f64) -> Relief {
        let period = mesh.period();
        let (mut size, mut wrap) = ([r.max(f64::MIN_POSITIVE); 2], [0i64; 2]);
        for i in 0..2 {
            if period[i] > 0.0 {
                let n = (period[i] / size[i]).floor() as i64;
                wrap[i] = if n >= 3 { n } else { 1 };
                size[i] = period[i] / wrap[i] as f64;
            }
        }
        Relief {
            r2: r * r,
            points: Vec::new(),
            size,
            wrap,
            period,
            cells: id_map(0),
        }
    }

    fn cell(&self, p: &[f64; 3]) -> [i64; 2] {
        let mut c = [0i64; 2];
        for i in 0..2 {
            c[i] = if self.wrap[i] > 0 {
                let x = p[i].rem_euclid(self.period[i]);
                ((x / self.size[i]).floor() as i64).clamp(0, self.wrap[i] - 1)
            } else {
                (p[i] / self.size[i]).floor() as i64
            };
        }
        c
    }

    fn insert(&mut self, p: [f64; 3]) {
        self.points.push(p);
        if self.points.len() == RELIEF_SCAN + 1 {
            for k in 0..self.points.len() {
                let c = self.cell(&self.points[k]);
                self.cells.entry(c).or_default().push(k as u32);
            }
        } else if self.points.len() > RELIEF_SCAN + 1 {
            let c = self.cell(&p);
            let k = self.points.len() as u32 - 1;
            self.cells.entry(c).or_default().push(k);
        }
    }

    fn within(&self, mesh: &Mesh, p: &[f64; 3], q: &[f64; 3]) -> bool {
        let e = mesh.delta_between(p, q);
        e[0] * e[0] + e[1] * e[1] + e[2] * e[2] < self.r2
    }

    /// True if a node of the batch lies within the relief radius of p.
    fn near(&self, mesh: &Mesh, p: &[f64; 3]) -> bool {
        if self.points.len() <= RELIEF_SCAN {
            return self.points.iter().any(|q| self.within(mesh, p, q));
        }
        let c = self.cell(p);
        let steps = |i: usize| -> &'static [i64] {
            if self.wrap[i] == 1 {
                &[0]
            } else {
                &[-1, 0, 1]
            }
        };
        let axis = |i: usize, d: i64| {
            if self.wrap[i] > 0 {
                (c[i] + d).rem_euclid(self.wrap[i])
            } else {
                c[i] + d
            }
        };
        steps(0).iter().any(|&dx| {
            steps(1).iter().any(|&dy| {
                self.cells
                    .get(&[axis(0, dx), axis(1, dy)])
                    .is_some_and(|ks| {
                        ks.iter()
                            .any(|&k| self.within(mesh, p, &self.points[k as usize]))
                    })
            })
        })
    }
}

impl Simulation {
    pub(super) fn settings(&self) -> CrackSettings {
        CrackSettings::from(&self.params)
    }

    pub(super) fn attempt_cap(&self) -> u32 {
        4 * (self.params.cracks_per_iteration + u32::from(self.params.cracks_fraction > 0.0)) + 16
    }

    /// η of this iteration: `cracks_per_iteration`, plus one on a `cracks_fraction` share of
    /// the iterations spread evenly (⌊(k+1)φ⌋ − ⌊kφ⌋, k counted from the set's start), so a
    /// spacing-scaled η need not be rounded to a whole number (an integer η: η exactly).
    pub(super) fn eta_now(&self) -> u32 {
        let phi = self.params.cracks_fraction;
        let extra = if phi > 0.0 {
            let k = self.iteration.saturating_sub(self.set_start) as f64;
            ((k + 1.0) * phi).floor() - (k * phi).floor()
        } else {
            0.0
        };
        self.params.cracks_per_iteration + extra as u32
    }

    /// Cracks up to η failing nodes, most stressed first (Chapter 5). A crack relieves the
    /// stress beside it, but only relaxation carries that relief to its neighbours: a node
    /// within `relief_radius` mean edges of a node cracked earlier in the same iteration
    /// waits for the next one (unless it is a tip that iteration made, which continues its
    /// own crack), so a batch of η never holds twin cracks side by side.
    pub(super) fn crack_phase(&mut self) -> u32 {
        let t0 = Instant::now();
        let eta = self.eta_now();
        let cap = self.attempt_cap();
        let settings = self.settings();
        let tag = CrackTag {
            set: self.set,
            iteration: self.iteration,
        };
        // Nodes cracked in this batch, and the tips the batch made.
        let mut cracked = Relief::new(&self.mesh, self.params.relief_radius * super::SIM_MEAN_EDGE);
        let mut own: IdHashSet<u32> = IdHashSet::default();
        let mut waited = 0;
        let (mut events, mut attempts) = (0, 0);
        while events < eta && attempts < cap && waited <= 4 * cap {
            if crate::error::stop_requested() {
                break; // the caller reports the interruption
            }
            if self.queue.needs_rebuild() {
                self.rebuild_queue();
            }
            let Some((val, v)) = self.queue.pop() else {
                break;
            };
            if val != self.queue.exact(&mut self.at.cache.vplus, v) {
                continue; // stale entry
            }
            if val <= settings.tau {
                break;
            }
            let p = self.mesh.pos[v as usize];
            // By the shortest way round a periodic domain (nearest image).
            if !own.contains(&v) && cracked.near(&self.mesh, &p) {
                waited += 1;
                continue; // relief has not reached it yet
            }
            attempts += 1;
            if let Event::Cracked { tips, .. } = self.crack_vertex(v, tag) {
                events += 1;
                cracked.insert(p);
                own.extend(tips);
            }
        }
        self.timings.crack += t0.elapsed().as_secs_f64();
        events
    }

    /// One crack event at node v in the direction of its effective separation tensor
    /// (Chapter 5), with the local refresh that follows it; a no-op puts v to sleep.
    pub fn crack_vertex(&mut self, v: u32, tag: CrackTag) -> Event {
        let settings = self.settings();
        let t = self.effective_tensor(v);
        let (vp, dir) = max_eigenpair(&t);
        let ev = crack_node(&mut self.mesh, &mut self.at, v, vp, dir, &settings, tag);
        match ev {
            Event::Cracked { .. } => {
                self.crack_events += 1;
                self.refresh_local();
            }
            Event::NoOp => {
                self.noops += 1;
                if !self.at.dirty.is_empty() {
                    self.refresh_local(); // the event flipped an edge before giving up
                }
                self.at.rho[v as usize] = [0.0; 6];
                self.at.cache.dormant[v as usize] = vp;
                let vp_now = max_eigenvalue(&self.effective_tensor(v));
                self.at.cache.vplus[v as usize] = vp_now;
                self.queue.set_exact(v);
            }
        }
        ev
    }
}

#[cfg(test)]
mod tests {
    use super::{Relief, RELIEF_SCAN};
    use crate::mesh::Mesh;
    use crate::testing;
    use rand::{Rng, SeedableRng};

    /// `Relief::near` answers as a scan over every node of the batch does (below and above
    /// the scan size), on a plane and on
    /// periodic domains (several cells per period, and fewer than three), for radii from a
    /// fraction of an edge to more than the domain.
    #[test]
    fn relief_cells_answer_as_a_scan() {
        let (v, f) = testing::grid_plane(12, 0.4, 1);
        let plane = Mesh::from_triangles(&v, &f).unwrap().0;
        let (pv, pf, off, period) = testing::periodic_grid(12, 0.4, 1);
        let tile = Mesh::from_periodic_triangles(&pv, &pf, &off, period)
            .unwrap()
            .0;
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let (mut hits, mut misses) = (0, 0);
        for mesh in [&plane, &tile] {
            for r in [0.05, 0.2, 0.5, 0.8, 1.5, 5.0] {
                let mut relief = Relief::new(mesh, r);
                let mut batch: Vec<[f64; 3]> = Vec::new();
                for k in 0..300 {
                    // Points inside and outside the square, on the tile past its seams too.
                    let p = [
                        rng.gen_range(-1.6..1.6),
                        rng.gen_range(-1.6..1.6),
                        rng.gen_range(-0.1..0.1),
                    ];
                    let scan = batch.iter().any(|q| {
                        let e = mesh.delta_between(&p, q);
                        e[0] * e[0] + e[1] * e[1] + e[2] * e[2] < r * r
                    });
                    assert_eq!(relief.near(mesh, &p), scan, "r {r}, point {k} {p:?}");
                    if scan {
                        hits += 1;
                    } else {
                        misses += 1;
                    }
                    if k % 3 == 0 {
                        relief.insert(p);
                        batch.push(p);
                    }
                }
            }
        }
        // One node at a time near p, across the seams and cell edges: no other node hides a
        // miss.
        for mesh in [&plane, &tile] {
            for r in [0.05, 0.3, 0.8] {
                for k in 0..2000 {
                    let p = [rng.gen_range(-1.2..1.2), rng.gen_range(-1.2..1.2), 0.0];
                    let shift = [-2.0, 0.0, 2.0][k % 3];
                    let q = [
                        p[0] + rng.gen_range(-1.5 * r..1.5 * r) + shift,
                        p[1] + rng.gen_range(-1.5 * r..1.5 * r),
                        rng.gen_range(-r..r),
                    ];
                    let mut relief = Relief::new(mesh, r);
                    // Far off the plane (never within r): the batch is past the scan size,
                    // so the cells answer.
                    for k in 0..=RELIEF_SCAN {
                        relief.insert([0.1 * k as f64 - 3.0, 0.05 * k as f64, 1e6]);
                    }
                    relief.insert(q);
                    let e = mesh.delta_between(&p, &q);
                    let scan = e[0] * e[0] + e[1] * e[1] + e[2] * e[2] < r * r;
                    assert_eq!(relief.near(mesh, &p), scan, "r {r}, {p:?} against {q:?}");
                    if scan {
                        hits += 1;
                    }
                }
            }
        }
        assert!(hits > 2500 && misses > 500, "{hits} hits, {misses} misses");
    }
}
