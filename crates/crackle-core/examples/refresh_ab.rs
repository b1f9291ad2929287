//! `Simulation::refresh_all` alone, for A/B runs between builds (not part of the crate): a mud
//! run's cracked state (jittered plane, η as `crackle bench`'s mud scenes), then the refresh
//! with every face's σ moved (as after a relaxation) and with none moved (the change test and
//! the queue's rebuild only). Best of 25 rounds in process CPU time (the refresh runs on the
//! pool's threads; a shared machine's preemptions left out). It uses only API older trees
//! have, so the same file builds in a checkout of the base: copy it there.
//! `cargo run --release --example refresh_ab -- [mesh.obj] [n [reps [iterations [threads]]]]`
//! (2n² triangles; defaults 99, 200, 30, 1; with an OBJ, n and iterations are unused).
use crackle_core::{testing, Simulation};

#[repr(C)]
struct Timespec {
    sec: i64,
    nsec: i64,
}
extern "C" {
    fn clock_gettime(clock: i32, tp: *mut Timespec) -> i32;
}

/// CPU seconds of the process (Linux's CLOCK_PROCESS_CPUTIME_ID), here rather than in
/// `crackle_core::bench` so that the file builds against older trees.
fn process_cpu_seconds() -> f64 {
    let mut t = Timespec { sec: 0, nsec: 0 };
    // SAFETY: clock_gettime writes one timespec into the valid pointer it is given.
    unsafe { clock_gettime(2, &mut t) };
    t.sec as f64 + 1e-9 * t.nsec as f64
}

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    // An OBJ first: the bench's glaze-bunny-56k parameters on it (most faces with both a
    // tensile and a compressive part), 40 iterations.
    let obj = (args.first().is_some_and(|x| x.ends_with(".obj"))).then(|| args.remove(0));
    let a: Vec<usize> = args.iter().map(|x| x.parse().unwrap()).collect();
    let n = a.first().copied().unwrap_or(99);
    let reps = a.get(1).copied().unwrap_or(200).max(25);
    let iterations = a.get(2).copied().unwrap_or(30) as u32;
    let threads = a.get(3).copied().unwrap_or(1);
    let (v, f, p) = if let Some(path) = &obj {
        let (v, f) = testing::read_obj(std::path::Path::new(path)).unwrap();
        let mut p = crackle_core::Params::default();
        p.toughness = 0.1;
        p.initial_shrinkage = 0.3;
        p.shrinkage_rate = 0.004;
        p.residual_boost = 0.25;
        p.propagation = 0.6;
        p.iterations = 40;
        p.cracks_per_iteration = 30;
        p.relax_steps = 3;
        p.relax_rate = 0.05;
        p.stress_noise = 0.03;
        (v, f, p)
    } else {
        let (v, f) = testing::grid_plane(n, 0.4, 1);
        let eta = ((22 * f.len()) as f64 / 19602.0).round().max(1.0) as u32;
        (v, f, testing::mud_params(iterations, eta))
    };
    let mut s = Simulation::new(&v, &f, p, 1, None, threads).unwrap();
    while s.step().unwrap() {}
    let mut sign = 1.0;
    let mut best = |moved: bool| {
        let mut best = f64::INFINITY;
        for _ in 0..25 {
            let t0 = process_cpu_seconds();
            for _ in 0..reps / 25 {
                if moved {
                    sign = -sign;
                    s.at.sigma.iter_mut().for_each(|x| x[1] += sign * 1e-9);
                }
                s.refresh_all();
            }
            best = best.min((process_cpu_seconds() - t0) / (reps / 25) as f64);
        }
        best * 1e3
    };
    let (moved, none) = (best(true), best(false));
    println!(
        "refresh_all: every face moved {moved:.3} ms, none moved {none:.3} ms ({} faces, {} \
         nodes, {threads} threads)",
        s.mesh.n_faces(),
        s.mesh.n_vertices()
    );
}
