//! Stress relaxation (thesis §4.1, eqs. 4.1–4.7): passes over contiguous arrays.
//!
//! One explicit step, two passes: over the nodes, the node force F_n = Σ_j f_j summed over
//! the node's corners (CSR) with each corner force f_j = −A E σ b_j (eq. 3.1, reduced)
//! computed where it is summed — the gather formulation: no per-corner force array is
//! written and read back (144 of the 368 bytes per triangle-step the earlier scheme moved),
//! and no scattered adds, so the result is independent of the thread count — then the
//! virtual displacement Δp_n = Δt F_n (eq. 4.1; zero at fixed nodes); over the faces, the
//! stress update σ += ½(L + Lᵀ) with L = Eᵀ Σ_j Δp_j b_jᵀ, the linearised Green strain that
//! eq. 4.6 intends (stress = strain, constant 1). The corner forces and their order of
//! summation are those of the earlier scheme, so the results are the same bit for bit.

use super::element::Element;
use crate::math::Sym2;
use rayon::prelude::*;

/// Node → corner lists (corner c = 3f + j), rebuilt once per iteration after cracking.
#[derive(Clone, Debug, Default)]
pub struct Csr {
    pub start: Vec<u32>,
    pub corners: Vec<u32>,
}

impl Csr {
    pub fn build(face_vertices: &[u32], n_vertices: usize) -> Csr {
        let mut start = vec![0u32; n_vertices + 1];
        for &v in face_vertices {
            start[v as usize + 1] += 1;
        }
        for i in 0..n_vertices {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut corners = vec![0u32; face_vertices.len()];
        for (c, &v) in face_vertices.iter().enumerate() {
            corners[fill[v as usize] as usize] = c as u32;
            fill[v as usize] += 1;
        }
        Csr { start, corners }
    }
    #[inline]
    pub fn of(&self, v: usize) -> &[u32] {
        &self.corners[self.start[v] as usize..self.start[v + 1] as usize]
    }
    pub fn n_vertices(&self) -> usize {
        self.start.len() - 1
    }
}

const CHUNK: usize = 1024;

/// Node forces F_n = Σ over the node's corners of f_j (eq. 3.1, computed in place from the
/// corner's face), then Δp_n = Δt F_n (zero where fixed); also accumulates the widening
/// displacement D_n += γ F_n (eq. 6.2) when `disp` is given.
#[allow(clippy::too_many_arguments)]
pub fn gather(
    csr: &Csr,
    el: &[Element],
    sigma: &[Sym2],
    fixed: &[bool],
    dt: f64,
    gamma: f64,
    dp: &mut [[f64; 3]],
    disp: Option<&mut [[f64; 3]]>,
) {
    gather_constrained(csr, el, sigma, fixed, &[], dt, gamma, dp, disp);
}

/// `gather` with sliding nodes: node v's force loses its components along the unit
/// normals `slide[v]` (zero vectors: none), so it moves along the outline only (§4.1, a
/// roller); nodes past the end of `slide` are unconstrained.
#[allow(clippy::too_many_arguments)]
pub fn gather_constrained(
    csr: &Csr,
    el: &[Element],
    sigma: &[Sym2],
    fixed: &[bool],
    slide: &[[[f64; 3]; 2]],
    dt: f64,
    gamma: f64,
    dp: &mut [[f64; 3]],
    disp: Option<&mut [[f64; 3]]>,
) {
    let node_force = |v: usize| {
        let mut f = [0.0; 3];
        if !fixed[v] {
            for &c in csr.of(v) {
                let face = (c / 3) as usize;
                let x = super::stress::corner_force(&el[face], &sigma[face], (c % 3) as usize);
                f[0] += x[0];
                f[1] += x[1];
                f[2] += x[2];
            }
            if let Some(normals) = slide.get(v) {
                for m in normals {
                    let d = f[0] * m[0] + f[1] * m[1] + f[2] * m[2];
                    f[0] -= d * m[0];
                    f[1] -= d * m[1];
                    f[2] -= d * m[2];
                }
            }
        }
        f
    };
    match disp {
        Some(disp) => dp
            .par_chunks_mut(CHUNK)
            .zip(disp.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(ci, (dc, pc))| {
                for (k, (d, p)) in dc.iter_mut().zip(pc.iter_mut()).enumerate() {
                    let f = node_force(ci * CHUNK + k);
                    for i in 0..3 {
                        p[i] += gamma * f[i];
                        d[i] = dt * f[i];
                    }
                }
            }),
        None => dp.par_chunks_mut(CHUNK).enumerate().for_each(|(ci, dc)| {
            for (k, d) in dc.iter_mut().enumerate() {
                let f = node_force(ci * CHUNK + k);
                *d = [dt * f[0], dt * f[1], dt * f[2]];
            }
        }),
    }
}

/// σ += ½(L + Lᵀ), L = Σ_j (Eᵀ Δp_j) b_jᵀ (eqs. 4.5–4.7, linearised).
pub fn apply_strain(el: &[Element], face_vertices: &[u32], dp: &[[f64; 3]], sigma: &mut [Sym2]) {
    sigma
        .par_chunks_mut(CHUNK)
        .enumerate()
        .for_each(|(ci, chunk)| {
            for (k, s) in chunk.iter_mut().enumerate() {
                let f = ci * CHUNK + k;
                let e = &el[f];
                let (mut lxx, mut lxy, mut lyx, mut lyy) = (0.0, 0.0, 0.0, 0.0);
                for j in 0..3 {
                    let d = dp[face_vertices[3 * f + j] as usize];
                    let qx = e.u[0] * d[0] + e.u[1] * d[1] + e.u[2] * d[2];
                    let qy = e.v[0] * d[0] + e.v[1] * d[1] + e.v[2] * d[2];
                    let b = e.b[j];
                    lxx += qx * b[0];
                    lxy += qx * b[1];
                    lyx += qy * b[0];
                    lyy += qy * b[1];
                }
                s[0] += lxx;
                s[1] += 0.5 * (lxy + lyx);
                s[2] += lyy;
            }
        });
}

/// Why `Relaxer::run` stopped before its last step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RelaxStop {
    /// A stop was requested (`crate::error::request_stop`).
    Interrupted,
    /// max |σ| over the faces exceeded the bound (or became non-finite) after `step` steps.
    Diverged { step: u32, max_abs: f64 },
}

/// Steps between two checks of max |σ| against the divergence bound.
const CHECK_EVERY: u32 = 64;

/// The largest |component| of any face's stress (NaN if one is NaN).
pub fn max_abs(sigma: &[Sym2]) -> f64 {
    sigma
        .par_chunks(CHUNK)
        .map(|c| {
            c.iter().fold(0.0f64, |m, s| {
                let a = s[0].abs().max(s[1].abs()).max(s[2].abs());
                if a.is_nan() || m.is_nan() {
                    f64::NAN
                } else {
                    m.max(a)
                }
            })
        })
        .reduce(
            || 0.0,
            |a, b| {
                if a.is_nan() || b.is_nan() {
                    f64::NAN
                } else {
                    a.max(b)
                }
            },
        )
}

/// Scratch buffers for relaxation, and the sliding nodes' constraints.
#[derive(Default)]
pub struct Relaxer {
    pub dp: Vec<[f64; 3]>,
    /// Per node, up to two unit normals its displacement must not have a component along
    /// (`gather_constrained`); empty: no node slides.
    pub slide: Vec<[[f64; 3]; 2]>,
}

impl Relaxer {
    /// One explicit relaxation step.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        csr: &Csr,
        el: &[Element],
        face_vertices: &[u32],
        fixed: &[bool],
        dt: f64,
        gamma: f64,
        sigma: &mut [Sym2],
        disp: Option<&mut [[f64; 3]]>,
    ) {
        let _ = self.run(
            1,
            csr,
            el,
            face_vertices,
            fixed,
            dt,
            gamma,
            sigma,
            disp,
            f64::INFINITY,
        );
    }

    /// `steps` explicit relaxation steps (a node pass and a face pass each). Stops early on a
    /// stop request (checked every step) or when max |σ| exceeds `bound` or is not finite
    /// (checked every 64 steps and at the end; `bound` = ∞ checks nothing).
    #[allow(clippy::too_many_arguments)]
    pub fn run(
        &mut self,
        steps: u32,
        csr: &Csr,
        el: &[Element],
        face_vertices: &[u32],
        fixed: &[bool],
        dt: f64,
        gamma: f64,
        sigma: &mut [Sym2],
        mut disp: Option<&mut [[f64; 3]]>,
        bound: f64,
    ) -> Result<(), RelaxStop> {
        if steps == 0 {
            return Ok(());
        }
        let check = bound.is_finite();
        self.dp.resize(csr.n_vertices(), [0.0; 3]);
        for k in 0..steps {
            gather_constrained(
                csr,
                el,
                sigma,
                fixed,
                &self.slide,
                dt,
                gamma,
                &mut self.dp,
                disp.as_deref_mut(),
            );
            apply_strain(el, face_vertices, &self.dp, sigma);
            if crate::error::stop_requested() {
                return Err(RelaxStop::Interrupted);
            }
            if check && ((k + 1) % CHECK_EVERY == 0 || k + 1 == steps) {
                let m = max_abs(sigma);
                if !(m <= bound) {
                    return Err(RelaxStop::Diverged {
                        step: k + 1,
                        max_abs: m,
                    });
                }
            }
        }
        Ok(())
    }

    /// λ_max of the relaxation operator (σ ↦ −(strain of the displacement its forces
    /// cause), Δt = 1): self-adjoint and positive semi-definite in the area-weighted inner
    /// product, so Lanczos applies; explicit steps are stable for Δt < 2/λ_max. Lanczos
    /// (`iterations` steps, three vectors, no re-orthogonalisation: only the extreme Ritz
    /// value is used) converges far faster than power iteration on this dense spectrum.
    #[allow(clippy::too_many_arguments)]
    pub fn lambda_max(
        &mut self,
        csr: &Csr,
        el: &[Element],
        face_vertices: &[u32],
        fixed: &[bool],
        iterations: usize,
        seed: u64,
    ) -> f64 {
        use rand::{Rng, SeedableRng};
        let nf = el.len();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let dot = |a: &[Sym2], b: &[Sym2]| -> f64 {
            a.iter()
                .zip(b)
                .zip(el)
                .map(|((x, y), e)| e.area * (x[0] * y[0] + 2.0 * x[1] * y[1] + x[2] * y[2]))
                .sum::<f64>()
        };
        let axpy = |y: &mut [Sym2], a: f64, x: &[Sym2]| {
            for (yi, xi) in y.iter_mut().zip(x) {
                for c in 0..3 {
                    yi[c] += a * xi[c];
                }
            }
        };
        let mut q: Vec<Sym2> = (0..nf)
            .map(|_| {
                [
                    rng.gen::<f64>() - 0.5,
                    rng.gen::<f64>() - 0.5,
                    rng.gen::<f64>() - 0.5,
                ]
            })
            .collect();
        let n0 = dot(&q, &q).sqrt();
        if n0 == 0.0 {
            return 0.0;
        }
        q.iter_mut()
            .for_each(|s| s.iter_mut().for_each(|c| *c /= n0));
        let mut q_prev: Vec<Sym2> = vec![[0.0; 3]; nf];
        let (mut alphas, mut betas) = (Vec::new(), Vec::new());
        let mut beta_prev = 0.0;
        for _ in 0..iterations.max(1) {
            // w = Op q = q − step(q)
            let mut w = q.clone();
            self.step(csr, el, face_vertices, fixed, 1.0, 0.0, &mut w, None);
            for (wi, qi) in w.iter_mut().zip(&q) {
                for c in 0..3 {
                    wi[c] = qi[c] - wi[c];
                }
            }
            axpy(&mut w, -beta_prev, &q_prev);
            let alpha = dot(&w, &q);
            axpy(&mut w, -alpha, &q);
            let beta = dot(&w, &w).sqrt();
            alphas.push(alpha);
            if !(beta > 1e-12 * alpha.abs().max(1e-300)) {
                break;
            }
            betas.push(beta);
            w.iter_mut()
                .for_each(|s| s.iter_mut().for_each(|c| *c /= beta));
            q_prev = std::mem::replace(&mut q, w);
            beta_prev = beta;
        }
        let k = alphas.len();
        let t = nalgebra::DMatrix::from_fn(k, k, |i, j| {
            if i == j {
                alphas[i]
            } else if i + 1 == j || j + 1 == i {
                betas[i.min(j)]
            } else {
                0.0
            }
        });
        t.symmetric_eigenvalues().max()
    }
}
