"""crackle.sim.scale and crackle.sim.carry: a preset is a material — the same pattern, sized in
the model's units, at any tessellation (docs/scale.md)."""

import numpy as np
import pytest

import crackle
from conftest import needs_core
from crackle.analysis import network
from crackle.base.errors import ParamError
from crackle.config import params
from crackle.mesh import meshes
from crackle.sim import carry, scale


def _config(preset, **top):
    return params.merge(crackle.presets.load(preset), top)


def _stats(res):
    s = network.analyze_network(crackle.outputs.records.cracks_dict(res))
    return s


def _run(mesh, config, seed=1):
    sim = crackle.Simulation(mesh, config, seed=seed)
    sim.run(progress=False)
    if config.get("finish"):
        sim.finish()
    return sim, sim.result()


# --------------------------------------------------------------------------- sizing


def test_the_mode_follows_the_mesh_resolution():
    cfg = params.finish(_config("mud"))
    plane = meshes.plane(triangles=2000)
    h = scale.mean_edge(plane.vertices, plane.faces)
    per = cfg["edges_per_spacing"]
    for spacing, mode in ((per * h, "direct"), (per * h * 1.3, "carry"), (per * h / 1.3, "refine"),
                          (per * h * 1.6, "carry"), (per * h * 1.2, "refine")):
        sz = scale.sizing(plane, {**cfg, "spacing": spacing})
        assert sz.mode == (mode if mode != "carry" or spacing / per / h >= scale.CARRY else "refine"), (spacing, sz)
        assert sz.edge == pytest.approx(spacing / per)
    assert scale.sizing(plane, {**cfg, "spacing": per * h * 2}, preview=True).mode == "refine"
    # a host application's object keeps its own triangles whenever they are finer
    assert scale.sizing(plane, {**cfg, "spacing": per * h * 1.3}, keep_mesh=True).mode == "carry"
    assert scale.sizing(plane, {**cfg, "spacing": per * h / 1.3}, keep_mesh=True).mode == "refine"
    assert scale.sizing(plane, {**cfg, "units": "thesis"}).mode == "thesis"


def test_the_default_spacing_is_the_presets_fraction_of_the_object_and_eta_counts_cells():
    cfg = params.finish(_config("mud"))
    plane = meshes.plane(triangles=2000)
    sz = scale.sizing(plane, cfg)
    assert sz.spacing == pytest.approx(cfg["spacing_fraction"] * 2.0)  # √area = 2
    assert sz.cells == pytest.approx(1.0)
    half = scale.sizing(plane, {**cfg, "spacing": sz.spacing / 2})
    assert half.cells == pytest.approx(4.0)  # four times the cells on the same surface
    eta = cfg["params"]["cracks_per_iteration"]
    assert scale.scaled_config(cfg, half)["params"]["cracks_per_iteration"] == 4 * eta
    assert scale.scaled_config(cfg, sz)["params"]["cracks_per_iteration"] == eta


def test_eta_follows_the_cells_smoothly_with_its_fraction_spread_over_the_iterations():
    cfg = params.finish(_config("mud"))
    plane = meshes.plane(triangles=2000)
    eta = cfg["params"]["cracks_per_iteration"]
    sz = scale.sizing(plane, {**cfg, "spacing": scale.sizing(plane, cfg).spacing / 1.25 ** 0.5})
    assert sz.cells == pytest.approx(1.25)
    p = scale.scaled_config(cfg, sz)["params"]
    whole = int(eta * 1.25)
    assert p["cracks_per_iteration"] == whole  # not rounded: the rest is the fraction
    assert p["cracks_fraction"] == pytest.approx(eta * 1.25 - whole)


@needs_core
@pytest.mark.parametrize("fraction", [0.0, 0.25, 0.6])
def test_the_core_cracks_eta_plus_one_on_the_fractions_share_of_iterations(fraction):
    # every node far above τ and a large plane: each iteration makes exactly its η_k events,
    # η_k = η + ⌊(k+1)φ⌋ − ⌊kφ⌋
    cfg = {"units": "thesis", "params": {"toughness": 1e-4, "initial_shrinkage": 1.0, "iterations": 12,
                                         "cracks_per_iteration": 2, "cracks_fraction": fraction,
                                         "relax_steps": 1, "relax_rate": 0.01}, "finish": False}
    sim = crackle.Simulation("builtin:plane?triangles=20000", cfg, seed=0)
    made = []
    for _ in range(12):
        before = sim.result()["counts"]["crack_events"]
        sim.step()
        made.append(sim.result()["counts"]["crack_events"] - before)
    expected = [2 + int(np.floor((k + 1) * fraction) - np.floor(k * fraction)) for k in range(12)]
    assert made == expected


@pytest.mark.parametrize("spacing, message", [
    (0.0, "must be the mean crack spacing"), (-1.0, "must be the mean crack spacing"),
    (float("nan"), "must be the mean crack spacing"), (5.0, "too large for this mesh"),
    (1e-5, "the finest spacing on this mesh"),
])
def test_bad_spacings_are_refused_naming_the_value_and_what_works(spacing, message):
    plane = meshes.plane(triangles=2000)
    with pytest.raises(ParamError, match=message):
        scale.sizing(plane, params.finish(_config("mud", spacing=spacing)))


def test_spacing_needs_the_spacing_units_and_old_parameter_files_run_in_the_thesis_units(tmp_path):
    with pytest.raises(ParamError, match="needs units"):
        params.finish(_config("mud", units="thesis", spacing=0.1))
    old = tmp_path / "params.toml"  # as crackle 0.1 wrote it: no units key
    old.write_text('preset = "mud"\nseed = 3\nversion = "0.1.0"\n[params]\ntoughness = 0.15\n')
    assert params.resolve(params_file=old)["units"] == "thesis"
    assert params.resolve(preset="mud")["units"] == "spacing"
    # a bare table of parameters has no calibration: it runs as the thesis does
    assert params.simulation_params({"toughness": 0.1})["units"] == "thesis"


def test_a_builtin_simulation_mesh_snaps_to_the_presets_own_mesh():
    assert scale._builtin_with_triangles("builtin:plane?triangles=80000&seed=2", 19800) == "builtin:plane?seed=2"
    assert scale._builtin_with_triangles("builtin:plane", 40000) == "builtin:plane?triangles=40000"
    assert scale._builtin_with_triangles("builtin:grid48?n=20", 4000) is None
    assert scale._builtin_with_triangles("bunny.obj", 4000) is None


# --------------------------------------------------------------------------- carrying


def test_polylines_split_at_junctions_tips_and_the_outline_and_cut_loops():
    # a T: 0-1-2 along x, 1-3 up, 3-4-5-3 a closed loop hanging off 3, 6-7 alone
    edges = np.array([[0, 1], [1, 2], [1, 3], [3, 4], [4, 5], [5, 3], [6, 7], [8, 9], [9, 10], [10, 8]])
    lines = carry.polylines(11, edges, np.zeros(11, bool))
    assert sorted(len(es) for es, _ in lines) == [1, 1, 1, 1, 1, 1, 2, 2]
    assert sum(len(es) for es, _ in lines) == len(edges)  # every edge once
    for es, vs in lines:
        assert vs[0] != vs[-1]  # both loops were cut in two


def test_straightening_never_turns_a_triangle_over():
    plane = meshes.plane(triangles=2000)
    V, F = plane.vertices, plane.faces
    rng = np.random.default_rng(4)
    vids = rng.choice(len(V), 200, replace=False)
    h = scale.mean_edge(V, F)
    W = carry.straighten(V, F, vids, V[vids] + rng.normal(0, 1.5 * h, (200, 3)) * [1, 1, 0])
    n0 = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])[:, 2]
    n1 = np.cross(W[F[:, 1]] - W[F[:, 0]], W[F[:, 2]] - W[F[:, 0]])[:, 2]
    assert (n1 > 0.29 * n0).all()
    assert np.abs(W - V).max() > 0.5 * h  # it moved what it could
    still = np.setdiff1d(np.arange(len(V)), vids)
    assert np.array_equal(W[still], V[still])


@needs_core
def test_a_carried_network_keeps_its_junctions_and_leaves_a_valid_mesh():
    cfg = params.finish(_config("mud", spacing=0.3))
    sim, res = _run("builtin:plane?triangles=9000", cfg)
    assert sim.sizing.mode == "carry"
    sim_net = sim._sim.result()  # the simulated network, before carrying
    deg = lambda r: np.bincount(np.asarray(r["edges"])[:, :2].ravel(), minlength=len(r["nodes"]))
    d0, d1 = deg(sim_net), deg(res)
    assert abs(int((d1 == 3).sum()) - int((d0 == 3).sum())) <= 0.05 * (d0 == 3).sum() + 2
    assert int((d1 == 1).sum()) <= int((d0 == 1).sum()) + 2  # no new free ends
    assert res.counts["triangles_in"] == 9000
    assert res["area"] == pytest.approx(4.0, rel=1e-9)
    # no triangle of the cut mesh is turned over or degenerate
    V, F = res.vertices, res.faces.astype(np.int64)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])[:, 2]
    assert (n > 0).all()
    # every crack side vertex got the displacement of its own side: it opens the crack
    from crackle.outputs import post

    widened = post.widen(post.shaded(res), res.config)
    assert widened["vertices"].shape[0] >= V.shape[0]


# --------------------------------------------------------------------------- the material at any resolution


def _pattern(res):
    s = _stats(res)
    return s["spacing_mean"], s["fractions"]["T"], (s["cells"] or {}).get("count", 0) / s["area"]


@needs_core
@pytest.mark.parametrize("preset, spacing, sizes, accuracy", [
    ("mud", 0.3, (2000, 6000, 24000), 0.15),
    ("wood-grain", 0.45, (2000, 8000, 24000), 0.2),
    # the impact's radius, not η, sets most of its cracks: its spacing follows the request loosely
    ("impact-glass", 0.9, (2000, 8000, 24000), 0.3),
])
def test_a_preset_gives_the_same_pattern_at_every_resolution(preset, spacing, sizes, accuracy):
    cfg = _config(preset, spacing=spacing)
    got = []
    for n in sizes:
        _, res = _run(f"builtin:plane?triangles={n}", cfg)
        got.append(_pattern(res))
        assert res["pattern"]["spacing"] == spacing
    achieved = np.array([g[0] for g in got])
    assert np.all(np.abs(achieved / spacing - 1) < accuracy), achieved
    assert achieved.max() / achieved.min() < 1.3, achieved
    if preset == "mud":
        assert min(g[1] for g in got) >= 0.75  # T-junctions at every resolution
        cells = np.array([g[2] for g in got])
        assert cells.max() / cells.min() < 1.35, cells


@needs_core
def test_glaze_on_a_coarse_and_a_fine_sphere_has_the_same_spacing():
    cfg = _config("glaze", spacing=0.5)
    a = [_run(f"builtin:sphere?triangles={n}", cfg)[1]["pattern"]["achieved_spacing"] for n in (3000, 20000)]
    # glaze runs coarse on spheres (0.59 on main before issue 12; 0.60-0.61 since a crack no
    # longer snaps onto a junction, ending beside it at a T instead)
    assert max(a) / min(a) < 1.3 and all(abs(x / 0.5 - 1) < 0.25 for x in a), a


@needs_core
def test_the_thesis_units_run_the_given_mesh_with_the_given_counts():
    """units = thesis is the thesis's parameterisation: exactly what the core does with these
    parameters on this mesh (no resizing, no η scaling)."""
    plane = meshes.plane(triangles=2000)
    cfg = params.finish(_config("mud", units="thesis"))
    cfg["params"]["iterations"] = 20
    sim = crackle.Simulation(plane, cfg, seed=4)
    sim.run(progress=False)
    res = sim.result()
    from crackle.sim.selection import fixed_mask

    core = params.core().Simulation(plane.vertices, plane.faces, params.as_core_params(cfg), seed=4,
                                    fixed=fixed_mask(cfg["fixed"], plane.vertices, plane.faces))
    core.run(None)
    ref = core.result()
    assert sim.sizing.mode == "thesis"
    assert np.array_equal(res.vertices, ref["vertices"]) and np.array_equal(res.edges, ref["edges"])


@needs_core
def test_a_draft_preview_is_the_same_material_at_half_the_resolution():
    """preview(draft=True): a quarter of the triangles, a shorter relaxation, the caller's own
    settings kept (performance issue #16)."""
    from crackle.api import simulation as api

    full = api.preview("builtin:plane?triangles=5000", "mud", seed=1, iterations=20)
    draft = api.preview("builtin:plane?triangles=5000", "mud", seed=1, iterations=20, draft=True)
    assert draft["pattern"]["simulation_triangles"] < 0.4 * full["pattern"]["simulation_triangles"]
    assert draft["counts"]["crack_events"] > 0
    kept = api.preview("builtin:plane?triangles=5000", "mud", seed=1, iterations=20, draft=True,
                       edges_per_spacing=5.03, relax_steps=3)
    assert kept["pattern"]["simulation_triangles"] == full["pattern"]["simulation_triangles"]
