//! The outside-stress API (thesis §4.2): how heuristics and stages act on a running
//! simulation between iterations — world-space stress fields (`add_world_stress`), scaling
//! (`scale_stress`), new parameters (`set_params`), fixed nodes (`set_fixed`), the
//! separation scale (`set_sep_scale`) — and `Simulation::hold_open`, which keeps the run
//! from stopping early while a heuristic stage is still to come.

use super::Simulation;
use crate::error::Error;
use crate::math::{bilinear, Sym3};
use crate::params::Params;

/// The largest outside stress (sum of |T| entries of one face's tensor) accepted: far above
/// any physical setting, far below where relaxation's arithmetic would overflow.
pub const MAX_STRESS: f64 = 1e12;

impl Simulation {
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
        let biggest = t
            .iter()
            .map(|x| x.iter().map(|v| v.abs()).sum::<f64>())
            .fold(0.0, f64::max);
        if biggest > MAX_STRESS {
            return Err(Error::Input(format!(
                "the outside stress is too large (|T| up to {biggest:.3e}, at most {MAX_STRESS:.0e} \
                 allowed): lower the stress amounts"
            )));
        }
        self.applied += 2.0 * biggest;
        for (f, tf) in t.iter().enumerate() {
            let e = &self.at.el[f];
            let q = |a: &[f64; 3], b: &[f64; 3]| bilinear(tf, a, b);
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
        self.applied *= k.iter().fold(1.0f64, |m, x| m.max(x.abs()));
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
        if params.slide_outline != self.params.slide_outline {
            // the sliding constraints are rebuilt with it
            self.at.cache.csr_stale = true;
            self.at.cache.csr_rebuild = true;
        }
        self.params = params;
        if self.params.relax_rate > self.relax_dt() {
            self.warnings.push(format!(
                "relax_rate Δt = {} is above the stability limit ≈ {:.4}: using Δt = {:.4} instead; \
                 lower relax_rate",
                self.params.relax_rate,
                self.stability_dt,
                self.relax_dt()
            ));
        }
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
}
