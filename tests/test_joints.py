"""Joint sets (thesis Chapter 7, crackle.joints): the rock-crosscut preset, crossings versus
T-junctions measured on the network, widening of every set, the [[sets]] format, and
reproducibility from params.toml."""

import crackle.outputs.ply
import json

import numpy as np
import pytest

from crackle.base.errors import CrackleError
from crackle.sim import joints
from crackle.config import params as P


from conftest import needs_core


pytestmark = needs_core

SMALL = "builtin:plane?triangles=4000"


def run(preset, *sets, mesh=None, seed=0):
    import crackle

    cfg = P.resolve(preset=preset, sets=list(sets))
    sim = crackle.Simulation(mesh or cfg["mesh"], cfg, seed=seed)
    sim.run(progress=False)
    sim.validate()
    return sim, sim.result()


@pytest.fixture(scope="module")
def crosscut():
    return run("rock-crosscut")


def opening(result, s):
    """Share of the side vertices of set ``s`` whose displacement points away from the crack
    (into their own face), over those that moved, and the number that did not move."""
    v = np.asarray(result["vertices"])
    f = np.asarray(result["faces"], dtype=np.int64)
    d = np.asarray(result["displacement"])
    sides = np.asarray(result["crack_sides"], dtype=np.int64)
    third = {}
    for a, b, c in f.tolist():
        third[(a, b)], third[(b, c)], third[(c, a)] = c, a, b
    good = moved = still = 0
    for a, b, _, _ in sides[sides[:, 2] == s].tolist():
        c = third.get((a, b), third.get((b, a)))
        e = v[b] - v[a]
        e /= np.linalg.norm(e)
        w = v[c] - v[a]
        w -= e * (w @ e)
        for x in (a, b):
            if np.linalg.norm(d[x]) == 0:
                still += 1
            else:
                moved += 1
                good += d[x] @ w > 0
    return good / max(moved, 1), still


def test_rock_crosscut_sets_cross_and_rock_interacting_sets_end_on_each_other(crosscut):
    _, r = crosscut
    cc = joints.junctions(r)
    assert cc["junctions"] >= 20, cc
    assert cc["crossing_fraction"] > 0.7, cc  # measured 0.95 (53 of 56; seeds 0-4: 0.91-0.98)
    # the same two sets, the second running on the cracked mesh: it ends on the first
    _, ri = run("rock-crosscut", "sets.0.cross=false")
    it = joints.junctions(ri)
    assert it["junctions"] >= 20, it
    assert it["crossing_fraction"] < 0.1, it  # measured 0.05 (6 of 119; seeds 0-4: 0.03-0.06)
    assert it["tees"] > 0.8 * it["junctions"], it


def test_rock_interacting_preset_makes_t_junctions():
    from crackle.config import presets

    if "rock-interacting" not in presets.names():
        pytest.skip("no rock-interacting preset")
    cfg = P.resolve(preset="rock-interacting")
    if cfg.get("sets"):
        _, r = run("rock-interacting")
        j = joints.junctions(r)
    else:  # two stages of one simulation: label the edges by time
        _, r = run("rock-interacting")
        j = joints.junctions(r, by_iteration=int(cfg["stages"][0]["after"]))
    assert j["junctions"] >= 20, j
    assert j["crossing_fraction"] < 0.15, j  # measured 0.04 (5 of 113; seeds 0-4: 0.02-0.04)


def test_both_sets_widen_and_every_crack_vertex_moves(crosscut):
    from crackle.outputs import post

    _, r = crosscut
    sides = np.asarray(r["crack_sides"])
    assert set(np.unique(sides[:, 2])) == {0, 1}
    for s in (0, 1):
        frac, still = opening(r, s)
        assert frac > 0.95, (s, frac)  # measured 0.99 for both sets
        assert still == 0, f"{still} vertices on set {s}'s cracks have no displacement"
    w = post.widen(r, r.config)
    off = np.linalg.norm(w["offset"][: w["n_top"]], axis=1)
    on_crack = post.crack_vertex_mask(r)
    assert (off[on_crack] > 0).mean() > 0.99
    # crossings have four distinct corners after widening (Fig. 7.6)
    e = np.asarray(r["edges"], dtype=np.int64)
    origin = np.asarray(r["origin"])
    deg = np.bincount(e[:, :2].ravel(), minlength=len(r["nodes"]))
    sets_at = {}
    for a, b, s, _ in e.tolist():
        sets_at.setdefault(a, set()).add(s)
        sets_at.setdefault(b, set()).add(s)
    crossing = [n for n in range(len(deg)) if deg[n] == 4 and len(sets_at.get(n, ())) == 2]
    top = w["vertices"][: w["n_top"]]
    four = 0
    for n in crossing:
        copies = np.flatnonzero(origin == n)
        if len(copies) == 4 and len(np.unique(np.round(top[copies], 9), axis=0)) == 4:
            four += 1
    assert four > 0.9 * len(crossing), (four, len(crossing))


def test_result_carries_sets_and_bitmasks(crosscut):
    _, r = crosscut
    e = np.asarray(r["edges"])
    m = np.asarray(r["edge_sets"])
    assert len(m) == len(e) and len(r["side_sets"]) == len(r["crack_sides"])
    assert (m & (1 << e[:, 2]) != 0).all()
    lowest = np.array([(int(x) & -int(x)).bit_length() - 1 for x in m])
    assert (lowest == e[:, 2]).all(), "set column is the lowest set of the mask"
    assert r.counts["iterations"] == 300  # both sets' iterations, counted on


def test_outputs_record_each_edges_set_and_params_toml_reruns_exactly(tmp_path):
    from typer.testing import CliRunner

    import crackle.cli.main as cli

    runner = CliRunner()
    args = ["run", SMALL, "--preset", "rock-crosscut", "--set", "iterations=40", "--seed", "3"]
    a = runner.invoke(cli.app, args + ["--out", str(tmp_path / "a")])
    assert a.exit_code == 0, a.output
    b = runner.invoke(cli.app, ["run", "--params", str(tmp_path / "a" / "params.toml"), "--out", str(tmp_path / "b")])
    assert b.exit_code == 0, b.output
    for name in ("cracks.json", "cracked.ply", "widened.ply", "params.toml"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    cj = json.loads((tmp_path / "a" / "cracks.json").read_text())
    assert {row[2] for row in cj["edges"]} == {0, 1}
    ply = crackle.outputs.ply.read_ply(tmp_path / "a" / "cracked.ply")
    assert set(np.unique(ply["crack_edge"]["set"])) == {0, 1}
    saved = P.read_toml(tmp_path / "a" / "params.toml")
    assert saved["sets"][0]["cross"] is True
    assert saved["sets"][0]["stress"][0]["direction"] == [0, 1, 0]


def test_three_sets_any_mix_of_crossing_and_ending():
    import crackle

    cfg = P.resolve(preset="rock-crosscut", sets=["iterations=30", "mesh=" + SMALL])
    cfg["sets"] = [
        {"cross": True, "stress": [{"kind": "direction", "direction": [0, 1, 0], "amount": 0.6}]},
        {"cross": False, "params": {"iterations": 20},
         "stress": [{"kind": "direction", "direction": [1, 1, 0], "amount": 0.6}]},
    ]
    sim = crackle.Simulation(SMALL, cfg, seed=1)
    sim.run(progress=False)
    sim.validate()
    r = sim.result()
    assert set(np.unique(np.asarray(r["edges"])[:, 2])) == {0, 1, 2}
    assert r.counts["iterations"] <= 80
    assert sim.done


def test_sets_tables_are_checked():
    cfg = P.resolve(preset="rock-crosscut")
    cfg["sets"] = [{"crss": True}]
    with pytest.raises(CrackleError, match="did you mean 'cross'"):
        joints.check_sets(cfg)
    cfg["sets"] = [{"params": {"tougness": 0.1}}]
    with pytest.raises(CrackleError, match="toughness"):
        joints.check_sets(cfg)
    cfg["sets"] = [{"cross": "yes"}]
    with pytest.raises(CrackleError, match="true or false"):
        joints.check_sets(cfg)
    cfg["sets"] = [{"stress": [{"kind": "directoin"}]}]
    with pytest.raises(CrackleError):
        joints.check_sets(cfg)
    cfg["sets"] = [{}] * 32
    with pytest.raises(CrackleError, match="at most 32"):
        joints.check_sets(cfg)


def test_finishing_the_last_set_passes_through_the_earlier_ones():
    import crackle

    cfg = P.resolve(preset="rock-crosscut", sets=["iterations=40", "mesh=" + SMALL, "stress_noise=0.05"])
    sim = crackle.Simulation(SMALL, cfg, seed=2)
    sim.run(progress=False)
    before = sim._sim.result()  # merged: set 0 closed
    sim.finish()
    sim.validate()
    r = sim.result()
    assert len(r["tips"]) == 0 or len(r["tips"]) < len(before["tips"])
    e = np.asarray(r["edges"])
    assert len(e) > len(before["edges"])
    assert set(np.unique(e[:, 2])) == {0, 1}
    assert len(r["crack_sides"]) == 2 * len(e), "every set re-opened"
    # the same with finish = true on the set: identical
    cfg2 = P.resolve(preset="rock-crosscut", sets=["iterations=40", "mesh=" + SMALL, "stress_noise=0.05",
                                                   "sets.0.finish=true"])
    sim2 = crackle.Simulation(SMALL, cfg2, seed=2)
    sim2.run(progress=False)
    r2 = sim2.result()
    assert np.array_equal(np.asarray(r2["edges"]), e)
