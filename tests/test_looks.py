"""The presets' looks, measured on the crack network (never against a stored output): each
heuristic must make the pattern its thesis figure shows. Smaller meshes than the presets' own
where the measure allows, to keep the suite fast."""

import crackle.mesh.curvature
import crackle.mesh.surface
import crackle.sim.driver
import crackle.sim.images
import numpy as np
import pytest

import crackle
from crackle.config import params
from crackle.config import presets

from lookstats import length_by, node_degrees, pieces, radial_cos, weighted_abs_cos
from conftest import needs_core
from netstats import chains

pytestmark = needs_core


def run(name, *sets, seed=0):
    cfg = params.resolve(preset=name, sets=list(sets))
    sim = crackle.Simulation(cfg["mesh"], cfg, seed=seed)
    sim.run(progress=False)
    sim.validate()
    return sim.result(), sim


def test_every_preset_names_a_figure_and_a_mesh():
    names = presets.names()
    for want in ("mud", "mud-jagged", "glaze-teacup", "glaze", "crackle-glass", "wood-grain", "wood-end",
                 "impact-glass", "rock-interacting", "curvature-directions", "curvature-concentration",
                 "expanding", "image-stress"):
        assert want in names
        raw = presets.raw(want)
        assert raw["figure"].startswith("Fig") and raw["mesh"].startswith("builtin:")
        crackle.sim.driver.plan(presets.load(want))  # its heuristics check


def test_wood_grain_cracks_run_along_the_grain():
    res, _ = run("wood-grain", "mesh=builtin:plane?triangles=8000")
    _, d, lens, _ = pieces(res)
    assert lens.sum() > 20.0
    assert weighted_abs_cos(d, lens, [0, 1, 0]) >= 0.9
    # the same measure on mud (no direction) is far from it: the test can tell
    mud, _ = run("mud", "mesh=builtin:plane?triangles=8000")
    _, d2, l2, _ = pieces(mud)
    assert weighted_abs_cos(d2, l2, [0, 1, 0]) < 0.75


def test_wood_end_cracks_are_radial():
    res, _ = run("wood-end", "mesh=builtin:plane?triangles=8000")
    m, d, lens, _ = pieces(res)
    assert lens.sum() > 10.0
    c = radial_cos(m, d)
    assert np.sum(c * lens) / lens.sum() >= 0.9


def test_impact_radial_cracks_first_concentric_later():
    res, _ = run("impact-glass", "mesh=builtin:plane?triangles=8000")
    m, d, lens, it = pieces(res)
    c = radial_cos(m, d)
    early = it <= np.quantile(it, 0.25)
    late = it > np.quantile(it, 0.5)
    assert np.sum(c[early] * lens[early]) / lens[early].sum() >= 0.85  # radial
    concentric = late & (c < 0.5)
    assert lens[concentric].sum() >= 0.3 * lens[late].sum()
    assert lens[early & (c < 0.5)].sum() < 0.1 * lens[early].sum()
    # nothing beyond the impact radius (0.9): the falloff reaches zero there
    assert np.linalg.norm(m[:, :2], axis=1).max() < 1.0


def test_rock_second_set_ends_on_the_first():
    res, _ = run("rock-interacting", "mesh=builtin:plane?triangles=8000")
    after = presets.load("rock-interacting")["stages"][0]["after"]
    e = np.asarray(res.edges, dtype=np.int64)
    first, second = e[e[:, 3] < after], e[e[:, 3] >= after]
    assert len(first) > 100 and len(second) > 100
    _, d, lens, it = pieces(res)
    assert weighted_abs_cos(d[it < after], lens[it < after], [1, 0, 0]) > 0.9  # horizontal set
    assert weighted_abs_cos(d[it >= after], lens[it >= after], [0, 1, 0]) > 0.9  # then vertical
    d1, d2 = node_degrees(first), node_degrees(second)
    outline = {int(o) for lp in res.outline for o in lp}
    meet = [n for n in set(d1) & set(d2) if n not in outline]
    tees = sum(1 for n in meet if d1[n] >= 2 and d2[n] == 1)
    crossings = sum(1 for n in meet if d1[n] >= 2 and d2[n] >= 2)
    assert tees >= 30
    assert crossings <= 0.1 * tees


def test_expanding_torus_has_no_crack_where_it_is_not_convex():
    res, _ = run("expanding", "mesh=builtin:torus?triangles=6000")
    L, mid = length_by(res, None)
    rho = np.hypot(mid[:, 0], mid[:, 1])
    assert L.sum() > 10.0
    assert L[rho < 1.0].sum() == 0.0  # the inner half (R = 1): negative Gaussian curvature


def _density_ratio(res, sim, per_face_measure):
    """Crack length per area on the faces with the top 30% of a measure over the bottom 30%."""
    S = crackle.mesh.surface.InputSurface(sim.mesh.vertices, sim.mesh.faces)
    m = per_face_measure(S)
    L, mid = length_by(res, None)
    f, _ = S.locate(mid)
    hi, lo = m >= np.quantile(m, 0.7), m <= np.quantile(m, 0.3)
    return (L[hi[f]].sum() / S.areas[hi].sum()) / max(L[lo[f]].sum() / S.areas[lo].sum(), 1e-12)


def test_curvature_concentration_cracks_where_the_measure_is_high():
    def measure(S):
        return crackle.mesh.curvature.curvature_measure(S.K, S.normals, "sum_squares")

    mesh = "mesh=builtin:torus?r=0.5&triangles=8000"
    res, sim = run("curvature-concentration", mesh)
    assert len(res.edges) > 100
    assert _density_ratio(res, sim, measure) >= 2.5
    plain, sim2 = run("curvature-concentration", mesh, "stress=[]")  # the same without the scale
    assert _density_ratio(plain, sim2, measure) < 1.5


def test_image_stress_crack_density_follows_darkness():
    res, sim = run("image-stress", "mesh=builtin:plane?triangles=30000")
    after = presets.load("image-stress")["stages"][0]["after"]
    img = crackle.sim.images.load_image("builtin:letters")
    S = crackle.mesh.surface.InputSurface(sim.mesh.vertices, sim.mesh.faces)
    allf = np.arange(len(S.F))
    dark = 1.0 - crackle.sim.images.sample_image(img, S.uv_at(allf, np.full((len(allf), 3), 1 / 3), "auto"))
    L, mid = length_by(res, None)
    it = np.asarray(res.edges)[:, 3]
    f, _ = S.locate(mid)

    def density(sel, region):
        return L[sel & region[f]].sum() / S.areas[region].sum()

    first = it < after
    assert density(first, dark > 0.5) > 5 * density(first, dark < 0.5)  # the letters crack first
    # the second stage cracks the ground around them
    assert density(~first, (dark < 0.05)) > 0.0


def test_glaze_teacup_cracks_meet_the_fixed_base_at_right_angles():
    res, _ = run("glaze-teacup", "mesh=builtin:teacup?triangles=12000")
    nodes = np.asarray(res.nodes)
    e = np.asarray(res.edges, dtype=np.int64)
    outline = {int(o) for lp in res.outline for o in lp}
    assert all(abs(nodes[o, 2]) < 1e-9 for o in outline)  # the outline is the foot ring
    angles = []
    for path in chains(e, outline):
        for end, inner in ((path[0], path[1:4]), (path[-1], path[-2:-5:-1])):
            if end in outline and len(inner):
                d = nodes[inner[-1]] - nodes[end]
                d /= np.linalg.norm(d)
                t = np.array([-nodes[end, 1], nodes[end, 0], 0.0])
                t /= np.linalg.norm(t)
                angles.append(np.degrees(np.arccos(min(1.0, abs(d @ t)))))
    angles = np.array(angles)
    assert len(angles) >= 15
    assert angles.mean() >= 57.0  # random directions would give 45
    assert (angles > 45.0).mean() >= 0.75


def test_curvature_directions_crack_along_the_cylinder():
    res, _ = run("curvature-directions", "mesh=builtin:cylinder?triangles=6000")
    _, d, lens, _ = pieces(res)
    assert lens.sum() > 10.0
    assert weighted_abs_cos(d, lens, [0, 0, 1]) >= 0.85


@pytest.mark.parametrize("name", presets.names())
def test_any_preset_runs_on_any_mesh(name):
    """A preset's heuristics are defined in input units and on any surface: a few iterations on
    a small sphere (no UVs: the image projects; curvature everywhere positive) run clean."""
    cfg = params.resolve(preset=name, sets=["iterations=4"])
    for st in cfg["stages"]:
        st["after"] = 2
    sim = crackle.Simulation("builtin:sphere?triangles=2000", cfg, seed=1)
    sim.run(progress=False)
    sim.validate()
    assert sim.result().counts["iterations"] >= 1


def test_gallery_writes_a_contact_sheet(tmp_path):
    from PIL import Image

    from crackle.cli.gallery import run_gallery

    sheet = run_gallery(tmp_path, names=["wood-grain", "expanding"], size=160,
                        sets=["iterations=3"])
    assert sheet.name == "gallery.png" and (tmp_path / "wood-grain" / "cracks.json").is_file()
    img = np.asarray(Image.open(sheet).convert("L"))
    assert img.shape[0] > 200 and img.std() > 10  # not blank
