"""Each stress heuristic (crackle.heuristics, thesis §4.2) at a few triangles against values
computed by hand, how the core takes the tensors, stages, and the checks of the tables."""

import crackle.base.geometry
import crackle.config.schema
import crackle.mesh.curvature
import crackle.mesh.surface
import crackle.sim.driver
import crackle.sim.images
import crackle.sim.stress
import math

import numpy as np
import pytest

import crackle
from crackle.base.errors import CrackleError
from conftest import needs_core
from crackle.mesh import meshes
from crackle.config import params


def sym(T):
    return crackle.base.geometry.unpack(np.atleast_2d(T))[0]


# --- the heuristics ----------------------------------------------------------------------------


def test_shrinkage_is_c_times_the_plane_identity():
    n = np.array([[0.0, 0.0, 1.0], [0.0, math.sqrt(0.5), math.sqrt(0.5)]])
    T = crackle.sim.stress.shrinkage(n, 0.4)
    assert np.allclose(sym(T[0]), 0.4 * np.diag([1.0, 1.0, 0.0]))
    # tilted 45° about x: I - n n^T = [[1,0,0],[0,.5,-.5],[0,-.5,.5]]
    assert np.allclose(sym(T[1]), 0.4 * np.array([[1, 0, 0], [0, 0.5, -0.5], [0, -0.5, 0.5]]))


def test_direction_is_s_d_dT_and_directions_add():
    T = crackle.sim.stress.direction(2, [[2.0, 0.0, 0.0]], [0.6])  # the direction is normalised
    assert np.allclose(sym(T[1]), np.diag([0.6, 0.0, 0.0]))
    T = crackle.sim.stress.direction(1, [[1, 0, 0], [0, 1, 0]], [0.5, 0.2])
    assert np.allclose(sym(T[0]), np.diag([0.5, 0.2, 0.0]))
    T = crackle.sim.stress.direction(1, [[1, 1, 0]], [1.0])
    assert np.allclose(sym(T[0]), [[0.5, 0.5, 0], [0.5, 0.5, 0], [0, 0, 0]])


def test_concentric_stress_follows_the_rings():
    c = np.array([[0.5, 0.0, 0.0], [0.0, 0.3, 7.0], [0.0, 0.0, 1.0]])
    T = crackle.sim.stress.concentric(c, [0, 0, 0], [0, 0, 1], 0.6)
    assert np.allclose(sym(T[0]), np.diag([0.0, 0.6, 0.0]))  # at +x the ring runs along y
    assert np.allclose(sym(T[1]), np.diag([0.6, 0.0, 0.0]))  # at +y along x (height does not matter)
    assert np.allclose(T[2], 0.0)  # on the axis: nothing
    # power 1: the hoop stress grows linearly from the axis to the reach
    T = crackle.sim.stress.concentric(c, [0, 0, 0], [0, 0, 1], 0.6, power=1.0, reach=1.0)
    assert np.allclose(sym(T[0]), np.diag([0.0, 0.3, 0.0])) and np.allclose(sym(T[1]), np.diag([0.18, 0, 0]))


def test_impact_weights_radial_and_hoop_parts_by_hand():
    r = 0.8
    n = np.array([[0.0, 0.0, 1.0]] * 4)
    c = np.array([[0.4, 0.0, 0.0], [0.0, 0.2, 0.0], [0.8, 0.0, 0.0], [0.0, 0.0, 0.0]])
    T = crackle.sim.stress.impact(c, n, [0, 0, 0], r, amount=1.0, hoop=1.25)
    # d = r/2: w = 2 cos(pi/4) = sqrt 2; v_rad = sqrt2 x, v_circ = 1.25 sqrt2 y
    assert np.allclose(sym(T[0]), np.diag([2.0, 2 * 1.5625, 0.0]))
    # d = r/4 along y: w = 2 cos(pi/8)
    w = 2 * math.cos(math.pi / 8)
    assert np.allclose(sym(T[1]), np.diag([1.5625 * w * w, w * w, 0.0]))
    assert np.allclose(T[2], 0.0)  # the falloff reaches zero at r (the corrected eq. 4.10)
    assert np.allclose(T[3], 0.0)  # at the impact point there is no radial direction
    assert crackle.sim.stress.impact_weight(np.array([0.0, 0.8, 2.0]), 0.8) == pytest.approx([2.0, 0.0, 0.0], abs=1e-12)


def test_image_stress_is_darkness_times_shrinkage():
    n = np.array([[0.0, 0.0, 1.0]] * 2)
    T = crackle.sim.stress.image_stress(np.array([1.0, 0.25]), n, 0.8)
    assert np.allclose(sym(T[0]), np.diag([0.8, 0.8, 0.0]))
    assert np.allclose(sym(T[1]), np.diag([0.2, 0.2, 0.0]))


def test_image_lookup_planar_projection_and_uvs():
    img = np.ones((2, 2))
    img[:, 0] = 0.0  # left half black
    uv = crackle.mesh.surface.planar_uv(np.array([[-1.0, -1, 0], [1, 1, 0]]), np.array([[-0.9, 0.0, 0.0], [0.9, 0.5, 0.0]]))
    assert np.allclose(uv, [[0.05, 0.5], [0.95, 0.75]])
    assert crackle.sim.images.sample_image(img, np.array([[0.0, 0.3], [1.0, 0.3]])) == pytest.approx([0.0, 1.0])
    # rows run top-down: v = 1 is the top row
    img2 = np.zeros((2, 2))
    img2[1, :] = 1.0
    assert crackle.sim.images.sample_image(img2, np.array([[0.5, 1.0], [0.5, 0.0]])) == pytest.approx([0.0, 1.0])
    letters = crackle.sim.images.load_image("builtin:letters")
    assert letters.shape == (1024, 1024) and 0.1 < (letters < 0.5).mean() < 0.5
    with pytest.raises(CrackleError, match="builtin:letters"):
        crackle.sim.images.load_image("builtin:bricks")
    with pytest.raises(CrackleError, match="not found"):
        crackle.sim.images.load_image("no/such/image.png")


def test_builtin_images_are_drawn_once_and_shared_read_only():
    """A preview re-run (a slider) reuses the built-in image its first run drew and blurred;
    nobody can write into the shared array."""
    plane = meshes.plane(triangles=200)
    cfg = {"params": {}, "stress": [{"kind": "image", "image": "builtin:letters?blur=3", "amount": 1.0}]}
    drivers = [crackle.sim.driver.Driver(crackle.sim.driver.plan(params.simulation_params(cfg)), plane, cfg)
               for _ in range(2)]
    a, b = (d.image("builtin:letters?blur=3") for d in drivers)
    assert a is b and not a.flags.writeable
    assert np.array_equal(a, crackle.sim.images.load_image("builtin:letters?blur=3"))
    with pytest.raises(ValueError):
        a[0, 0] = 1.0


def test_normal_cycle_tensor_of_a_fold_by_hand():
    """Two triangles folded along the x axis by a dihedral angle beta (convex). The region of each
    face is both faces; one interior edge of length 2 along x: H = beta * 2 * x x^T / (A1 + A2);
    projected into face 1's plane and its eigenvectors swapped: K = tr(PHP) P - PHP, i.e. the
    bending beta*2/(A1+A2) across the fold (along face 1's in-plane direction perpendicular to x)."""
    beta = 0.3
    V = np.array([[-1.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -math.cos(beta), -math.sin(beta)]])
    F = np.array([[0, 1, 2], [1, 0, 3]])  # both normals: +z for face 0, tilted down for face 1
    K = crackle.mesh.curvature.curvature_tensors(V, F)
    N, A = crackle.base.geometry.face_normals(V, F, areas=True)
    assert np.allclose(N[0], [0, 0, 1])
    k = beta * 2.0 / A.sum()
    assert np.allclose(K[0], np.diag([0.0, k, 0.0]), atol=1e-12)
    k1, k2, e1, e2 = crackle.mesh.curvature.principal_curvatures(K, N)
    assert k1[0] == pytest.approx(k) and k2[0] == pytest.approx(0.0, abs=1e-12)
    assert abs(e1[0] @ [0, 1, 0]) == pytest.approx(1.0)
    # folded the other way (concave): the same, negative
    V2 = V.copy()
    V2[3, 2] *= -1
    assert np.allclose(crackle.mesh.curvature.curvature_tensors(V2, F)[0], np.diag([0.0, -k, 0.0]), atol=1e-12)


@pytest.fixture(scope="module")
def torus():
    return meshes.torus(triangles=6000)


def test_curvature_tensors_on_a_torus_match_its_principal_curvatures(torus):
    """R = 1, r = 0.4: around the tube kappa = 1/r = 2.5; along the ring kappa = cos v/(R + r cos v),
    +0.71 on the outer equator, -1.67 on the inner one."""
    S = crackle.mesh.surface.InputSurface(torus.vertices, torus.faces)
    k1, k2 = S.principal()
    c = S.centroids
    cosv = (np.hypot(c[:, 0], c[:, 1]) - 1.0) / 0.4
    outer, inner = cosv > 0.97, cosv < -0.97
    assert np.median(k1) == pytest.approx(2.5, rel=0.03)
    assert np.median(k2[outer]) == pytest.approx(1 / 1.4, rel=0.08)
    assert np.median(k2[inner]) == pytest.approx(-1 / 0.6, rel=0.08)
    m = {name: crackle.mesh.curvature.curvature_measure(S._K_raw, S.normals, name) for name in
         ("frobenius", "sum_squares", "mean_positive", "convex", "max_positive")}
    assert np.median(m["sum_squares"][inner]) == pytest.approx(2.5**2 + (1 / 0.6) ** 2, rel=0.06)
    assert np.median(m["frobenius"][outer]) == pytest.approx(math.hypot(2.5, 1 / 1.4), rel=0.05)
    assert np.median(m["mean_positive"][outer]) == pytest.approx((2.5 + 1 / 1.4) / 2, rel=0.05)
    assert np.all(m["convex"][cosv < -0.2] == 0.0) and np.median(m["convex"][outer]) > 0.6
    assert np.all(m["max_positive"] > 2.0)  # the printed max(0, kappa_max) is positive everywhere
    # the dimensionless K the heuristics use: divided by the 95th percentile of ||K||
    assert np.percentile(np.sqrt(np.einsum("nij,nij->n", S.K, S.K)), 95) == pytest.approx(1.0)
    # stress from curvature: k K; its positive part drops the concave ring direction inside
    T = crackle.sim.stress.curvature_stress(S.K[inner], S.normals[inner], 0.5, positive=True)
    Kp = crackle.base.geometry.unpack(T) / 0.5
    ring = np.cross([0, 0, 1.0], c[inner])
    ring /= np.linalg.norm(ring, axis=1, keepdims=True)
    assert np.allclose(np.einsum("ni,nij,nj->n", ring, Kp, ring), 0.0, atol=1e-3)
    assert np.all(np.einsum("nii->n", Kp) > 0.5)


def test_separation_scale_by_its_percentile():
    m = np.linspace(0.0, 1.0, 101)
    s = crackle.sim.stress.separation_scale(m, 2.0, base=0.1)
    assert s[0] == pytest.approx(0.1) and s[95] == pytest.approx(2.1)
    assert np.all(crackle.sim.stress.separation_scale(m, 1.0, base=-0.5) >= 0.0)


# --- how the core takes them -------------------------------------------------------------------

QUIET = dict(toughness=100.0, iterations=3, relax_steps=0, initial_shrinkage=0.0, stress_noise=0.0,
             shrinkage_noise=0.0)


def world_stress(sim):
    return np.asarray(sim.result()["face_stress"])


@needs_core
def test_core_projects_world_tensors_into_each_triangle(torus):
    """sigma_world = P T P per face: what the core's E^T T E reads back as in world space."""
    cfg = {"params": QUIET, "stress": [{"kind": "direction", "direction": [1, 2, 3], "amount": 0.7}]}
    sim = crackle.Simulation(torus, cfg)
    _, n = sim._sim.face_frames()
    d = np.array([1.0, 2, 3]) / math.sqrt(14)
    expect = crackle.base.geometry.project(0.7 * crackle.base.geometry.outer(d)[0][None, :].repeat(len(n), 0), np.asarray(n))
    assert np.allclose(world_stress(sim), expect, atol=1e-12)


@needs_core
def test_every_iteration_heuristics_accumulate_and_where_limits_them():
    plane = meshes.plane(triangles=2000)
    cfg = {"params": QUIET, "stress": [
        {"kind": "shrinkage", "amount": 0.1, "when": "every_iteration", "where": "x > 0"}]}
    sim = crackle.Simulation(plane, cfg)
    for _ in range(3):
        sim.step()
    c, _ = sim._sim.face_frames()
    S = world_stress(sim)
    right = np.asarray(c)[:, 0] > 0
    assert np.allclose(S[right][:, [0, 3]], 0.3) and np.allclose(S[~right], 0.0)


@needs_core
def test_stages_reset_reduce_and_add():
    plane = meshes.plane(triangles=2000)
    cfg = {"params": dict(QUIET, iterations=6), "stress": [
        {"kind": "direction", "direction": [0, 1, 0], "amount": 0.5},
        {"kind": "shrinkage", "amount": 0.01, "when": "every_iteration"}],
        "stages": [{"after": 2, "reset_stress": True,
                    "stress": [{"kind": "direction", "direction": [1, 0, 0], "amount": 0.4}]},
                   {"after": 4, "reduce": {"where": "y > 0", "factor": 0.5}}]}
    sim = crackle.Simulation(plane, cfg)
    sim.step()
    S = world_stress(sim)
    assert np.allclose(S[:, 3], 0.51) and np.allclose(S[:, 0], 0.01)  # y stress + one shrinkage
    sim.step()  # iteration 2: reset (the per-iteration shrinkage stops too), then x stress
    S = world_stress(sim)
    assert np.allclose(S[:, 0], 0.4) and np.allclose(S[:, 3], 0.0)
    sim.step(), sim.step()  # iteration 4: halve the upper half
    c, _ = sim._sim.face_frames()
    S = world_stress(sim)
    up = np.asarray(c)[:, 1] > 0
    assert np.allclose(S[up, 0], 0.2) and np.allclose(S[~up, 0], 0.4)


@needs_core
def test_a_pending_stage_keeps_a_quiet_run_going():
    """Nothing cracks before the stage; the core would stop after 10 quiet iterations."""
    plane = meshes.plane(triangles=2000)
    cfg = {"params": dict(QUIET, toughness=0.15, relax_steps=2, relax_rate=0.05, iterations=40),
           "stages": [{"after": 30, "stress": [{"kind": "shrinkage", "amount": 0.6}]}]}
    sim = crackle.Simulation(plane, cfg)
    sim.run(progress=False)
    res = sim.result()
    assert res.counts["iterations"] == 40
    assert len(res.edges) > 0 and res.edges[:, 3].min() >= 30


@needs_core
def test_separation_scale_reaches_the_core_per_input_vertex(torus):
    cfg = {"params": QUIET, "stress": [{"kind": "scale", "measure": "convex", "amount": 1.0}]}
    d = crackle.sim.driver.Driver(crackle.sim.driver.plan(params.simulation_params(cfg)), torus, cfg)
    s = d.initial_sep_scale()
    rho = np.hypot(torus.vertices[:, 0], torus.vertices[:, 1])
    assert len(s) == len(torus.vertices)
    assert np.all(s[rho < 0.85] == 0.0) and np.median(s[rho > 1.3]) > 0.7


@needs_core
def test_current_faces_are_located_in_the_input_face_they_came_from():
    """After cracks split faces, every current face lies inside the input face found for it."""
    plane = meshes.plane(triangles=2000)
    cfg = crackle.presets.load("mud")
    # on the given mesh itself (the thesis's units): the core's own splits are what is located
    sim = crackle.Simulation(plane, params.merge(cfg, {"units": "thesis", "params": {"iterations": 30}}))
    sim.run(progress=False)
    res = sim.result()
    assert res.counts["triangles_out"] > res.counts["triangles_in"]
    S = crackle.mesh.surface.InputSurface(plane.vertices, plane.faces)
    P = res.vertices[res.faces]  # (m, 3, 3)
    f, _ = S.locate(P.mean(axis=1))
    for k in range(3):  # each corner of the current face is inside (or on) the input face
        _, b = S.locate(P[:, k])
        Tin = plane.vertices[plane.faces[f]]
        v0, v1, v2 = Tin[:, 1] - Tin[:, 0], Tin[:, 2] - Tin[:, 0], P[:, k] - Tin[:, 0]
        cross = np.cross(v0, v1)[:, 2]
        l1 = np.cross(v2, v1)[:, 2] / cross
        l2 = np.cross(v0, v2)[:, 2] / cross
        assert np.all(np.minimum(np.minimum(l1, l2), 1 - l1 - l2) > -1e-9)


# --- the tables ------------------------------------------------------------------------------


@pytest.mark.parametrize("entry, message", [
    ({"kind": "shrink"}, "did you mean 'shrinkage'"),
    ({"kind": "impact", "center": [0, 0, 0]}, "needs radius"),
    ({"kind": "direction"}, "needs direction"),
    ({"kind": "direction", "direction": [0, 0, 0]}, "non-zero"),
    ({"kind": "direction", "direction": [1, 0, 0], "amout": 1}, "did you mean 'amount'"),
    ({"kind": "scale", "measure": "convex", "when": "every_iteration"}, "applies once"),
    ({"kind": "scale", "measure": "gauss"}, "measure must be one of"),
    ({"kind": "shrinkage", "when": "always"}, "when must be"),
    ({"kind": "image", "projection": "cylinder"}, "projection must be"),
])
def test_bad_tables_are_refused_with_a_hint(entry, message):
    with pytest.raises(CrackleError, match=message):
        crackle.config.schema.check_entry(entry, "stress.0")


@needs_core
def test_bad_stages_and_regions_are_refused():
    with pytest.raises(CrackleError, match="after must be"):
        crackle.config.schema.check_stage({"after": -1}, "stages.0")
    with pytest.raises(CrackleError, match="did you mean 'reset_stress'"):
        crackle.config.schema.check_stage({"after": 3, "reset_stres": True}, "stages.0")
    cfg = {"params": QUIET, "stress": [{"kind": "shrinkage", "where": "q > 1"}]}
    with pytest.raises(CrackleError, match="unknown name 'q'"):
        crackle.Simulation(meshes.plane(triangles=2000), cfg)


@needs_core
def test_set_reaches_into_stress_tables_and_replaces_lists():
    cfg = params.resolve(preset="wood-grain", sets=["stress.0.amount=0.9", "stages=[]"])
    assert cfg["stress"][0]["amount"] == 0.9 and cfg["stages"] == []
    cfg = params.resolve(preset="impact-glass", sets=["stress.0.center=[0.2, 0, 0]"])
    assert cfg["stress"][0]["center"] == [0.2, 0, 0]
