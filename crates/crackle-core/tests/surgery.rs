//! Mesh surgery: input validation, each mutation's postconditions, and seeded random crack
//! sequences that must keep every invariant (manifold, oriented, mated crack sides, area).

use crackle_core::math::{cross, dot, normalize};
use crackle_core::mesh::vertex_normal;
use crackle_core::mesh::{prev, CrackTag, MeshError, NoObserver};
use crackle_core::sim::{crack_node, CrackSettings, Event};
use crackle_core::{testing, Mesh, Params, Simulation};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};

fn data(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data")
        .join(name)
}

#[test]
fn bad_inputs_are_refused_naming_the_element() {
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.5, 0.5, 1.0],
    ];
    assert_eq!(Mesh::from_triangles(&v, &[]).unwrap_err(), MeshError::Empty);
    assert_eq!(
        Mesh::from_triangles(&v, &[[0, 1, 7]]).unwrap_err(),
        MeshError::BadIndex {
            face: 0,
            index: 7,
            vertices: 5
        }
    );
    let mut w = v.clone();
    w[2][1] = f64::NAN;
    assert_eq!(
        Mesh::from_triangles(&w, &[[0, 1, 2]]).unwrap_err(),
        MeshError::NonFinite { vertex: 2 }
    );
    // Collinear (0,0),(1,0),(2,0).
    let c = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
    assert_eq!(
        Mesh::from_triangles(&c, &[[0, 1, 2]]).unwrap_err(),
        MeshError::DegenerateFace { face: 0 }
    );
    // Three faces on edge (0,1).
    let e = Mesh::from_triangles(&v, &[[0, 1, 2], [1, 0, 3], [0, 1, 4]]).unwrap_err();
    assert!(
        matches!(
            e,
            MeshError::NonManifoldEdge { a: 0, b: 1, .. }
                | MeshError::InconsistentOrientation { .. }
        ),
        "{e:?}"
    );
    // Flipped neighbour.
    assert_eq!(
        Mesh::from_triangles(&v, &[[0, 1, 2], [0, 1, 3]]).unwrap_err(),
        MeshError::InconsistentOrientation { a: 0, b: 1 }
    );
    // Bow-tie: two triangles sharing only vertex 0.
    let b = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [-1.0, 0.0, 0.0],
        [-1.0, -1.0, 0.0],
    ];
    assert_eq!(
        Mesh::from_triangles(&b, &[[0, 1, 2], [0, 3, 4]]).unwrap_err(),
        MeshError::NonManifoldVertex { vertex: 0 }
    );
    // Messages say what to do.
    assert!(MeshError::NonManifoldVertex { vertex: 0 }
        .to_string()
        .contains("remesh"));
}

#[test]
fn duplicated_vertices_are_merged() {
    // Two triangles of a square given as a soup with duplicated corners.
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    let (m, rep) = Mesh::from_triangles(&v, &[[0, 1, 2], [3, 4, 5]]).unwrap();
    assert_eq!(rep.merged_vertices, 2);
    assert_eq!(m.n_vertices(), 4);
    m.validate().unwrap();
    assert_eq!(m.outline_loops().len(), 1);
    assert_eq!(m.outline_loops()[0].len(), 4);
}

fn square() -> Mesh {
    let (v, f) = testing::grid_plane(2, 0.0, 0);
    Mesh::from_triangles(&v, &f).unwrap().0
}

#[test]
fn split_edge_interior_outline_and_crack_side() {
    let mut m = square();
    let (nv, nf, a0) = (m.n_vertices(), m.n_faces(), m.total_area());
    // Interior edge: one vertex, two faces.
    let h = (0..m.n_halfedges() as u32)
        .find(|&h| !m.is_boundary(h))
        .unwrap();
    m.split_edge(h, 0.4, &mut NoObserver);
    m.validate().unwrap();
    assert_eq!((m.n_vertices(), m.n_faces()), (nv + 1, nf + 2));
    // Outline edge: one vertex, one face.
    let b = (0..m.n_halfedges() as u32)
        .find(|&h| m.is_boundary(h))
        .unwrap();
    let v = m.split_edge(b, 0.5, &mut NoObserver);
    m.validate().unwrap();
    assert_eq!((m.n_vertices(), m.n_faces()), (nv + 2, nf + 3));
    assert!(m.is_boundary_vertex(v));
    assert!(((m.total_area() - a0) / a0).abs() < 1e-12);
    // Crack an interior edge, then split one of its sides: the mate splits too.
    let h = (0..m.n_halfedges() as u32)
        .find(|&h| !m.is_boundary(h) && !m.is_boundary_vertex(m.vert(h)))
        .unwrap();
    let tag = CrackTag {
        set: 0,
        iteration: 5,
    };
    m.crack_edges(&[h], tag, &mut NoObserver);
    m.validate().unwrap();
    let side = (0..m.n_halfedges() as u32)
        .find(|&h| m.is_crack(h))
        .unwrap();
    let before = m.n_vertices();
    let p = m.split_edge(side, 0.3, &mut NoObserver);
    m.validate().unwrap();
    assert_eq!(m.n_vertices(), before + 2, "two copies of the new origin");
    let copies = (0..m.n_vertices())
        .filter(|&v| m.origin[v] == m.origin[p as usize])
        .count();
    assert_eq!(copies, 2);
    let sides = (0..m.n_halfedges() as u32)
        .filter(|&h| m.is_crack(h))
        .collect::<Vec<_>>();
    assert_eq!(sides.len(), 4);
    assert!(sides.iter().all(|&h| m.tag(h) == tag));
    assert!(((m.total_area() - a0) / a0).abs() < 1e-12);
}

#[test]
fn crack_through_the_middle_reaching_the_outline_splits_the_boundary_vertex() {
    // 2×2 grid: the centre vertex and the midpoint of the left edge; crack the edge between.
    let mut m = square();
    let centre = (0..m.n_vertices() as u32)
        .find(|&v| m.pos[v as usize] == [0.0, 0.0, 0.0])
        .unwrap();
    let left = (0..m.n_vertices() as u32)
        .find(|&v| m.pos[v as usize] == [-1.0, 0.0, 0.0])
        .unwrap();
    let h = m.find_halfedge(centre, left).unwrap();
    let copies = m.crack_edges(
        &[h],
        CrackTag {
            set: 0,
            iteration: 0,
        },
        &mut NoObserver,
    );
    m.validate().unwrap();
    assert_eq!(
        copies.len(),
        1,
        "the outline vertex splits in two; the tip does not"
    );
    assert!(m.is_boundary_vertex(centre));
    // Outline in origin terms is unchanged: still one loop through 8 origins.
    assert_eq!(m.outline_loops().len(), 1);
    assert_eq!(m.outline_loops()[0].len(), 8);
    // Continue the crack to the right edge: the plane is cut in two.
    let right = (0..m.n_vertices() as u32)
        .find(|&v| m.pos[v as usize] == [1.0, 0.0, 0.0])
        .unwrap();
    let h = m.find_halfedge(centre, right).unwrap();
    m.crack_edges(
        &[h],
        CrackTag {
            set: 0,
            iteration: 1,
        },
        &mut NoObserver,
    );
    m.validate().unwrap();
    assert_eq!(
        (0..m.n_vertices())
            .filter(|&v| m.origin[v] == m.origin[centre as usize])
            .count(),
        2
    );
    assert_eq!(m.outline_loops()[0].len(), 8);
}

/// Random crack events at random nodes in random tangent directions, validating after each.
fn random_cracks(
    v: &[[f64; 3]],
    f: &[[i64; 3]],
    events: usize,
    seed: u64,
    validate_every: usize,
) -> (usize, usize) {
    let mut sim = Simulation::new(v, f, Params::default(), seed, None, 1).unwrap();
    let a0 = sim.mesh.total_area();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let s = CrackSettings {
        tau: 0.0,
        ..CrackSettings::from(&Params::default())
    };
    let (mut cracked, mut noop) = (0, 0);
    for i in 0..events {
        let n = rng.gen_range(0..sim.mesh.n_vertices()) as u32;
        let normal = vertex_normal(&sim.mesh, n);
        let a = normalize(&cross(&normal, &[0.577, 0.577, 0.577]));
        let b = cross(&normal, &a);
        let th: f64 = rng.gen_range(0.0..std::f64::consts::PI);
        let d = [
            a[0] * th.cos() + b[0] * th.sin(),
            a[1] * th.cos() + b[1] * th.sin(),
            a[2] * th.cos() + b[2] * th.sin(),
        ];
        assert!(dot(&d, &normal).abs() < 1e-9);
        let tag = CrackTag {
            set: 0,
            iteration: i as u32,
        };
        match crack_node(&mut sim.mesh, &mut sim.at, n, 1.0, d, &s, tag) {
            Event::Cracked { .. } => cracked += 1,
            Event::NoOp => noop += 1,
        }
        sim.at.dirty.clear();
        sim.at.touched.clear();
        if i % validate_every == 0 || i + 1 == events {
            if let Err(e) = sim.mesh.validate() {
                panic!("after event {i} (seed {seed}): {e}");
            }
            let a = sim.mesh.total_area();
            assert!(((a - a0) / a0).abs() < 1e-9, "area changed: {a0} → {a}");
        }
    }
    // Attribute arrays grew with the mesh.
    assert_eq!(sim.at.sigma.len(), sim.mesh.n_faces());
    assert_eq!(sim.at.rho.len(), sim.mesh.n_vertices());
    (cracked, noop)
}

#[test]
fn thousands_of_random_cracks_on_plane_sphere_torus() {
    let (v, f) = testing::grid_plane(24, 0.4, 11);
    let (c, _) = random_cracks(&v, &f, 2000, 1, 1);
    assert!(c > 800, "most events should crack: {c}");
    let (v, f) = testing::icosphere(3);
    let (c, _) = random_cracks(&v, &f, 2000, 2, 1);
    assert!(c > 800, "{c}");
    let (v, f) = testing::torus(40, 20, 1.0, 0.4);
    let (c, _) = random_cracks(&v, &f, 2000, 3, 1);
    assert!(c > 800, "{c}");
}

#[test]
fn thousands_of_random_cracks_on_the_bunny() {
    let path = data("bunny-4k.obj");
    if !path.exists() {
        eprintln!("skipping: {} not found", path.display());
        return;
    }
    let (v, f) = testing::read_obj(&path).unwrap();
    let (c, _) = random_cracks(&v, &f, 3000, 4, 1);
    assert!(c > 1000, "{c}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, .. ProptestConfig::default() })]
    #[test]
    fn random_crack_sequences_keep_the_mesh_valid(seed in 0u64..1_000_000, n in 4usize..14, jitter in 0.0f64..0.6) {
        let (v, f) = testing::grid_plane(n, jitter, seed);
        random_cracks(&v, &f, 300, seed, 1);
    }
}

/// Random crack events mixed with tips run exactly straight on, as finishing runs them
/// (§6.4: each tip keeps the crack plane it was made with): tips meet tips and cracks at every
/// angle and distance. Validates (topology, and no degenerate face or vanishing edge) every
/// `validate_every` events; returns the events that cracked.
fn random_cracks_and_tips(
    v: &[[f64; 3]],
    f: &[[i64; 3]],
    events: usize,
    seed: u64,
    validate_every: usize,
) -> usize {
    let mut sim = Simulation::new(v, f, Params::default(), seed, None, 1).unwrap();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed ^ 0xf1);
    let s = CrackSettings {
        tau: 0.0,
        ..CrackSettings::from(&Params::default())
    };
    let mut plane: std::collections::BTreeMap<u32, [f64; 3]> = Default::default();
    let mut cracked = 0;
    for i in 0..events {
        plane.retain(|&t, _| sim.is_tip(t));
        let pick = if !plane.is_empty() && rng.gen_bool(0.8) {
            let k = rng.gen_range(0..plane.len());
            plane.iter().nth(k).map(|(&t, &d)| (t, d))
        } else {
            None
        };
        let (n, d) = pick.unwrap_or_else(|| {
            let n = rng.gen_range(0..sim.mesh.n_vertices()) as u32;
            let normal = vertex_normal(&sim.mesh, n);
            let a = normalize(&cross(&normal, &[0.577, 0.577, 0.577]));
            let b = cross(&normal, &a);
            let th: f64 = rng.gen_range(0.0..std::f64::consts::PI);
            (
                n,
                [
                    a[0] * th.cos() + b[0] * th.sin(),
                    a[1] * th.cos() + b[1] * th.sin(),
                    a[2] * th.cos() + b[2] * th.sin(),
                ],
            )
        });
        let tag = CrackTag {
            set: 0,
            iteration: i as u32,
        };
        match crack_node(&mut sim.mesh, &mut sim.at, n, 1.0, d, &s, tag) {
            Event::Cracked { tips, .. } => {
                cracked += 1;
                plane.remove(&n);
                plane.extend(tips.into_iter().map(|t| (t, d)));
            }
            Event::NoOp => {
                plane.remove(&n);
            }
        }
        sim.at.dirty.clear();
        sim.at.touched.clear();
        if i % validate_every == 0 || i + 1 == events {
            if let Err(e) = sim.mesh.validate() {
                panic!("after event {i} (seed {seed}): {e}");
            }
        }
    }
    cracked
}

#[test]
fn tips_running_straight_on_never_stack_vertices() {
    for seed in 0..6 {
        let (v, f) = testing::grid_plane(16, 0.4, seed);
        let c = random_cracks_and_tips(&v, &f, 1500, seed, 25);
        assert!(c > 300, "most events crack: {c}");
    }
    let (v, f) = testing::icosphere(3);
    random_cracks_and_tips(&v, &f, 1500, 7, 25);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, .. ProptestConfig::default() })]
    #[test]
    fn random_events_and_straight_tips_leave_no_degenerate_face(seed in 0u64..1_000_000, n in 6usize..16, jitter in 0.0f64..0.6) {
        let (v, f) = testing::grid_plane(n, jitter, seed);
        random_cracks_and_tips(&v, &f, 400, seed, 20);
    }
}

#[test]
fn flipping_edges_keeps_the_mesh_valid_with_its_links_and_area() {
    let (v, f) = testing::grid_plane(5, 0.25, 3);
    let mut m = Mesh::from_triangles(&v, &f).unwrap().0;
    let a0 = m.total_area();
    // A crack first, so that some flipped quads have crack sides among their outer edges.
    let h = (0..m.n_halfedges() as u32)
        .find(|&h| !m.is_boundary(h) && !m.is_boundary_vertex(m.vert(h)))
        .unwrap();
    let tag = CrackTag {
        set: 0,
        iteration: 3,
    };
    m.crack_edges(&[h], tag, &mut NoObserver);
    let sides = |m: &Mesh| {
        (0..m.n_halfedges() as u32)
            .filter(|&h| m.is_crack(h))
            .count()
    };
    let (s0, nv, nf) = (sides(&m), m.n_vertices(), m.n_faces());
    let mut flipped = 0;
    for h in 0..m.n_halfedges() as u32 {
        if !m.can_flip_edge(h, 1e-6) {
            continue;
        }
        let (c, d) = (m.vert(prev(h)), m.vert(prev(m.twin(h))));
        m.flip_edge(h, &mut NoObserver);
        m.validate()
            .unwrap_or_else(|e| panic!("after flipping {h}: {e}"));
        assert_eq!((m.vert(h), m.head(h)), (d, c), "h is the new edge d→c");
        assert!(m.find_halfedge(c, d).is_some());
        flipped += 1;
    }
    assert!(flipped > 10, "{flipped}");
    assert_eq!((sides(&m), m.n_vertices(), m.n_faces()), (s0, nv, nf));
    assert!((0..m.n_halfedges() as u32)
        .filter(|&h| m.is_crack(h))
        .all(|h| m.tag(h) == tag));
    assert!(((m.total_area() - a0) / a0).abs() < 1e-12);
}

#[test]
fn edges_that_must_stay_are_not_flipped() {
    let mut m = square();
    // Outline edges and crack sides have no twin.
    let b = (0..m.n_halfedges() as u32)
        .find(|&h| m.is_boundary(h))
        .unwrap();
    assert!(!m.can_flip_edge(b, 0.0));
    // The 2×2 grid's diagonals flip (its quads are squares); a joint-marked edge does not.
    let h = (0..m.n_halfedges() as u32)
        .find(|&h| m.can_flip_edge(h, 0.0))
        .unwrap();
    m.set_joint(
        h,
        crackle_core::mesh::JointMark {
            mask: 1,
            iteration: 0,
        },
    );
    assert!(!m.can_flip_edge(h, 0.0));
    // Curved: no edge of an icosphere flips (the surface would change).
    let (v, f) = testing::icosphere(2);
    let s = Mesh::from_triangles(&v, &f).unwrap().0;
    assert!((0..s.n_halfedges() as u32).all(|h| !s.can_flip_edge(h, 0.0)));
    // A quad that is not convex at an end of the edge: (0,0) (2,0) (1,1) and (1,0.2) below.
    let v = vec![
        [0.0, 0.0, 0.0],
        [2.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [1.0, -0.2, 0.0],
        [-1.0, -3.0, 0.0],
    ];
    let q = Mesh::from_triangles(&v, &[[0, 1, 2], [1, 0, 3]]).unwrap().0;
    let h = (0..q.n_halfedges() as u32)
        .find(|&h| !q.is_boundary(h))
        .unwrap();
    assert!(
        q.can_flip_edge(h, 0.0),
        "convex: (0,0) (1,-0.2) (2,0) (1,1)"
    );
    let v2 = vec![
        [0.0, 0.0, 0.0],
        [2.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [2.5, -0.2, 0.0],
    ];
    let q = Mesh::from_triangles(&v2, &[[0, 1, 2], [1, 0, 3]])
        .unwrap()
        .0;
    let h = (0..q.n_halfedges() as u32)
        .find(|&h| !q.is_boundary(h))
        .unwrap();
    assert!(!q.can_flip_edge(h, 0.0), "reflex at (2,0)");
}
