//! Per-face, per-vertex and per-corner simulation data, and the caches derived from it.
//!
//! Everything indexed by faces, vertices or corners follows the mesh's mutations through one
//! mechanism, the `MeshObserver` hooks: a split face's child, a split edge's new vertex, a
//! vertex copy and a renumbering by `merge_cracks` each update every array here at the moment
//! of the mutation, so no array is ever shorter than the mesh.

use crate::math::{bilinear, cross, dot, lerp, norm, normalize, sub, Sym2, Sym3};
use crate::mesh::{next, prev, Mesh, MeshObserver};
use crate::physics::element::Element;
use crate::physics::relax::Csr;

/// Per-face and per-vertex simulation data; grows with the mesh through `MeshObserver`.
#[derive(Clone, Debug, Default)]
pub struct Attrs {
    /// Per face: stress in the face's basis (tension positive).
    pub sigma: Vec<Sym2>,
    /// Per face: cached element (frame, area, β; eqs. 3.2, 5.4–5.5). The thesis (§5, eq. 5.1)
    /// gives a split triangle's children a new local frame and rotates σ into it; since the
    /// plane is unchanged, the children here keep the parent's in-plane basis (û, v̂)
    /// instead, so σ keeps its meaning without a rotation and only area and β are rebuilt
    /// (docs/thesis-notes.md, "Crack insertion (§5, Figs. 5.1–5.2)").
    pub el: Vec<Element>,
    /// Per vertex: residual tensor ρ (eq. 5.3), world space.
    pub rho: Vec<Sym3>,
    /// Per vertex: accumulated displacement D (eq. 6.2).
    pub disp: Vec<[f64; 3]>,
    pub fixed: Vec<bool>,
    /// Per vertex: separation-tensor scale s_n (§4.2.4); 1 by default.
    pub sep_scale: Vec<f64>,
    /// Per corner (half-edge): the displacement D its vertex copy had accumulated when the
    /// cracks of earlier joint sets were merged (§7.2, `sim::joints`); empty (and not kept
    /// up) until a multi-set run first merges.
    pub corner_disp: Vec<[f64; 3]>,
    /// Faces whose element must be rebuilt.
    pub dirty: Vec<u32>,
    /// Vertices whose separation tensor must be refreshed.
    pub touched: Vec<u32>,
    /// Values derived from the above by the refresh and the queue.
    pub(crate) cache: Caches,
}

/// Derived per-vertex and per-face data of the separation refresh (`sim::separation`) and
/// the queue. New entries start as "not computed yet", which every reader treats as such.
#[derive(Clone, Debug, Default)]
pub(crate) struct Caches {
    /// Per vertex: largest eigenvalue v⁺ of the effective separation tensor (0 until first
    /// computed: below any τ ≥ 0, so never queued).
    pub vplus: Vec<f64>,
    /// Per vertex: v⁺ at which a no-op happened (the node sleeps until it grows 5% past it);
    /// −∞ when awake.
    pub dormant: Vec<f64>,
    /// Per face: σ at the last full refresh that saw it change; `None` where never taken
    /// (the face counts as changed at the next refresh).
    pub sigma_snap: Vec<Option<Sym2>>,
    /// Per face: the tensile/compressive split of σ (eqs. 3.4–3.5) at that refresh.
    pub split: Vec<(Sym2, Sym2)>,
    /// Per face: whether σ moved at the last full refresh (scratch of `refresh_all`).
    pub changed: Vec<bool>,
    /// The vertex → corner index (CSR) no longer matches the mesh.
    pub csr_stale: bool,
    /// The index (and the sliding constraints) must be built from scratch, not patched: a
    /// fresh mesh, a renumbering, a change of `slide_outline`.
    pub csr_rebuild: bool,
    /// Faces whose corners changed since the index was last brought up to date (split,
    /// flipped): their vertices, with `csr_verts`, are the only ones whose corner lists or
    /// outline constraints can differ (`changed_vertices`).
    pub csr_faces: Vec<u32>,
    /// Vertices whose fans changed since then (split by fans, copied, inserted).
    pub csr_verts: Vec<u32>,
}

impl Caches {
    /// Caches of a fresh mesh: nothing computed yet.
    fn new(faces: usize, vertices: usize) -> Caches {
        Caches {
            vplus: vec![0.0; vertices],
            dormant: vec![f64::NEG_INFINITY; vertices],
            sigma_snap: vec![None; faces],
            split: vec![([0.0; 3], [0.0; 3]); faces],
            changed: vec![true; faces],
            csr_stale: true,
            csr_rebuild: true,
            csr_faces: Vec::new(),
            csr_verts: Vec::new(),
        }
    }

    /// Forgets everything derived: after a renumbering or a re-opening every value is
    /// recomputed at the next refresh and every node is awake.
    pub fn invalidate(&mut self) {
        let nv = self.vplus.len();
        self.vplus = vec![0.0; nv];
        self.dormant = vec![f64::NEG_INFINITY; nv];
        self.sigma_snap.iter_mut().for_each(|s| *s = None);
        self.csr_stale = true;
        self.csr_rebuild = true;
    }

    /// The vertices whose corner lists or fans changed since the index was last brought up
    /// to date (sorted, each once), and the record of them cleared.
    pub fn changed_vertices(&mut self, mesh: &Mesh) -> Vec<u32> {
        let mut out = std::mem::take(&mut self.csr_verts);
        for f in self.csr_faces.drain(..) {
            out.extend(mesh.face(f));
        }
        out.sort_unstable();
        out.dedup();
        out
    }

    fn reserve(&mut self, faces: usize, vertices: usize) {
        self.vplus.reserve(vertices);
        self.dormant.reserve(vertices);
        self.sigma_snap.reserve(faces);
        self.split.reserve(faces);
        self.changed.reserve(faces);
    }

    fn push_vertex(&mut self, v: u32) {
        self.vplus.push(0.0);
        self.dormant.push(f64::NEG_INFINITY);
        self.csr_stale = true;
        self.csr_verts.push(v);
    }
}

/// `old`, the vertex → corner index of the mesh before some mutations, brought up to date
/// into `out`: the corner lists of the vertices in `changed` (sorted) and of every vertex
/// past `old`'s end are read from their fans, the others copied. Each list is in ascending
/// corner order, as `Csr::build` makes it, so the result is `Csr::build`'s bit for bit (the
/// relaxation and separation gathers sum in this order) at a copy's cost instead of a
/// scatter over every corner.
pub(crate) fn patch_csr(old: &Csr, mesh: &Mesh, changed: &[u32], out: &mut Csr) {
    let nv = mesh.n_vertices();
    let old_nv = old.n_vertices().min(nv);
    out.start.clear();
    out.corners.clear();
    out.start.reserve(nv + 1);
    out.corners.reserve(mesh.n_halfedges());
    out.start.push(0);
    let mut fan: Vec<u32> = Vec::new();
    let mut v = 0usize;
    let mut pending = changed.iter().map(|&c| c as usize).peekable();
    while v < nv {
        // The run of unchanged vertices v..e is copied, its offsets shifted.
        let e = pending.peek().map_or(old_nv, |&c| c.min(old_nv)).max(v);
        if e > v {
            let (s0, s1) = (old.start[v] as usize, old.start[e] as usize);
            let base = out.corners.len() as u32;
            out.corners.extend_from_slice(&old.corners[s0..s1]);
            let s0 = s0 as u32;
            out.start
                .extend(old.start[v + 1..=e].iter().map(|&s| s - s0 + base));
            v = e;
            continue;
        }
        if pending.peek() == Some(&v) {
            pending.next();
        }
        fan.clear();
        fan.extend(mesh.outgoing(v as u32));
        fan.sort_unstable();
        out.corners.extend_from_slice(&fan);
        out.start.push(out.corners.len() as u32);
        v += 1;
    }
}

impl Attrs {
    /// Attributes of a fresh run: zero stress, residual and displacement, the given
    /// elements (one per face) and per-vertex inputs.
    pub(crate) fn initial(el: Vec<Element>, fixed: Vec<bool>, sep_scale: Vec<f64>) -> Attrs {
        let (nf, nv) = (el.len(), fixed.len());
        Attrs {
            sigma: vec![[0.0; 3]; nf],
            el,
            rho: vec![[0.0; 6]; nv],
            disp: vec![[0.0; 3]; nv],
            fixed,
            sep_scale,
            corner_disp: Vec::new(),
            dirty: Vec::new(),
            touched: Vec::new(),
            cache: Caches::new(nf, nv),
        }
    }

    /// Reserves room for this many more faces and vertices.
    pub(crate) fn reserve(&mut self, faces: usize, vertices: usize) {
        self.sigma.reserve(faces);
        self.el.reserve(faces);
        self.rho.reserve(vertices);
        self.disp.reserve(vertices);
        self.fixed.reserve(vertices);
        self.sep_scale.reserve(vertices);
        self.cache.reserve(faces, vertices);
    }
}

impl MeshObserver for Attrs {
    fn face_split(&mut self, parent: u32, child: u32) {
        debug_assert_eq!(child as usize, self.sigma.len());
        self.sigma.push(self.sigma[parent as usize]);
        self.el.push(self.el[parent as usize]);
        self.dirty.push(parent);
        self.dirty.push(child);
        let c = &mut self.cache;
        c.sigma_snap.push(None);
        c.split.push(c.split[parent as usize]);
        c.changed.push(true);
        c.csr_stale = true;
        c.csr_faces.push(parent);
        c.csr_faces.push(child);
    }
    fn edge_split(&mut self, a: u32, b: u32, t: f64, new: u32) {
        debug_assert_eq!(new as usize, self.rho.len());
        let (a, b) = (a as usize, b as usize);
        self.rho.push([0.0; 6]);
        self.disp.push(lerp(&self.disp[a], &self.disp[b], t));
        self.fixed.push(self.fixed[a] && self.fixed[b]);
        self.sep_scale
            .push(self.sep_scale[a] + t * (self.sep_scale[b] - self.sep_scale[a]));
        self.touched.push(new);
        self.cache.push_vertex(new);
    }
    fn corner_split(&mut self, h: u32, t: f64, child: u32) {
        if self.corner_disp.is_empty() {
            return;
        }
        debug_assert_eq!(3 * child as usize, self.corner_disp.len());
        let cd = &mut self.corner_disp;
        let (hn, hp) = (next(h) as usize, prev(h) as usize);
        let (a, b, c) = (cd[h as usize], cd[hn], cd[hp]);
        // §7.2: each side of a split edge interpolates its own corners' displacement.
        let v = lerp(&a, &b, t);
        cd.extend_from_slice(&[v, b, c]);
        cd[hn] = v;
    }
    fn vertices_merged(&mut self, remap: &[u32], kept: &[u32]) {
        fn gather<T: Copy>(x: &[T], kept: &[u32]) -> Vec<T> {
            kept.iter().map(|&v| x[v as usize]).collect()
        }
        self.disp = gather(&self.disp, kept);
        self.rho = gather(&self.rho, kept);
        self.fixed = gather(&self.fixed, kept);
        self.sep_scale = gather(&self.sep_scale, kept);
        for v in self.touched.iter_mut() {
            *v = remap[*v as usize];
        }
        let c = &mut self.cache;
        c.vplus = gather(&c.vplus, kept);
        c.dormant = gather(&c.dormant, kept);
        c.csr_stale = true;
        c.csr_rebuild = true;
    }
    /// The two faces of a flipped edge share the area-weighted mean of their old stresses
    /// (taken to world space through the old frames); each keeps its frame, turned into its
    /// new plane, and is rebuilt (dirty). Per-corner displacements follow their corners.
    fn edge_flipped(&mut self, h: u32, g: u32, p1: &[[f64; 3]; 3], p2: &[[f64; 3]; 3]) {
        let (f1, f2) = ((h / 3) as usize, (g / 3) as usize);
        let world = |f: usize| {
            let (e, s) = (&self.el[f], &self.sigma[f]);
            let mut t = [0.0; 6];
            let idx = [
                (0, 0, 0),
                (1, 0, 1),
                (2, 0, 2),
                (3, 1, 1),
                (4, 1, 2),
                (5, 2, 2),
            ];
            for (k, i, j) in idx {
                t[k] = s[0] * e.u[i] * e.u[j]
                    + s[1] * (e.u[i] * e.v[j] + e.v[i] * e.u[j])
                    + s[2] * e.v[i] * e.v[j];
            }
            t
        };
        let (a1, a2) = (self.el[f1].area, self.el[f2].area);
        let (t1, t2) = (world(f1), world(f2));
        let w = if a1 + a2 > 0.0 { a1 / (a1 + a2) } else { 0.5 };
        let mut t: Sym3 = [0.0; 6];
        for k in 0..6 {
            t[k] = w * t1[k] + (1.0 - w) * t2[k];
        }
        for (f, p) in [(f1, p1), (f2, p2)] {
            let n = normalize(&cross(&sub(&p[1], &p[0]), &sub(&p[2], &p[0])));
            let e = &mut self.el[f];
            let mut u = sub(
                &e.u,
                &[
                    n[0] * dot(&e.u, &n),
                    n[1] * dot(&e.u, &n),
                    n[2] * dot(&e.u, &n),
                ],
            );
            if norm(&u) < 1e-6 {
                u = sub(&p[1], &p[0]);
            }
            e.u = normalize(&u);
            e.v = cross(&n, &e.u);
            self.sigma[f] = [
                bilinear(&t, &e.u, &e.u),
                bilinear(&t, &e.u, &e.v),
                bilinear(&t, &e.v, &e.v),
            ];
            self.dirty.push(f as u32);
            self.cache.sigma_snap[f] = None;
            self.cache.changed[f] = true;
            self.cache.csr_faces.push(f as u32);
        }
        self.cache.csr_stale = true;
        if !self.corner_disp.is_empty() {
            let cd = &mut self.corner_disp;
            let (hn, hp, gn, gp) = (
                next(h) as usize,
                prev(h) as usize,
                next(g) as usize,
                prev(g) as usize,
            );
            let (h, g) = (h as usize, g as usize);
            let (da, db, dc, dd) = (cd[h], cd[g], cd[hp], cd[gp]);
            cd[h] = dd;
            cd[hn] = dc;
            cd[hp] = da;
            cd[g] = dc;
            cd[gn] = dd;
            cd[gp] = db;
        }
    }
    fn vertex_copied(&mut self, src: u32, copy: u32) {
        debug_assert_eq!(copy as usize, self.rho.len());
        let s = src as usize;
        self.rho.push([0.0; 6]);
        self.disp.push(self.disp[s]);
        self.fixed.push(self.fixed[s]);
        self.sep_scale.push(self.sep_scale[s]);
        self.touched.push(src);
        self.touched.push(copy);
        self.cache.csr_verts.push(src);
        self.cache.push_vertex(copy);
    }
    fn fan_changed(&mut self, v: u32) {
        self.cache.csr_verts.push(v);
        self.cache.csr_stale = true;
    }
}

#[cfg(test)]
mod tests {
    use super::super::Simulation;
    use crate::mesh::{outline_constraint, CrackTag};
    use crate::physics::relax::Csr;
    use crate::{testing, Params};
    use rand::{Rng, SeedableRng};

    /// The patched index and sliding constraints equal the ones built from scratch.
    fn assert_index_fresh(s: &mut Simulation, when: &str) {
        s.ensure_csr();
        s.mesh.validate().unwrap();
        let full = Csr::build(s.mesh.face_vertices(), s.mesh.n_vertices());
        assert_eq!(s.csr.start, full.start, "CSR offsets differ {when}");
        assert_eq!(s.csr.corners, full.corners, "CSR corners differ {when}");
        if s.params.slide_outline == 1 {
            let slide: Vec<_> = (0..s.mesh.n_vertices() as u32)
                .map(|v| outline_constraint(&s.mesh, v))
                .collect();
            assert_eq!(
                s.relaxer.slide(),
                &slide[..],
                "sliding constraints differ {when}"
            );
            // the packed passes read the constraints through their index
            for (v, m) in slide.iter().enumerate() {
                assert_eq!(
                    s.relaxer.indexed_slide(v),
                    *m,
                    "indexed constraint of {v} differs {when}"
                );
            }
        }
    }

    fn mud(iterations: u32) -> Params {
        testing::mud_params(iterations, 12)
    }

    /// Crack events (splits, flips, cracks reaching the outline and each other), finishing
    /// and a merge of the sets: after each, the index brought up to date by `patch_csr` is
    /// `Csr::build`'s of the mesh, and the outline constraints are those of every vertex.
    #[test]
    fn patched_index_equals_a_rebuild() {
        let (v, f) = testing::grid_plane(24, 0.4, 3);
        let mut s = Simulation::new(&v, &f, mud(40), 2, None, 1).unwrap();
        let mut events = 0;
        while s.step().unwrap() {
            events = s.crack_events;
            let when = format!("after iteration {}", s.iteration);
            assert_index_fresh(&mut s, &when);
        }
        assert!(events > 50, "the run cracked only {events} times");
        // Events at random nodes: cracks from the outline, across cracks, with flips.
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let tag = CrackTag {
            set: 0,
            iteration: s.iteration,
        };
        for k in 0..200 {
            let v = rng.gen_range(0..s.mesh.n_vertices() as u32);
            s.crack_vertex(v, tag);
            if k % 10 == 0 {
                assert_index_fresh(&mut s, &format!("after random event {k}"));
            }
        }
        assert_index_fresh(&mut s, "after the random events");
        // Flips on their own (a crack event flips before it splits, Fig. 5.1 right).
        let mut flips = 0;
        for _ in 0..400 {
            let h = rng.gen_range(0..s.mesh.n_halfedges() as u32);
            if s.mesh.can_flip_edge(h, 1e-3) {
                s.mesh.flip_edge(h, &mut s.at);
                flips += 1;
            }
        }
        assert!(flips > 20, "only {flips} flips");
        s.refresh_local();
        assert_index_fresh(&mut s, "after flips");
        s.finish(50).unwrap();
        assert_index_fresh(&mut s, "after finishing");
        s.merge_sets();
        assert_index_fresh(&mut s, "after merging");
    }

    /// The simulation's kept packed layout, brought up to date after crack events, relaxes
    /// bit for bit as a layout packed from scratch every call: two runs, one packing afresh,
    /// the same stress, displacements and events after every iteration, after random events
    /// (cracks reaching the outline and each other, appended faces and nodes) and flips
    /// (relaxed before and after their elements are rebuilt), each followed by a relaxation,
    /// after finishing and after a merge of the sets, on a plane (sliding outline) and a
    /// periodic tile, 2 threads.
    #[test]
    fn kept_layout_relaxes_as_a_fresh_pack() {
        let (v, f) = testing::grid_plane(24, 0.4, 3);
        let soup = testing::periodic_grid(24, 0.3, 4);
        // steps enough for the kept layout to be taken
        let mut p = mud(40);
        p.relax_steps = crate::physics::relax::KEPT_FROM;
        let plane = |fresh: bool| {
            let s = Simulation::new(&v, &f, p.clone(), 2, None, 2).unwrap();
            refresh_every_call(s, fresh)
        };
        let tile = |fresh: bool| {
            let (pv, pf) = testing::unwrapped(&soup);
            let s =
                Simulation::periodic(&pv, &pf, Some(soup.3), p.clone(), 2, Default::default(), 2);
            refresh_every_call(s.unwrap(), fresh)
        };
        for (name, make) in [
            ("plane", &plane as &dyn Fn(bool) -> Simulation),
            ("tile", &tile),
        ] {
            let (mut a, mut b) = (make(false), make(true));
            let same = |a: &Simulation, b: &Simulation, when: &str| {
                let bits =
                    |x: &[[f64; 3]]| x.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(
                    a.crack_events, b.crack_events,
                    "{name}: events differ {when}"
                );
                assert!(
                    bits(&a.at.sigma) == bits(&b.at.sigma),
                    "{name}: σ differs {when}"
                );
                assert!(
                    bits(&a.at.disp) == bits(&b.at.disp),
                    "{name}: D differs {when}"
                );
            };
            let nf0 = a.mesh.n_faces();
            loop {
                let more = a.step().unwrap();
                assert_eq!(more, b.step().unwrap());
                same(&a, &b, &format!("after iteration {}", a.iteration));
                if !more {
                    break;
                }
            }
            assert!(
                a.crack_events > 50,
                "{name}: only {} events",
                a.crack_events
            );
            assert!(a.mesh.n_faces() > nf0, "{name}: no faces appended");
            let mut rng = rand_pcg::Pcg64::seed_from_u64(6);
            let tag = CrackTag {
                set: 0,
                iteration: a.iteration,
            };
            for k in 0..60 {
                let v = rng.gen_range(0..a.mesh.n_vertices() as u32);
                a.crack_vertex(v, tag);
                b.crack_vertex(v, tag);
                if k % 3 == 0 {
                    let h = rng.gen_range(0..a.mesh.n_halfedges() as u32);
                    if a.mesh.can_flip_edge(h, 1e-3) {
                        a.mesh.flip_edge(h, &mut a.at);
                        b.mesh.flip_edge(h, &mut b.at);
                        // relaxed before the flipped faces' elements are rebuilt: the
                        // rebuild comes after the layout took the CSR's changes
                        a.relax_phase().unwrap();
                        b.relax_phase().unwrap();
                        a.refresh_local();
                        b.refresh_local();
                    }
                }
                a.relax_phase().unwrap();
                b.relax_phase().unwrap();
                same(&a, &b, &format!("after random event {k}"));
            }
            // finishing (its own events), then a merge of the sets: a renumbering, packed anew
            assert_eq!(a.finish(50).unwrap(), b.finish(50).unwrap());
            a.relax_phase().unwrap();
            b.relax_phase().unwrap();
            same(&a, &b, "after finishing");
            a.merge_sets();
            b.merge_sets();
            a.relax_phase().unwrap();
            b.relax_phase().unwrap();
            same(&a, &b, "after merging");
        }
    }

    /// `s` with a relaxer that packs from scratch on every call (`fresh`; the sliding
    /// constraints carried over), or as it is (the kept layout).
    fn refresh_every_call(mut s: Simulation, fresh: bool) -> Simulation {
        if fresh {
            let mut r = crate::physics::relax::Relaxer::default();
            r.packed_from = 0;
            r.set_slide(s.relaxer.slide().to_vec());
            s.relaxer = r;
        }
        s
    }
}
