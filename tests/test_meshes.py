"""Built-in meshes: counts, topology, exact geometry, quality, isotropy, determinism, specs.

Every statistic here is computed from the mesh, never compared with numbers copied from a run;
the isotropy statistic is shown to reject a jittered grid, which is the failure it guards
against (thesis §4.3).
"""

from __future__ import annotations

import functools
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

try:
    from crackle.mesh import meshes
except ImportError:  # running from a checkout without the package installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))
    from crackle.mesh import meshes


@pytest.fixture(autouse=True, scope="module")
def _private_cache(tmp_path_factory):
    """Never touch the user's cache; share builds between the tests of this module."""
    old = os.environ.get("CRACKLE_MESH_CACHE")
    os.environ["CRACKLE_MESH_CACHE"] = str(tmp_path_factory.mktemp("mesh-cache"))
    yield
    if old is None:
        os.environ.pop("CRACKLE_MESH_CACHE", None)
    else:
        os.environ["CRACKLE_MESH_CACHE"] = old


@functools.lru_cache(maxsize=None)
def build(name: str, **kw) -> meshes.Mesh:
    return meshes.BUILTINS[name](**kw)


# sizes: the plane at its default (the thesis's), the others small enough to keep this file fast
CASES = {
    "plane": dict(),
    "disk": dict(triangles=3000),
    "sphere": dict(triangles=3000),
    "cylinder": dict(triangles=3000),
    "torus": dict(triangles=4000),
}
REMESHED = list(CASES)
ALL = REMESHED + ["grid48"]


def get(name: str) -> meshes.Mesh:
    return build(name, **CASES.get(name, {}))


# ------------------------------------------------------------------------------------------
# helpers computed from first principles (not from the module under test)
# ------------------------------------------------------------------------------------------


def directed_edges(F):
    return np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])


def boundary_vertices(F):
    he = directed_edges(F)
    fwd = set(map(tuple, he.tolist()))
    bnd = [(a, b) for a, b in he.tolist() if (b, a) not in fwd]
    return np.unique(np.array(bnd, dtype=np.int64).ravel()) if bnd else np.zeros(0, np.int64)


def face_normals(V, F):
    return np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])


def signed_volume(V, F):
    return float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6.0)


def min_angles_deg(V, F):
    P = V[F]
    out = []
    for k in range(3):
        u = P[:, (k + 1) % 3] - P[:, k]
        w = P[:, (k + 2) % 3] - P[:, k]
        cos = np.einsum("ij,ij->i", u, w) / (np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1))
        out.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    return np.min(out, axis=0)


def edge_directions_deg(V, F, exclude=None):
    """Directions (mod 180°) of the undirected edges, optionally without edges touching
    ``exclude`` vertices (the boundary, whose edges align with the outline by construction)."""
    E = np.unique(np.sort(directed_edges(F), axis=1), axis=0)
    if exclude is not None and len(exclude):
        mask = np.zeros(len(V), dtype=bool)
        mask[exclude] = True
        E = E[~(mask[E[:, 0]] | mask[E[:, 1]])]
    d = V[E[:, 1]] - V[E[:, 0]]
    return np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 180.0


def anisotropy(angles_deg, bins=18):
    """max/min ratio of an edge-direction histogram; 1 for a perfectly isotropic mesh."""
    h, _ = np.histogram(angles_deg, bins=bins, range=(0.0, 180.0))
    return h.max() / max(h.min(), 1)


def jittered_grid(n=99, jitter=0.2, seed=0):
    """The rejected construction: a square grid with jittered interior points, Delaunay'd."""
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(seed)
    t = np.linspace(-1, 1, n + 1)
    X, Y = np.meshgrid(t, t)
    P = np.c_[X.ravel(), Y.ravel()]
    inner = (np.abs(P) < 1 - 1e-9).all(axis=1)
    P[inner] += rng.uniform(-jitter, jitter, (inner.sum(), 2)) * (2.0 / n)
    return np.c_[P, np.zeros(len(P))], Delaunay(P).simplices


# ------------------------------------------------------------------------------------------
# counts
# ------------------------------------------------------------------------------------------


def test_plane_default_count_is_the_thesis_size():
    m = get("plane")
    assert abs(len(m.faces) - 19602) <= 0.03 * 19602
    assert m.source == "builtin:plane?triangles=19602&seed=0"


@pytest.mark.parametrize("name", REMESHED[1:])
def test_requested_count_is_met(name):
    m = get(name)
    req = CASES[name]["triangles"]
    assert abs(len(m.faces) - req) <= 0.03 * req


@pytest.mark.parametrize("n", [1, 2, 7, 99])
def test_grid48_counts(n):
    m = meshes.grid48(n=n)
    assert len(m.faces) == 2 * n * n
    assert len(m.vertices) == (n + 1) ** 2
    assert np.unique(m.faces).size == (n + 1) ** 2


def test_default_grid48_matches_default_plane_size():
    assert len(meshes.grid48().faces) == 19602


# ------------------------------------------------------------------------------------------
# topology and exact geometry
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ALL)
def test_manifold_and_consistently_oriented(name):
    m = get(name)
    V, F = m.vertices, m.faces
    assert V.dtype == np.float64 and V.ndim == 2 and V.shape[1] == 3
    assert F.dtype == np.int64 and F.ndim == 2 and F.shape[1] == 3
    assert np.isfinite(V).all()
    assert F.min() >= 0 and F.max() < len(V)
    assert np.unique(F).size == len(V), "unreferenced vertices"
    assert (F[:, 0] != F[:, 1]).all() and (F[:, 1] != F[:, 2]).all() and (F[:, 2] != F[:, 0]).all()
    he = directed_edges(F)
    # consistently oriented: each directed edge at most once
    assert len(np.unique(he, axis=0)) == len(he)
    # edge-manifold: each undirected edge in one or two faces
    _, uses = np.unique(np.sort(he, axis=1), axis=0, return_counts=True)
    assert uses.max() <= 2
    # no duplicate faces
    assert len(np.unique(np.sort(F, axis=1), axis=0)) == len(F)
    # vertex-manifold on the boundary: as many boundary edges as boundary vertices
    assert (uses == 1).sum() == len(boundary_vertices(F))


EXPECTED_TOPOLOGY = {  # name: (Euler characteristic, boundary loops)
    "plane": (1, 1),
    "disk": (1, 1),
    "sphere": (2, 0),
    "cylinder": (0, 2),
    "torus": (0, 0),
    "grid48": (1, 1),
}


@pytest.mark.parametrize("name", ALL)
def test_topology(name):
    m = get(name)
    q = meshes.quality(m.vertices, m.faces)
    n_edges = len(np.unique(np.sort(directed_edges(m.faces), axis=1), axis=0))
    euler = len(m.vertices) - n_edges + len(m.faces)
    assert (euler, q["boundary_loops"]) == EXPECTED_TOPOLOGY[name]
    assert q["euler_characteristic"] == euler


@pytest.mark.parametrize("name", ["plane", "grid48"])
def test_square_is_flat_straight_and_faces_up(name):
    m = get(name)
    V, F = m.vertices, m.faces
    assert np.abs(V[:, 2]).max() <= 1e-9
    assert (face_normals(V, F)[:, 2] > 0).all()
    assert np.abs(V[:, :2]).max() <= 1.0
    b = boundary_vertices(F)
    on_side = (np.abs(V[b, 0]) == 1.0) | (np.abs(V[b, 1]) == 1.0)
    assert on_side.all(), "the outline must stay exactly straight"
    interior = np.setdiff1d(np.arange(len(V)), b)
    assert (np.abs(V[interior, :2]).max(axis=1) < 1.0).all()
    for cx in (-1.0, 1.0):
        for cy in (-1.0, 1.0):
            assert ((V[:, 0] == cx) & (V[:, 1] == cy)).any(), "corner missing"
    # the faces tile the whole square
    assert math.isclose(0.5 * face_normals(V, F)[:, 2].sum(), 4.0, rel_tol=1e-12)


def test_disk_geometry():
    m = get("disk")
    V, F = m.vertices, m.faces
    assert np.abs(V[:, 2]).max() <= 1e-9
    assert (face_normals(V, F)[:, 2] > 0).all()
    r = np.hypot(V[:, 0], V[:, 1])
    b = boundary_vertices(F)
    assert np.abs(r[b] - 1.0).max() < 1e-12
    assert r[np.setdiff1d(np.arange(len(V)), b)].max() < 1.0
    area = 0.5 * face_normals(V, F)[:, 2].sum()
    assert abs(area - math.pi) < 0.01 * math.pi  # a polygon inscribed in the circle


def test_sphere_geometry():
    m = get("sphere")
    V, F = m.vertices, m.faces
    assert np.abs(np.linalg.norm(V, axis=1) - 1.0).max() < 1e-9
    centroids = V[F].mean(axis=1)
    assert (np.einsum("ij,ij->i", face_normals(V, F), centroids) > 0).all(), "normals must point out"
    vol = signed_volume(V, F)
    assert vol > 0
    assert abs(vol - 4.0 / 3.0 * math.pi) < 0.01 * 4.0 / 3.0 * math.pi


def test_cylinder_geometry():
    m = get("cylinder")
    V, F = m.vertices, m.faces
    rho = np.hypot(V[:, 0], V[:, 1])
    assert np.abs(rho - 0.5).max() < 1e-9
    assert np.abs(V[:, 2]).max() <= 1.0
    b = boundary_vertices(F)
    assert set(np.unique(V[b, 2]).tolist()) == {-1.0, 1.0}, "rims must lie exactly at z = ±1"
    assert np.abs(V[np.setdiff1d(np.arange(len(V)), b), 2]).max() < 1.0
    radial = V[F].mean(axis=1).copy()
    radial[:, 2] = 0.0
    assert (np.einsum("ij,ij->i", face_normals(V, F), radial) > 0).all(), "normals must point out"


def test_torus_geometry():
    R, r = 1.0, 0.4
    m = get("torus")
    V, F = m.vertices, m.faces
    rho = np.hypot(V[:, 0], V[:, 1])
    tube = np.hypot(rho - R, V[:, 2])
    assert np.abs(tube - r).max() < 1e-9
    C = V[F].mean(axis=1)
    rc = np.hypot(C[:, 0], C[:, 1])
    centre = np.c_[C[:, 0] * R / rc, C[:, 1] * R / rc, np.zeros(len(C))]
    assert (np.einsum("ij,ij->i", face_normals(V, F), C - centre) > 0).all(), "normals must point out"
    vol = signed_volume(V, F)
    assert vol > 0
    assert abs(vol - 2 * math.pi**2 * R * r * r) < 0.01 * 2 * math.pi**2 * R * r * r


def test_options_change_the_shape():
    c = meshes.cylinder(triangles=1200, height=1.0, radius=0.8)
    assert np.abs(np.hypot(c.vertices[:, 0], c.vertices[:, 1]) - 0.8).max() < 1e-9
    assert set(np.unique(c.vertices[boundary_vertices(c.faces), 2]).tolist()) == {-0.5, 0.5}
    t = meshes.torus(triangles=1200, R=2.0, r=0.5)
    rho = np.hypot(t.vertices[:, 0], t.vertices[:, 1])
    assert np.abs(np.hypot(rho - 2.0, t.vertices[:, 2]) - 0.5).max() < 1e-9


# ------------------------------------------------------------------------------------------
# quality
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", REMESHED)
def test_remeshed_quality(name):
    m = get(name)
    q = meshes.quality(m.vertices, m.faces)
    ours = min_angles_deg(m.vertices, m.faces)
    assert math.isclose(q["min_angle_deg"], ours.min(), abs_tol=1e-9)
    assert q["min_angle_deg"] >= 25.0
    assert q["share_below_25"] == 0.0 and q["share_below_10"] == 0.0
    vh = q["valence_histogram"]
    assert max(vh, key=vh.get) == 6
    assert vh[6] > 0.5 * sum(vh.values())
    assert min(vh) >= 4 and max(vh) <= 8
    assert sum(q["angle_histogram"].values()) == len(m.faces)
    assert q["angle_histogram"][0] == q["angle_histogram"][10] == 0


def test_grid48_valences_are_exactly_4_and_8():
    m = meshes.grid48(n=20)
    q = meshes.quality(m.vertices, m.faces)
    assert set(q["valence_histogram"]) == {4, 8}
    assert sum(q["valence_histogram"].values()) == 19 * 19
    assert abs(q["valence_histogram"][4] - q["valence_histogram"][8]) <= 1
    assert math.isclose(q["min_angle_deg"], 45.0, abs_tol=1e-9)


def test_quality_on_a_hand_made_mesh():
    # unit square as two right triangles, plus a far equilateral triangle: 2 components
    s = math.sqrt(3) / 2
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [5, 0, 0], [6, 0, 0], [5.5, s, 0]], float)
    F = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6]])
    q = meshes.quality(V, F)
    assert math.isclose(q["min_angle_deg"], 45.0, abs_tol=1e-9)
    assert q["angle_histogram"] == {0: 0, 10: 0, 20: 0, 30: 0, 40: 2, 50: 1}
    assert q["share_below_25"] == 0.0
    assert q["boundary_loops"] == 2
    assert q["euler_characteristic"] == 7 - 8 + 3
    assert q["valence_histogram"] == {}  # every vertex is on a boundary
    assert math.isclose(q["mean_edge"], (4 + math.sqrt(2) + 3) / 8)
    # a sliver counts below 10° and 25°
    V2 = np.array([[0, 0, 0], [1, 0, 0], [0.5, 0.05, 0]], float)
    q2 = meshes.quality(V2, np.array([[0, 1, 2]]))
    assert q2["share_below_10"] == 1.0 and q2["angle_histogram"][0] == 1
    # interior valences only: the centre of a 2x2 4-8 grid has valence 8
    g = meshes.grid48(n=2)
    assert meshes.quality(g.vertices, g.faces)["valence_histogram"] == {8: 1}


# ------------------------------------------------------------------------------------------
# no regular pattern
# ------------------------------------------------------------------------------------------


ISOTROPY_LIMIT = 1.5  # max/min of an 18-bin (10°) edge-direction histogram


def test_plane_edge_directions_are_isotropic():
    m = get("plane")
    dirs = edge_directions_deg(m.vertices, m.faces, exclude=boundary_vertices(m.faces))
    assert len(dirs) > 25000
    assert anisotropy(dirs) < ISOTROPY_LIMIT


def test_cylinder_edge_directions_are_isotropic():
    # unrolled: (arc length, z)
    m = get("cylinder")
    V = m.vertices
    th = np.arctan2(V[:, 1], V[:, 0])
    E = np.unique(np.sort(directed_edges(m.faces), axis=1), axis=0)
    b = np.zeros(len(V), bool)
    b[boundary_vertices(m.faces)] = True
    E = E[~(b[E[:, 0]] | b[E[:, 1]])]
    dth = (th[E[:, 1]] - th[E[:, 0]] + np.pi) % (2 * np.pi) - np.pi
    dz = V[E[:, 1], 2] - V[E[:, 0], 2]
    dirs = np.degrees(np.arctan2(dz, 0.5 * dth)) % 180.0
    assert anisotropy(dirs, bins=12) < ISOTROPY_LIMIT


def test_isotropy_statistic_rejects_regular_and_jittered_grids():
    g = meshes.grid48()
    dirs = edge_directions_deg(g.vertices, g.faces)
    near = np.min(np.abs(((dirs[:, None] - np.array([0, 45, 90, 135, 180])))), axis=1) < 1e-6
    assert near.all(), "grid48 has exactly four edge directions"
    assert anisotropy(dirs) > 100
    V, F = jittered_grid()
    assert anisotropy(edge_directions_deg(V, F, exclude=boundary_vertices(F))) > 3 * ISOTROPY_LIMIT
    # and the plane's four lattice directions are not over-represented
    m = get("plane")
    pd = edge_directions_deg(m.vertices, m.faces, exclude=boundary_vertices(m.faces))
    lattice = np.min(np.abs(pd[:, None] - np.array([0, 45, 90, 135, 180])), axis=1) < 2.5
    assert lattice.mean() < 1.5 * (4 * 5.0 / 180.0)


# ------------------------------------------------------------------------------------------
# determinism and the cache
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["plane", "sphere", "torus"])
def test_same_seed_same_mesh_other_seed_other_mesh(name, monkeypatch):
    monkeypatch.setenv("CRACKLE_MESH_CACHE", "0")
    fn = meshes.BUILTINS[name]
    a = fn(triangles=1500, seed=4)
    b = fn(triangles=1500, seed=4)
    c = fn(triangles=1500, seed=5)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    assert a.source == b.source != c.source
    assert a.vertices.shape != c.vertices.shape or not np.array_equal(a.vertices, c.vertices)


def test_cache_round_trip_is_exact(tmp_path, monkeypatch):
    monkeypatch.setenv("CRACKLE_MESH_CACHE", str(tmp_path))
    first = meshes.disk(triangles=800, seed=2)
    files = list(tmp_path.glob("*.npz"))
    assert len(files) == 1
    again = meshes.disk(triangles=800, seed=2)  # read back from the cache
    monkeypatch.setenv("CRACKLE_MESH_CACHE", "0")
    fresh = meshes.disk(triangles=800, seed=2)
    for m in (first, again):
        assert m.vertices.dtype == np.float64 and m.faces.dtype == np.int64
        assert np.array_equal(m.vertices, fresh.vertices) and np.array_equal(m.faces, fresh.faces)
    assert not list(tmp_path.glob(".tmp-*")), "temporary files left behind"
    monkeypatch.setenv("CRACKLE_MESH_CACHE", str(tmp_path))
    # a corrupt entry is a miss, not an error
    files[0].write_bytes(b"not a zip")
    assert np.array_equal(meshes.disk(triangles=800, seed=2).faces, fresh.faces)


def test_cache_hit_skips_the_build(tmp_path, monkeypatch):
    monkeypatch.setenv("CRACKLE_MESH_CACHE", str(tmp_path))
    meshes.sphere(triangles=600, seed=1)

    def boom(*a, **k):
        raise AssertionError("rebuilt despite a cache entry")

    monkeypatch.setattr(meshes, "_build", boom)
    m = meshes.sphere(triangles=600, seed=1)
    assert len(m.faces) == 600
    with pytest.raises(AssertionError):
        meshes.sphere(triangles=600, seed=2)


def test_unwritable_cache_is_skipped(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    monkeypatch.setenv("CRACKLE_MESH_CACHE", str(blocker / "sub"))
    m = meshes.plane(triangles=600, seed=3)
    assert len(m.faces) == 600


# ------------------------------------------------------------------------------------------
# specs
# ------------------------------------------------------------------------------------------


def test_names_and_builtins():
    # the built-in meshes (crackle.mesh.meshes)
    assert set(meshes.names()) == {"plane", "disk", "sphere", "cylinder", "torus", "grid48", "vase", "teacup", "tile"}
    assert set(meshes.BUILTINS) == set(meshes.names())


def test_from_spec_applies_options():
    m = meshes.from_spec("builtin:plane?triangles=1000&seed=3")
    ref = meshes.plane(triangles=1000, seed=3)
    assert np.array_equal(m.vertices, ref.vertices) and np.array_equal(m.faces, ref.faces)
    assert m.source == "builtin:plane?triangles=1000&seed=3"
    g = meshes.from_spec("builtin:grid48?n=4")
    assert len(g.faces) == 32 and g.source == "builtin:grid48?n=4"
    c = meshes.from_spec("builtin:cylinder?triangles=1000&height=1.5&radius=0.25")
    assert np.isclose(np.abs(c.vertices[:, 2]).max(), 0.75)
    assert np.abs(np.hypot(c.vertices[:, 0], c.vertices[:, 1]) - 0.25).max() < 1e-9
    assert abs(len(c.faces) - 1000) <= 30
    # the recorded source reproduces the mesh
    again = meshes.from_spec(c.source)
    assert np.array_equal(again.vertices, c.vertices) and np.array_equal(again.faces, c.faces)


def test_from_spec_without_options_gives_defaults():
    g = meshes.from_spec("builtin:grid48")
    assert len(g.faces) == 2 * 99 * 99


@pytest.mark.parametrize(
    "spec, hint",
    [
        ("builtin:plain", "plane"),
        ("builtin:spere", "sphere"),
        ("builtin:grid4-8", "grid48"),
        ("builtin:plane?triangls=1000", "triangles"),
        ("builtin:torus?rr=0.3", "r"),
        ("builtin:cylinder?hieght=1", "height"),
    ],
)
def test_from_spec_suggests_the_nearest_name(spec, hint):
    with pytest.raises(ValueError) as err:
        meshes.from_spec(spec)
    msg = str(err.value)
    assert f"'{hint}'" in msg


@pytest.mark.parametrize(
    "spec",
    ["plane", "file:plane", "builtin:plane?triangles=abc", "builtin:plane?triangles", "builtin:grid48?n=2.5",
     "builtin:plane?triangles=10", "builtin:torus?r=2"],
)
def test_from_spec_rejects_bad_specs(spec):
    with pytest.raises(ValueError):
        meshes.from_spec(spec)


def test_unknown_name_message_lists_valid_names():
    with pytest.raises(ValueError) as err:
        meshes.from_spec("builtin:teapot")
    for name in meshes.names():
        assert name in str(err.value)


# ------------------------------------------------------------------------------------------
# the fast construction for large requests (Poisson-disk sampling + Delaunay + smoothing)
# ------------------------------------------------------------------------------------------

FAST_N = 90000  # just above the threshold, so that these tests stay quick


def test_fast_threshold_keeps_the_sizes_in_use():
    # the defaults and the presets' sizes (72,202; the bench's 79,202) keep the exact old meshes
    assert meshes._FAST_ABOVE >= 79202
    assert not meshes._fast(79202) and meshes._fast(meshes._FAST_ABOVE + 1)


def fast(name):
    return build(name, triangles=FAST_N)


def regularity(V, F):
    from crackle.mesh.repair import regularity as reg

    return reg(V, F)


@pytest.mark.parametrize("name", ["plane", "sphere", "torus", "vase"])
def test_fast_quality(name):
    m = fast(name)
    V, F = m.vertices, m.faces
    assert abs(len(F) - FAST_N) <= 0.03 * FAST_N
    ang = min_angles_deg(V, F)
    assert ang.min() >= 25.0
    assert np.mean(ang < 30.0) < 1e-3
    q = meshes.quality(V, F)
    vh = q["valence_histogram"]
    total = sum(vh.values())
    assert max(vh, key=vh.get) == 6
    assert sum(vh.get(k, 0) for k in (5, 6, 7)) > 0.95 * total
    assert min(vh) >= 4 and max(vh) <= 9
    # unstructured: few vertices in a defect-free lattice patch (a grid or a subdivided mesh
    # scores near 1)
    assert regularity(V, F) < 0.3


def test_fast_plane_is_exact_and_isotropic():
    m = fast("plane")
    V, F = m.vertices, m.faces
    assert len(F) == FAST_N
    assert np.abs(V[:, 2]).max() == 0.0
    assert (face_normals(V, F)[:, 2] > 0).all()
    b = boundary_vertices(F)
    assert ((np.abs(V[b, 0]) == 1.0) | (np.abs(V[b, 1]) == 1.0)).all(), "the outline must stay exactly straight"
    interior = np.setdiff1d(np.arange(len(V)), b)
    assert (np.abs(V[interior, :2]).max(axis=1) < 1.0).all()
    for cx in (-1.0, 1.0):
        for cy in (-1.0, 1.0):
            assert ((V[:, 0] == cx) & (V[:, 1] == cy)).any(), "corner missing"
    assert math.isclose(0.5 * face_normals(V, F)[:, 2].sum(), 4.0, rel_tol=1e-12)
    dirs = edge_directions_deg(V, F, exclude=b)
    assert anisotropy(dirs) < 1.2
    lattice = np.min(np.abs(dirs[:, None] - np.array([0, 45, 90, 135, 180])), axis=1) < 2.5
    assert lattice.mean() < 1.5 * (4 * 5.0 / 180.0)


@pytest.mark.parametrize("name", ["plane", "disk", "sphere", "cylinder", "torus", "vase", "teacup"])
def test_fast_topology_and_surface(name):
    m = fast(name)
    V, F = m.vertices, m.faces
    assert abs(len(F) - FAST_N) <= 0.03 * FAST_N
    he = directed_edges(F)
    assert len(np.unique(he, axis=0)) == len(he)
    assert np.unique(F).size == len(V)
    q = meshes.quality(V, F)
    euler = {"plane": 1, "disk": 1, "sphere": 2, "cylinder": 0, "torus": 0, "vase": 1, "teacup": 1}[name]
    loops = {"sphere": 0, "torus": 0, "cylinder": 2}.get(name, 1)
    assert (q["euler_characteristic"], q["boundary_loops"]) == (euler, loops)
    if name == "sphere":
        assert np.abs(np.linalg.norm(V, axis=1) - 1.0).max() < 1e-9
        assert abs(signed_volume(V, F) - 4 / 3 * math.pi) < 1e-3 * 4 / 3 * math.pi
    if name == "torus":
        rho = np.hypot(V[:, 0], V[:, 1])
        assert np.abs(np.hypot(rho - 1.0, V[:, 2]) - 0.4).max() < 1e-9
        assert abs(signed_volume(V, F) - 2 * math.pi**2 * 0.16) < 1e-3 * 2 * math.pi**2 * 0.16
    if name == "cylinder":
        assert np.abs(np.hypot(V[:, 0], V[:, 1]) - 0.5).max() < 1e-9
        assert set(np.unique(V[boundary_vertices(F), 2]).tolist()) == {-1.0, 1.0}
    if name == "disk":
        assert np.abs(np.hypot(V[boundary_vertices(F), 0], V[boundary_vertices(F), 1]) - 1.0).max() < 1e-12
        assert (face_normals(V, F)[:, 2] > 0).all()


def test_fast_is_deterministic_and_cached_apart(tmp_path, monkeypatch):
    monkeypatch.setenv("CRACKLE_MESH_CACHE", str(tmp_path))
    a = meshes.torus(triangles=FAST_N, seed=3)
    assert len(list(tmp_path.glob("*.npz"))) == 1
    assert meshes._cache_path(a.source, True) != meshes._cache_path(a.source, False)
    assert meshes._cache_path(a.source, True).is_file()
    monkeypatch.setenv("CRACKLE_MESH_CACHE", "0")
    b = meshes.torus(triangles=FAST_N, seed=3)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)


def test_fast_flips_keep_the_half_edge_structure_exact():
    # flips updated in place must leave the same twins a fresh sort finds, and end Delaunay
    rng = np.random.default_rng(5)
    P = rng.uniform(-1, 1, size=(3000, 2))
    V = np.c_[P, np.zeros(len(P))]
    F = meshes._delaunay_ccw(P)
    # an ODT step moves the points (folding no triangle), so that edges are no longer Delaunay
    movable = np.ones(len(V), dtype=bool)
    movable[boundary_vertices(F)] = False
    V2 = meshes._odt_fast(V, F, meshes._PlaneZ(), movable)
    assert (face_normals(V2, F)[:, 2] > 0).all()
    twin = meshes._twins(F)
    F2, twin2 = meshes._fast_flips(V2, F, twin, meshes._PlaneZ().normal)
    assert not np.array_equal(F2, F)
    assert np.array_equal(twin2, meshes._twins(F2))
    he = directed_edges(F2)
    assert len(np.unique(he, axis=0)) == len(he)
    # no flip left to do: the full pass finds nothing
    F3, _ = meshes._fast_flips(V2, F2, twin2, meshes._PlaneZ().normal)
    assert np.array_equal(F3, F2)


def test_fast_delaunay_matches_qhull():
    rng = np.random.default_rng(6)
    P = rng.uniform(-1, 1, size=(5000, 2))
    a = np.sort(meshes._fast_delaunay(P), axis=1)
    b = np.sort(meshes._delaunay_ccw(P), axis=1)
    key = lambda T: np.sort(T[:, 0] * len(P) ** 2 + T[:, 1] * len(P) + T[:, 2])
    assert np.array_equal(key(a), key(b))


def test_local_collapse_equals_the_full_one():
    # the fast route's prefiltered collapse makes the same mesh as the full scan
    rng = np.random.default_rng(7)
    P = rng.uniform(-1, 1, size=(1000, 2))
    V = np.c_[P, np.zeros(len(P))]
    F = meshes._delaunay_ccw(P)
    fixed = np.zeros(len(V), dtype=bool)
    fixed[boundary_vertices(F)] = True
    a = meshes._collapse_bad(V, F, fixed, meshes._PlaneZ(), 30.0)
    b = meshes._collapse_bad(V, F, fixed, meshes._PlaneZ(), 30.0, mark=True, fast=True)
    assert a[3] > 10 and a[3] == b[3]
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])
    assert 0 < b[4].sum() <= a[3]  # a vertex may be kept by several collapses


def test_sphere_delaunay_matches_the_convex_hull():
    from scipy.spatial import ConvexHull

    X = np.random.default_rng(8).normal(size=(4000, 3))
    X /= np.linalg.norm(X, axis=1, keepdims=True)
    key = lambda T: np.sort((lambda S: S[:, 0] * len(X) ** 2 + S[:, 1] * len(X) + S[:, 2])(np.sort(T, axis=1).astype(np.int64)))
    assert np.array_equal(key(meshes._sphere_delaunay(X)), key(ConvexHull(X).simplices))


def _check_manifold_disk(V, F):
    from crackle.base.geometry import degenerate_counts, face_areas

    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    _, cnt = np.unique(E, axis=0, return_counts=True)
    assert cnt.max() <= 2
    d = degenerate_counts(V, F)
    assert d["faces"] == 0 and d["edges"] == 0
    assert face_areas(V, F).sum() == pytest.approx(1.0)


def test_remesh_drops_a_flat_face_on_the_boundary():
    """remesh_botsch left dragon-48k (at glaze's spacing) a face whose third vertex sits on its
    boundary edge (the core refuses zero area): the face goes, its vertex joins the outline."""
    from crackle.mesh.repair import _drop_degenerate

    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 0], [0.5, 0, 0]], float)
    F = np.array([[0, 5, 4], [5, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4], [0, 1, 5]])
    V2, F2 = _drop_degenerate(V, F)
    assert len(F2) == 5 and not any(sorted(f) == [0, 1, 5] for f in F2.tolist())
    _check_manifold_disk(V2, F2)


def test_remesh_merges_a_vanishing_edge():
    """Two vertices at one point (six of the dragon's remeshed faces): merged, the two faces
    on their edge go, the fan around the point is whole again."""
    from crackle.mesh.repair import _drop_degenerate

    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 0], [0.5, 0.1, 0],
                  [0.5, 0.5 + 1e-13, 0]], float)
    F = np.array([[0, 5, 4], [5, 1, 4], [1, 6, 4], [1, 2, 6], [2, 3, 6], [6, 3, 4], [3, 0, 4], [0, 1, 5]])
    V2, F2 = _drop_degenerate(V, F)
    assert len(V2) == 6 and len(F2) == 6
    _check_manifold_disk(V2, F2)
    F0 = np.array([[0, 5, 4], [1, 2, 4]])
    assert _drop_degenerate(V[:6], F0)[1] is F0  # nothing degenerate: returned as it is


DRAGON_203K = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "dragon-203k.ply"


@pytest.mark.skipif(not DRAGON_203K.is_file(), reason="../shared/data/dragon-203k.ply not present")
def test_remeshing_a_fine_mesh_down_survives_a_decimation_that_pinches_edges():
    """Remeshing dragon-203k to crackle-glass's spacing decimates it first (199k -> ~17k faces),
    and the quadric collapses left edges of three or more faces, which remesh_botsch refused
    ('--remesh failed ... non-manifold', though no --remesh was asked for): the decimated mesh
    is repaired before remeshing. The remeshed surface is a valid mesh for the core."""
    from crackle._core import check_mesh
    from crackle.base.geometry import face_areas
    from crackle.mesh import meshes, repair
    from crackle.mesh.read import load

    m = load(DRAGON_203K)
    edge = 0.003755  # crackle-glass's simulation edge on this mesh
    fine_faces = len(m.faces)
    area = float(face_areas(m.vertices, m.faces).sum())
    expect = 4.0 * area / (math.sqrt(3.0) * edge * edge)  # as repair.remesh sizes it
    Vd, Fd = repair.decimate(m.vertices, m.faces, int(1.5 * expect))
    gpy = meshes.gpytoolbox()
    assert len(gpy.non_manifold_edges(Fd.astype(np.int32))) > 0  # what the decimation does here
    V, F, _, note = repair.remesh(m.vertices, m.faces, edge)
    check_mesh(V, F)
    assert fine_faces > 3 * len(F) and "remesh_botsch" in note
