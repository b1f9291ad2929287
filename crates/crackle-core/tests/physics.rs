//! Forces, separation tensor and relaxation against hand-computed values (thesis §3–4).

use crackle_core::math::{max_eigenpair, Sym2};
use crackle_core::physics::element::{self, Element};
use crackle_core::physics::relax::{Csr, Relaxer, PACKED_FROM};
use crackle_core::physics::stress::{corner_force, SeparationAcc};
use crackle_core::{testing, Mesh, Params, Simulation};

fn elements(mesh: &Mesh) -> Vec<Element> {
    (0..mesh.n_faces() as u32)
        .map(|f| {
            let p = mesh.face_pos(f);
            let (u, v) = element::initial_basis(&p);
            element::build(&p, u, v, f64::INFINITY)
        })
        .collect()
}

/// World tensor S (2×2 in the xy-plane) expressed in an element's basis: Eᵀ S E.
fn local(e: &Element, s: [[f64; 2]; 2]) -> Sym2 {
    let proj = |a: &[f64; 3], b: &[f64; 3]| {
        let sa = [
            s[0][0] * a[0] + s[0][1] * a[1],
            s[1][0] * a[0] + s[1][1] * a[1],
        ];
        sa[0] * b[0] + sa[1] * b[1]
    };
    [proj(&e.u, &e.u), proj(&e.u, &e.v), proj(&e.v, &e.v)]
}

fn separation_at(mesh: &Mesh, el: &[Element], sigma: &[Sym2], v: u32) -> [f64; 6] {
    let mut acc = SeparationAcc::default();
    for h in mesh.outgoing(v) {
        let f = (h / 3) as usize;
        acc.add_element_corner(&el[f], &sigma[f], (h % 3) as usize);
    }
    acc.finish()
}

#[test]
fn forces_of_one_triangle_by_hand() {
    // Right triangle (0,0),(1,0),(0,1): A = 1/2, b = (−1,−1), (1,0), (0,1).
    // σ = [[2, .5], [.5, 1]]: f_j = −A σ b_j.
    let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let (u, v) = element::initial_basis(&p);
    let e = element::build(&p, u, v, f64::INFINITY);
    let s = [2.0, 0.5, 1.0];
    let want = [[1.25, 0.75, 0.0], [-1.0, -0.25, 0.0], [-0.25, -0.5, 0.0]];
    for j in 0..3 {
        let f = corner_force(&e, &s, j);
        for i in 0..3 {
            assert!((f[i] - want[j][i]).abs() < 1e-12, "corner {j}: {f:?}");
        }
    }
}

#[test]
fn reduced_force_equals_eq_3_1_on_a_tilted_triangle() {
    // Eq. 3.1 literally: f_i = −A Σ_j p_j Σ_k Σ_l β_jl β_ik σ_kl, with p_j in 3D.
    let p = [[0.3, -0.2, 1.0], [1.4, 0.5, 0.7], [0.1, 0.9, 1.8]];
    let (u, v) = element::initial_basis(&p);
    let e = element::build(&p, u, v, f64::INFINITY);
    let beta = element::beta(&p, &u, &v);
    let s = [0.7, -0.3, 0.2];
    let sig = [[s[0], s[1]], [s[1], s[2]]];
    for i in 0..3 {
        let mut f = [0.0; 3];
        for j in 0..3 {
            let mut w = 0.0;
            for k in 0..2 {
                for l in 0..2 {
                    w += beta[(j, l)] * beta[(i, k)] * sig[k][l];
                }
            }
            for r in 0..3 {
                f[r] -= e.area * p[j][r] * w;
            }
        }
        let g = corner_force(&e, &s, i);
        for r in 0..3 {
            assert!((f[r] - g[r]).abs() < 1e-12, "corner {i}: {f:?} vs {g:?}");
        }
    }
}

#[test]
fn forces_sum_to_zero_per_triangle_and_vanish_inside_under_uniform_stress() {
    let (v, f) = testing::grid_plane(12, 0.5, 7);
    let (mesh, _) = Mesh::from_triangles(&v, &f).unwrap();
    let el = elements(&mesh);
    let s_world = [[0.8, 0.3], [0.3, -0.4]];
    let sigma: Vec<Sym2> = el.iter().map(|e| local(e, s_world)).collect();
    let mut net = vec![[0.0; 3]; mesh.n_vertices()];
    for fi in 0..mesh.n_faces() {
        let mut sum = [0.0; 3];
        for j in 0..3 {
            let x = corner_force(&el[fi], &sigma[fi], j);
            let vtx = mesh.face(fi as u32)[j] as usize;
            for r in 0..3 {
                sum[r] += x[r];
                net[vtx][r] += x[r];
            }
        }
        assert!(sum.iter().all(|x| x.abs() < 1e-12), "face {fi}: {sum:?}");
    }
    let mut interior = 0;
    for vtx in 0..mesh.n_vertices() as u32 {
        if !mesh.is_boundary_vertex(vtx) {
            interior += 1;
            assert!(
                net[vtx as usize].iter().all(|x| x.abs() < 1e-12),
                "vertex {vtx}: {:?}",
                net[vtx as usize]
            );
        }
    }
    assert!(interior > 50);
    // …while boundary nodes feel a net force (pulled inward under tension).
    assert!(
        (0..mesh.n_vertices()).any(|i| mesh.is_boundary_vertex(i as u32) && net[i][0].abs() > 1e-3)
    );
}

#[test]
fn separation_tensor_on_a_regular_hexagonal_fan_by_hand() {
    let (v, f) = testing::regular_fan(6);
    let (mesh, _) = Mesh::from_triangles(&v, &f).unwrap();
    let el = elements(&mesh);
    // Isotropic tension c: each corner force at the centre has length c/2 and points to the
    // opposite edge's midpoint; Σ m(f) = (c/2)·3 I₂, F = 0, so ς = 0.75 c I₂.
    let c = 0.4;
    let sigma: Vec<Sym2> = el.iter().map(|_| [c, 0.0, c]).collect();
    let s = separation_at(&mesh, &el, &sigma, 0);
    let want = [0.75 * c, 0.0, 0.0, 0.75 * c, 0.0, 0.0];
    for i in 0..6 {
        assert!((s[i] - want[i]).abs() < 1e-12, "{s:?}");
    }
    // σ = diag(1, −1): Σ m(f⁺) = √3 x̂x̂ᵀ, Σ m(f⁻) = 2 ŷŷᵀ, F± = 0 → ς = ½(√3 x̂x̂ᵀ − 2 ŷŷᵀ).
    let sigma: Vec<Sym2> = el
        .iter()
        .map(|e| local(e, [[1.0, 0.0], [0.0, -1.0]]))
        .collect();
    let s = separation_at(&mesh, &el, &sigma, 0);
    let want = [0.5 * 3f64.sqrt(), 0.0, 0.0, -1.0, 0.0, 0.0];
    for i in 0..6 {
        assert!((s[i] - want[i]).abs() < 1e-12, "{s:?}");
    }
    let (l, n) = max_eigenpair(&s);
    assert!((l - 0.5 * 3f64.sqrt()).abs() < 1e-12 && n[0].abs() > 1.0 - 1e-12);
}

#[test]
fn a_lone_triangle_has_no_separation() {
    // Each node's one corner force is its whole net force: −m(F) + m(f) = 0 (eq. 3.3).
    let v = [[0.0, 0.0, 0.0], [1.0, 0.2, 0.0], [0.3, 0.9, 0.1]];
    let (mesh, _) = Mesh::from_triangles(&v, &[[0, 1, 2]]).unwrap();
    let el = elements(&mesh);
    let sigma = vec![[0.9, 0.4, -0.3]];
    for n in 0..3 {
        let s = separation_at(&mesh, &el, &sigma, n);
        assert!(s.iter().all(|x| x.abs() < 1e-12), "{s:?}");
    }
}

#[test]
fn isotropic_tension_is_isotropic_only_on_regular_fans() {
    let ratio = |v: &[[f64; 3]], f: &[[i64; 3]]| {
        let (mesh, _) = Mesh::from_triangles(v, f).unwrap();
        let el = elements(&mesh);
        let sigma: Vec<Sym2> = el.iter().map(|_| [1.0, 0.0, 1.0]).collect();
        let s = separation_at(&mesh, &el, &sigma, 0);
        let m = nalgebra::Matrix2::new(s[0], s[1], s[1], s[3]);
        let e = m.symmetric_eigenvalues();
        assert!(
            s[2].abs() < 1e-12 && s[4].abs() < 1e-12 && s[5].abs() < 1e-12,
            "in-plane"
        );
        e.min() / e.max()
    };
    for k in [5, 6, 7, 8] {
        let (v, f) = testing::regular_fan(k);
        assert!((ratio(&v, &f) - 1.0).abs() < 1e-12, "regular {k}-fan");
    }
    let (mut v, f) = testing::regular_fan(6);
    v[1] = [1.3, 0.1, 0.0];
    v[2] = [0.4, 0.6, 0.0];
    v[4] = [-1.4, -0.1, 0.0];
    v[5] = [-0.4, -0.6, 0.0];
    let r = ratio(&v, &f);
    assert!(r < 0.9, "irregular fan should be anisotropic: {r}");
}

fn relax_plane(fixed_boundary: bool) -> (Mesh, Vec<Element>, Vec<Sym2>) {
    let (v, f) = testing::grid_plane(20, 0.3, 3);
    let (mesh, _) = Mesh::from_triangles(&v, &f).unwrap();
    let el = elements(&mesh);
    let mut sigma: Vec<Sym2> = el.iter().map(|_| [0.5, 0.0, 0.5]).collect();
    let fixed: Vec<bool> = (0..mesh.n_vertices())
        .map(|i| fixed_boundary && mesh.is_boundary_vertex(i as u32))
        .collect();
    let csr = Csr::build(mesh.face_vertices(), mesh.n_vertices());
    let mut r = Relaxer::default();
    for _ in 0..400 {
        r.step(
            &csr,
            &el,
            mesh.face_vertices(),
            &fixed,
            0.002,
            1.0,
            &mut sigma,
            None,
        );
    }
    (mesh, el, sigma)
}

/// World σ_xx and σ_yy of faces touching the left edge x = −1.
fn left_edge_stress(mesh: &Mesh, el: &[Element], sigma: &[Sym2]) -> (f64, f64) {
    let (mut sxx, mut syy, mut n) = (0.0, 0.0, 0.0);
    for f in 0..mesh.n_faces() {
        if mesh.face_pos(f as u32).iter().any(|p| p[0] < -1.0 + 1e-9) {
            let (e, s) = (&el[f], sigma[f]);
            let w = |a: usize, b: usize| {
                s[0] * e.u[a] * e.u[b]
                    + s[1] * (e.u[a] * e.v[b] + e.v[a] * e.u[b])
                    + s[2] * e.v[a] * e.v[b]
            };
            sxx += w(0, 0);
            syy += w(1, 1);
            n += 1.0;
        }
    }
    (sxx / n, syy / n)
}

#[test]
fn free_boundary_relieves_normal_stress_fixed_does_not() {
    let (mesh, el, sigma) = relax_plane(false);
    let (sxx, syy) = left_edge_stress(&mesh, &el, &sigma);
    assert!(
        sxx < 0.5 * 0.7,
        "normal stress at a free edge should drop: {sxx}"
    );
    assert!(
        syy > sxx + 0.05,
        "tangential stress stays higher: {syy} vs {sxx}"
    );
    let (mesh, el, sigma) = relax_plane(true);
    let (sxx, syy) = left_edge_stress(&mesh, &el, &sigma);
    assert!(
        (sxx - 0.5).abs() < 1e-9 && (syy - 0.5).abs() < 1e-9,
        "fixed edge keeps its stress: {sxx} {syy}"
    );
}

#[test]
fn explicit_steps_diverge_above_the_stability_bound_only() {
    let (v, f) = testing::grid_plane(16, 0.3, 5);
    let mut p = Params::default();
    p.initial_shrinkage = 0.0;
    let sim = Simulation::new(&v, &f, p, 1, None, 1).unwrap();
    let bound = sim.stability_dt;
    assert!(bound.is_finite() && bound > 0.0);
    let mesh = &sim.mesh;
    let el = &sim.at.el;
    let csr = Csr::build(mesh.face_vertices(), mesh.n_vertices());
    let fixed = vec![false; mesh.n_vertices()];
    let growth = |dt: f64| {
        let mut sigma: Vec<Sym2> = (0..el.len())
            .map(|i| {
                let x = (i as f64 * 0.7548776662).fract() - 0.5;
                let y = (i as f64 * 0.5698402910).fract() - 0.5;
                [x, 0.3 * y, y]
            })
            .collect();
        let norm = |s: &[Sym2]| {
            s.iter()
                .map(|s| s[0] * s[0] + 2.0 * s[1] * s[1] + s[2] * s[2])
                .sum::<f64>()
                .sqrt()
        };
        let n0 = norm(&sigma);
        let mut r = Relaxer::default();
        for _ in 0..400 {
            r.step(
                &csr,
                el,
                mesh.face_vertices(),
                &fixed,
                dt,
                1.0,
                &mut sigma,
                None,
            );
        }
        norm(&sigma) / n0
    };
    assert!(growth(1.1 * bound) > 10.0, "should diverge above the bound");
    assert!(
        growth(0.95 * bound) <= 1.0,
        "should not grow below the bound"
    );
    // A warning names the limit when Δt exceeds it.
    let mut p = Params::default();
    p.relax_rate = 2.0 * bound;
    let sim = Simulation::new(&v, &f, p, 1, None, 1).unwrap();
    assert!(sim.warnings.iter().any(|w| w.contains("stability limit")));
}

/// Outline nodes' accumulated displacement after relaxing a shrunk plane without cracks.
fn relaxed_outline(slide: u32) -> Vec<([f64; 3], [[f64; 3]; 2])> {
    let (v, f) = testing::grid_plane(16, 0.3, 5);
    let mut p = Params::default();
    p.toughness = 1e6; // no cracks
    p.initial_shrinkage = 0.5;
    p.iterations = 3;
    p.relax_steps = 10;
    p.relax_rate = 0.05;
    p.slide_outline = slide;
    let mut sim = Simulation::new(&v, &f, p, 1, None, 1).unwrap();
    sim.run(|_, _| {}).unwrap();
    (0..sim.mesh.n_vertices() as u32)
        .filter(|&v| sim.mesh.is_boundary_vertex(v))
        .map(|v| {
            (
                sim.at.disp[v as usize],
                crackle_core::mesh::outline_constraint(&sim.mesh, v),
            )
        })
        .collect()
}

#[test]
fn a_sliding_outline_moves_along_itself_only_and_holds_its_corners() {
    let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let slid = relaxed_outline(1);
    let scale = slid
        .iter()
        .map(|(d, _)| dot(d, d).sqrt())
        .fold(0.0, f64::max);
    assert!(scale > 0.0, "the outline slides");
    let (mut sides, mut corners) = (0, 0);
    for (d, [m1, m2]) in &slid {
        assert!(dot(d, m1).abs() <= 1e-12 * scale && dot(d, m2).abs() <= 1e-12 * scale);
        if dot(m2, m2) > 0.5 {
            corners += 1;
            assert!(dot(d, d).sqrt() <= 1e-12 * scale, "a corner is held");
        } else {
            sides += 1;
        }
    }
    assert_eq!(corners, 4);
    assert!(sides > 40);
    // A free outline moves across itself (the shrinking plane pulls it in).
    let free = relaxed_outline(0);
    let across = free
        .iter()
        .map(|(d, [m1, _])| dot(d, m1).abs())
        .fold(0.0, f64::max);
    assert!(across > 0.1 * scale, "{across} vs {scale}");
}

/// The packed relaxation (`Relaxer::run`: AVX2 or portable face pass, fused node pass, any
/// thread count) gives the scalar gather formulation's stress and widening displacement bit
/// for bit, with fixed and sliding nodes, a padded last block, and runs split into calls.
#[test]
fn packed_relaxation_matches_the_scalar_gather_bit_for_bit() {
    use crackle_core::physics::relax::{apply_strain, gather_constrained};
    // 2·23² = 1058 faces: not a multiple of the block width, several tiles and parts.
    let (v, f) = testing::grid_plane(23, 0.35, 7);
    let mut p = Params::default();
    p.initial_shrinkage = 0.5;
    p.shrinkage_noise = 0.1;
    p.stress_noise = 0.05;
    p.iterations = 0;
    let s = Simulation::new(&v, &f, p, 3, None, 1).unwrap();
    let mesh = &s.mesh;
    let csr = Csr::build(mesh.face_vertices(), mesh.n_vertices());
    let fv = mesh.face_vertices();
    let nv = mesh.n_vertices();
    let fixed: Vec<bool> = (0..nv).map(|i| i % 37 == 5).collect();
    let slide: Vec<[[f64; 3]; 2]> = (0..nv as u32)
        .map(|v| crackle_core::mesh::outline_constraint(mesh, v))
        .collect();
    assert!(slide.iter().any(|m| m[0] != [0.0; 3]), "some nodes slide");
    let (dt, gamma, steps) = (0.05, 0.7, 70u32);
    let (mut s_ref, mut d_ref) = (s.at.sigma.clone(), vec![[0.01, -0.02, 0.0]; nv]);
    let mut dp = vec![[0.0; 3]; nv];
    for _ in 0..steps {
        gather_constrained(
            &csr,
            &s.at.el,
            &s_ref,
            &fixed,
            &slide,
            dt,
            gamma,
            &mut dp,
            Some(&mut d_ref),
        );
        apply_strain(&s.at.el, fv, &dp, &mut s_ref);
    }
    let bits = |a: &[[f64; 3]]| a.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
    // (threads, AVX2, steps per call, Relaxer::packed_from): packed passes, and the scalar path
    // that runs of fewer than `packed_from` steps take
    for (threads, simd, per, from) in [
        (1, true, steps, 0),
        (2, true, 7, 0),
        (2, false, 64, 0),
        (3, true, 1, 0),
        (2, true, 3, PACKED_FROM),
    ] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut r = Relaxer::default();
        r.simd = simd;
        r.packed_from = from;
        r.set_slide(slide.clone());
        let (mut sg, mut d) = (s.at.sigma.clone(), vec![[0.01, -0.02, 0.0]; nv]);
        let mut done = 0;
        while done < steps {
            let n = per.min(steps - done);
            pool.install(|| {
                r.run(
                    n,
                    &csr,
                    &s.at.el,
                    fv,
                    &fixed,
                    dt,
                    gamma,
                    &mut sg,
                    Some(&mut d),
                    1e9,
                )
            })
            .unwrap();
            done += n;
        }
        assert!(
            bits(&sg) == bits(&s_ref),
            "σ differs: {threads} threads, simd {simd}, {per} per call"
        );
        assert!(
            bits(&d) == bits(&d_ref),
            "D differs: {threads} threads, simd {simd}, {per} per call"
        );
    }
    // and the stress did move
    assert!(s_ref
        .iter()
        .zip(&s.at.sigma)
        .any(|(a, b)| (a[0] - b[0]).abs() > 1e-3));
}
