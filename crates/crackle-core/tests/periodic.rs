//! The periodic domain (a flat torus): per-corner translations through building, crack
//! events across the seams, and results with true edge lengths.

use crackle_core::math::{cross, dot, norm, normalize};
use crackle_core::mesh::{mean_edge_length, vertex_normal, CrackTag, Mesh, MeshError};
use crackle_core::params::Params;
use crackle_core::sim::{crack_node, CrackSettings, Event, Inputs, Simulation};
use crackle_core::testing;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};

fn sim_with(soup: &testing::PeriodicSoup, seed: u64, p: Params) -> Simulation {
    let (v, f) = testing::unwrapped(soup);
    let sim = Simulation::periodic(&v, &f, Some(soup.3), p, seed, Inputs::default(), 1).unwrap();
    assert_eq!(
        sim.mesh.n_vertices(),
        soup.0.len(),
        "images merged into one vertex each"
    );
    sim
}

fn sim_of(soup: &testing::PeriodicSoup, seed: u64) -> Simulation {
    sim_with(soup, seed, Params::default())
}

/// The longest edge, read through corner positions, in input units.
fn longest_edge(sim: &Simulation) -> f64 {
    (0..sim.mesh.n_halfedges() as u32)
        .map(|h| norm(&sim.mesh.edge_vector(h)))
        .fold(0.0, f64::max)
        / sim.scale
}

#[test]
fn a_flat_torus_builds_valid_with_no_outline_and_plane_edge_lengths() {
    let (v, f, off, period) = testing::periodic_grid(12, 0.3, 1);
    let (m, _) = Mesh::from_periodic_triangles(&v, &f, &off, period).unwrap();
    m.validate().unwrap();
    assert!(m.outline_loops().is_empty());
    assert!((m.total_area() - 4.0).abs() < 1e-9);
    let me = mean_edge_length(&m);
    assert!(
        me < 0.25,
        "an edge measured across the seam as a period: mean {me}"
    );
    // Twins that disagree are refused naming the edge.
    let mut bad = off.clone();
    let g = bad
        .iter()
        .position(|o| o.iter().any(|k| k[0] != 0))
        .unwrap();
    bad[g][0][1] += 1; // one corner moved by a period: the face no longer meets its twins
    match Mesh::from_periodic_triangles(&v, &f, &bad, period) {
        Err(MeshError::PeriodMismatch { .. }) => {}
        other => panic!("expected a period mismatch, got {other:?}"),
    }
}

/// Random crack events, half of them at nodes next to a seam, validating after each.
fn random_periodic_cracks(soup: &testing::PeriodicSoup, events: usize, seed: u64) -> usize {
    let mut sim = sim_of(soup, seed);
    sim.mesh.validate().unwrap();
    let a0 = sim.mesh.total_area();
    let longest = longest_edge(&sim);
    assert!(longest < 0.4 * sim.mesh.period()[0] / sim.scale);
    let half = 0.5 * sim.mesh.period()[0];
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let s = CrackSettings {
        tau: 0.0,
        ..CrackSettings::from(&Params::default())
    };
    let mut cracked = 0;
    for i in 0..events {
        let n = loop {
            let n = rng.gen_range(0..sim.mesh.n_vertices()) as u32;
            let p = sim.mesh.pos[n as usize];
            let near_seam = p[0].abs() > 0.8 * half || p[1].abs() > 0.8 * half;
            if i % 2 == 0 || near_seam {
                break n;
            }
        };
        let normal = vertex_normal(&sim.mesh, n);
        assert!(
            (normal[2] - 1.0).abs() < 1e-9,
            "flat torus normal {normal:?}"
        );
        let a = normalize(&cross(&normal, &[0.577, 0.577, 0.577]));
        let b = cross(&normal, &a);
        let th: f64 = rng.gen_range(0.0..std::f64::consts::PI);
        let d = [0, 1, 2].map(|k| a[k] * th.cos() + b[k] * th.sin());
        let tag = CrackTag {
            set: 0,
            iteration: i as u32,
        };
        if let Event::Cracked { .. } = crack_node(&mut sim.mesh, &mut sim.at, n, 1.0, d, &s, tag) {
            cracked += 1;
        }
        sim.at.dirty.clear();
        sim.at.touched.clear();
        if let Err(e) = sim.mesh.validate() {
            panic!("after event {i} (seed {seed}): {e}");
        }
        let a = sim.mesh.total_area();
        assert!(((a - a0) / a0).abs() < 1e-9, "area changed: {a0} → {a}");
    }
    assert!(
        sim.mesh.outline_loops().is_empty(),
        "a crack opened an outline on the torus"
    );
    // Every network edge has its true length (none measures a period).
    let r = sim.result();
    let p = r.period.unwrap();
    let me = longest + 1e-9; // splits never lengthen an edge
    assert!(longest_edge(&sim) <= me);
    assert_eq!(r.edge_offsets.len(), r.edges.len());
    let mut across = 0;
    for (e, k) in r.edges.iter().zip(&r.edge_offsets) {
        let (a, b) = (r.nodes[e[0] as usize], r.nodes[e[1] as usize]);
        let d = [0, 1].map(|i| b[i] + k[i] as f64 * p[i] - a[i]);
        assert!(
            norm(&[d[0], d[1], 0.0]) <= me,
            "edge {e:?} offset {k:?}: {d:?}"
        );
        across += usize::from(*k != [0, 0]);
        for n in [a, b] {
            assert!(
                n[0] >= -0.5 * p[0]
                    && n[0] < 0.5 * p[0]
                    && n[1] >= -0.5 * p[1]
                    && n[1] < 0.5 * p[1]
            );
        }
    }
    assert!(across > 0, "no crack crossed a seam");
    // The unwrapped faces are whole: no face spans more than a few edges.
    for f in &r.faces {
        let q = f.map(|i| r.vertices[i as usize]);
        for k in 0..3 {
            let d = [0, 1, 2].map(|i| q[(k + 1) % 3][i] - q[k][i]);
            assert!(dot(&d, &d).sqrt() <= me);
        }
    }
    cracked
}

#[test]
fn thousands_of_crack_events_across_the_seams_keep_the_torus_valid() {
    let soup = testing::periodic_grid(24, 0.4, 7);
    let c = random_periodic_cracks(&soup, 2500, 3);
    assert!(c > 1000, "most events should crack: {c}");
}

#[test]
fn a_periodic_run_relaxes_cracks_and_finishes_with_no_tip_and_no_outline() {
    let soup = testing::periodic_grid(30, 0.4, 2);
    let mut p = Params::default();
    p.toughness = 0.1;
    p.initial_shrinkage = 0.5;
    p.iterations = 25;
    p.cracks_per_iteration = 6;
    p.relax_rate = 0.05;
    p.propagation = 0.85;
    let mut sim = sim_with(&soup, 1, p);
    sim.run(|_, _| {}).unwrap();
    sim.finish(1000).unwrap();
    sim.mesh.validate().unwrap();
    let r = sim.result();
    assert!(r.edges.len() > 50, "{} crack edges", r.edges.len());
    assert!(r.outline.is_empty());
    assert!(r.tips.is_empty(), "finishing left tips on the torus");
    assert!(
        r.edge_offsets.iter().any(|k| *k != [0, 0]),
        "no crack crossed a seam"
    );
}

#[test]
fn the_clean_network_reads_see_across_the_seams() {
    let (v, f, off, period) = testing::periodic_grid(12, 0.3, 4);
    let (m, _) = Mesh::from_periodic_triangles(&v, &f, &off, period).unwrap();
    // The relief radius measures by the nearest image: two points by opposite seams are close.
    let d = m.delta_between(&[0.95, -0.95, 0.0], &[-0.95, 0.95, 0.0]);
    assert!(norm(&d) < 0.15, "{d:?}");
    assert!(
        (d[0] - 0.1).abs() < 1e-12 && (d[1] + 0.1).abs() < 1e-12,
        "{d:?}"
    );
    // A torus has no outline: nothing slides.
    for v in 0..m.n_vertices() as u32 {
        assert_eq!(crackle_core::mesh::outline_constraint(&m, v), [[0.0; 3]; 2]);
    }
    // A run with the relief radius, finishing that turns tips to cracks ahead (walking across
    // the seams) and a sliding outline ends valid with no tip.
    let soup = testing::periodic_grid(30, 0.4, 5);
    let mut p = Params::default();
    p.toughness = 0.1;
    p.initial_shrinkage = 0.5;
    p.iterations = 25;
    p.cracks_per_iteration = 8;
    p.relax_rate = 0.05;
    p.propagation = 0.85;
    p.relief_radius = 4.0;
    p.slide_outline = 1;
    let mut sim = sim_with(&soup, 3, p);
    sim.run(|_, _| {}).unwrap();
    sim.finish(1000).unwrap();
    sim.mesh.validate().unwrap();
    let r = sim.result();
    assert!(r.edges.len() > 50, "{} crack edges", r.edges.len());
    assert!(r.tips.is_empty(), "finishing left tips on the torus");
    assert!(r.edge_offsets.iter().any(|k| *k != [0, 0]));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 8, .. ProptestConfig::default() })]
    #[test]
    fn random_crack_sequences_keep_the_torus_valid(seed in 0u64..1_000_000, n in 6usize..14, jitter in 0.0f64..0.6) {
        let soup = testing::periodic_grid(n, jitter, seed);
        random_periodic_cracks(&soup, 300, seed);
    }
}
