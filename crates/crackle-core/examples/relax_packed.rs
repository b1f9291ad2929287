//! A/B timing of the relaxation kernel (not part of the crate): `Relaxer::run` (the packed,
//! vectorised passes) against the scalar gather formulation it replaced (`gather_constrained` +
//! `apply_strain`, still in `physics::relax` as the reference), alternated in one process on grid
//! planes, results compared bit for bit (stress and widening displacement, with fixed and
//! sliding nodes), on 1 and 2 threads; and the same packed passes with the layout kept between
//! calls (`Relaxer::kept`, as the simulation relaxes: only the stress is read in per call).
//! `cargo run --release --example relax_packed -- [n ...]` (n: grid side; 2n² triangles).

use crackle_core::math::Sym2;
use crackle_core::physics::element::Element;
use crackle_core::physics::relax::{apply_strain, gather_constrained, Csr, Relaxer};
use crackle_core::{testing, Params, Simulation};

#[allow(clippy::too_many_arguments)]
fn reference(
    steps: u32,
    csr: &Csr,
    el: &[Element],
    fv: &[u32],
    fixed: &[bool],
    slide: &[[[f64; 3]; 2]],
    dt: f64,
    gamma: f64,
    sigma: &mut [Sym2],
    disp: &mut [[f64; 3]],
    dp: &mut Vec<[f64; 3]>,
) {
    dp.resize(csr.n_vertices(), [0.0; 3]);
    for _ in 0..steps {
        gather_constrained(
            csr,
            el,
            sigma,
            fixed,
            slide,
            dt,
            gamma,
            dp,
            Some(&mut *disp),
        );
        apply_strain(el, fv, dp, sigma);
    }
}

/// CPU seconds on one thread (a machine shared with other work), wall seconds on more (CPU
/// time would count the pool's idle spinning).
fn clock(threads: usize) -> f64 {
    if threads == 1 {
        crackle_core::bench::cpu_seconds()
    } else {
        std::time::UNIX_EPOCH.elapsed().unwrap().as_secs_f64()
    }
}

fn bits_equal(a: &[[f64; 3]], b: &[[f64; 3]]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits()))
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
        p.shrinkage_noise = 0.1;
        p.iterations = 0;
        // CRACK=k: run k iterations first (thesis-like: τ 0.05, 3 cracks and 7 steps per
        // iteration), so that the mesh has the appended faces and nodes cracks leave
        let crack: u32 = std::env::var("CRACK")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(0);
        if crack > 0 {
            p.iterations = crack;
            p.toughness = 0.05;
            p.cracks_per_iteration = 3;
            p.relax_steps = 7;
            p.relax_rate = 0.005;
            p.shrinkage_rate = 0.01;
        }
        let mut s = Simulation::new(&v, &f, p, 1, None, 1).unwrap();
        if crack > 0 {
            s.run(|_, _| {}).unwrap();
            let nv = s.mesh.n_vertices() as u32;
            let t: Vec<_> = (0..nv).map(|v| s.effective_tensor(v)).collect();
            let over = |x: f64| {
                t.iter()
                    .filter(|t| crackle_core::math::max_eigenvalue(t) > x)
                    .count()
            };
            let bound = t
                .iter()
                .filter(|t| crackle_core::math::eigenvalue_bound(t) > 0.05)
                .count();
            println!(
                "after {crack} iterations: {} faces, {nv} nodes; v+ > tau: {} nodes, Gershgorin bound > tau: {bound}, v+ > 2 tau: {}",
                s.mesh.n_faces(),
                over(0.05),
                over(0.1)
            );
        }
        let csr = Csr::build(s.mesh.face_vertices(), s.mesh.n_vertices());
        let fv = s.mesh.face_vertices().to_vec();
        let nv = s.mesh.n_vertices();
        // Some fixed nodes and a sliding outline, as runs have them.
        let fixed: Vec<bool> = (0..nv).map(|i| i % 97 == 0).collect();
        let slide: Vec<[[f64; 3]; 2]> = (0..nv as u32)
            .map(|v| crackle_core::mesh::outline_constraint(&s.mesh, v))
            .collect();
        let nf = s.mesh.n_faces();
        let steps = ((4e7 / nf as f64) as u32).clamp(7, 400);
        // steps per `run` call (a run's relax_steps; the thesis scene's 7): each call packs
        let per: u32 = std::env::var("PER")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(steps);
        for threads in std::env::var("THREADS")
            .map(|t| vec![t.parse().unwrap()])
            .unwrap_or(vec![1usize, 2])
        {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let (mut sa, mut sb) = (s.at.sigma.clone(), s.at.sigma.clone());
            let (mut da, mut db) = (s.at.disp.clone(), s.at.disp.clone());
            let mut r = Relaxer::default();
            r.set_slide(slide.clone());
            r.packed_from = 0; // the packed passes at any steps per call
            let mut rk = Relaxer::kept();
            rk.set_slide(slide.clone());
            let (mut sk, mut dk) = (s.at.sigma.clone(), s.at.disp.clone());
            let mut dp = Vec::new();
            let (mut ta, mut tb, mut tk) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
            let calls = |r: &mut Relaxer, sg: &mut [Sym2], d: &mut [[f64; 3]]| {
                pool.install(|| {
                    (0..steps.div_ceil(per)).try_for_each(|i| {
                        r.run(
                            per.min(steps - i * per),
                            &csr,
                            &s.at.el,
                            &fv,
                            &fixed,
                            0.05,
                            1.0,
                            sg,
                            Some(&mut *d),
                            f64::INFINITY,
                        )
                    })
                })
                .unwrap()
            };
            let only = std::env::var("ONLY").unwrap_or_default();
            for _ in 0..5 {
                let t0 = clock(threads);
                if only != "packed" {
                    pool.install(|| {
                        reference(
                            steps, &csr, &s.at.el, &fv, &fixed, &slide, 0.05, 1.0, &mut sb,
                            &mut db, &mut dp,
                        )
                    });
                }
                tb = tb.min(clock(threads) - t0);
                let t0 = clock(threads);
                if only != "ref" {
                    calls(&mut r, &mut sa, &mut da);
                }
                ta = ta.min(clock(threads) - t0);
                let t0 = clock(threads);
                if only != "ref" {
                    calls(&mut rk, &mut sk, &mut dk);
                }
                tk = tk.min(clock(threads) - t0);
            }
            let same = bits_equal(&sa, &sb) && bits_equal(&da, &db);
            let same_kept = bits_equal(&sk, &sb) && bits_equal(&dk, &db);
            let rate = |t: f64| nf as f64 * steps as f64 / t / 1e6;
            let (ra, rb, rk) = (rate(ta), rate(tb), rate(tk));
            println!(
                "{nf:>8} tris, {threads} thr, {steps} steps ({per} per call): packed {ra:7.1} Mtri-steps/s (CPU s on 1 thread, wall on 2) ({:.2}/GB/s), scalar gather {rb:7.1} ({:.2}/GB/s): {:.2}x, bitwise same: {same}; kept layout {rk:7.1}: {:.2}x, bitwise same: {same_kept}",
                ra / bw,
                rb / bw,
                ra / rb,
                rk / rb
            );
        }
    }
}
