//! Per-event timing at two mesh sizes (diagnostic): `cargo run --release --example event_timing`.
use crackle_core::mesh::CrackTag;
use crackle_core::{testing, Params, Simulation};
use rand::{Rng, SeedableRng};

fn main() {
    for n in [100usize, 224] {
        let (v, f) = testing::grid_plane(n, 0.4, 1);
        let mut p = Params::default();
        p.initial_shrinkage = 0.5;
        p.stress_noise = 0.05;
        let mut s = Simulation::new(&v, &f, p, 1, None, 1).unwrap();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
        let mut t: Vec<f64> = Vec::new();
        for _ in 0..400 {
            let v = rng.gen_range(0..s.mesh.n_vertices() as u32);
            let t0 = std::time::Instant::now();
            s.crack_vertex(
                v,
                CrackTag {
                    set: 0,
                    iteration: 0,
                },
            );
            t.push(t0.elapsed().as_secs_f64() * 1e6);
        }
        let mean = t.iter().sum::<f64>() / t.len() as f64;
        let mut st = t.clone();
        st.sort_by(f64::total_cmp);
        println!(
            "{} tris: mean {:.1} µs, median {:.1}, p99 {:.1}, max {:.1}",
            2 * n * n,
            mean,
            st[200],
            st[396],
            st[399]
        );
    }
}
