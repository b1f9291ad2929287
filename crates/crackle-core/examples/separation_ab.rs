//! Timing of the separation refresh's parts (not part of the crate; `refresh_ab` times the
//! whole refresh) on a mud run's cracked mesh and stress (jittered plane of the thesis
//! scene's size, η as `crackle bench`'s mud scenes), re-done here: the face pass (split, eqs.
//! 3.4–3.5, and the corner terms f, 1/|f|), the node sums of eq. 3.3 from those terms, the
//! same sums gathered from the elements as the refresh did before the face pass, and the exact
//! eigenvalue (eq. 3.6) of every node, which pending nodes skip. One thread; the best of 25
//! rounds in the main thread's CPU time (a shared machine's preemptions left out).
//! `cargo run --release --example separation_ab -- [n [reps [iterations]]]` (2n² triangles;
//! defaults 99, 200, 30).

use crackle_core::bench::thread_cpu_seconds;
use crackle_core::math::{eigenvalue_bound, max_eigenvalue, Sym2, Sym3};
use crackle_core::physics::relax::Csr;
use crackle_core::physics::stress::{corner_term, has_minus, split, CornerTerm, SeparationAcc};
use crackle_core::{testing, Simulation};
use std::hint::black_box;

fn main() {
    let a: Vec<usize> = std::env::args()
        .skip(1)
        .map(|x| x.parse().unwrap())
        .collect();
    let n = a.first().copied().unwrap_or(99);
    let reps = a.get(1).copied().unwrap_or(200);
    let iterations = a.get(2).copied().unwrap_or(30) as u32;
    let (v, f) = testing::grid_plane(n, 0.4, 1);
    let eta = ((22 * f.len()) as f64 / 19602.0).round().max(1.0) as u32;
    let p = testing::mud_params(iterations, eta);
    let mut s = Simulation::new(&v, &f, p, 1, None, 1).unwrap();
    while s.step().unwrap() {}
    let csr = Csr::build(s.mesh.face_vertices(), s.mesh.n_vertices());
    let (nv, nf) = (s.mesh.n_vertices(), s.mesh.n_faces());
    // Best of 25 rounds in the main thread's CPU time (the parts run here).
    let time = |name: &str, f: &mut dyn FnMut()| {
        let mut best = f64::INFINITY;
        for _ in 0..25 {
            let t0 = thread_cpu_seconds();
            for _ in 0..reps / 25 {
                f();
            }
            best = best.min((thread_cpu_seconds() - t0) / (reps / 25) as f64);
        }
        println!(
            "{name:<34} {:8.3} ms {:6.1} ns/node",
            best * 1e3,
            best * 1e9 / nv as f64
        );
    };
    let sigma = s.at.sigma.clone();
    let el = s.at.el.clone();
    let mut sp: Vec<(Sym2, Sym2)> = vec![([0.0; 3], [0.0; 3]); nf];
    time("face split (before)", &mut || {
        for (o, x) in sp.iter_mut().zip(&sigma) {
            *o = split(black_box(x));
        }
    });
    let mut ts: Vec<Sym3> = vec![[0.0; 6]; nv];
    time("node sums from elements (before)", &mut || {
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
    let before = ts.clone();
    // The refresh's face pass and node sums, without its caches' bookkeeping (f⁺ terms, and
    // f⁻ taken where a face has a compressive part).
    let mut terms: Vec<[CornerTerm; 3]> = vec![[[0.0; 4]; 3]; nf];
    // (scalar: the refresh takes tensile faces four at a time in AVX2 where it can)
    time("face pass: split + terms", &mut || {
        for ((t, s), e) in terms.iter_mut().zip(&sigma).zip(&el) {
            let (p, _) = split(black_box(s));
            for (j, t) in t.iter_mut().enumerate() {
                *t = corner_term(e, &p, j);
            }
        }
        black_box(&terms);
    });
    let mixed = sp.iter().filter(|x| has_minus(&x.1)).count();
    time("node sums from terms", &mut || {
        for (v, t) in ts.iter_mut().enumerate() {
            let mut acc = SeparationAcc::default();
            for &c in csr.of(v) {
                let (f, j) = ((c / 3) as usize, (c % 3) as usize);
                acc.add_plus(&terms[f][j]);
                if has_minus(&sp[f].1) {
                    acc.add_minus(&corner_term(&el[f], &sp[f].1, j));
                }
            }
            *t = acc.finish();
        }
        black_box(&ts);
    });
    let same = ts
        .iter()
        .zip(&before)
        .all(|(a, b)| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()));
    assert!(
        same,
        "the node sums from terms differ from the element gather"
    );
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
    println!(
        "{nv} nodes, {nf} faces ({mixed} with σ⁻ ≠ 0) after {iterations} iterations, {above} \
         with a bound above τ"
    );
}
