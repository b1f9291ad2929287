//! A/B timing of the relaxation kernel (not part of the crate): the gather formulation
//! (`Relaxer::run`) against the earlier stored-corner-force scheme, interleaved, on grid planes.
//! `cargo run --release --example relax_ab -- [n ...]` (n: grid side; 2n² triangles).

use crackle_core::math::Sym2;
use crackle_core::physics::element::Element;
use crackle_core::physics::relax::{Csr, Relaxer};
use crackle_core::{testing, Params, Simulation};
use rayon::prelude::*;
use std::time::Instant;

mod old {
    use super::*;
    const CHUNK: usize = 1024;

    /// Corner forces of every triangle (eq. 3.1), three per face.
    pub fn corner_forces(el: &[Element], sigma: &[Sym2], out: &mut [[f64; 3]]) {
        out.par_chunks_mut(3 * CHUNK)
            .enumerate()
            .for_each(|(ci, chunk)| {
                let f0 = ci * CHUNK;
                for (k, fc) in chunk.chunks_mut(3).enumerate() {
                    let e = &el[f0 + k];
                    let s = &sigma[f0 + k];
                    for j in 0..3 {
                        fc[j] = crackle_core::physics::stress::corner_force(e, s, j);
                    }
                }
            });
    }

    /// Node forces F_n = Σ corners, then Δp_n = Δt F_n (zero where fixed); also accumulates
    /// the widening displacement D_n += γ F_n (eq. 6.2) when `disp` is given.
    pub fn gather(
        csr: &Csr,
        corner_f: &[[f64; 3]],
        fixed: &[bool],
        dt: f64,
        gamma: f64,
        dp: &mut [[f64; 3]],
        disp: Option<&mut [[f64; 3]]>,
    ) {
        let node_force = |v: usize| {
            let mut f = [0.0; 3];
            if !fixed[v] {
                for &c in csr.of(v) {
                    let x = corner_f[c as usize];
                    f[0] += x[0];
                    f[1] += x[1];
                    f[2] += x[2];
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

    /// σ += ½(L + Lᵀ), L = Σ_j (Eᵀ Δp_j) b_jᵀ (eqs. 4.5–4.7, linearised); then, if `forces`
    /// is given, the new corner forces of the face (fused, to read each face once per step).
    pub fn apply_strain(
        el: &[Element],
        face_vertices: &[u32],
        dp: &[[f64; 3]],
        sigma: &mut [Sym2],
        forces: Option<&mut [[f64; 3]]>,
    ) {
        let update = |f: usize, s: &mut Sym2| {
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
        };
        match forces {
            Some(out) => sigma
                .par_chunks_mut(CHUNK)
                .zip(out.par_chunks_mut(3 * CHUNK))
                .enumerate()
                .for_each(|(ci, (chunk, fc))| {
                    for (k, s) in chunk.iter_mut().enumerate() {
                        let f = ci * CHUNK + k;
                        update(f, s);
                        for j in 0..3 {
                            fc[3 * k + j] =
                                crackle_core::physics::stress::corner_force(&el[f], s, j);
                        }
                    }
                }),
            None => sigma
                .par_chunks_mut(CHUNK)
                .enumerate()
                .for_each(|(ci, chunk)| {
                    for (k, s) in chunk.iter_mut().enumerate() {
                        update(ci * CHUNK + k, s);
                    }
                }),
        }
    }

    #[allow(clippy::too_many_arguments)]
    pub fn run(
        steps: u32,
        csr: &Csr,
        el: &[Element],
        fv: &[u32],
        fixed: &[bool],
        dt: f64,
        gamma: f64,
        sigma: &mut [Sym2],
        disp: &mut [[f64; 3]],
        cf: &mut Vec<[f64; 3]>,
        dp: &mut Vec<[f64; 3]>,
    ) {
        cf.resize(fv.len(), [0.0; 3]);
        dp.resize(csr.n_vertices(), [0.0; 3]);
        corner_forces(el, sigma, cf);
        for k in 0..steps {
            gather(csr, cf, fixed, dt, gamma, dp, Some(&mut *disp));
            let next = (k + 1 < steps).then_some(&mut cf[..]);
            apply_strain(el, fv, dp, sigma, next);
        }
    }
}

mod f32el {
    use super::*;
    #[derive(Clone, Copy, Default)]
    pub struct El32 {
        pub u: [f32; 3],
        pub v: [f32; 3],
        pub b: [[f32; 2]; 3],
        pub area: f32,
    }
    pub fn build(el: &[Element]) -> Vec<El32> {
        el.iter()
            .map(|e| El32 {
                u: e.u.map(|x| x as f32),
                v: e.v.map(|x| x as f32),
                b: e.b.map(|r| r.map(|x| x as f32)),
                area: e.area as f32,
            })
            .collect()
    }
    const CHUNK: usize = 1024;
    #[inline]
    fn force(e: &El32, s: &Sym2, j: usize) -> [f64; 3] {
        let b = e.b[j];
        let a = -(e.area as f64);
        let (b0, b1) = (b[0] as f64, b[1] as f64);
        let x = a * (s[0] * b0 + s[1] * b1);
        let y = a * (s[1] * b0 + s[2] * b1);
        [
            e.u[0] as f64 * x + e.v[0] as f64 * y,
            e.u[1] as f64 * x + e.v[1] as f64 * y,
            e.u[2] as f64 * x + e.v[2] as f64 * y,
        ]
    }
    #[allow(clippy::too_many_arguments)]
    pub fn run(
        steps: u32,
        csr: &Csr,
        el: &[El32],
        fv: &[u32],
        fixed: &[bool],
        dt: f64,
        gamma: f64,
        sigma: &mut [Sym2],
        disp: &mut [[f64; 3]],
        dp: &mut Vec<[f64; 3]>,
    ) {
        dp.resize(csr.n_vertices(), [0.0; 3]);
        for _ in 0..steps {
            dp.par_chunks_mut(CHUNK)
                .zip(disp.par_chunks_mut(CHUNK))
                .enumerate()
                .for_each(|(ci, (dc, pc))| {
                    for (k, (d, p)) in dc.iter_mut().zip(pc.iter_mut()).enumerate() {
                        let v = ci * CHUNK + k;
                        let mut f = [0.0; 3];
                        if !fixed[v] {
                            for &c in csr.of(v) {
                                let face = (c / 3) as usize;
                                let x = force(&el[face], &sigma[face], (c % 3) as usize);
                                f[0] += x[0];
                                f[1] += x[1];
                                f[2] += x[2];
                            }
                        }
                        for i in 0..3 {
                            p[i] += gamma * f[i];
                            d[i] = dt * f[i];
                        }
                    }
                });
            let dp = &*dp;
            sigma
                .par_chunks_mut(CHUNK)
                .enumerate()
                .for_each(|(ci, chunk)| {
                    for (k, s) in chunk.iter_mut().enumerate() {
                        let f = ci * CHUNK + k;
                        let e = &el[f];
                        let (mut lxx, mut lxy, mut lyx, mut lyy) = (0.0, 0.0, 0.0, 0.0);
                        for j in 0..3 {
                            let d = dp[fv[3 * f + j] as usize];
                            let qx =
                                e.u[0] as f64 * d[0] + e.u[1] as f64 * d[1] + e.u[2] as f64 * d[2];
                            let qy =
                                e.v[0] as f64 * d[0] + e.v[1] as f64 * d[1] + e.v[2] as f64 * d[2];
                            let (b0, b1) = (e.b[j][0] as f64, e.b[j][1] as f64);
                            lxx += qx * b0;
                            lxy += qx * b1;
                            lyx += qy * b0;
                            lyy += qy * b1;
                        }
                        s[0] += lxx;
                        s[1] += 0.5 * (lxy + lyx);
                        s[2] += lyy;
                    }
                });
        }
    }
}

fn main() {
    let sides: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let sides = if sides.is_empty() {
        vec![100, 224, 707]
    } else {
        sides
    };
    let bw = crackle_core::bench::triad_bandwidth(1 << 24, 5, 0);
    println!("triad {bw:.2} GB/s");
    for n in sides {
        let (v, f) = testing::grid_plane(n, 0.4, 1);
        let mut p = Params::default();
        p.initial_shrinkage = 0.5;
        p.stress_noise = 0.05;
        for threads in [1usize, 2] {
            let s = Simulation::new(&v, &f, p.clone(), 1, None, threads).unwrap();
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let csr = Csr::build(s.mesh.face_vertices(), s.mesh.n_vertices());
            let fv = s.mesh.face_vertices().to_vec();
            let fixed = vec![false; s.mesh.n_vertices()];
            let nf = s.mesh.n_faces();
            let steps = ((4e7 / nf as f64) as u32).clamp(5, 400);
            let (mut sa, mut sb) = (s.at.sigma.clone(), s.at.sigma.clone());
            let (mut da, mut db) = (s.at.disp.clone(), s.at.disp.clone());
            let mut r = Relaxer::default();
            let (mut cf, mut dp) = (Vec::new(), Vec::new());
            let (mut ta, mut tb, mut tc) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
            let mut sc = s.at.sigma.clone();
            let mut dc = s.at.disp.clone();
            let mut dpc = Vec::new();
            let t0 = Instant::now();
            let el32 = f32el::build(&s.at.el);
            let conv = t0.elapsed().as_secs_f64();
            for _ in 0..5 {
                let t0 = Instant::now();
                pool.install(|| {
                    f32el::run(
                        steps, &csr, &el32, &fv, &fixed, 0.05, 1.0, &mut sc, &mut dc, &mut dpc,
                    )
                });
                tc = tc.min(t0.elapsed().as_secs_f64());
                let t0 = Instant::now();
                pool.install(|| {
                    r.run(
                        steps,
                        &csr,
                        &s.at.el,
                        &fv,
                        &fixed,
                        0.05,
                        1.0,
                        &mut sa,
                        Some(&mut da),
                        f64::INFINITY,
                    )
                })
                .unwrap();
                ta = ta.min(t0.elapsed().as_secs_f64());
                let t0 = Instant::now();
                pool.install(|| {
                    old::run(
                        steps, &csr, &s.at.el, &fv, &fixed, 0.05, 1.0, &mut sb, &mut db, &mut cf,
                        &mut dp,
                    )
                });
                tb = tb.min(t0.elapsed().as_secs_f64());
            }
            let same = sa
                .iter()
                .zip(&sb)
                .all(|(x, y)| x.iter().zip(y).all(|(a, b)| a.to_bits() == b.to_bits()))
                && da
                    .iter()
                    .zip(&db)
                    .all(|(x, y)| x.iter().zip(y).all(|(a, b)| a.to_bits() == b.to_bits()));
            let (ra, rb) = (
                nf as f64 * steps as f64 / ta / 1e6,
                nf as f64 * steps as f64 / tb / 1e6,
            );
            let rc = nf as f64 * steps as f64 / tc / 1e6;
            let dev = sa
                .iter()
                .zip(&sc)
                .map(|(x, y)| (0..3).map(|i| (x[i] - y[i]).abs()).fold(0.0, f64::max))
                .fold(0.0, f64::max);
            let mag = sa
                .iter()
                .map(|x| x[0].abs().max(x[2].abs()))
                .fold(0.0, f64::max);
            println!("{nf:>8} tris, {threads} thr: f32-element gather {rc:7.1} ({:.2}/GB/s) = {:.2}x the f64 gather; max |Δσ| {dev:.2e} of max |σ| {mag:.2e} after {steps}x5 steps; conversion {:.1} ms ({:.2} steps)",
                     rc / bw, rc / ra, conv * 1e3, conv / (ta / steps as f64));
            println!("{nf:>8} tris, {threads} thr: gather {ra:7.1} Mtri-steps/s ({:.2}/GB/s), stored forces {rb:7.1} ({:.2}/GB/s): {:.2}x, bitwise same: {same}",
                     ra / bw, rb / bw, ra / rb);
        }
    }
    let _ = (0..1).into_par_iter().count();
}
