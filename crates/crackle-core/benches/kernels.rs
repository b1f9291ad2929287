//! Kernel microbenchmarks (`cargo bench -p crackle-core`): one relaxation step, one full
//! separation refresh, one crack event, each at two mesh sizes so that per-step cost can be
//! checked for linearity in triangles and per-event cost for independence of mesh size.

use crackle_core::mesh::CrackTag;
use crackle_core::physics::relax::{Csr, Relaxer};
use crackle_core::{testing, Params, Simulation};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use rand::{Rng, SeedableRng};

fn sim(n: usize) -> Simulation {
    let (v, f) = testing::grid_plane(n, 0.4, 1);
    let mut p = Params::default();
    p.initial_shrinkage = 0.5;
    p.stress_noise = 0.05;
    Simulation::new(&v, &f, p, 1, None, 1).unwrap()
}

fn kernels(c: &mut Criterion) {
    let mut g = c.benchmark_group("kernels");
    g.sample_size(20);
    for n in [100usize, 224] {
        let tris = 2 * n * n;
        let mut s = sim(n);
        let csr = Csr::build(s.mesh.face_vertices(), s.mesh.n_vertices());
        let fv = s.mesh.face_vertices().to_vec();
        let fixed = vec![false; s.mesh.n_vertices()];
        let mut r = Relaxer::default();
        g.bench_with_input(BenchmarkId::new("relax_step", tris), &tris, |b, _| {
            b.iter(|| {
                r.step(
                    &csr,
                    &s.at.el,
                    &fv,
                    &fixed,
                    0.05,
                    1.0,
                    &mut s.at.sigma,
                    Some(&mut s.at.disp),
                )
            })
        });
        g.bench_with_input(
            BenchmarkId::new("separation_refresh", tris),
            &tris,
            |b, _| {
                b.iter(|| {
                    // perturb so that every face counts as changed, then refresh all
                    s.at.sigma.iter_mut().for_each(|x| x[1] += 1e-9);
                    s.refresh_all()
                })
            },
        );
        // Crack events at random interior nodes of a fresh stressed plane, with the local
        // refresh each one triggers (as in a run); the time per event is the mean over a batch.
        g.bench_with_input(BenchmarkId::new("crack_event", tris), &tris, |b, _| {
            b.iter_custom(|iters| {
                let mut total = std::time::Duration::ZERO;
                let mut done = 0;
                while done < iters {
                    let mut s = sim(n);
                    let mut rng = rand_pcg::Pcg64::seed_from_u64(done);
                    let batch = (iters - done).min(200);
                    let picks: Vec<u32> = (0..batch)
                        .map(|_| rng.gen_range(0..s.mesh.n_vertices() as u32))
                        .collect();
                    let t0 = std::time::Instant::now();
                    for &v in &picks {
                        std::hint::black_box(s.crack_vertex(
                            v,
                            CrackTag {
                                set: 0,
                                iteration: 0,
                            },
                        ));
                    }
                    total += t0.elapsed();
                    done += batch;
                }
                total
            })
        });
    }
    g.finish();
}

criterion_group!(benches, kernels);
criterion_main!(benches);
