"""Draft previews (issue #16): ``crackle.preview(mesh, preset, draft=True)`` is the same material
as the full preview, and what the caller states wins over the draft rule.

The full previews' statistics are not recomputed here (a full preview of mud costs ~1 s, of rock
~2 s): the reference values below are the means and the single-run standard deviations of
``crackle.analysis.network.analyze_network`` over the full previews of seeds 1-4, measured on
the preset's own mesh (docs/performance.md, "Draft previews"). A draft statistic passes when its
3-seed mean is within 3 standard errors of the difference of the two means, the draft's scatter
taken as the full's. The spacing is the exception: its seed scatter is ~1 %, and the draft's
spacing is 1-4 % off the full's on these presets (beyond the scatter: recorded in the docs), so
it is held to 5 %.
"""

import math

import pytest

from conftest import needs_core

#: full preview (draft=False), seeds 1-4: statistic -> (mean, single-run s.d.)
FULL = {
    "mud": {"T": (0.988, 0.0026), "corners": (4.08, 0.025), "spacing": (0.111, 0.00085)},
    "rock-crosscut": {"corners": (4.04, 0.016), "order": (0.0368, 0.0029), "spacing": (0.277, 0.00087)},
    "wood-grain": {"T": (1.0, 0.0), "spacing": (0.212, 0.0025)},
}
SEEDS = (1, 2, 3)


def _stats(preset):
    from crackle.analysis.network import analyze_network
    from crackle.api import simulation as api
    from crackle.config import presets

    mesh = api.as_mesh(presets.load(preset)["mesh"])
    rows = []
    for seed in SEEDS:
        s = analyze_network(api.preview(mesh, preset, seed=seed, draft=True))
        rows.append({"T": s["fractions"]["T"], "corners": s["cells"].get("corners_mean"),
                     "spacing": s["spacing_mean"], "order": s["orientation"]["order_cos2"]})
    return {k: sum(r[k] for r in rows) / len(rows) for k in rows[0] if rows[0][k] is not None}


@needs_core
@pytest.mark.parametrize("preset", sorted(FULL))
def test_a_draft_preview_has_the_full_previews_statistics(preset):
    draft = _stats(preset)
    for key, (mean, sd) in FULL[preset].items():
        if key == "spacing":
            assert abs(draft[key] / mean - 1) <= 0.05, (preset, key, draft[key], mean)
            continue
        tol = 3 * sd * math.sqrt(1 / 4 + 1 / len(SEEDS)) + 1e-9
        assert abs(draft[key] - mean) <= max(tol, 0.005), (preset, key, draft[key], mean, tol)


@needs_core
def test_the_draft_rule_compresses_the_schedule_and_coarsens():
    from crackle.api import simulation as api
    from crackle.config import params

    cfg = api._draft(params.resolve(preset="glaze"), {}, {})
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
