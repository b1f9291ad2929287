//! The crack event's rules (Figs. 5.1–5.2) on hand-built fans, and run determinism.

use crackle_core::mesh::CrackTag;
use crackle_core::sim::{crack_node, CrackSettings, Event};
use crackle_core::{testing, Params, Simulation};

fn settings() -> CrackSettings {
    CrackSettings {
        tau: 0.1,
        ..CrackSettings::from(&Params::default())
    }
}

/// Regular hexagonal fan with a second ring so the centre's neighbours are interior.
fn two_ring_fan() -> Simulation {
    let mut v = vec![[0.0, 0.0, 0.0]];
    let mut f = Vec::new();
    for i in 0..6 {
        let a = std::f64::consts::TAU * i as f64 / 6.0;
        v.push([a.cos(), a.sin(), 0.0]);
    }
    for i in 0..6 {
        let a = std::f64::consts::TAU * (i as f64 + 0.5) / 6.0;
        v.push([2.0 * a.cos(), 2.0 * a.sin(), 0.0]);
    }
    for i in 0..6i64 {
        let (b, c) = (1 + i, 1 + (i + 1) % 6);
        let o = 7 + i;
        f.push([0, b, c]);
        f.push([b, o, c]);
        f.push([b, 7 + (i + 5) % 6, o]);
    }
    Simulation::new(&v, &f, Params::default(), 0, None, 1).unwrap()
}

/// The fan's centre (vertex ids follow the core's spatial order, not the input's).
fn centre(sim: &Simulation) -> u32 {
    (0..sim.mesh.n_vertices() as u32)
        .find(|&v| sim.mesh.pos[v as usize] == [0.0; 3])
        .unwrap()
}

/// Crack-plane normal whose crack line makes angle `deg` with the x axis.
fn plane_normal(deg: f64) -> [f64; 3] {
    let a = (deg + 90.0).to_radians();
    [a.cos(), a.sin(), 0.0]
}

#[test]
fn branch_within_snap_angle_follows_the_edge() {
    let mut sim = two_ring_fan();
    let (nv, no) = (sim.mesh.n_vertices(), sim.mesh.n_origins);
    let c = centre(&sim);
    let ev = crack_node(
        &mut sim.mesh,
        &mut sim.at,
        c,
        1.0,
        plane_normal(8.0),
        &settings(),
        CrackTag {
            set: 0,
            iteration: 0,
        },
    );
    sim.mesh.validate().unwrap();
    assert!(
        matches!(ev, Event::Cracked { ref tips, .. } if tips.len() == 2),
        "{ev:?}"
    );
    assert_eq!(
        sim.mesh.n_origins, no,
        "no split: both branches follow spokes (8° < θ₁)"
    );
    assert_eq!(
        sim.mesh.n_vertices(),
        nv + 1,
        "only the centre splits in two"
    );
    // The crack edges are the spokes to (1,0) and (−1,0) (scaled to simulation units).
    let ends: Vec<[f64; 3]> = (0..sim.mesh.n_halfedges() as u32)
        .filter(|&h| sim.mesh.is_crack(h))
        .map(|h| sim.mesh.pos[sim.mesh.head(h) as usize])
        .collect();
    assert!(
        ends.iter().any(|p| p[0] > 0.1 && p[1].abs() < 1e-12)
            && ends.iter().any(|p| p[0] < -0.1 && p[1].abs() < 1e-12),
        "{ends:?}"
    );
}

#[test]
fn branch_between_edges_splits_the_opposite_edge_and_hands_on_residual() {
    let mut sim = two_ring_fan();
    let no = sim.mesh.n_origins;
    // 30°: midway between spokes at 0° and 60°: crosses the link edges at their middles.
    let n = plane_normal(30.0);
    let c = centre(&sim);
    let ev = crack_node(
        &mut sim.mesh,
        &mut sim.at,
        c,
        0.5,
        n,
        &settings(),
        CrackTag {
            set: 0,
            iteration: 0,
        },
    );
    sim.mesh.validate().unwrap();
    let Event::Cracked { tips, junctions } = ev else {
        panic!("no-op")
    };
    assert_eq!(sim.mesh.n_origins, no + 2, "two split points");
    assert!(junctions.is_empty());
    // Each tip gets ρ = α (v⁺ − τ) n̂⁺n̂⁺ᵀ (eq. 5.3): α = .5, v* = .4.
    for t in tips {
        let r = sim.at.rho[t as usize];
        let want = 0.5 * 0.4;
        assert!(
            (r[0] - want * n[0] * n[0]).abs() < 1e-12 && (r[3] - want * n[1] * n[1]).abs() < 1e-12,
            "{r:?}"
        );
    }
    assert!(
        sim.at.rho[c as usize].iter().all(|&x| x == 0.0),
        "the cracked node's residual is consumed"
    );
}

#[test]
fn no_back_cracking_within_theta_2_of_a_crack() {
    let mut sim = two_ring_fan();
    let s = settings();
    let tag = CrackTag {
        set: 0,
        iteration: 0,
    };
    let c = centre(&sim);
    crack_node(
        &mut sim.mesh,
        &mut sim.at,
        c,
        1.0,
        plane_normal(30.0),
        &s,
        tag,
    );
    // Crack again at the tip on the +30° side, in nearly the same direction (10° off):
    // the branch pointing back along the crack is dropped, the other extends it.
    let tip = (0..sim.mesh.n_vertices() as u32)
        .filter(|&v| {
            sim.mesh.is_boundary_vertex(v)
                && sim.mesh.pos[v as usize][0] > 0.5
                && sim.mesh.pos[v as usize][1] > 0.3
        })
        .next()
        .unwrap();
    let cracks_before = (0..sim.mesh.n_halfedges() as u32)
        .filter(|&h| sim.mesh.is_crack(h))
        .count();
    let ev = crack_node(
        &mut sim.mesh,
        &mut sim.at,
        tip,
        1.0,
        plane_normal(40.0),
        &s,
        tag,
    );
    sim.mesh.validate().unwrap();
    assert!(matches!(ev, Event::Cracked { .. }), "{ev:?}");
    let cracks_after = (0..sim.mesh.n_halfedges() as u32)
        .filter(|&h| sim.mesh.is_crack(h))
        .count();
    assert_eq!(
        cracks_after - cracks_before,
        2,
        "exactly one new crack edge (two sides)"
    );
}

#[test]
fn same_seed_same_result_with_one_and_two_threads() {
    let (v, f) = testing::grid_plane(30, 0.4, 9);
    let mut p = Params::default();
    p.toughness = 0.1;
    p.initial_shrinkage = 0.5;
    p.iterations = 40;
    p.cracks_per_iteration = 6;
    p.relax_rate = 0.05;
    p.shrinkage_noise = 0.05;
    p.stress_noise = 0.05;
    p.shrinkage_rate = 0.002;
    let run = |threads: usize, seed: u64| {
        let mut s = Simulation::new(&v, &f, p.clone(), seed, None, threads).unwrap();
        s.run(|_, _| {}).unwrap();
        let r = s.result();
        (
            r.vertices,
            r.faces,
            r.face_stress
                .iter()
                .map(|s| s.map(f64::to_bits))
                .collect::<Vec<_>>(),
            r.edges,
        )
    };
    let a = run(1, 5);
    assert!(a.3.len() > 50);
    assert!(a == run(2, 5), "thread count changed the result");
    assert!(a != run(1, 6), "seed has no effect");
}

#[test]
fn separation_scale_multiplies_the_failure_test() {
    use crackle_core::sim::Inputs;
    let (v, f) = testing::grid_plane(20, 0.4, 2);
    let mut p = Params::default();
    p.initial_shrinkage = 0.5;
    p.toughness = 0.1;
    p.iterations = 5;
    let events = |scale: f64| {
        let s = vec![scale; v.len()];
        let mut sim = Simulation::with_inputs(
            &v,
            &f,
            p.clone(),
            0,
            Inputs {
                fixed: None,
                sep_scale: Some(&s),
            },
            1,
        )
        .unwrap();
        sim.run(|_, _| {}).unwrap();
        sim.crack_events
    };
    assert!(events(1.0) > 0);
    assert_eq!(events(0.0), 0, "s_n = 0 switches failure off");
    assert_eq!(events(0.1), 0, "0.1·v⁺ stays below τ");
    let bad = vec![-1.0; v.len()];
    assert!(Simulation::with_inputs(
        &v,
        &f,
        p,
        0,
        Inputs {
            fixed: None,
            sep_scale: Some(&bad)
        },
        1
    )
    .is_err());
}

#[test]
fn world_stress_enters_each_face_in_its_own_frame() {
    // σ += s d dᵀ with d = x̂ (eq. 4.9): on a planar mesh every face's world stress is s x̂x̂ᵀ.
    let (v, f) = testing::grid_plane(6, 0.4, 1);
    let mut p = Params::default();
    p.initial_shrinkage = 0.0;
    let mut sim = Simulation::new(&v, &f, p, 0, None, 1).unwrap();
    let t = vec![[0.7, 0.0, 0.0, 0.0, 0.0, 0.0]; sim.mesh.n_faces()];
    sim.add_world_stress(&t).unwrap();
    for fi in 0..sim.mesh.n_faces() {
        let w = sim.world_stress(fi);
        let want = [0.7, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert!(
            w.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12),
            "{w:?}"
        );
    }
    // The out-of-plane part of a tensor is dropped (stress lives in the surface).
    let t = vec![[0.0, 0.0, 0.0, 0.0, 0.0, 5.0]; sim.mesh.n_faces()];
    sim.add_world_stress(&t).unwrap();
    assert!((sim.world_stress(0)[0] - 0.7).abs() < 1e-12 && sim.world_stress(0)[5].abs() < 1e-12);
    let k = vec![0.5; sim.mesh.n_faces()];
    sim.scale_stress(&k).unwrap();
    assert!((sim.world_stress(3)[0] - 0.35).abs() < 1e-12);
    assert!(
        sim.add_world_stress(&t[..3]).is_err(),
        "wrong length is refused"
    );
}

#[test]
fn finishing_leaves_no_tip_inside_the_surface() {
    let (v, f) = testing::grid_plane(40, 0.4, 4);
    let mut p = Params::default();
    p.toughness = 0.1;
    p.initial_shrinkage = 0.5;
    p.iterations = 25;
    p.cracks_per_iteration = 6;
    p.relax_rate = 0.05;
    p.propagation = 0.85;
    let mut sim = Simulation::new(&v, &f, p, 1, None, 1).unwrap();
    sim.run(|_, _| {}).unwrap();
    let tips_before = sim.result().tips.len();
    assert!(tips_before > 0, "an unfinished run has tips");
    let rounds = sim.finish(2000).unwrap();
    sim.mesh.validate().unwrap();
    assert!(rounds > 0);
    assert_eq!(
        sim.result().tips.len(),
        0,
        "every tip ends on a crack or the outline"
    );
}

#[test]
fn outside_stress_draws_no_noise_and_params_change_between_iterations() {
    // Regression: adding stress from outside (a heuristic, even a zero one) used to re-draw
    // the χ/ψ noise of eq. 4.13-4.14 although c = 0; a run must not depend on it.
    let (v, f) = testing::grid_plane(24, 0.4, 3);
    let mut p = Params::default();
    p.toughness = 0.1;
    p.initial_shrinkage = 0.5;
    p.iterations = 30;
    p.cracks_per_iteration = 4;
    p.relax_rate = 0.05;
    p.stress_noise = 0.05;
    p.shrinkage_noise = 0.05;
    let run = |poke: bool| {
        let mut s = Simulation::new(&v, &f, p.clone(), 7, None, 1).unwrap();
        while !s.done {
            if poke {
                let z = vec![[0.0; 6]; s.mesh.n_faces()];
                s.add_world_stress(&z).unwrap();
            }
            s.step().unwrap();
        }
        s.result().edges
    };
    assert_eq!(run(false), run(true));
    // hold_open keeps a quiet run going; set_params takes effect between iterations.
    let mut q = p.clone();
    q.toughness = 10.0; // nothing fails
    q.iterations = 50;
    let mut s = Simulation::new(&v, &f, q.clone(), 7, None, 1).unwrap();
    s.run(|_, _| {}).unwrap();
    assert!(s.iteration < 50, "a quiet run stops early");
    let mut s = Simulation::new(&v, &f, q.clone(), 7, None, 1).unwrap();
    s.hold_open = true;
    for _ in 0..20 {
        s.step().unwrap();
    }
    assert_eq!(s.iteration, 20);
    assert_eq!(s.crack_events, 0);
    q.toughness = 0.1;
    s.set_params(q).unwrap();
    s.step().unwrap();
    assert!(s.crack_events > 0, "lower τ from now on");
}

/// Node n = (0, 0.02) just above the edge (−1,0)–(1,0), whose far side has apex (0, −1); a
/// crack across n along the y axis: its lower branch would split that edge 0.02 from n.
fn cap(lift: f64) -> (Simulation, u32) {
    let v = vec![
        [0.0, 0.02, 0.0],
        [-1.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, -1.0, lift],
        [1.0, 1.0, 0.0],
        [0.5, 1.2, 0.0],
        [-1.0, 1.0, 0.0],
    ];
    let f = vec![
        [1, 2, 0],
        [2, 1, 3],
        [0, 2, 4],
        [0, 4, 5],
        [0, 5, 6],
        [0, 6, 1],
    ];
    let sim = Simulation::new(&v, &f, Params::default(), 0, None, 1).unwrap();
    let n = (0..sim.mesh.n_vertices() as u32)
        .find(|&i| sim.mesh.pos[i as usize][0] == 0.0 && sim.mesh.pos[i as usize][1] > 0.0)
        .unwrap();
    (sim, n)
}

/// Crack edges at n, as (length, head position) in input units.
fn crack_edges_at(sim: &Simulation, n: u32) -> Vec<(f64, [f64; 3])> {
    let o = sim.mesh.origin[n as usize];
    (0..sim.mesh.n_halfedges() as u32)
        .filter(|&h| sim.mesh.is_crack(h) && sim.mesh.origin[sim.mesh.vert(h) as usize] == o)
        .map(|h| {
            let p = sim.mesh.pos[sim.mesh.head(h) as usize].map(|x| x / sim.scale);
            let q = sim.mesh.pos[n as usize].map(|x| x / sim.scale);
            (
                ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt(),
                p,
            )
        })
        .collect()
}

#[test]
fn a_split_next_to_the_node_flips_the_crossed_edge_instead() {
    let (mut sim, n) = cap(0.0);
    let tag = CrackTag {
        set: 0,
        iteration: 0,
    };
    let ev = crack_node(
        &mut sim.mesh,
        &mut sim.at,
        n,
        1.0,
        [1.0, 0.0, 0.0],
        &settings(),
        tag,
    );
    sim.mesh.validate().unwrap();
    // (every ring vertex is on the outline: the branch ends are junctions)
    assert!(
        matches!(ev, Event::Cracked { ref junctions, .. } if junctions.len() == 2),
        "{ev:?}"
    );
    let edges = crack_edges_at(&sim, n);
    assert_eq!(edges.len(), 2, "{edges:?}");
    assert!(
        edges.iter().all(|&(l, _)| l > 0.5),
        "no crack edge 0.02 long: {edges:?}"
    );
    assert!(
        edges
            .iter()
            .any(|&(_, p)| p[1] < -0.99 && p[0].abs() < 1e-9),
        "the lower branch runs to the far apex along the flipped edge: {edges:?}"
    );
}

#[test]
fn a_split_next_to_the_node_on_a_curved_surface_is_dropped() {
    let (mut sim, n) = cap(0.3); // the quad is not flat: no flip
    let tag = CrackTag {
        set: 0,
        iteration: 0,
    };
    let ev = crack_node(
        &mut sim.mesh,
        &mut sim.at,
        n,
        1.0,
        [1.0, 0.0, 0.0],
        &settings(),
        tag,
    );
    sim.mesh.validate().unwrap();
    assert!(
        matches!(ev, Event::Cracked { ref junctions, .. } if junctions.len() == 1),
        "{ev:?}"
    );
    let edges = crack_edges_at(&sim, n);
    assert!(edges.iter().all(|&(l, _)| l > 0.5), "{edges:?}");
}

/// The ring-1 vertex of the two-ring fan at `deg` degrees.
fn ring(sim: &Simulation, deg: f64) -> u32 {
    let (x, y) = (deg.to_radians().cos(), deg.to_radians().sin());
    (0..sim.mesh.n_vertices() as u32)
        .find(|&v| {
            let p = sim.mesh.pos[v as usize].map(|c| c / sim.scale);
            (p[0] - x).abs() < 1e-9 && (p[1] - y).abs() < 1e-9
        })
        .unwrap()
}

/// Cracks the spokes from the centre to the ring vertices at these angles.
fn crack_spokes(sim: &mut Simulation, degs: &[f64]) {
    let c = centre(sim);
    let edges: Vec<u32> = degs
        .iter()
        .map(|&d| sim.mesh.find_halfedge(c, ring(sim, d)).unwrap())
        .collect();
    let tag = CrackTag {
        set: 0,
        iteration: 0,
    };
    sim.mesh.crack_edges(&edges, tag, &mut sim.at);
    sim.at.dirty.clear();
    sim.at.touched.clear();
    sim.mesh.validate().unwrap();
}

#[test]
fn a_branch_never_snaps_onto_a_junction_it_ends_beside_it_at_a_t() {
    let mut sim = two_ring_fan();
    crack_spokes(&mut sim, &[0.0, 120.0, 240.0]); // the centre is a junction (Y)
    let c = centre(&sim);
    assert_eq!(sim.mesh.crack_degree(c), 3);
    // From the ring vertex at 60°, a crack whose line runs exactly through the centre:
    // snapping would make the centre a crossing (four crack edges).
    let r = ring(&sim, 60.0);
    let a = 60f64.to_radians();
    let normal = [a.sin(), -a.cos(), 0.0]; // perpendicular to the line r → centre
    let tag = CrackTag {
        set: 0,
        iteration: 1,
    };
    let ev = crack_node(&mut sim.mesh, &mut sim.at, r, 1.0, normal, &settings(), tag);
    sim.mesh.validate().unwrap();
    assert!(
        matches!(ev, Event::Cracked { ref junctions, .. } if !junctions.is_empty()),
        "{ev:?}"
    );
    assert_eq!(sim.mesh.crack_degree(c), 3, "the junction stays a Y, no X");
    let max_degree = (0..sim.mesh.n_vertices() as u32)
        .map(|v| sim.mesh.crack_degree(v))
        .max();
    assert_eq!(
        max_degree,
        Some(3),
        "the branch ends on a crack edge beside it: a T"
    );
}

#[test]
fn crack_degrees_count_the_crack_edges_of_an_origin() {
    let mut sim = two_ring_fan();
    let c = centre(&sim);
    assert_eq!(sim.mesh.crack_degree(c), 0);
    crack_spokes(&mut sim, &[0.0, 180.0]);
    assert_eq!(sim.mesh.crack_degree(c), 2);
    assert_eq!(sim.mesh.copies(c).len(), 2);
    assert_eq!(sim.mesh.crack_degree(ring(&sim, 0.0)), 1);
    crack_spokes(&mut sim, &[60.0]);
    let c = centre(&sim);
    assert_eq!(sim.mesh.crack_degree(c), 3);
    assert_eq!(sim.mesh.copies(c).len(), 3);
}

#[test]
fn an_acute_pair_of_crack_edges_is_an_intersection_tip_on_its_open_side() {
    let mut sim = two_ring_fan();
    crack_spokes(&mut sim, &[0.0, 60.0]); // two crack edges meeting at 60° < θ_f = 75°
    let c = centre(&sim);
    let copies = sim.mesh.copies(c);
    let open: Vec<u32> = copies
        .iter()
        .copied()
        .filter(|&v| sim.is_intersection_tip(v))
        .collect();
    assert_eq!(
        open.len(),
        1,
        "one copy, the one on the 300° side: {copies:?}"
    );
    let mut straight = two_ring_fan();
    crack_spokes(&mut straight, &[0.0, 180.0]); // one crack going on
    let c = centre(&straight);
    assert!(straight
        .mesh
        .copies(c)
        .iter()
        .all(|&v| !straight.is_intersection_tip(v)));
    // Finishing continues the intersection: the centre becomes a junction of three.
    sim.params.finish_angle = 75.0;
    sim.finish(50).unwrap();
    sim.mesh.validate().unwrap();
    assert_eq!(sim.mesh.crack_degree(centre(&sim)), 3);
}

#[test]
fn a_large_relief_radius_keeps_one_crack_per_iteration() {
    let (v, f) = testing::grid_plane(24, 0.4, 3);
    let run = |relief: f64| {
        let mut p = Params::default();
        p.toughness = 0.05;
        p.initial_shrinkage = 0.5;
        p.iterations = 1;
        p.cracks_per_iteration = 12;
        p.propagation = 0.0;
        p.relief_radius = relief;
        let mut sim = Simulation::new(&v, &f, p, 2, None, 1).unwrap();
        sim.step().unwrap();
        sim.mesh.validate().unwrap();
        // cracks of iteration 0, as connected groups of origins
        let r = sim.result();
        let mut parent: Vec<usize> = (0..r.nodes.len()).collect();
        fn find(p: &mut Vec<usize>, x: usize) -> usize {
            if p[x] != x {
                let y = find(p, p[x]);
                p[x] = y;
            }
            p[x]
        }
        let mut used = std::collections::BTreeSet::new();
        for e in &r.edges {
            let (a, b) = (e[0] as usize, e[1] as usize);
            used.insert(a);
            used.insert(b);
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            parent[ra] = rb;
        }
        let groups: std::collections::BTreeSet<usize> =
            used.iter().map(|&x| find(&mut parent, x)).collect();
        (r.edges.len(), groups.len())
    };
    let (edges, groups) = run(0.0);
    assert!(
        edges >= 12 && groups > 3,
        "without relief the batch starts many cracks: {groups}"
    );
    let (_, groups) = run(1000.0);
    assert_eq!(
        groups, 1,
        "within the relief radius of the first, no other crack starts"
    );
}
