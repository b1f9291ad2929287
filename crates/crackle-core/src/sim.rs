//! The iteration loop (thesis §3.1, Table 8.1): stress initialisation, cracking by priority,
//! relaxation, per-iteration shrinkage, early stop.

use crate::element::{self, Element};
use crate::fracture::{self, CrackSettings, Event};
use crate::mesh::{lerp, norm, sub, CrackTag, Mesh, MeshObserver};
use crate::params::Params;
use crate::relax::{Csr, Relaxer};
use crate::stress::SeparationAcc;
use crate::tensor::{add3, eigenvalue_bound, max_eigenpair, max_eigenvalue, Sym2, Sym3};
use crate::Error;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;
use std::time::Instant;

/// The mean edge length meshes are scaled to (DESIGN §3 "Simulation units").
pub const SIM_MEAN_EDGE: f64 = 0.75;
/// Iterations without failure, with nothing adding stress, before the run stops early.
const PATIENCE: u32 = 10;
/// A face whose stress components all moved less than this since the last refresh keeps
/// its nodes' cached v⁺ (the change in v⁺ is of the same order: far below any τ).
const SIGMA_EPS: f64 = 1e-13;
/// How many times an iteration's attempt cap of failing nodes the queue keeps.
const QUEUE_KEEP: usize = 4;
/// Lanczos steps for the stability limit (λ_max of the relaxation operator).
const LANCZOS_STEPS: usize = 30;

/// Per-face and per-vertex simulation data; grows with the mesh through `MeshObserver`.
#[derive(Clone, Debug, Default)]
pub struct Attrs {
    /// Per face: stress in the face's basis (tension positive).
    pub sigma: Vec<Sym2>,
    /// Per face: cached element (basis kept by children of a split, §5 / DESIGN).
    pub el: Vec<Element>,
    /// Per vertex: residual tensor ρ (eq. 5.3), world space.
    pub rho: Vec<Sym3>,
    /// Per vertex: accumulated displacement D (eq. 6.2).
    pub disp: Vec<[f64; 3]>,
    pub fixed: Vec<bool>,
    /// Per vertex: separation-tensor scale s_n (§4.2.4); 1 by default.
    pub sep_scale: Vec<f64>,
    /// Per corner (half-edge): the displacement D its vertex copy had accumulated when the
    /// cracks of earlier joint sets were merged (§7.2, `crate::joints`); empty (and not kept
    /// up) until a multi-set run first merges.
    pub corner_disp: Vec<[f64; 3]>,
    /// Faces whose element must be rebuilt.
    pub dirty: Vec<u32>,
    /// Vertices whose separation tensor must be refreshed.
    pub touched: Vec<u32>,
}

impl Attrs {
    fn reserve(&mut self, faces: usize, vertices: usize) {
        self.sigma.reserve(faces);
        self.el.reserve(faces);
        self.rho.reserve(vertices);
        self.disp.reserve(vertices);
        self.fixed.reserve(vertices);
        self.sep_scale.reserve(vertices);
    }
}

impl MeshObserver for Attrs {
    fn face_split(&mut self, parent: u32, child: u32) {
        debug_assert_eq!(child as usize, self.sigma.len());
        self.sigma.push(self.sigma[parent as usize]);
        self.el.push(self.el[parent as usize]);
        self.dirty.push(parent);
        self.dirty.push(child);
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
    }
    fn corner_split(&mut self, h: u32, t: f64, child: u32) {
        if self.corner_disp.is_empty() {
            return;
        }
        debug_assert_eq!(3 * child as usize, self.corner_disp.len());
        let cd = &mut self.corner_disp;
        let (hn, hp) = (crate::mesh::next(h) as usize, crate::mesh::prev(h) as usize);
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
    }
}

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

/// Per-vertex inputs of a run, indexed like the input positions.
#[derive(Clone, Copy, Default)]
pub struct Inputs<'a> {
    /// Fixed nodes (zero net force in relaxation, §4.1).
    pub fixed: Option<&'a [bool]>,
    /// Separation-tensor scale s_n (§4.2.4): ς is multiplied by it before the test v⁺ > τ.
    pub sep_scale: Option<&'a [f64]>,
}

/// Seconds spent per phase.
#[derive(Clone, Debug, Default)]
pub struct Timings {
    /// Triangle-steps of relaxation done (faces × steps, summed): the work behind `relax`.
    pub relax_tri_steps: u64,
    pub setup: f64,
    pub relax: f64,
    pub separation: f64,
    pub crack: f64,
}

/// A running simulation.
pub struct Simulation {
    pub mesh: Mesh,
    pub at: Attrs,
    pub params: Params,
    /// Simulation units per input unit.
    pub scale: f64,
    pub zeta: f64,
    pub iteration: u32,
    /// The joint set now running (§7; 0 unless a multi-set run began another) and the
    /// iteration it began at: each set runs its own `params.iterations`.
    pub set: u32,
    pub set_start: u32,
    pub done: bool,
    pub crack_events: u64,
    pub noops: u64,
    /// Rounds of finishing (§6.4) run; they advance `iteration` (crack tags stay in time
    /// order) but are not iterations of the run proper.
    pub finish_rounds: u32,
    pub triangles_in: usize,
    pub stability_dt: f64,
    pub warnings: Vec<String>,
    pub timings: Timings,
    rng: rand_pcg::Pcg64,
    csr: Csr,
    csr_faces: usize,
    csr_vertices: usize,
    relaxer: Relaxer,
    /// Per vertex: largest eigenvalue of the effective separation tensor.
    vplus: Vec<f64>,
    /// Per vertex: v⁺ at which a no-op happened (the node sleeps until it grows 5% past it).
    dormant: Vec<f64>,
    heap: BinaryHeap<Key>,
    /// The heap holds only the top of the failing nodes (see `rebuild_queue`).
    queue_truncated: bool,
    /// Per face: σ at the last full refresh, its split (3.4–3.5), and whether it moved.
    sigma_snap: Vec<Sym2>,
    split: Vec<(Sym2, Sym2)>,
    changed: Vec<bool>,
    quiet: u32,
    /// Stress was changed from outside (heuristics) since the last refresh.
    external_stress: bool,
    /// While true the run does not stop early (a heuristic stage is still to come).
    pub hold_open: bool,
    pool: rayon::ThreadPool,
}

impl Simulation {
    /// Validates the inputs, scales the mesh to simulation units (mean edge 0.75), builds
    /// elements and ζ (eq. 5.4), estimates the stability limit, initialises the stress field
    /// (uniform shrinkage with noise, eqs. 4.8, 4.13–4.14) and the queue.
    pub fn new(
        positions: &[[f64; 3]],
        faces: &[[i64; 3]],
        params: Params,
        seed: u64,
        fixed: Option<&[bool]>,
        threads: usize,
    ) -> Result<Simulation, Error> {
        Self::with_inputs(
            positions,
            faces,
            params,
            seed,
            Inputs {
                fixed,
                sep_scale: None,
            },
            threads,
        )
    }

    /// As `new`, with every per-vertex input (indexed like `positions`).
    pub fn with_inputs(
        positions: &[[f64; 3]],
        faces: &[[i64; 3]],
        params: Params,
        seed: u64,
        inputs: Inputs<'_>,
        threads: usize,
    ) -> Result<Simulation, Error> {
        let t0 = Instant::now();
        params.validate()?;
        let Inputs { fixed, sep_scale } = inputs;
        for (name, len) in [
            ("fixed", fixed.map(<[bool]>::len)),
            ("sep_scale", sep_scale.map(<[f64]>::len)),
        ] {
            if let Some(l) = len {
                if l != positions.len() {
                    return Err(Error::Input(format!(
                        "{name} has {l} entries but the mesh has {} vertices",
                        positions.len()
                    )));
                }
            }
        }
        if let Some(s) = sep_scale {
            if let Some(i) = s.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(Error::Input(format!(
                    "sep_scale[{i}] = {} must be finite and ≥ 0",
                    s[i]
                )));
            }
        }
        // Vertices and faces in Morton order: neighbours sit close in memory, which the
        // gathers of relaxation and separation need (results do not depend on the order
        // beyond it being fixed).
        let (order, spos, sfaces) = spatial_order(positions, faces);
        let (mut mesh, report) = Mesh::from_triangles(&spos, &sfaces)?;
        let mean_edge = mean_edge_length(&mesh);
        let scale = SIM_MEAN_EDGE / mean_edge;
        for p in mesh.pos.iter_mut() {
            *p = p.map(|x| x * scale);
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| Error::Input(format!("cannot start {threads} threads: {e}")))?;
        let nf = mesh.n_faces();
        let nv = mesh.n_vertices();
        // A merged vertex is fixed if any of its input copies is.
        let mut fixed_v = vec![false; nv];
        let mut scale_v = vec![1.0; nv];
        for (i, &k) in order.iter().enumerate() {
            let m = report.input_to_mesh[k as usize];
            if m != crate::mesh::NONE {
                fixed_v[m as usize] |= fixed.is_some_and(|f| f[i]);
                if let Some(s) = sep_scale {
                    scale_v[m as usize] = s[i];
                }
            }
        }
        let mut el = Vec::with_capacity(nf);
        let mut sing = Vec::with_capacity(nf);
        for f in 0..nf as u32 {
            let p = mesh.face_pos(f);
            let (u, v) = element::initial_basis(&p);
            sing.push(element::beta_max_singular(&p, &u, &v));
            el.push((p, u, v));
        }
        let zeta = element::clamp_threshold(&sing, params.beta_clamp);
        let el: Vec<Element> = el
            .into_iter()
            .map(|(p, u, v)| element::build(&p, u, v, zeta))
            .collect();
        // Cracking grows a mesh by some 10-25% (mud: 19,602 → 23,000 faces, 9,986 → 16,000
        // vertices): reserve that up front.
        let (grow_f, grow_v) = (nf / 4 + 64, nv * 3 / 4 + 64);
        mesh.reserve(grow_f, grow_v);
        let mut at = Attrs {
            sigma: vec![[0.0; 3]; nf],
            el,
            rho: vec![[0.0; 6]; nv],
            disp: vec![[0.0; 3]; nv],
            fixed: fixed_v,
            sep_scale: scale_v,
            corner_disp: Vec::new(),
            dirty: Vec::new(),
            touched: Vec::new(),
        };
        at.reserve(grow_f, grow_v);
        let mut sim = Simulation {
            triangles_in: nf,
            mesh,
            at,
            scale,
            zeta,
            iteration: 0,
            set: 0,
            set_start: 0,
            done: false,
            crack_events: 0,
            noops: 0,
            finish_rounds: 0,
            stability_dt: f64::INFINITY,
            warnings: Vec::new(),
            timings: Timings::default(),
            rng: rand_pcg::Pcg64::seed_from_u64(seed),
            csr: Csr::default(),
            csr_faces: usize::MAX,
            csr_vertices: usize::MAX,
            relaxer: Relaxer::default(),
            vplus: Vec::new(),
            dormant: vec![f64::NEG_INFINITY; nv],
            heap: BinaryHeap::new(),
            queue_truncated: false,
            sigma_snap: Vec::new(),
            split: Vec::new(),
            changed: Vec::new(),
            quiet: 0,
            external_stress: false,
            hold_open: false,
            params,
            pool,
        };
        sim.ensure_csr();
        let lambda = sim.pool.install(|| {
            let fv = sim.mesh.face_vertices().to_vec();
            sim.relaxer.lambda_max(
                &sim.csr,
                &sim.at.el,
                &fv,
                &sim.at.fixed,
                LANCZOS_STEPS,
                seed ^ 0x5eed,
            )
        });
        sim.stability_dt = if lambda > 0.0 {
            2.0 / lambda
        } else {
            f64::INFINITY
        };
        if sim.params.relax_rate > sim.stability_dt {
            sim.warnings.push(format!(
                "relax_rate Δt = {} is above the stability limit ≈ {:.4} (2/λ_max of the relaxation \
                 on this mesh): relaxation will diverge; lower relax_rate and raise relax_steps instead",
                sim.params.relax_rate, sim.stability_dt
            ));
        }
        let c0 = sim.params.initial_shrinkage;
        sim.add_shrinkage(c0);
        sim.refresh_all();
        sim.timings.setup = t0.elapsed().as_secs_f64();
        Ok(sim)
    }

    /// σ += (c + r₁) I and σ_xy += r₂ in every triangle's own frame (eqs. 4.8, 4.13, 4.14);
    /// r₁ ~ U[0, χ], r₂ ~ U[0, ψ] drawn afresh per triangle from the run's generator.
    pub fn add_shrinkage(&mut self, c: f64) {
        let (chi, psi) = (self.params.shrinkage_noise, self.params.stress_noise);
        for s in self.at.sigma.iter_mut() {
            let r1 = chi * self.rng.gen::<f64>();
            let r2 = psi * self.rng.gen::<f64>();
            s[0] += c + r1;
            s[2] += c + r1;
            s[1] += r2;
        }
    }

    fn settings(&self) -> CrackSettings {
        CrackSettings::from(&self.params)
    }

    fn ensure_csr(&mut self) {
        if self.csr_faces != self.mesh.n_faces() || self.csr_vertices != self.mesh.n_vertices() {
            self.csr = Csr::build(self.mesh.face_vertices(), self.mesh.n_vertices());
            self.csr_faces = self.mesh.n_faces();
            self.csr_vertices = self.mesh.n_vertices();
        }
    }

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
    /// rebuilds the queue.
    pub fn refresh_all(&mut self) {
        let t0 = Instant::now();
        self.ensure_csr();
        let nv = self.mesh.n_vertices();
        let nf = self.mesh.n_faces();
        self.vplus.resize(nv, 0.0);
        self.dormant.resize(nv, f64::NEG_INFINITY);
        self.split.resize(nf, ([0.0; 3], [0.0; 3]));
        self.changed.resize(nf, true);
        let snap_len = self.sigma_snap.len();
        let tau = self.params.toughness;
        let (csr, at) = (&self.csr, &self.at);
        let (split, changed, snap) = (&mut self.split, &mut self.changed, &mut self.sigma_snap);
        let vplus = &mut self.vplus;
        self.pool.install(|| {
            split
                .par_iter_mut()
                .zip(changed.par_iter_mut())
                .enumerate()
                .for_each(|(f, (sp, ch))| {
                    let s = &at.sigma[f];
                    *ch = f >= snap_len || {
                        let o = &snap[f];
                        (s[0] - o[0]).abs() > SIGMA_EPS
                            || (s[1] - o[1]).abs() > SIGMA_EPS
                            || (s[2] - o[2]).abs() > SIGMA_EPS
                    };
                    if *ch {
                        *sp = crate::stress::split(s);
                    }
                });
            vplus.par_iter_mut().enumerate().for_each(|(v, out)| {
                let corners = csr.of(v);
                if !corners.iter().any(|&c| changed[(c / 3) as usize]) {
                    return;
                }
                let mut acc = SeparationAcc::default();
                for &c in corners {
                    let f = (c / 3) as usize;
                    acc.add_split_corner(&at.el[f], &split[f].0, &split[f].1, (c % 3) as usize);
                }
                let mut t = acc.finish();
                let s = at.sep_scale[v];
                for x in t.iter_mut() {
                    *x *= s;
                }
                add3(&mut t, &at.rho[v], 1.0);
                // Below τ the exact value is never used (only nodes above τ are queued).
                let bound = eigenvalue_bound(&t);
                *out = if bound <= tau {
                    bound
                } else {
                    max_eigenvalue(&t)
                };
            });
        });
        snap.resize(nf, [0.0; 3]);
        for (f, ch) in changed.iter().enumerate() {
            if *ch {
                snap[f] = at.sigma[f];
            }
        }
        self.rebuild_queue();
        self.timings.separation += t0.elapsed().as_secs_f64();
    }

    /// Queues the failing nodes. Only the most stressed `QUEUE_KEEP`·(attempt cap) enter the
    /// heap (an iteration pops no more than its cap plus stale entries); if the heap runs dry
    /// while more were failing, `crack_phase` rebuilds it.
    fn rebuild_queue(&mut self) {
        let tau = self.params.toughness;
        let mut failing: Vec<Key> = (0..self.vplus.len())
            .filter(|&v| self.vplus[v] > tau && self.vplus[v] > 1.05 * self.dormant[v])
            .map(|v| Key(self.vplus[v], Reverse(v as u32)))
            .collect();
        let keep = QUEUE_KEEP * self.attempt_cap() as usize;
        self.queue_truncated = failing.len() > keep;
        if self.queue_truncated {
            failing.select_nth_unstable_by(keep, |a, b| b.cmp(a));
            failing.truncate(keep);
        }
        self.heap = BinaryHeap::from(failing);
    }

    fn attempt_cap(&self) -> u32 {
        4 * self.params.cracks_per_iteration + 16
    }

    /// Rebuilds elements of dirty faces and refreshes v⁺ of touched vertices.
    fn refresh_local(&mut self) {
        let mut dirty = std::mem::take(&mut self.at.dirty);
        dirty.sort_unstable();
        dirty.dedup();
        for &f in &dirty {
            let e = self.at.el[f as usize];
            self.at.el[f as usize] = element::build(&self.mesh.face_pos(f), e.u, e.v, self.zeta);
            self.at.touched.extend(self.mesh.face(f));
        }
        let mut touched = std::mem::take(&mut self.at.touched);
        touched.sort_unstable();
        touched.dedup();
        let nv = self.mesh.n_vertices();
        self.vplus.resize(nv, 0.0);
        self.dormant.resize(nv, f64::NEG_INFINITY);
        let tau = self.params.toughness;
        for v in touched {
            let t = self.effective_tensor(v);
            let vp = max_eigenvalue(&t);
            self.vplus[v as usize] = vp;
            self.dormant[v as usize] = f64::NEG_INFINITY;
            if vp > tau {
                self.heap.push(Key(vp, Reverse(v)));
            }
        }
    }

    /// Cracks up to η failing nodes, most stressed first (Chapter 5).
    fn crack_phase(&mut self) -> u32 {
        let t0 = Instant::now();
        let eta = self.params.cracks_per_iteration;
        let cap = self.attempt_cap();
        let settings = self.settings();
        let tag = CrackTag {
            set: self.set,
            iteration: self.iteration,
        };
        let (mut events, mut attempts) = (0, 0);
        while events < eta && attempts < cap {
            if self.heap.is_empty() && self.queue_truncated {
                self.rebuild_queue();
            }
            let Some(Key(val, Reverse(v))) = self.heap.pop() else {
                break;
            };
            if val != self.vplus[v as usize] {
                continue; // stale entry
            }
            if val <= settings.tau {
                break;
            }
            attempts += 1;
            match self.crack_vertex(v, tag) {
                Event::Cracked { .. } => events += 1,
                Event::NoOp => {}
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
        let ev = fracture::crack_node(&mut self.mesh, &mut self.at, v, vp, dir, &settings, tag);
        match ev {
            Event::Cracked { .. } => {
                self.crack_events += 1;
                self.refresh_local();
            }
            Event::NoOp => {
                self.noops += 1;
                self.at.rho[v as usize] = [0.0; 6];
                self.dormant[v as usize] = vp;
                self.vplus[v as usize] = max_eigenvalue(&self.effective_tensor(v));
            }
        }
        ev
    }

    /// R explicit relaxation steps (eqs. 4.1–4.7), accumulating D (eq. 6.2).
    fn relax_phase(&mut self) {
        let t0 = Instant::now();
        self.ensure_csr();
        let (dt, gamma) = (self.params.relax_rate, self.params.displacement_gain);
        let steps = self.params.relax_steps;
        let Simulation {
            relaxer,
            csr,
            at,
            mesh,
            pool,
            ..
        } = self;
        let fv = mesh.face_vertices();
        pool.install(|| {
            relaxer.run(
                steps,
                csr,
                &at.el,
                fv,
                &at.fixed,
                dt,
                gamma,
                &mut at.sigma,
                Some(&mut at.disp),
            )
        });
        self.timings.relax_tri_steps += steps as u64 * self.mesh.n_faces() as u64;
        self.timings.relax += t0.elapsed().as_secs_f64();
    }

    /// One iteration; false once the run is over.
    pub fn step(&mut self) -> Result<bool, Error> {
        if self.done {
            return Ok(false);
        }
        if self.iteration - self.set_start >= self.params.iterations {
            self.done = true;
            return Ok(false);
        }
        let external = std::mem::take(&mut self.external_stress);
        if external {
            self.refresh_all();
        }
        let events = self.crack_phase();
        self.relax_phase();
        let c = self.params.shrinkage_rate;
        let adds_stress = c > 0.0 || external;
        if c > 0.0 {
            // χ/ψ noise is drawn with shrinkage only (eqs. 4.13-4.14), not when a heuristic
            // added stress from outside.
            self.add_shrinkage(c);
        }
        self.refresh_all();
        if self.vplus.iter().any(|v| !v.is_finite()) {
            return Err(Error::Numeric(format!(
                "the stress field became non-finite at iteration {} (relax_rate {} vs. stability \
                 limit ≈ {:.4}); lower relax_rate",
                self.iteration, self.params.relax_rate, self.stability_dt
            )));
        }
        self.iteration += 1;
        if events == 0 && self.heap.is_empty() && !adds_stress {
            self.quiet += 1;
        } else {
            self.quiet = 0;
        }
        if (self.quiet >= PATIENCE && !self.hold_open)
            || self.iteration - self.set_start >= self.params.iterations
        {
            self.done = true;
        }
        Ok(!self.done)
    }

    /// Steps until done; `cb(iteration, total)` after each iteration.
    pub fn run(&mut self, mut cb: impl FnMut(u32, u32)) -> Result<(), Error> {
        while self.step()? {
            cb(self.iteration, self.params.iterations);
        }
        cb(self.iteration, self.params.iterations);
        Ok(())
    }

    /// σ_f += Eᵀ T_f E for a world-space symmetric tensor T_f per current face: every stress
    /// field a heuristic defines in world space enters this way (directional d dᵀ, eq. 4.9;
    /// impact, eqs. 4.10–4.12; curvature, §4.2.4; image weights, §4.2.5). The queue is
    /// refreshed before the next iteration, and the run does not stop early meanwhile.
    pub fn add_world_stress(&mut self, t: &[Sym3]) -> Result<(), Error> {
        self.check_len("stress tensors", t.len(), self.mesh.n_faces(), "faces")?;
        if let Some(i) = t.iter().position(|x| !x.iter().all(|v| v.is_finite())) {
            return Err(Error::Input(format!(
                "stress tensor of face {i} is not finite"
            )));
        }
        for (f, tf) in t.iter().enumerate() {
            let e = &self.at.el[f];
            let q = |a: &[f64; 3], b: &[f64; 3]| crate::tensor::bilinear(tf, a, b);
            let s = &mut self.at.sigma[f];
            s[0] += q(&e.u, &e.u);
            s[1] += q(&e.u, &e.v);
            s[2] += q(&e.v, &e.v);
        }
        self.external_stress = true;
        Ok(())
    }

    /// σ_f *= k_f per current face (stages: k = 0 reinitialises, 0 < k < 1 reduces).
    pub fn scale_stress(&mut self, k: &[f64]) -> Result<(), Error> {
        self.check_len("stress factors", k.len(), self.mesh.n_faces(), "faces")?;
        if let Some(i) = k.iter().position(|x| !x.is_finite()) {
            return Err(Error::Input(format!(
                "stress factor of face {i} is not finite"
            )));
        }
        for (s, &kf) in self.at.sigma.iter_mut().zip(k) {
            for x in s.iter_mut() {
                *x *= kf;
            }
        }
        self.external_stress = true;
        Ok(())
    }

    /// Replaces the parameters between iterations, keeping the state (stress, cracks,
    /// residuals): a stage may change α, τ, relaxation... (Fig. 4.16's second stage).
    pub fn set_params(&mut self, params: Params) -> Result<(), Error> {
        params.validate()?;
        if params.relax_rate > self.stability_dt {
            self.warnings.push(format!(
                "relax_rate Δt = {} is above the stability limit ≈ {:.4}; lower relax_rate",
                params.relax_rate, self.stability_dt
            ));
        }
        self.params = params;
        self.external_stress = true; // τ may have changed: rebuild the queue
        Ok(())
    }

    /// Replaces the fixed mask (per current vertex).
    pub fn set_fixed(&mut self, mask: &[bool]) -> Result<(), Error> {
        self.check_len("fixed mask", mask.len(), self.mesh.n_vertices(), "vertices")?;
        self.at.fixed.copy_from_slice(mask);
        Ok(())
    }

    /// Replaces the separation-tensor scale s_n (per current vertex, §4.2.4).
    pub fn set_sep_scale(&mut self, s: &[f64]) -> Result<(), Error> {
        self.check_len(
            "separation scale",
            s.len(),
            self.mesh.n_vertices(),
            "vertices",
        )?;
        if let Some(i) = s.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
            return Err(Error::Input(format!(
                "sep_scale[{i}] = {} must be finite and ≥ 0",
                s[i]
            )));
        }
        self.at.sep_scale.copy_from_slice(s);
        self.at.touched.extend(0..s.len() as u32);
        self.refresh_local();
        Ok(())
    }

    fn check_len(&self, what: &str, got: usize, want: usize, of: &str) -> Result<(), Error> {
        if got != want {
            return Err(Error::Input(format!(
                "{what}: got {got} entries, the mesh has {want} {of} now"
            )));
        }
        Ok(())
    }

    /// Current face centroids and unit normals, in input units.
    pub fn face_frames(&self) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
        let inv = 1.0 / self.scale;
        (0..self.mesh.n_faces() as u32)
            .map(|f| {
                let p = self.mesh.face_pos(f);
                let c = [0, 1, 2].map(|i| (p[0][i] + p[1][i] + p[2][i]) / 3.0 * inv);
                let e = &self.at.el[f as usize];
                (c, crate::mesh::cross(&e.u, &e.v))
            })
            .unzip()
    }

    /// True if v is a crack tip inside the surface: its one fan is bounded by the two sides
    /// of a single crack edge.
    pub fn is_tip(&self, v: u32) -> bool {
        let h = self.mesh.out_halfedge(v);
        let m = self.mesh.mate(h);
        self.mesh.is_boundary(h) && m != crate::mesh::NONE && self.mesh.head(m) == v
    }

    /// Finishing (§6.4): every crack tip keeps cracking in its last direction — the residual
    /// tensor's, or perpendicular to its last crack edge where it has none — with the τ test
    /// bypassed and relaxation between rounds (so widening data stays right), until no tip
    /// ends inside the surface or `max_rounds` rounds have passed. Returns the rounds taken.
    pub fn finish(&mut self, max_rounds: u32) -> Result<u32, Error> {
        let mut settings = self.settings();
        settings.boost = 0.0;
        let mut stuck = vec![false; self.mesh.n_vertices()];
        let mut rounds = 0;
        while rounds < max_rounds {
            let t0 = Instant::now();
            let tips: Vec<u32> = (0..self.mesh.n_vertices() as u32)
                .filter(|&v| self.is_tip(v))
                .collect();
            let tag = CrackTag {
                set: self.set,
                iteration: self.iteration,
            };
            let mut progressed = false;
            for t in tips {
                stuck.resize(self.mesh.n_vertices(), false);
                if stuck[t as usize] || !self.is_tip(t) {
                    continue;
                }
                let dir = self.tip_direction(t);
                // v⁺ = τ + 1 hands each new tip a unit residual along the same direction.
                match fracture::crack_node(
                    &mut self.mesh,
                    &mut self.at,
                    t,
                    settings.tau + 1.0,
                    dir,
                    &settings,
                    tag,
                ) {
                    Event::Cracked { .. } => {
                        progressed = true;
                        self.crack_events += 1;
                        self.refresh_local();
                    }
                    Event::NoOp => stuck[t as usize] = true,
                }
            }
            if !progressed {
                break;
            }
            self.timings.crack += t0.elapsed().as_secs_f64();
            self.relax_phase();
            self.iteration += 1;
            self.finish_rounds += 1;
            rounds += 1;
        }
        self.refresh_all();
        Ok(rounds)
    }

    /// Crack-plane normal that continues tip t straight on: the residual's direction if it
    /// has one, else perpendicular (in the tangent plane) to the tip's crack edge.
    fn tip_direction(&self, t: u32) -> [f64; 3] {
        let rho = self.at.rho[t as usize];
        if rho[0] + rho[3] + rho[5] > 1e-12 {
            return max_eigenpair(&rho).1;
        }
        let h = self.mesh.out_halfedge(t);
        let other = self.mesh.pos[self.mesh.head(h) as usize];
        let c = crate::mesh::normalize(&sub(&self.mesh.pos[t as usize], &other));
        let n = fracture::vertex_normal(&self.mesh, t);
        crate::mesh::normalize(&crate::mesh::cross(&n, &c))
    }

    /// World-space stress E σ Eᵀ of face f.
    pub fn world_stress(&self, f: usize) -> Sym3 {
        let e = &self.at.el[f];
        let s = self.at.sigma[f];
        let (u, v) = (e.u, e.v);
        let m = |i: usize, j: usize| {
            s[0] * u[i] * u[j] + s[1] * (u[i] * v[j] + v[i] * u[j]) + s[2] * v[i] * v[j]
        };
        [m(0, 0), m(0, 1), m(0, 2), m(1, 1), m(1, 2), m(2, 2)]
    }
}

// ------------------------------------------------------------- joint sets (§7, crate::joints)

impl Simulation {
    /// Starts the next joint set (§7.1 step 4) on the current mesh, cracked or merged: the
    /// set number goes up, `params` are the new set's, stress and residuals start from zero,
    /// the new set's initial shrinkage (with its noise) is applied and the queue rebuilt. The
    /// iteration counter runs on (crack tags stay in time order); the new set runs its own
    /// `params.iterations` from here. Displacement D keeps accumulating per vertex copy.
    pub fn begin_set(&mut self, params: Params) -> Result<(), Error> {
        params.validate()?;
        if self.set + 1 >= crate::joints::MAX_SETS {
            return Err(Error::Input(format!(
                "at most {} joint sets are supported (edges record their sets as a 32-bit mask)",
                crate::joints::MAX_SETS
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
        let (nf, nv) = (self.mesh.n_faces(), self.mesh.n_vertices());
        let (grow_f, grow_v) = (nf / 4 + 64, nv * 3 / 4 + 64);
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
        self.dormant.iter_mut().for_each(|d| *d = f64::NEG_INFINITY);
        let c0 = self.params.initial_shrinkage;
        self.add_shrinkage(c0);
        self.external_stress = true;
        self.refresh_all();
        Ok(())
    }

    /// After a renumbering of vertices (`Mesh::merge_cracks`): per-vertex caches are rebuilt
    /// and every face counts as changed at the next refresh.
    pub(crate) fn topology_changed(&mut self) {
        self.csr_faces = usize::MAX;
        self.csr_vertices = usize::MAX;
        let nv = self.mesh.n_vertices();
        self.vplus = vec![0.0; nv];
        self.dormant = vec![f64::NEG_INFINITY; nv];
        self.sigma_snap.clear();
        self.heap.clear();
        self.at.dirty.clear();
        self.at.touched.clear();
        self.refresh_all();
    }
}

/// Mean length of the mesh's edges (each counted once).
pub fn mean_edge_length(mesh: &Mesh) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for h in 0..mesh.n_halfedges() as u32 {
        let t = mesh.twin(h);
        if t == crate::mesh::NONE || h < t {
            sum += norm(&sub(
                &mesh.pos[mesh.head(h) as usize],
                &mesh.pos[mesh.vert(h) as usize],
            ));
            n += 1;
        }
    }
    sum / n as f64
}

/// 3 × 21-bit Morton code of a point in a bounding box.
fn morton(p: &[f64; 3], lo: &[f64; 3], inv: &[f64; 3]) -> u64 {
    let spread = |x: u64| {
        let mut x = x & 0x1f_ffff;
        x = (x | x << 32) & 0x1f00000000ffff;
        x = (x | x << 16) & 0x1f0000ff0000ff;
        x = (x | x << 8) & 0x100f00f00f00f00f;
        x = (x | x << 4) & 0x10c30c30c30c30c3;
        (x | x << 2) & 0x1249249249249249
    };
    let q = |i: usize| (((p[i] - lo[i]) * inv[i]).clamp(0.0, 1.0) * 2_097_151.0) as u64;
    spread(q(0)) | spread(q(1)) << 1 | spread(q(2)) << 2
}

/// Vertices and faces sorted along a Morton curve. Returns, per input vertex, its index in
/// the sorted soup, and the sorted soup (faces refer to sorted vertices). Inputs that are
/// not finite or out of range are passed through for `Mesh::from_triangles` to refuse.
fn spatial_order(
    positions: &[[f64; 3]],
    faces: &[[i64; 3]],
) -> (Vec<u32>, Vec<[f64; 3]>, Vec<[i64; 3]>) {
    let n = positions.len();
    let ok = positions.iter().all(|p| p.iter().all(|x| x.is_finite()))
        && faces
            .iter()
            .all(|f| f.iter().all(|&i| i >= 0 && (i as usize) < n));
    if !ok {
        return ((0..n as u32).collect(), positions.to_vec(), faces.to_vec());
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in positions {
        for i in 0..3 {
            lo[i] = lo[i].min(p[i]);
            hi[i] = hi[i].max(p[i]);
        }
    }
    let inv = [0, 1, 2].map(|i| {
        if hi[i] > lo[i] {
            1.0 / (hi[i] - lo[i])
        } else {
            0.0
        }
    });
    let mut vs: Vec<(u64, u32)> = positions
        .iter()
        .enumerate()
        .map(|(i, p)| (morton(p, &lo, &inv), i as u32))
        .collect();
    vs.sort_unstable();
    let mut order = vec![0u32; n];
    for (k, &(_, i)) in vs.iter().enumerate() {
        order[i as usize] = k as u32;
    }
    let spos: Vec<[f64; 3]> = vs.iter().map(|&(_, i)| positions[i as usize]).collect();
    let mut fs: Vec<(u64, usize)> = faces
        .iter()
        .enumerate()
        .map(|(fi, f)| {
            let c =
                [0, 1, 2].map(|a| f.iter().map(|&i| positions[i as usize][a]).sum::<f64>() / 3.0);
            (morton(&c, &lo, &inv), fi)
        })
        .collect();
    fs.sort_unstable();
    let sfaces = fs
        .iter()
        .map(|&(_, fi)| faces[fi].map(|i| order[i as usize] as i64))
        .collect();
    (order, spos, sfaces)
}
