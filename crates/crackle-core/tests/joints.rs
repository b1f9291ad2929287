//! Cross-cutting joint sets (thesis Chapter 7): merging, running a later set on the whole
//! mesh, re-opening, and the displacement bookkeeping that widening needs.

use crackle_core::math::{cross, normalize};
use crackle_core::mesh::vertex_normal;
use crackle_core::mesh::{CrackTag, Mesh};
use crackle_core::sim::{crack_node, CrackSettings, Event};
use crackle_core::{testing, Params, SimResult, Simulation};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use std::collections::HashMap;

// ------------------------------------------------------------------------------ helpers

/// σ += s d dᵀ on every face (eq. 4.9 through `add_world_stress`): a set pulled along d
/// cracks across d.
fn pull(sim: &mut Simulation, d: [f64; 3], s: f64) {
    let d = normalize(&d);
    let t = [
        s * d[0] * d[0],
        s * d[0] * d[1],
        s * d[0] * d[2],
        s * d[1] * d[1],
        s * d[1] * d[2],
        s * d[2] * d[2],
    ];
    let n = sim.mesh.n_faces();
    sim.add_world_stress(&vec![t; n]).unwrap();
}

fn rock_params(iterations: u32) -> Params {
    let mut p = Params::default();
    p.toughness = 0.15;
    p.iterations = iterations;
    p.cracks_per_iteration = 6;
    p.relax_steps = 3;
    p.relax_rate = 0.05;
    p.initial_shrinkage = 0.0;
    p.propagation = 0.85;
    p.stress_noise = 0.03;
    p
}

/// Runs the current set to its end, validating after every iteration.
fn run_validated(sim: &mut Simulation) {
    while sim.step().unwrap() {
        sim.mesh.validate().unwrap();
    }
    sim.mesh.validate().unwrap();
}

/// Euler characteristic V − E + F (edges: interior pairs plus boundary half-edges).
fn euler(m: &Mesh) -> i64 {
    let nh = m.n_halfedges() as u32;
    let e = (0..nh)
        .filter(|&h| m.is_boundary(h) || h < m.twin(h))
        .count();
    m.n_vertices() as i64 - e as i64 + m.n_faces() as i64
}

/// Crack segments of set `s` (by edge mask) as point pairs, sim units.
fn segments(m: &Mesh, s: u32) -> Vec<([f64; 3], [f64; 3])> {
    (0..m.n_halfedges() as u32)
        .filter(|&h| m.is_crack(h) && h < m.mate(h))
        .filter(|&h| m.joint(h).with(m.tag(h)).mask & (1 << s) != 0)
        .map(|h| (m.pos[m.vert(h) as usize], m.pos[m.head(h) as usize]))
        .collect()
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Every piece lies on one original segment and the pieces of each segment add up to its
/// length: the re-opened polylines are the original ones as geometry.
fn assert_same_polylines(orig: &[([f64; 3], [f64; 3])], pieces: &[([f64; 3], [f64; 3])]) {
    let mut covered = vec![0.0; orig.len()];
    for (a, b) in pieces {
        let on = |p: &[f64; 3], (q0, q1): &([f64; 3], [f64; 3])| {
            let l = dist(q0, q1);
            (dist(q0, p) + dist(p, q1) - l).abs() < 1e-9 * l.max(1.0)
        };
        let k = orig
            .iter()
            .position(|s| on(a, s) && on(b, s))
            .unwrap_or_else(|| panic!("piece {a:?}–{b:?} lies on no original crack segment"));
        covered[k] += dist(a, b);
    }
    for (k, (q0, q1)) in orig.iter().enumerate() {
        let l = dist(q0, q1);
        assert!(
            (covered[k] - l).abs() < 1e-9 * l.max(1.0),
            "segment {k} covered {} of {l}",
            covered[k]
        );
    }
}

/// Junctions between sets on the network (outline nodes excluded): (crossings, all).
/// A junction is a node where edges of two or more sets (each edge counted under its lowest
/// set) meet; a crossing is a degree-4 junction where two sets each pass through with two
/// edges.
fn junctions(r: &SimResult) -> (usize, usize) {
    let on_outline: std::collections::HashSet<u32> = r.outline.iter().flatten().copied().collect();
    let mut per: HashMap<u32, Vec<u32>> = HashMap::new();
    for e in &r.edges {
        per.entry(e[0]).or_default().push(e[2]);
        per.entry(e[1]).or_default().push(e[2]);
    }
    let (mut x, mut all) = (0, 0);
    for (n, sets) in per {
        if on_outline.contains(&n) {
            continue;
        }
        let mut by: HashMap<u32, usize> = HashMap::new();
        for s in &sets {
            *by.entry(*s).or_default() += 1;
        }
        if by.len() < 2 {
            continue;
        }
        all += 1;
        if sets.len() == 4 && by.values().all(|&c| c == 2) {
            x += 1;
        }
    }
    (x, all)
}

/// A random crack event of set `set` at a random node in a random tangent direction.
fn random_event(sim: &mut Simulation, rng: &mut rand_pcg::Pcg64, set: u32, i: u32) -> bool {
    let s = CrackSettings {
        tau: 0.0,
        ..CrackSettings::from(&Params::default())
    };
    let n = rng.gen_range(0..sim.mesh.n_vertices()) as u32;
    let normal = vertex_normal(&sim.mesh, n);
    let a = normalize(&cross(&normal, &[0.577, 0.577, 0.577]));
    let b = cross(&normal, &a);
    let th: f64 = rng.gen_range(0.0..std::f64::consts::PI);
    let d = [0, 1, 2].map(|k| a[k] * th.cos() + b[k] * th.sin());
    let tag = CrackTag { set, iteration: i };
    let ev = crack_node(&mut sim.mesh, &mut sim.at, n, 1.0, d, &s, tag);
    sim.at.dirty.clear();
    sim.at.touched.clear();
    matches!(ev, Event::Cracked { .. })
}

fn soups() -> Vec<(&'static str, testing::Soup)> {
    vec![
        ("plane", testing::grid_plane(16, 0.4, 3)),
        ("sphere", testing::icosphere(2)),
        ("torus", testing::torus(30, 14, 1.0, 0.4)),
    ]
}

/// Checks after re-opening: valid mesh, each set's polylines as recorded, tags = lowest set
/// of the mask, the saved corner displacements consistent per copy.
fn check_reopened(sim: &Simulation, recorded: &[Vec<([f64; 3], [f64; 3])>], spread: f64) {
    sim.mesh.validate().unwrap();
    assert!(
        sim.mesh.joint_edges().is_empty(),
        "an annotated edge stayed closed"
    );
    for (s, seg) in recorded.iter().enumerate() {
        assert_same_polylines(seg, &segments(&sim.mesh, s as u32));
    }
    for h in 0..sim.mesh.n_halfedges() as u32 {
        if sim.mesh.is_crack(h) {
            let j = sim.mesh.joint(h).with(sim.mesh.tag(h));
            assert_eq!(
                sim.mesh.tag(h).set,
                j.lowest_set(),
                "tag is not the lowest set"
            );
        }
    }
    assert!(
        spread < 1e-9,
        "corners of one copy saved different displacements: {spread}"
    );
    assert_eq!(sim.at.disp.len(), sim.mesh.n_vertices());
    assert_eq!(sim.at.sigma.len(), sim.mesh.n_faces());
}

// --------------------------------------------------------------------------------- tests

#[test]
fn merging_restores_a_valid_mesh_with_the_inputs_genus_and_outline() {
    for (name, (v, f)) in soups() {
        let mut sim = Simulation::new(&v, &f, Params::default(), 1, None, 1).unwrap();
        let (chi, loops, area) = (
            euler(&sim.mesh),
            sim.mesh.outline_loops().len(),
            sim.mesh.total_area(),
        );
        let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
        let mut cracked = 0;
        for i in 0..300 {
            cracked += random_event(&mut sim, &mut rng, 0, i) as u32;
        }
        assert!(cracked > 100, "{name}: {cracked}");
        assert_ne!(
            euler(&sim.mesh),
            chi,
            "{name}: cracks should change the topology"
        );
        let copies = sim.mesh.n_vertices();
        let rep = sim.merge_sets();
        sim.mesh
            .validate()
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(euler(&sim.mesh), chi, "{name}: genus changed");
        assert_eq!(
            sim.mesh.outline_loops().len(),
            loops,
            "{name}: outline changed"
        );
        assert!(((sim.mesh.total_area() - area) / area).abs() < 1e-12);
        assert_eq!(sim.mesh.n_vertices(), sim.mesh.n_origins as usize, "{name}");
        assert_eq!(rep.vertices_joined, copies - sim.mesh.n_vertices());
        assert!((0..sim.mesh.n_halfedges() as u32).all(|h| !sim.mesh.is_crack(h)));
        assert_eq!(sim.mesh.joint_edges().len(), rep.edges, "{name}");
        assert_eq!(sim.at.rho.len(), sim.mesh.n_vertices());
        // The merged mesh runs like any other.
        sim.begin_set(rock_params(5)).unwrap();
        pull(&mut sim, [1.0, 0.3, 0.1], 0.6);
        run_validated(&mut sim);
    }
}

#[test]
fn crossing_sets_reopen_to_the_first_sets_polylines_with_displacement_everywhere() {
    let (v, f) = testing::grid_plane(40, 0.4, 7);
    let mut sim = Simulation::new(&v, &f, rock_params(80), 5, None, 1).unwrap();
    pull(&mut sim, [1.0, 0.0, 0.0], 0.6);
    run_validated(&mut sim);
    let seg0 = segments(&sim.mesh, 0);
    assert!(seg0.len() > 200, "set 0 made {} crack edges", seg0.len());
    sim.merge_sets();
    sim.begin_set(rock_params(80)).unwrap();
    assert_eq!(sim.set, 1);
    pull(&mut sim, [0.0, 1.0, 0.0], 0.6);
    run_validated(&mut sim);
    let seg1 = segments(&sim.mesh, 1);
    let rep = sim.reopen_sets();
    check_reopened(&sim, &[seg0, seg1], rep.corner_spread);
    // Widening data (§6.2, Fig. 7.6): no vertex on a crack of either set without displacement
    // (the outline is free here, so no node is held).
    for h in 0..sim.mesh.n_halfedges() as u32 {
        if sim.mesh.is_crack(h) {
            let v = sim.mesh.vert(h) as usize;
            let d = sim.at.disp[v];
            assert!(
                d.iter().any(|x| *x != 0.0),
                "crack vertex {v} (set {}) has no displacement",
                sim.mesh.tag(h).set
            );
        }
    }
    let r = sim.result();
    let (x, all) = junctions(&r);
    assert!(
        all > 20 && x * 10 > all * 7,
        "crossings {x} of {all} junctions"
    );
    assert_eq!(r.edge_sets.len(), r.edges.len());
    assert_eq!(r.side_sets.len(), r.crack_sides.len());
    assert!(r
        .edges
        .iter()
        .zip(&r.edge_sets)
        .all(|(e, m)| m & (1 << e[2]) != 0 && m.trailing_zeros() == e[2]));
}

#[test]
fn multi_set_runs_are_deterministic() {
    let (v, f) = testing::grid_plane(24, 0.4, 2);
    let run = || {
        let mut sim = Simulation::new(&v, &f, rock_params(30), 11, None, 2).unwrap();
        pull(&mut sim, [1.0, 0.0, 0.0], 0.6);
        sim.run(|_, _| {}).unwrap();
        sim.merge_sets();
        sim.begin_set(rock_params(30)).unwrap();
        pull(&mut sim, [0.0, 1.0, 0.0], 0.6);
        sim.run(|_, _| {}).unwrap();
        sim.reopen_sets();
        let r = sim.result();
        (r.vertices, r.edges, r.edge_sets, r.displacement)
    };
    let (a, b) = (run(), run());
    assert!(a == b, "same seed, different result");
}

/// One random multi-set run: 2–4 sets, each crossing or ending on the ones before, each a
/// short simulation pulled along a random direction plus random crack events, validating
/// after every iteration and every event; then re-open and check everything.
fn random_multi_set_run(soup: &testing::Soup, seed: u64, sets: u32, cross_mask: u32) {
    let (v, f) = soup;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut sim = Simulation::new(v, f, rock_params(8), seed, None, 1).unwrap();
    let (chi, loops) = (euler(&sim.mesh), sim.mesh.outline_loops().len());
    let mut recorded = Vec::new();
    let mut merged = false;
    for s in 0..sets {
        if s > 0 {
            if cross_mask & (1 << s) != 0 {
                sim.merge_sets();
                sim.mesh.validate().unwrap();
                assert_eq!(euler(&sim.mesh), chi);
                assert_eq!(sim.mesh.outline_loops().len(), loops);
                merged = true;
            }
            sim.begin_set(rock_params(8)).unwrap();
        }
        let d = [0, 1, 2].map(|_| rng.gen_range(-1.0..1.0));
        pull(&mut sim, d, 0.6);
        run_validated(&mut sim);
        for i in 0..40 {
            let it = sim.iteration + i;
            random_event(&mut sim, &mut rng, s, it);
            if let Err(e) = sim.mesh.validate() {
                panic!("seed {seed}, set {s}, event {i}: {e}");
            }
        }
        recorded.push(segments(&sim.mesh, s));
    }
    let spread = if merged {
        sim.reopen_sets().corner_spread
    } else {
        0.0
    };
    check_reopened(&sim, &recorded, spread);
    let n: usize = recorded.iter().map(Vec::len).sum();
    assert!(
        n > 40 * sets as usize / 2,
        "seed {seed}: only {n} crack edges in {sets} sets"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, .. ProptestConfig::default() })]
    #[test]
    fn random_multi_set_runs_keep_the_topology_valid(
        seed in 0u64..1_000_000, which in 0usize..3, sets in 2u32..5, cross_mask in 0u32..16,
    ) {
        let soup = &soups()[which].1;
        random_multi_set_run(soup, seed, sets, cross_mask);
    }
}
