//! What a crack event costs at 20k, 100k and 1M triangles, and the whole-mesh work of an
//! iteration beside it (diagnostic, performance issue #16):
//! `cargo run --release --example event_scale [-- 20000 100000 1000000]`.
//!
//! Mud on a jittered plane, η scaled with the triangle count like `crackle bench`'s mud
//! scenes (22 per 19,602 triangles), 1 thread. Per size: µs per crack event of the crack
//! phase (pops, surgery, local refresh, queue rebuilds), and per iteration the relaxation,
//! separation refresh and the vertex → corner index (CSR) rebuild, in ns per face.
use crackle_core::bench::thread_cpu_seconds;
use crackle_core::physics::relax::Csr;
use crackle_core::{testing, Simulation};
use std::time::Instant;

/// CPU seconds of this process so far, all threads (Linux; 0 elsewhere): on a shared machine
/// wall clocks mostly measure the neighbours.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<f64> = after
        .split_whitespace()
        .skip(11)
        .take(2)
        .filter_map(|x| x.parse().ok())
        .collect();
    f.iter().sum::<f64>() / 100.0
}

fn main() {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("a triangle count"))
        .collect();
    let sizes = if sizes.is_empty() {
        vec![20_000, 100_000, 1_000_000]
    } else {
        sizes
    };
    for tris in sizes {
        let n = ((tris / 2) as f64).sqrt().round() as usize;
        let (v, f) = testing::grid_plane(n, 0.4, 1);
        let eta = ((22 * f.len()) as f64 / 19602.0).round().max(1.0) as u32;
        let iterations = if tris >= 500_000 { 30 } else { 100 };
        let p = testing::mud_params(iterations, eta);
        let c0 = cpu_seconds();
        let t0 = Instant::now();
        let mut s = Simulation::new(&v, &f, p, 1, None, 1).unwrap();
        let setup = t0.elapsed().as_secs_f64();
        let setup_cpu = cpu_seconds() - c0;
        let t0 = Instant::now();
        let m0 = thread_cpu_seconds();
        while s.step().unwrap() {}
        let main_cpu = thread_cpu_seconds() - m0;
        let wall = t0.elapsed().as_secs_f64();
        let cpu = cpu_seconds() - c0;
        let t = &s.timings;
        let it = s.iteration.max(1) as f64;
        let nf = s.mesh.n_faces() as f64;
        let t0 = Instant::now();
        let reps = 5;
        for _ in 0..reps {
            std::hint::black_box(Csr::build(s.mesh.face_vertices(), s.mesh.n_vertices()));
        }
        let csr = t0.elapsed().as_secs_f64() / reps as f64;
        println!(
            "{:>8} tris, η {:>4}: {} events in {} iterations; crack {:.1} µs/event; per iteration: \
             relax {:.0} ns/face, separation {:.0} ns/face, CSR build {:.1} ns/face; setup {:.3} s, \
             run {:.3} s, events/s {:.0}; CPU {:.2} s (setup {:.2}), events per CPU s {:.0}; \
             main thread (events, index, queue) {:.1} µs CPU per event",
            f.len(),
            s.params.cracks_per_iteration,
            s.crack_events,
            s.iteration,
            1e6 * t.crack / s.crack_events.max(1) as f64,
            1e9 * t.relax / it / nf,
            1e9 * t.separation / it / nf,
            1e9 * csr / nf,
            setup,
            wall,
            s.crack_events as f64 / (setup + wall),
            cpu,
            setup_cpu,
            s.crack_events as f64 / cpu,
            1e6 * main_cpu / s.crack_events.max(1) as f64,
        );
        // Relaxation on the cracked mesh (crack faces and vertices appended at the arrays'
        // ends) against a fresh one of the same input: locality lost to cracking.
        let relax_ns = |s: &mut Simulation| {
            s.params.cracks_per_iteration = 0;
            s.done = false;
            s.params.iterations = s.iteration + 10;
            let (r0, n0) = (s.timings.relax, s.timings.relax_tri_steps);
            while s.step().unwrap() {}
            1e9 * (s.timings.relax - r0) / (s.timings.relax_tri_steps - n0) as f64
        };
        let mut fresh = Simulation::new(&v, &f, s.params.clone(), 1, None, 1).unwrap();
        let (cracked_ns, fresh_ns) = (relax_ns(&mut s), relax_ns(&mut fresh));
        println!(
            "{:>8} tris: relaxation {cracked_ns:.1} ns per triangle-step on the cracked mesh, \
             {fresh_ns:.1} on the uncracked one ({:.2}x)",
            f.len(),
            cracked_ns / fresh_ns
        );
    }
}
