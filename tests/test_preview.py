"""Draft previews (issue #16): ``crackle.preview(mesh, preset, draft=True)`` is the same material
as the full preview, and what the caller states wins over the draft rule.

The reference is the full preview (``draft=False``, unchanged by the draft rule) of seeds 1-4,
run here: a draft statistic passes when its 3-seed mean is within 3 standard errors of the
difference of the two means, the draft's scatter taken as the full's (at least a floor for a
statistic that hardly scatters). The spacing is the exception: its seed scatter is ~1 %, and the
draft's spacing is 1-4 % off the full's on these presets (beyond the scatter: recorded in
docs/performance.md, "Draft previews"), so it is held to 5 %.
"""

import math
import statistics

import pytest

from conftest import needs_core

#: presets and the statistics compared (the others are recorded in docs/performance.md)
COMPARED = {"mud": ("T", "corners", "spacing"), "rock-crosscut": ("corners", "order", "spacing"),
            "wood-grain": ("T", "spacing")}
SEEDS = (1, 2, 3)
FULL_SEEDS = (1, 2, 3, 4)
#: the least standard deviation assumed (T is exactly 1 on every wood-grain seed)
FLOOR = {"T": 0.002, "corners": 0.01, "order": 0.002}


def _stats(preset, seeds, draft):
    from crackle.analysis.network import analyze_network
    from crackle.api import simulation as api
    from crackle.config import presets

    mesh = api.as_mesh(presets.load(preset)["mesh"])
    rows = []
    for seed in seeds:
        s = analyze_network(api.preview(mesh, preset, seed=seed, draft=draft))
        rows.append({"T": s["fractions"]["T"], "corners": s["cells"].get("corners_mean"),
                     "spacing": s["spacing_mean"], "order": s["orientation"]["order_cos2"]})
    return rows


@needs_core
@pytest.mark.parametrize("preset", sorted(COMPARED))
def test_a_draft_preview_has_the_full_previews_statistics(preset):
    full = _stats(preset, FULL_SEEDS, False)
    draft = _stats(preset, SEEDS, True)
    for key in COMPARED[preset]:
        mean = statistics.fmean(r[key] for r in full)
        got = statistics.fmean(r[key] for r in draft)
        if key == "spacing":
            assert abs(got / mean - 1) <= 0.05, (preset, key, got, mean)
            continue
        sd = max(statistics.stdev(r[key] for r in full), FLOOR[key])
        tol = 3 * sd * math.sqrt(1 / len(FULL_SEEDS) + 1 / len(SEEDS))
        assert abs(got - mean) <= tol, (preset, key, got, mean, tol)


@needs_core
def test_a_glaze_draft_keeps_its_open_crazing():
    """glaze keeps its schedule in a draft (``draft_iterations = 0``): compressed into 30 batches
    of 13 × η its crack tips ran on to the next crack and every cell closed (0-2 free ends
    against the full preview's ~700); at the draft's coarser resolution about half remain."""
    from crackle.analysis.network import analyze_network
    from crackle.api import simulation as api
    from crackle.config import presets

    mesh = api.as_mesh(presets.load("glaze")["mesh"])
    full = analyze_network(api.preview(mesh, "glaze", seed=1))["junctions"]["free_ends"]
    draft = analyze_network(api.preview(mesh, "glaze", seed=1, draft=True))["junctions"]["free_ends"]
    assert full > 300 and draft >= 0.3 * full, (full, draft)


@needs_core
def test_the_draft_rule_compresses_the_schedule_and_coarsens():
    from crackle.api import simulation as api
    from crackle.config import params

    glaze = params.resolve(preset="glaze")
    assert glaze.pop("draft_iterations") == 0  # glaze keeps its schedule (the test above) ...
    assert api._draft(params.resolve(preset="glaze"), {}, {})["params"]["iterations"] == 400
    cfg = api._draft(glaze, {}, {})  # ... the rule's arithmetic, on its parameters without that
    p = cfg["params"]
    k = 400 / api.DRAFT_ITERATIONS
    ratio = cfg["edges_per_spacing"] / 3.83
    assert cfg["edges_per_spacing"] >= api.DRAFT_MIN_EDGES
    assert p["iterations"] == api.DRAFT_ITERATIONS
    assert p["cracks_per_iteration"] + p["cracks_fraction"] == pytest.approx(10 * k * ratio, rel=1e-6)
    assert p["shrinkage_rate"] == pytest.approx(0.01 * k)
    assert p["relax_steps"] * p["relax_rate"] == pytest.approx(6 * 0.05 * ratio ** api.DRAFT_RELAX_RES * k)
    assert p["relax_rate"] <= max(0.05, api.DRAFT_MAX_RATE) + 1e-12
    # a stage's `after` and its own relaxation follow the compressed schedule
    img = api._draft(params.resolve(preset="image-stress"), {}, {})
    assert img["stages"][0]["after"] == round(250 / (400 / api.DRAFT_ITERATIONS))
    assert {"relax_steps", "relax_rate", "propagation"} <= set(img["stages"][0]["params"])


@needs_core
def test_what_the_caller_states_wins_over_the_draft_rule():
    from crackle.api import simulation as api
    from crackle.config import params

    stated = {"iterations": 12, "cracks_per_iteration": 5, "relax_steps": 4, "relax_rate": 0.02, "shrinkage_rate": 0.003}
    base = params.resolve(preset="glaze")
    base["params"].update(stated)  # as preview() merges them before the rule
    cfg = api._draft(base, stated, {"edges_per_spacing": 3.83})
    assert cfg["edges_per_spacing"] == 3.83
    for key, value in stated.items():
        assert cfg["params"][key] == value, key
    # end to end: the stated iterations and resolution reach the simulation
    full = api.preview("builtin:plane?triangles=5000", "mud", seed=1, iterations=9)
    kept = api.preview("builtin:plane?triangles=5000", "mud", seed=1, draft=True, iterations=9,
                       edges_per_spacing=5.06, relax_steps=3, relax_rate=0.075, cracks_per_iteration=22)
    assert kept["counts"]["iterations"] == 9
    assert kept["pattern"]["simulation_triangles"] == full["pattern"]["simulation_triangles"]
    assert kept["counts"]["crack_events"] == full["counts"]["crack_events"]


@needs_core
def test_a_full_preview_ignores_the_draft_rule():
    from crackle.api import simulation as api

    a = api.preview("builtin:plane?triangles=5000", "mud", seed=3, iterations=6)
    b = api.preview("builtin:plane?triangles=5000", "mud", seed=3, iterations=6, draft=False)
    d = api.preview("builtin:plane?triangles=5000", "mud", seed=3, draft=True)
    assert a["counts"] == b["counts"]
    assert d["counts"]["iterations"] <= api.DRAFT_ITERATIONS


@needs_core
def test_previews_reuse_the_set_up_of_the_same_mesh_and_only_of_it():
    """What a slider's previews share (crackle.base.memo: the mesh's measures, its fixed
    vertices, where its faces lie) gives the same result as computing it afresh, and a mesh
    changed in place is a new mesh, not a stale hit."""
    import numpy as np

    from crackle.api import simulation as api
    from crackle.mesh import surface
    from crackle.sim import driver, scale

    def fresh():
        for memo in (scale._MEASURES, scale._BUILTINS, scale._REMESHED, api._FIXED, driver._SURFACES):
            memo.clear()

    mesh = api.as_mesh("builtin:plane")  # as a user's mesh, finer than a draft: remeshed
    V, F = np.array(mesh.vertices), np.array(mesh.faces)
    fresh()
    a = api.preview((V, F), "wood-end", seed=4, draft=True)  # a heuristic preset: the driver's surface
    b = api.preview((V, F), "wood-end", seed=4, draft=True)  # kept set-up
    assert a["counts"] == b["counts"]
    assert np.array_equal(a["vertices"], b["vertices"]) and np.array_equal(a["faces"], b["faces"])
    assert len(scale._REMESHED._kept) == 1  # (V, F) is no built-in: remeshed once, for both
    s1 = api.preview((V, F), "mud", seed=1, draft=True)["pattern"]["spacing"]
    V *= 2.0  # the same arrays, changed in place: a surface four times the area
    s2 = api.preview((V, F), "mud", seed=1, draft=True)["pattern"]["spacing"]
    assert s2 == pytest.approx(2 * s1, rel=1e-9)
    kept = next(iter(driver._SURFACES._kept.values()))
    assert isinstance(kept, surface.InputSurface) and not np.shares_memory(kept.V, V)



def test_a_memo_keeps_small_values_read_only_and_not_large_ones():
    """A kept value is shared, so its arrays are read-only; one over max_bytes of arrays is handed
    back but not kept (a long-lived process would hold it for good)."""
    import numpy as np

    from crackle.base.memo import Memo

    memo = Memo(2, max_bytes=1000)
    small = memo.get("small", lambda: (np.zeros(10), 1.5))
    assert not small[0].flags.writeable and memo.get("small", lambda: None) is small
    big = memo.get("big", lambda: np.zeros(1000))
    assert big.flags.writeable and memo.get("big", lambda: "made again") == "made again"
