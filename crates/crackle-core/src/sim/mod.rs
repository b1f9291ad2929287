//! The simulation (thesis §3.1, Table 8.1): a mesh with its attributes, run iteration by
//! iteration — stress initialisation, cracking by priority, relaxation, per-iteration
//! shrinkage, early stop.
//!
//! This file holds `Simulation`, its construction and the iteration loop. The rest of the
//! folder: `attrs` (per-face/per-vertex data and the caches derived from it, kept in step
//! with the mesh through `MeshObserver`), `queue` (the max-queue of failing nodes),
//! `separation` (v⁺ per node from the effective separation tensor, eq. 3.3), `fracture`
//! (crack insertion, Chapter 5), `external` (the outside-stress API of heuristics and
//! stages), `finish` (finishing, §6.4), `joints` (cross-cutting joint sets, Chapter 7),
//! `result` (the run as plain arrays) and `order` (Morton ordering of the input).

mod attrs;
mod external;
mod finish;
mod fracture;
mod joints;
mod order;
mod queue;
mod result;
mod separation;

pub use attrs::Attrs;
pub use fracture::{crack_node, crack_node_towards, CrackSettings, Event};
pub use joints::{MergeReport, ReopenReport, MAX_SETS};
pub use result::SimResult;

use crate::error::Error;
use crate::math::Sym2;
use crate::mesh::{mean_edge_length, LoadReport, Mesh, NONE};
use crate::params::Params;
use crate::physics::element::{self, Element};
use crate::physics::relax::{Csr, RelaxStop, Relaxer};
use rand::{Rng, SeedableRng};
use std::time::Instant;

/// The mean edge length meshes are scaled to before a run. The thesis states its parameters
/// (Table 8.1: τ, Δt, shrinkage, …) for meshes of its own scale without fixing a unit; a
/// fixed mean edge makes every parameter mean the same on every input (docs/thesis-notes.md,
/// "Simulation units (mean edge 0.75)").
pub const SIM_MEAN_EDGE: f64 = 0.75;
/// Iterations without failure, with nothing adding stress, before the run stops early.
const PATIENCE: u32 = 10;
/// Lanczos steps for the stability limit (λ_max of the relaxation operator).
const LANCZOS_STEPS: usize = 30;
/// A `relax_rate` above the stability limit is replaced by this fraction of the limit (the
/// Lanczos estimate of λ_max is a lower bound, and cracking refines the mesh a little).
pub const DT_SAFETY: f64 = 0.9;
/// Relaxation counts as diverged when max |σ| over the faces exceeds this multiple of the
/// stress applied so far (`Simulation::applied`): a stable relaxation only redistributes
/// the stress it was given.
pub const GROWTH_LIMIT: f64 = 1e3;
/// A run whose Δt is above this fraction of the stability limit keeps σ and D from before
/// each relaxation call: cracking adds small triangles and lowers the limit (eqs. 4.1–4.7 are
/// explicit), and a divergence is then undone, the limit measured on the cracked mesh and the
/// call relaxed again at `DT_SAFETY` × it. Runs far below the limit (mud: 0.24) copy nothing.
const GUARD_FRACTION: f64 = 0.4;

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
    /// The seed of a stability estimate not made yet: a simulation made to run no iteration
    /// (a network carried onto a mesh, docs/scale.md) measures it at its first relaxation.
    stability_pending: Option<u64>,
    /// An upper bound of the stress magnitude put in so far (shrinkage with its noise,
    /// outside stress): the reference of the divergence check.
    pub applied: f64,
    pub warnings: Vec<String>,
    pub timings: Timings,
    rng: rand_pcg::Pcg64,
    /// Vertex → corner index of the current mesh (brought up to date when
    /// `at.cache.csr_stale`), and the buffer the next update is written into.
    csr: Csr,
    csr_spare: Csr,
    relaxer: Relaxer,
    /// σ and D before the relaxation call, kept where Δt is near the limit (`GUARD_FRACTION`).
    guard_sigma: Vec<Sym2>,
    guard_disp: Vec<[f64; 3]>,
    /// Failing nodes, most stressed first.
    queue: queue::Queue,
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
        Self::periodic(positions, faces, None, params, seed, inputs, threads)
    }

    /// As `with_inputs`, on a periodic domain of periods (x, y) when `period` is given: the
    /// soup is unwrapped (every face whole; images of one point equal modulo the periods
    /// become one vertex, `Mesh::from_unwrapped_triangles`), and per-vertex inputs are indexed
    /// like its positions (images merged like duplicates).
    pub fn periodic(
        positions: &[[f64; 3]],
        faces: &[[i64; 3]],
        period: Option<[f64; 2]>,
        params: Params,
        seed: u64,
        inputs: Inputs<'_>,
        threads: usize,
    ) -> Result<Simulation, Error> {
        let t0 = Instant::now();
        params.validate()?;
        check_inputs(positions.len(), &inputs)?;
        if let Some(period) = period {
            if !period.iter().all(|p| p.is_finite() && *p > 0.0) {
                return Err(Error::Input(format!(
                    "the periods must be positive and finite, got {period:?}"
                )));
            }
        }
        let (mut mesh, order, report, scale) = load_scaled(positions, faces, period)?;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| Error::Input(format!("cannot start {threads} threads: {e}")))?;
        let nf = mesh.n_faces();
        let (fixed_v, scale_v) = vertex_inputs(&order, &report, &inputs, mesh.n_vertices());
        let (el, zeta) = initial_elements(&mesh, params.beta_clamp);
        // Cracking grows a mesh by some 10-25% (mud: 19,602 → 23,000 faces, 9,986 → 16,000
        // vertices): reserve that up front.
        let (grow_f, grow_v) = growth_room(&mesh);
        mesh.reserve(grow_f, grow_v);
        let mut at = Attrs::initial(el, fixed_v, scale_v);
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
            stability_pending: None,
            applied: 0.0,
            warnings: Vec::new(),
            timings: Timings::default(),
            rng: rand_pcg::Pcg64::seed_from_u64(seed),
            csr: Csr::default(),
            csr_spare: Csr::default(),
            relaxer: Relaxer::default(),
            guard_sigma: Vec::new(),
            guard_disp: Vec::new(),
            queue: queue::Queue::default(),
            quiet: 0,
            external_stress: false,
            hold_open: false,
            params,
            pool,
        };
        if sim.params.iterations > 0 {
            sim.estimate_stability(seed);
        } else {
            sim.stability_pending = Some(seed);
        }
        let c0 = sim.params.initial_shrinkage;
        sim.add_shrinkage(c0);
        sim.refresh_all();
        sim.timings.setup = t0.elapsed().as_secs_f64();
        Ok(sim)
    }

    /// The stability limit Δt < 2/λ_max of explicit relaxation (eqs. 4.1–4.7) on this mesh,
    /// λ_max by Lanczos; warns when `relax_rate` is above it.
    fn estimate_stability(&mut self, seed: u64) {
        self.measure_stability(seed);
        if self.params.relax_rate > self.relax_dt() {
            self.warnings.push(format!(
                "relax_rate Δt = {} is above the stability limit ≈ {:.4} (2/λ_max of the relaxation \
                 on this mesh): using Δt = {:.4} ({DT_SAFETY}× the limit) instead; to silence this, \
                 lower relax_rate and raise relax_steps",
                self.params.relax_rate,
                self.stability_dt,
                self.relax_dt()
            ));
        }
    }

    /// Measures `stability_dt` = 2/λ_max on the current mesh.
    fn measure_stability(&mut self, seed: u64) {
        self.ensure_csr();
        let lambda = self.pool.install(|| {
            let fv = self.mesh.face_vertices().to_vec();
            self.relaxer.lambda_max(
                &self.csr,
                &self.at.el,
                &fv,
                &self.at.fixed,
                LANCZOS_STEPS,
                seed ^ 0x5eed,
            )
        });
        self.stability_dt = if lambda > 0.0 {
            2.0 / lambda
        } else {
            f64::INFINITY
        };
    }

    /// The Δt relaxation uses: `relax_rate`, or `DT_SAFETY` × the stability limit where
    /// `relax_rate` is above that (explicit relaxation would diverge).
    pub fn relax_dt(&self) -> f64 {
        self.params.relax_rate.min(DT_SAFETY * self.stability_dt)
    }

    /// σ += (c + r₁) I and σ_xy += r₂ in every triangle's own frame (eqs. 4.8, 4.13, 4.14);
    /// r₁ ~ U[0, χ], r₂ ~ U[0, ψ] drawn afresh per triangle from the run's generator.
    pub fn add_shrinkage(&mut self, c: f64) {
        let (chi, psi) = (self.params.shrinkage_noise, self.params.stress_noise);
        self.applied += c.abs() + chi + psi;
        for s in self.at.sigma.iter_mut() {
            let r1 = chi * self.rng.gen::<f64>();
            let r2 = psi * self.rng.gen::<f64>();
            s[0] += c + r1;
            s[2] += c + r1;
            s[1] += r2;
        }
    }

    /// Brings the vertex → corner index up to date if a mutation made it stale, and with it
    /// the sliding outline's constraints (`slide_outline`, §4.1). After crack events only the
    /// vertices whose fans changed are read again (`attrs::patch_csr`): the rest is copied, so
    /// an iteration's events cost no scatter over the whole mesh. A fresh mesh or a
    /// renumbering builds both from scratch.
    fn ensure_csr(&mut self) {
        let c = &mut self.at.cache;
        if !c.csr_stale {
            return;
        }
        let slide = self.params.slide_outline == 1;
        let nv = self.mesh.n_vertices();
        if c.csr_rebuild || self.csr.start.is_empty() {
            c.csr_faces.clear();
            c.csr_verts.clear();
            self.csr = Csr::build(self.mesh.face_vertices(), nv);
            self.relaxer.set_slide(if slide {
                (0..nv as u32)
                    .map(|v| crate::mesh::outline_constraint(&self.mesh, v))
                    .collect()
            } else {
                Vec::new()
            });
        } else {
            let changed = c.changed_vertices(&self.mesh);
            attrs::patch_csr(&self.csr, &self.mesh, &changed, &mut self.csr_spare);
            std::mem::swap(&mut self.csr, &mut self.csr_spare);
            if slide {
                let mesh = &self.mesh;
                self.relaxer
                    .patch_slide(nv, &changed, |v| crate::mesh::outline_constraint(mesh, v));
            }
        }
        let c = &mut self.at.cache;
        c.csr_stale = false;
        c.csr_rebuild = false;
    }

    /// R explicit relaxation steps (eqs. 4.1–4.7), accumulating D (eq. 6.2). Stops with
    /// `Error::Interrupted` on a stop request and with `Error::Numeric` when the stress grows
    /// past `GROWTH_LIMIT` × the applied stress (divergence).
    pub(crate) fn relax_phase(&mut self) -> Result<(), Error> {
        if let Some(seed) = self.stability_pending.take() {
            self.estimate_stability(seed);
        }
        let t0 = Instant::now();
        self.ensure_csr();
        let (dt, gamma) = (self.relax_dt(), self.params.displacement_gain);
        let steps = self.params.relax_steps;
        let reference = if self.applied > 0.0 {
            self.applied
        } else {
            crate::physics::relax::max_abs(&self.at.sigma)
        };
        let bound = GROWTH_LIMIT * reference.max(1e-300);
        let guard = dt > GUARD_FRACTION * self.stability_dt;
        if guard {
            self.guard_sigma.clone_from(&self.at.sigma);
            self.guard_disp.clone_from(&self.at.disp);
        }
        let mut outcome = self.relax_call(steps, dt, gamma, bound);
        let mut dt = dt;
        if guard && matches!(outcome, Err(RelaxStop::Diverged { .. })) {
            // undone, and relaxed again under the limit of the mesh as cracked so far
            self.at.sigma.clone_from(&self.guard_sigma);
            self.at.disp.clone_from(&self.guard_disp);
            let before = self.stability_dt;
            self.measure_stability(0x5eed ^ u64::from(self.iteration));
            if self.relax_dt() < dt {
                self.warnings.push(format!(
                    "relaxation at Δt = {dt} diverged at iteration {}: cracking lowered the \
                     stability limit from ≈ {before:.4} to ≈ {:.4}, so Δt = {:.4} from there on; \
                     a lower relax_rate (with more relax_steps) avoids the change",
                    self.iteration,
                    self.stability_dt,
                    self.relax_dt()
                ));
                dt = self.relax_dt();
                outcome = self.relax_call(steps, dt, gamma, bound);
            }
        }
        self.timings.relax += t0.elapsed().as_secs_f64();
        match outcome {
            Ok(()) => Ok(()),
            Err(RelaxStop::Interrupted) => {
                self.done = true;
                Err(Error::Interrupted)
            }
            Err(RelaxStop::Diverged { step, max_abs }) => {
                self.done = true;
                Err(Error::Numeric(format!(
                    "relaxation diverged at iteration {} step {step} (max |σ| = {max_abs:.3e}, over \
                     {GROWTH_LIMIT:.0e}× the applied stress {:.3e}): lower relax_rate (Δt used {:.4}, \
                     stability limit as last measured ≈ {:.4})",
                    self.iteration,
                    reference,
                    dt,
                    self.stability_dt
                )))
            }
        }
    }

    /// One call of `steps` relaxation steps at `dt` (eqs. 4.1–4.7), counted in the timings.
    fn relax_call(&mut self, steps: u32, dt: f64, gamma: f64, bound: f64) -> Result<(), RelaxStop> {
        let Simulation {
            relaxer,
            csr,
            at,
            mesh,
            pool,
            ..
        } = self;
        let fv = mesh.face_vertices();
        let outcome = pool.install(|| {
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
                bound,
            )
        });
        self.timings.relax_tri_steps += steps as u64 * self.mesh.n_faces() as u64;
        outcome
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
        if crate::error::stop_requested() {
            self.done = true;
            return Err(Error::Interrupted);
        }
        if events > 0 && self.params.relax_rate > self.relax_dt() {
            // Δt is clamped to the limit: cracking refines the mesh and lowers the limit, so
            // measure it again on the cracked mesh (only runs that asked for too large a Δt
            // pay for this).
            let t0 = Instant::now();
            self.measure_stability(0x5eed ^ u64::from(self.iteration));
            self.timings.setup += t0.elapsed().as_secs_f64();
        }
        self.relax_phase()?;
        let c = self.params.shrinkage_rate;
        let adds_stress = c > 0.0 || external;
        if c > 0.0 {
            // χ/ψ noise is drawn with shrinkage only (eqs. 4.13-4.14), not when a heuristic
            // added stress from outside.
            self.add_shrinkage(c);
        }
        self.refresh_all();
        if self.at.cache.vplus.iter().any(|v| !v.is_finite()) {
            return Err(Error::Numeric(format!(
                "the stress field became non-finite at iteration {} (Δt used {:.4}, stability \
                 limit ≈ {:.4}, applied stress {:.3e}); lower relax_rate or the stress amounts",
                self.iteration,
                self.relax_dt(),
                self.stability_dt,
                self.applied
            )));
        }
        self.iteration += 1;
        if events == 0 && self.queue.is_empty() && !adds_stress {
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
}

/// Refuses per-vertex inputs whose length is not the input's vertex count, and separation
/// scales that are negative or not finite.
fn check_inputs(n_positions: usize, inputs: &Inputs<'_>) -> Result<(), Error> {
    let Inputs { fixed, sep_scale } = *inputs;
    for (name, len) in [
        ("fixed", fixed.map(<[bool]>::len)),
        ("sep_scale", sep_scale.map(<[f64]>::len)),
    ] {
        if let Some(l) = len {
            if l != n_positions {
                return Err(Error::Input(format!(
                    "{name} has {l} entries but the mesh has {} vertices",
                    n_positions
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
    Ok(())
}

/// The input as a mesh in Morton order, scaled to simulation units (mean edge
/// `SIM_MEAN_EDGE`). Returns the mesh, the Morton position of each input vertex, the load
/// report and the scale (simulation units per input unit).
fn load_scaled(
    positions: &[[f64; 3]],
    faces: &[[i64; 3]],
    period: Option<[f64; 2]>,
) -> Result<(Mesh, Vec<u32>, LoadReport, f64), Error> {
    // Vertices and faces in Morton order: neighbours sit close in memory, which the
    // gathers of relaxation and separation need (results do not depend on the order
    // beyond it being fixed).
    let (order, spos, sfaces) = order::spatial_order(positions, faces);
    let (mut mesh, report) = match period {
        None => Mesh::from_triangles(&spos, &sfaces)?,
        Some(period) => Mesh::from_unwrapped_triangles(&spos, &sfaces, period)?,
    };
    let mean_edge = mean_edge_length(&mesh);
    let scale = SIM_MEAN_EDGE / mean_edge;
    mesh.scale_by(scale);
    Ok((mesh, order, report, scale))
}

/// The per-vertex inputs on the mesh's vertices: a merged vertex is fixed if any of its
/// input copies is, and takes the separation scale of the last of them.
fn vertex_inputs(
    order: &[u32],
    report: &LoadReport,
    inputs: &Inputs<'_>,
    nv: usize,
) -> (Vec<bool>, Vec<f64>) {
    let Inputs { fixed, sep_scale } = *inputs;
    let mut fixed_v = vec![false; nv];
    let mut scale_v = vec![1.0; nv];
    for (i, &k) in order.iter().enumerate() {
        let m = report.input_to_mesh[k as usize];
        if m != NONE {
            fixed_v[m as usize] |= fixed.is_some_and(|f| f[i]);
            if let Some(s) = sep_scale {
                scale_v[m as usize] = s[i];
            }
        }
    }
    (fixed_v, scale_v)
}

/// Every face's element in its initial basis, with the β clamp ζ (eq. 5.4) chosen from the
/// largest singular values of all faces' β.
fn initial_elements(mesh: &Mesh, beta_clamp: f64) -> (Vec<Element>, f64) {
    let nf = mesh.n_faces();
    let mut el = Vec::with_capacity(nf);
    let mut sing = Vec::with_capacity(nf);
    for f in 0..nf as u32 {
        let p = mesh.face_pos(f);
        let (u, v) = element::initial_basis(&p);
        sing.push(element::beta_max_singular(&p, &u, &v));
        el.push((p, u, v));
    }
    let zeta = element::clamp_threshold(&sing, beta_clamp);
    let el: Vec<Element> = el
        .into_iter()
        .map(|(p, u, v)| element::build(&p, u, v, zeta))
        .collect();
    (el, zeta)
}

/// Room (faces, vertices) to reserve for a set's growth by cracking.
fn growth_room(mesh: &Mesh) -> (usize, usize) {
    let (nf, nv) = (mesh.n_faces(), mesh.n_vertices());
    (nf / 4 + 64, nv * 3 / 4 + 64)
}
