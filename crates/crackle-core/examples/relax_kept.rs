//! A/B timing of the kept packed layout in whole simulations (not part of the crate): two mud
//! runs on one grid plane, one keeping the relaxer's packed layout between iterations (the
//! default), one without (`Simulation::keep_packed_layout(false)`: the scalar gather below 5
//! steps a call, a fresh packing from 5 on), stepped alternately in one process on one thread,
//! their stress compared bit for bit after every iteration. Prints each side's relaxation
//! seconds (wall clock, summed over the iterations: the two sides interleave, so load hits both
//! alike) and CPU seconds of whole iterations.
//! `cargo run --release --example relax_kept -- [n ...]` (n: grid side; 2n² triangles);
//! `STEPS=7` relaxes 7 steps an iteration instead of mud's 3; `ITER` iterations (200);
//! `THREADS` (1).

use crackle_core::bench::cpu_seconds;
use crackle_core::{testing, Simulation};

fn env(name: &str, default: u32) -> u32 {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn main() {
    let sides: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let sides = if sides.is_empty() {
        vec![100, 224]
    } else {
        sides
    };
    let (steps, iterations) = (env("STEPS", 3), env("ITER", 200));
    let threads = env("THREADS", 1) as usize;
    for n in sides {
        let (v, f) = testing::grid_plane(n, 0.4, 1);
        // η as the bench's mud scenes scale it (18 at 19,602 triangles)
        let eta = (18.0 * f.len() as f64 / 19602.0).round().max(1.0) as u32;
        let mut p = testing::mud_params(iterations, eta);
        p.relax_steps = steps;
        let mut kept = Simulation::new(&v, &f, p.clone(), 1, None, threads).unwrap();
        let mut base = Simulation::new(&v, &f, p, 1, None, threads).unwrap();
        base.keep_packed_layout(false);
        let (mut cpu_kept, mut cpu_base) = (0.0, 0.0);
        loop {
            let c0 = cpu_seconds();
            let more = kept.step().unwrap();
            let c1 = cpu_seconds();
            assert_eq!(more, base.step().unwrap());
            let c2 = cpu_seconds();
            cpu_kept += c1 - c0;
            cpu_base += c2 - c1;
            let bits = |s: &Simulation| {
                let st = s.at.sigma.iter().chain(&s.at.disp);
                st.flatten().map(|x| x.to_bits()).collect::<Vec<_>>()
            };
            assert!(
                bits(&kept) == bits(&base),
                "the stress differs at iteration {}",
                kept.iteration
            );
            if !more {
                break;
            }
        }
        let (tk, tb) = (&kept.timings, &base.timings);
        let rate = |t: &crackle_core::sim::Timings| t.relax_tri_steps as f64 / t.relax / 1e6;
        println!(
            "{:>7} -> {:>7} faces, {} iterations of {steps} steps, {} events: relax kept {:.3} s ({:.1} M tri-steps/s), base {:.3} s ({:.1}): {:.2}x; iteration CPU kept {:.3} s, base {:.3} s: {:.2}x; bitwise same",
            f.len(),
            kept.mesh.n_faces(),
            kept.iteration,
            kept.crack_events,
            tk.relax,
            rate(tk),
            tb.relax,
            rate(tb),
            tb.relax / tk.relax,
            cpu_kept,
            cpu_base,
            cpu_base / cpu_kept
        );
    }
}
