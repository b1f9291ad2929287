"""Post-processing (thesis Chapter 6, crackle.post): shading split, crack distance and the glaze
falloff (§6.1), widening with side walls (§6.2), curling (§6.3), finishing (§6.4)."""

import crackle.base.geometry
import numpy as np
import pytest

import crackle
from conftest import needs_core
from crackle.outputs import post

pytestmark = needs_core

SMALL = "builtin:plane?triangles=2000"
FEW = {"iterations": 30, "cracks_per_iteration": 6, "toughness": 0.1, "initial_shrinkage": 0.5, "relax_rate": 0.05,
       "relax_steps": 3, "stress_noise": 0.05, "propagation": 0.85}


def run(params=None, seed=2, finish=False):
    sim = crackle.Simulation(SMALL, {**FEW, **(params or {})}, seed=seed)
    sim.run(progress=False)
    if finish:
        sim.finish()
    return sim.result()


@pytest.fixture(scope="module")
def result():
    return run()


@pytest.fixture(scope="module")
def shaded(result):
    return post.shaded(result, result.config)


def undirected(f):
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    return np.sort(e, axis=1)


def copy_pairs(r):
    """(a, b): pairs of vertex copies with the same origin."""
    o = np.asarray(r["origin"], dtype=np.int64)
    order = np.argsort(o, kind="stable")
    same = o[order][1:] == o[order][:-1]
    return order[1:][same], order[:-1][same]


# --- §6.1 shading -----------------------------------------------------------------------------


def test_glaze_falloff_is_eq_6_1():
    x = np.array([0.0, 0.05, 0.1, 0.2, 0.5, 1.0, 3.0])
    g = post.glaze_falloff(x)
    # hand-computed 0.79 e^(-x²/0.03) + 0.3 e^(-x²/0.5), then clamped to [0, 1]
    expect = [1.0, 1.0, 0.79 * np.exp(-0.01 / 0.03) + 0.3 * np.exp(-0.01 / 0.5), 0.4851766, 0.1821491, 0.0406006,
              0.3 * np.exp(-18.0)]
    assert np.allclose(g, expect, rtol=1e-6, atol=1e-7)
    assert 0.79 + 0.3 > 1 and g[0] == 1.0  # the sum exceeds one at the crack: capped (Fig. 6.2)


def test_glaze_uses_glaze_width_in_mean_edges(result):
    me = post.mean_edge(result)
    d = np.array([0.0, 0.2, 0.5]) * me
    assert np.allclose(post.glaze(d, result, {"glaze_width": 1.0}), post.glaze_falloff([0.0, 0.2, 0.5]))
    assert np.allclose(post.glaze(d, result, {"glaze_width": 2.0}), post.glaze_falloff([0.0, 0.1, 0.25]))


def test_split_leaves_at_most_one_crack_edge_or_one_crack_vertex_per_triangle(result, shaded):
    assert shaded["counts"]["shading_splits"] > 0  # the case occurs on a real result
    f = np.asarray(shaded["faces"], dtype=np.int64)
    nv = len(shaded["vertices"])
    is_crack = post.crack_vertex_mask(shaded)
    sides = np.asarray(shaded["crack_sides"], dtype=np.int64)
    crack_keys = set((np.minimum(sides[:, 0], sides[:, 1]) * nv + np.maximum(sides[:, 0], sides[:, 1])).tolist())
    a, b = f, f[:, [1, 2, 0]]
    key = np.minimum(a, b) * nv + np.maximum(a, b)
    on_crack = np.vectorize(crack_keys.__contains__)(key)
    n_edges, n_verts = on_crack.sum(axis=1), is_crack[f].sum(axis=1)
    assert (n_edges <= 1).all()
    assert (n_verts[n_edges == 0] <= 1).all()
    assert (n_verts[n_edges == 1] == 2).all()
    # before the split some triangles did hold two crack vertices without a crack edge between them
    f0 = np.asarray(result["faces"], dtype=np.int64)
    m0 = post.crack_vertex_mask(result)
    assert (m0[f0].sum(axis=1) == 3).any() or len(shaded["faces"]) > len(f0)


def test_split_keeps_the_result_consistent(result, shaded):
    v, f = shaded["vertices"], np.asarray(shaded["faces"], dtype=np.int64)
    nv0 = len(result["vertices"])
    assert np.array_equal(v[:nv0], result["vertices"])  # old vertices keep their index
    assert np.array_equal(shaded["crack_sides"], result["crack_sides"])
    o = np.asarray(shaded["origin"], dtype=np.int64)
    assert o.max() < len(shaded["nodes"]) and np.allclose(shaded["nodes"][o], v)  # every copy sits on its node
    # same surface: areas add up, orientation kept (all normals +z on the plane)
    def area(vv, ff):
        return 0.5 * np.linalg.norm(np.cross(vv[ff[:, 1]] - vv[ff[:, 0]], vv[ff[:, 2]] - vv[ff[:, 0]]), axis=1)
    assert np.isclose(area(v, f).sum(), area(result["vertices"], np.asarray(result["faces"], np.int64)).sum())
    assert (crackle.base.geometry.face_normals(v, f)[:, 2] > 0).all()
    # crack sides are still boundary edges; no edge is used by more than two faces
    e, c = np.unique(undirected(f), axis=0, return_counts=True)
    assert c.max() == 2
    boundary = set(map(tuple, e[c == 1].tolist()))
    assert all(tuple(sorted(s)) in boundary for s in shaded["crack_sides"][:, :2].tolist())
    assert len(shaded["face_stress"]) == len(f)


def test_crack_distance_is_zero_on_cracks_and_exact_nearby(shaded):
    d = shaded["crack_distance"]
    mask = post.crack_vertex_mask(shaded)
    assert (d[mask] == 0).all() and (d[~mask] > 0).all()
    v, sides = shaded["vertices"], shaded["crack_sides"].astype(np.int64)
    # points on crack edges are at distance zero
    t = np.linspace(0, 1, 5)[:, None, None]
    on = (v[sides[:, 0]][None] * (1 - t) + v[sides[:, 1]][None] * t).reshape(-1, 3)
    assert np.allclose(post.crack_distance(shaded, on), 0.0, atol=1e-12)
    # brute force for a few vertices
    rng = np.random.default_rng(0)
    pick = rng.choice(np.flatnonzero(~mask), 40, replace=False)
    a, b = v[sides[:, 0]], v[sides[:, 1]]
    for i in pick:
        ab = b - a
        tt = np.clip(((v[i] - a) * ab).sum(1) / (ab * ab).sum(1), 0, 1)
        brute = np.linalg.norm(v[i] - (a + tt[:, None] * ab), axis=1).min()
        assert np.isclose(d[i], brute)
    assert np.allclose(shaded["glaze"], post.glaze(d, shaded, shaded.get("config")))


# --- §6.2 widening ----------------------------------------------------------------------------


def copy_gap(r, params):
    w = post.widen(r, params)
    a, b = copy_pairs(r)
    top = w["vertices"][: len(r["vertices"])]
    return np.linalg.norm(top[a] - top[b], axis=1)


def test_widening_moves_the_two_sides_apart_and_grows_with_gamma(shaded):
    assert np.allclose(copy_gap(shaded, {"displacement_gain": 0.0}), 0.0)
    g1 = copy_gap(shaded, {"displacement_gain": 1.0})
    g2 = copy_gap(shaded, {"displacement_gain": 2.0})
    assert g1.mean() > 0.3 * post.WIDTH_FRACTION * post.mean_edge(shaded)
    assert g2.mean() > 1.9 * g1.mean()
    assert np.allclose(copy_gap(shaded, {"displacement_gain": 1.0, "crack_width": 2.0}).mean(), g2.mean(), rtol=0.02)


def test_widening_opens_every_crack_not_closes_it(shaded):
    """The relative displacement of the two copies points away from the crack (the relaxation
    pulls material back from a free edge): across each crack side, side 1 moves to its own side."""
    w = post.widen(shaded, {})
    v, f = shaded["vertices"], np.asarray(shaded["faces"], np.int64)
    off = w["offset"][: len(v)]
    ab = crackle.base.geometry.side_orientation(f, shaded["crack_sides"].astype(np.int64), len(v))
    t = v[ab[:, 1]] - v[ab[:, 0]]
    inward = np.cross([0.0, 0.0, 1.0], t)  # the face lies left of a→b
    inward /= np.linalg.norm(inward, axis=1, keepdims=True)
    a, b = copy_pairs(shaded)
    side_of = {}
    for k, (x, y) in enumerate(ab.tolist()):
        side_of.setdefault(x, inward[k])
        side_of.setdefault(y, inward[k])
    opening = np.array([(off[i] - off[j]) @ side_of[i] for i, j in zip(a.tolist(), b.tolist())
                        if i in side_of and j in side_of and np.isclose(side_of[i] @ side_of[j], -1, atol=0.6)])
    assert len(opening) > 20
    assert (opening >= -1e-12).mean() > 0.97 and opening.mean() > 0


def test_widening_with_gamma_zero_in_the_core_gives_no_gap():
    r = run({"displacement_gain": 0.0})
    assert np.allclose(r["displacement"], 0.0)
    assert np.allclose(copy_gap(r, {"displacement_gain": 0.0}), 0.0)


def test_side_walls_close_the_gap(shaded):
    w = post.widen(shaded, {})
    f = np.asarray(w["faces"], dtype=np.int64)
    nv = len(shaded["vertices"])
    walls = f[w["part"] == 1]
    assert len(walls) > 0
    e, c = np.unique(undirected(f), axis=0, return_counts=True)
    assert c.max() == 2  # manifold
    # the only holes left are the surface's own boundary: every open edge touches the outline
    outline = set(np.concatenate([np.asarray(l, np.int64) for l in shaded["outline"]]).tolist())
    o = np.asarray(w["origin"], dtype=np.int64)
    open_edges = e[c == 1]
    assert all(o[i] in outline or o[j] in outline for i, j in open_edges.tolist())
    # each crack side is shared by its surface face and one wall (consistently oriented: the
    # wall runs along the side the other way)
    he = {tuple(x) for x in np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]).tolist()}
    for s in shaded["crack_sides"][:, :2].astype(np.int64).tolist():
        assert (s[0], s[1]) in he and (s[1], s[0]) in he
    # bottoms lie crack_depth mean edges below the crack nodes
    depth = 0.5 * post.mean_edge(shaded)
    bottoms = w["vertices"][nv:]
    assert np.allclose(bottoms[:, 2], -depth) and np.allclose(bottoms[:, :2], shaded["nodes"][o[nv:]][:, :2])


def test_no_inverted_triangles_and_untangle_fixes_a_sliver():
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, 0.05, 0], [0.5, 1, 0]], float)
    f = np.array([[0, 1, 2], [0, 2, 3], [2, 1, 3]])
    off = np.zeros((4, 3))
    off[2] = [0, -0.2, 0]  # pushes vertex 2 across edge 0-1: triangle 0 inverts
    assert len(post.inverted_faces(v, v + off, f)) == 1
    fixed = post.untangle(v, f, off)
    assert len(post.inverted_faces(v, v + fixed, f)) == 0


def test_mud_preset_widens_without_inverted_triangles():
    sim = crackle.Simulation("builtin:plane?triangles=6000", crackle.presets.load("mud"), seed=1)
    sim.run(progress=False)
    r = post.shaded(sim.result(), sim.config)
    w = post.widen(r, sim.config)
    f = np.asarray(r["faces"], np.int64)
    assert len(post.inverted_faces(r["vertices"], w["vertices"][: len(r["vertices"])], f)) == 0
    raw = post.widening_scale(r, sim.config) * r["displacement"]
    changed = np.linalg.norm(w["offset"][: len(raw)] - raw, axis=1) > 1e-12
    assert changed.mean() < 0.01


# --- §6.3 curling -----------------------------------------------------------------------------


def test_curl_eq_6_3_initial_displacement(shaded):
    w = post.widen(shaded, {})
    d = post.curl_displacement(shaded, w["offset"], {"curl_iterations": 0, "curl_xi": 0.3, "curl_mu": 5.0})
    mask = post.crack_vertex_mask(shaded)
    off = w["offset"][: len(mask)]
    n = np.array([0.0, 0.0, 1.0])
    i = np.flatnonzero(mask & (np.linalg.norm(off, axis=1) > 0))[:10]
    lf = np.linalg.norm(off[i], axis=1)
    expect = 5.0 * lf[:, None] * (0.3 * off[i] / lf[:, None] + 0.7 * n)
    assert np.allclose(d[i], expect)
    assert np.allclose(d[~mask], 0.0)


def test_curl_one_iteration_follows_eqs_6_4_and_6_5():
    # a fan: centre 0 (not a crack vertex), ring 1..6; vertex 1 on a crack side (1-2)
    ang = np.linspace(0, 2 * np.pi, 7)[:-1]
    v = np.r_[[[0, 0, 0]], np.c_[np.cos(ang), np.sin(ang), np.zeros(6)]]
    f = np.array([[0, i, i % 6 + 1] for i in range(1, 7)])
    r = {"vertices": v, "faces": f, "crack_sides": np.array([[1, 2, 0, 0]]), "origin": np.arange(7)}
    offset = np.zeros((7, 3))
    offset[1] = [0.1, 0, 0]
    offset[2] = [0, 0.2, 0]
    p = {"curl_iterations": 1, "curl_gamma": 0.2, "curl_xi": 0.3, "curl_mu": 5.0}
    d = post.curl_displacement(r, offset, p)
    n = np.array([0, 0, 1.0])
    c = np.zeros((7, 3))
    c[1] = 5 * 0.1 * (0.3 * np.array([1, 0, 0]) + 0.7 * n)
    c[2] = 5 * 0.2 * (0.3 * np.array([0, 1, 0]) + 0.7 * n)
    w = 0.2  # i = 0
    avg0 = c.mean(axis=0)  # centre: itself and its whole ring
    expect0 = np.linalg.norm(avg0) * ((1 - w) * avg0 / np.linalg.norm(avg0) + w * n)  # eq. 6.4
    assert np.allclose(d[0], expect0)
    avg1 = c[[1, 0, 2, 6]].mean(axis=0)  # vertex 1: itself, the centre, 2 and 6
    expect1 = w * avg1 + (1 - w) * np.linalg.norm(avg1) * n  # eq. 6.5 as docs/thesis-notes.md, "Curling (eq. 6.5)" reads it
    assert np.allclose(d[1], expect1)


def test_curling_raises_crack_vertices_more_than_interior_ones(shaded):
    curled, under = post.curl(shaded, None, {})
    nv = len(shaded["vertices"])
    lift = curled["curl"][:nv] @ np.array([0.0, 0.0, 1.0])
    mask = post.crack_vertex_mask(shaded)
    far = shaded["crack_distance"] > 2 * post.mean_edge(shaded)
    assert lift[mask].mean() > 1.5 * lift[~mask].mean() > 0
    assert lift[mask].mean() > 3 * lift[far].mean()
    assert np.allclose(curled["vertices"][:nv], post.widen(shaded, {})["vertices"][:nv] + curled["curl"][:nv])
    # the under-layer is the widened mesh, moved inward
    w = post.widen(shaded, {})
    assert np.array_equal(under["faces"], w["faces"])
    assert np.allclose(under["vertices"][:, 2], w["vertices"][:, 2] - post.UNDERLAYER_GAP * post.mean_edge(shaded))


# --- §6.4 finishing ---------------------------------------------------------------------------


def test_after_finish_no_crack_tip_ends_inside_the_surface(result):
    assert len(result["tips"]) > 0  # there were tips to finish
    r = run(finish=True)
    assert len(r["tips"]) == 0 and r["counts"]["tips"] == 0
    # and every crack node of degree one lies on the outline
    e = np.asarray(r["edges"], np.int64)[:, :2]
    deg = np.bincount(e.ravel(), minlength=len(r["nodes"]))
    outline = set(np.concatenate([np.asarray(l, np.int64) for l in r["outline"]]).tolist())
    assert all(n in outline for n in np.flatnonzero(deg == 1).tolist())
