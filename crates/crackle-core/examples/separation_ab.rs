//! Timing of the separation refresh (not part of the crate): `refresh_all` on a stressed
//! grid plane of the thesis scene's size, and its parts re-done here — the face split
//! (eqs. 3.4–3.5), the per-corner accumulation (eq. 3.3) and the exact eigenvalue (eq. 3.6)
//! of every node, which pending nodes skip. One thread.
//! `cargo run --release --example separation_ab -- [n [reps]]` (2n² triangles; default 99).

use crackle_core::math::{eigenvalue_bound, max_eigenvalue, Sym2, Sym3};
use crackle_core::physics::relax::Csr;
use crackle_core::physics::stress::{split, SeparationAcc};
use crackle_core::{testing, Params, Simulation};
use std::hint::black_box;
use std::time::Instant;

fn main() {
    let a: Vec<usize> = std::env::args()
        .skip(1)
        .map(|x| x.parse().unwrap())
        .collect();
    let n = a.first().copied().unwrap_or(99);
    let reps = a.get(1).copied().unwrap_or(200);
    let (v, f) = testing::grid_plane(n, 0.4, 1);
    let p = Params {
        initial_shrinkage: 0.5,
        toughness: 0.05,
        ..Default::default()
    };
    let mut s = Simulation::new(&v, &f, p, 1, None, 1).unwrap();
    let csr = Csr::build(s.mesh.face_vertices(), s.mesh.n_vertices());
    let nv = s.mesh.n_vertices();
    let time = |name: &str, f: &mut dyn FnMut()| {
        let mut best = f64::INFINITY;
        for _ in 0..5 {
            let t0 = Instant::now();
            for _ in 0..reps / 5 {
                f();
            }
            best = best.min(t0.elapsed().as_secs_f64() / (reps / 5) as f64);
        }
        println!("{name:<28} {:8.3} ms", best * 1e3);
    };
    time("refresh_all", &mut || {
        s.at.sigma.iter_mut().for_each(|x| x[1] += 1e-9);
        s.refresh_all()
    });
    let sigma = s.at.sigma.clone();
    let el = s.at.el.clone();
    let mut sp: Vec<(Sym2, Sym2)> = vec![([0.0; 3], [0.0; 3]); sigma.len()];
    time("face split", &mut || {
        for (o, x) in sp.iter_mut().zip(&sigma) {
            *o = split(black_box(x));
        }
    });
    let mut ts: Vec<Sym3> = vec![[0.0; 6]; nv];
    time("corner accumulation", &mut || {
        for (v, t) in ts.iter_mut().enumerate() {
            let mut acc = SeparationAcc::default();
            for &c in csr.of(v) {
                let f = (c / 3) as usize;
                acc.add_split_corner(&el[f], &sp[f].0, &sp[f].1, (c % 3) as usize);
            }
            *t = acc.finish();
        }
        black_box(&ts);
    });
    let tau = s.params.toughness;
    let above = ts.iter().filter(|t| eigenvalue_bound(t) > tau).count();
    time("exact eigenvalue (above τ)", &mut || {
        let mut x = 0.0;
        for t in &ts {
            if eigenvalue_bound(t) > tau {
                x += max_eigenvalue(black_box(t));
            }
        }
        black_box(x);
    });
    println!("{nv} nodes, {above} with a bound above τ");
}
