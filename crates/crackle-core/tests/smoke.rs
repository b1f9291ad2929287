use crackle_core::{testing, Params, Simulation};

#[test]
fn mud_on_grid_runs_and_stays_valid() {
    let (v, f) = testing::grid_plane(40, 0.4, 1);
    let mut p = Params::default();
    p.toughness = 0.1;
    p.initial_shrinkage = 0.5;
    p.iterations = 60;
    p.cracks_per_iteration = 6;
    p.relax_rate = 0.05;
    p.propagation = 0.85;
    let mut sim = Simulation::new(&v, &f, p, 3, None, 1).unwrap();
    let a0 = sim.mesh.total_area();
    sim.run(|_, _| {}).unwrap();
    sim.mesh.validate().unwrap();
    let r = sim.result();
    println!("{:?} dt_stab={}", r.counts, r.stability_dt);
    assert!(r.counts["crack_events"] > 50);
    assert!(((sim.mesh.total_area() - a0) / a0).abs() < 1e-9);
}
