//! Carrying a crack network onto another mesh (docs/scale.md): edge paths traced along
//! segments, then cut with the joint-set surgery. The cut mesh must stay valid, every carried
//! edge must become a crack, and a path from outline to outline must cut the surface in two.

use crackle_core::mesh::trace::trace_segments;
use crackle_core::{testing, Params, Simulation};
use rand::{Rng, SeedableRng};

fn plane(n: usize, seed: u64) -> (Vec<[f64; 3]>, Vec<[u32; 3]>, Simulation) {
    let (v, f) = testing::grid_plane(n, 0.6, seed);
    let mut p = Params::default();
    p.iterations = 0;
    let sim = Simulation::new(&v, &f, p, seed, None, 1).unwrap();
    // trace on the simulation's own (reordered) arrays, in simulation units
    let pos = sim.mesh.pos.clone();
    let tris = (0..sim.mesh.n_faces() as u32)
        .map(|t| [0, 1, 2].map(|k| sim.mesh.vert(3 * t + k)))
        .collect();
    (pos, tris, sim)
}

fn pairs(paths: &[Vec<u32>]) -> Vec<[u32; 2]> {
    let mut out: Vec<[u32; 2]> = paths
        .iter()
        .flat_map(|p| p.windows(2).map(|w| [w[0].min(w[1]), w[0].max(w[1])]))
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}

/// Faces connected through non-crack edges: the number of pieces.
fn pieces(sim: &Simulation) -> usize {
    let m = &sim.mesh;
    let nf = m.n_faces();
    let mut seen = vec![false; nf];
    let mut count = 0;
    for s in 0..nf {
        if seen[s] {
            continue;
        }
        count += 1;
        let mut stack = vec![s];
        seen[s] = true;
        while let Some(t) = stack.pop() {
            for k in 0..3 {
                let o = m.twin(3 * t as u32 + k);
                if o != crackle_core::mesh::NONE {
                    let u = (o / 3) as usize;
                    if !seen[u] {
                        seen[u] = true;
                        stack.push(u);
                    }
                }
            }
        }
    }
    count
}

#[test]
fn a_path_across_the_plane_cuts_it_in_two() {
    let (pos, tris, mut sim) = plane(24, 3);
    // the vertices nearest (-1, 0.1) and (1, -0.2): both on the outline
    let near = |x: f64, y: f64| {
        (0..pos.len() as u32)
            .min_by(|&a, &b| {
                let d = |v: u32| {
                    (pos[v as usize][0] / sim.scale - x).hypot(pos[v as usize][1] / sim.scale - y)
                };
                d(a).total_cmp(&d(b))
            })
            .unwrap()
    };
    let (a, b) = (near(-1.0, 0.1), near(1.0, -0.2));
    let path = &trace_segments(&pos, &tris, &[[a, b]], &[])[0];
    assert!(path.len() > 20, "the path crosses the plane");
    let p = pairs(&[path.clone()]);
    let n = p.len();
    let cut = sim.carry_cracks(&p, &vec![1; n], &vec![7; n]).unwrap();
    assert_eq!(cut, n);
    sim.mesh.validate().unwrap();
    assert_eq!(pieces(&sim), 2);
    let res = sim.result();
    assert_eq!(res.edges.len(), n);
    assert!(res.edges.iter().all(|e| e[3] == 7));
}

#[test]
fn random_carried_networks_keep_the_mesh_valid_and_conserve_area() {
    for seed in 0..6u64 {
        let (pos, tris, mut sim) = plane(20, seed);
        let area0 = sim.mesh.total_area();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let nv = pos.len() as u32;
        let segs: Vec<[u32; 2]> = (0..12)
            .map(|_| [rng.gen_range(0..nv), rng.gen_range(0..nv)])
            .collect();
        let paths = trace_segments(&pos, &tris, &segs, &[]);
        let p = pairs(&paths);
        let n = p.len();
        sim.carry_cracks(&p, &vec![1; n], &vec![0; n]).unwrap();
        sim.mesh.validate().unwrap();
        assert!((sim.mesh.total_area() - area0).abs() < 1e-9 * area0);
        // every interior carried edge is now a crack: the network has them all
        let res = sim.result();
        assert!(res.edges.len() <= n && res.edges.len() + 4 * 12 >= n);
    }
}

#[test]
fn an_edge_that_is_not_in_the_mesh_is_refused() {
    let (_, _, mut sim) = plane(6, 1);
    let err = sim.carry_cracks(&[[0, 0]], &[1], &[0]).unwrap_err();
    assert!(err.to_string().contains("not an edge"), "{err}");
}
