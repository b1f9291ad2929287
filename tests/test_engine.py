"""The engine end to end on the built-in plane: the thesis's §8.2 trends, the mud look, mesh
quality after cracking. Each compares runs measured on the crack network, never stored output."""

import numpy as np
import pytest

import crackle
from crackle.mesh import meshes
from crackle.config import presets

from conftest import needs_core
from netstats import measures

pytestmark = needs_core


@pytest.fixture(scope="module")
def plane():
    return meshes.plane()  # 19,602 triangles like the thesis's planes


def run(mesh, params, seed=1):
    sim = crackle.Simulation(mesh, params, seed=seed)
    sim.run(progress=False)
    sim.validate()
    return sim.result()


# Fig. 8.14's fixed parameters (N = 150, η = 3, R = 7, Δt = 0.005, initial c = 0.5, c = 0, α = 0.75).
FIG_8_14 = dict(iterations=150, cracks_per_iteration=3, relax_steps=7, relax_rate=0.005,
                initial_shrinkage=0.5, shrinkage_rate=0.0, propagation=0.75)


def test_fig_8_14_toughness_pins_the_units(plane):
    """τ 0.05 → 0.25: more jagged cracks (shorter runs between junctions, more turning);
    τ = 0.5 exceeds the stress: no cracks (docs/thesis-notes.md, "Simulation units (mean edge 0.75)")."""
    low = measures(run(plane, dict(FIG_8_14, toughness=0.05)))
    high = measures(run(plane, dict(FIG_8_14, toughness=0.25)))
    none = measures(run(plane, dict(FIG_8_14, toughness=0.5)))
    assert low["edges"] > 200 and high["edges"] > 200
    assert high["segment_edges"] < 0.6 * low["segment_edges"], (low, high)
    assert high["turning_deg"] > low["turning_deg"], (low, high)
    assert none["edges"] == 0


def test_fig_8_15_more_iterations_more_cracks(plane):
    p = dict(toughness=0.05, cracks_per_iteration=3, relax_steps=7, relax_rate=0.009,
             initial_shrinkage=0.15, shrinkage_rate=0.001, propagation=0.95)
    short = measures(run(plane, dict(p, iterations=120)))
    long = measures(run(plane, dict(p, iterations=360)))
    assert long["edges"] > 2 * short["edges"], (short, long)


def test_figs_8_23_24_larger_alpha_longer_straighter_cracks(plane):
    p = dict(toughness=0.05, iterations=150, cracks_per_iteration=3, relax_steps=7, relax_rate=0.005,
             initial_shrinkage=0.5, shrinkage_rate=0.1, shrinkage_noise=0.1, stress_noise=0.11)
    a0 = measures(run(plane, dict(p, propagation=0.0)))
    a9 = measures(run(plane, dict(p, propagation=0.9)))
    assert a9["segment_edges"] > 5 * a0["segment_edges"], (a0, a9)
    assert a9["turning_deg"] < a0["turning_deg"], (a0, a9)


@pytest.fixture(scope="module")
def mud():
    cfg = presets.load("mud")
    return run(cfg["mesh"], cfg, seed=0)


def test_mud_fills_the_plane_with_cells_meeting_at_t_junctions(mud):
    from crackle.analysis.network import analyze_network

    s = analyze_network(mud)
    assert mud["counts"]["crack_events"] > 2000
    assert s["cells"]["count"] > 60, s["cells"]
    assert s["fractions"]["T"] > 0.8, s["fractions"]
    assert 3.5 < s["cells"]["corners_mean"] < 5.5, s["cells"]
    # isotropic: no direction preferred (the lattice bias of Figs. 4.17-4.19 would show here)
    assert abs(s["orientation"]["order_cos2"]) < 0.15, s["orientation"]


def test_mud_keeps_slivers_rare(mud):
    """After a full mud run fewer than 0.5% of triangles have an angle below 10° (measured:
    0.14% on seed 0); the β clamp (eq. 5.4) handles those."""
    q = meshes.quality(mud["vertices"], mud["faces"].astype(np.int64))
    assert q["share_below_10"] < 0.005, q
    assert q["min_angle_deg"] > 0.5, q


def test_mud_conserves_area_and_splits_only_along_cracks(mud, plane):
    assert mud["area"] == pytest.approx(4.0, rel=1e-9)
    # every crack side is a boundary edge of the output mesh, and both sides share origins
    f = mud["faces"].astype(np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    boundary = {tuple(x) for x in e[cnt[inv.ravel()] == 1]}
    sides = mud["crack_sides"]
    assert all((int(a), int(b)) in boundary for a, b in sides[:, :2])
    o = mud["origin"]
    pairs = {(int(o[a]), int(o[b])) for a, b in sides[:, :2]}
    assert all((b, a) in pairs for a, b in pairs), "each side has a mate running the other way"
    assert len(mud["edges"]) * 2 == len(sides)


def test_seed_changes_mud_and_repeats_exactly(plane):
    cfg = presets.load("mud")
    small = meshes.plane(triangles=4000)
    a = run(small, cfg, seed=3)
    b = run(small, cfg, seed=3)
    c = run(small, cfg, seed=4)
    assert np.array_equal(a["edges"], b["edges"]) and np.array_equal(a["face_stress"], b["face_stress"])
    assert not np.array_equal(a["edges"], c["edges"])


def test_same_seed_same_ply_bytes_with_one_and_two_threads(tmp_path):
    cfg = presets.load("mud")
    mesh = meshes.plane(triangles=4000)
    out = []
    for threads in (1, 2):
        sim = crackle.Simulation(mesh, cfg, seed=5, threads=threads)
        sim.run(progress=False)
        d = tmp_path / f"t{threads}"
        sim.result().save(d)
        out.append((d / "cracked.ply").read_bytes())
    assert len(out[0]) > 10000 and out[0] == out[1]
