"""The fast paths of a run's start-up and outputs (performance issue #16) give what the code
they replace gave, bit for bit: numpy's functions, meshes.quality, json's float repr."""

import json

import numpy as np
import pytest

from crackle.outputs import records


def test_median_and_in_sorted_equal_numpys():
    """The helpers that keep numpy.ma out of a run give numpy's answers bit for bit."""
    from crackle.base.geometry import in_sorted, median

    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 4, 7, 10, 1001, 4096):
        a = rng.standard_normal(n) * 10.0 ** rng.uniform(-3, 6)
        for arr in (a, np.round(a, 1), np.abs(a)):
            assert median(arr) == float(np.median(arr))
        keys = rng.integers(0, 3 * n, size=2 * n)
        table = np.sort(rng.integers(0, 3 * n, size=n))
        assert np.array_equal(in_sorted(table, keys), np.isin(keys, table))
    assert np.isnan(median(np.array([1.0, np.nan, 2.0])))
    assert not in_sorted(np.zeros(0, dtype=np.int64), np.arange(3)).any()


def test_the_builtins_load_check_measures_what_quality_does():
    """meshes._check's lean measures (every built-in load runs them) equal meshes.quality's."""
    from crackle.mesh import meshes

    for spec in ("builtin:plane?triangles=2000", "builtin:sphere?triangles=2000", "builtin:cylinder?triangles=2000"):
        m = meshes.from_spec(spec)
        V, F = m.vertices, m.faces
        he = np.concatenate([F[:, [1, 2]], F[:, [2, 0]], F[:, [0, 1]]])
        lean = meshes._check_measures(V, F, he, int(F.max()) + 1)
        full = meshes.quality(V, F)
        assert lean == {k: full[k] for k in lean}, spec
    # an open strip of two triangles: one boundary loop, Euler characteristic 1
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    he = np.concatenate([F[:, [1, 2]], F[:, [2, 0]], F[:, [0, 1]]])
    lean = meshes._check_measures(V, F, he, 4)
    assert lean["boundary_loops"] == 1 and lean["euler_characteristic"] == 1 and lean["vertices"] == 4


def test_cross_rows_is_np_cross():
    from crackle.base.geometry import cross_rows

    rng = np.random.default_rng(5)
    for shape in ((0, 3), (1, 3), (1000, 3), (3,)):
        a, b = rng.standard_normal(shape) * 1e3, rng.standard_normal(shape)
        assert np.array_equal(cross_rows(a, b).view(np.int64), np.cross(a, b).view(np.int64))
        a32 = a.astype(np.float32)
        assert cross_rows(a32, a32[::-1]).dtype == np.cross(a32, a32[::-1]).dtype


def _values(rng, mode, n, c):
    if mode == 0:
        return rng.uniform(-1, 1, (n, c))
    if mode == 1:
        return np.sign(rng.standard_normal((n, c))) * 10.0 ** rng.uniform(-8, 20, (n, c))
    if mode == 2:
        return rng.integers(-10**6, 10**6, (n, c)).astype(float) * 10.0 ** rng.integers(-12, 12, (n, c))
    if mode == 3:
        return np.round(rng.uniform(-1000, 1000, (n, c)), int(rng.integers(0, 6)))
    if mode == 4:
        return rng.choice([0.0, 1.0, -1.0, 0.5, 1e-4, 9.99999999e-5, 1e16, 1e17, 9999999999999998.0, 123456789.0,
                           1234567890.0, 0.001, 100.0, 1e-300, 5e-324, 1.7976931348623157e308], (n, c))
    return 10.0 ** rng.integers(-6, 18, (n, c)) * rng.choice([1, -1, 9.99999999, 1.00000001], (n, c))


@pytest.mark.parametrize("mode", range(6))
def test_float_rows_json_is_json(mode):
    """cracks.json's vectorised numbers: json.dumps's bytes for every value form (fixed and
    exponent notation, integers, zeros, powers of ten, the extremes)."""
    rng = np.random.default_rng(mode)
    for _ in range(40):
        n, c = int(rng.integers(0, 500)), int(rng.integers(1, 5))
        v = records._round_array(_values(rng, mode, n, c))
        assert records._float_rows_json(v) == json.dumps(v.tolist(), separators=(",", ":")).encode()
    for rows in ([[0.0, 0.0, 1.0]] * 4, [[-0.0, 0.0, 1.0]] * 3, [[-0.0, 2.5], [0.0, -2.5]], [[7.0]]):
        v = np.array(rows)
        assert records._float_rows_json(v) == json.dumps(rows, separators=(",", ":")).encode()


def test_cracks_json_bytes_are_cracks_dict_dumped():
    result = {"nodes": np.array([[0.1, -0.25, 3.0], [1e-5, 2.0, -7.125]]), "normals": np.array([[0.0, 0.0, 1.0]] * 2),
              "edges": np.array([[0, 1, 0, 3]]), "tips": np.array([1]), "outline": [np.array([0, 1])],
              "area": 4.0, "scale": 0.123456789123}
    want = records._json(records.cracks_dict(result)).encode()
    assert records.cracks_json_bytes(result) == want
    with pytest.raises(Exception, match="NaN"):
        records.cracks_json_bytes({**result, "nodes": np.array([[np.nan, 0.0, 0.0], [0.0, 0.0, 0.0]])})


def test_vertex_normals_sum_as_per_component_bincounts():
    from crackle.base.geometry import face_normals, vertex_normals

    rng = np.random.default_rng(9)
    V = rng.standard_normal((400, 3))
    F = rng.integers(0, 400, (700, 3))
    fn = face_normals(V, F, unit=False)
    idx = F.T.ravel()
    want = np.zeros_like(V)
    for c in range(3):  # the previous form, whose sums are np.add.at's over corners 0, 1, 2
        want[:, c] = np.bincount(idx, weights=np.tile(fn[:, c], 3), minlength=len(V))
    want /= np.maximum(np.linalg.norm(want, axis=1, keepdims=True), 1e-300)
    assert np.array_equal(vertex_normals(V, F).view(np.int64), want.view(np.int64))


def test_sizings_mean_edge_is_the_norms_mean():
    """sim.scale.mean_edge (the pattern's sizing reads it, summary.json records it): the mean of
    np.linalg.norm over the faces' edges, bit for bit."""
    from crackle.sim.scale import mean_edge

    rng = np.random.default_rng(11)
    for _ in range(20):
        V = rng.standard_normal((300, 3)) * 10.0 ** rng.uniform(-3, 3, (300, 1))
        F = rng.integers(0, 300, (int(rng.integers(1, 5000)), 3))
        want = float(np.linalg.norm(V[F[:, [1, 2, 0]]] - V[F], axis=2).mean())
        assert mean_edge(V, F) == want
        assert mean_edge(V, F.astype(np.uint32)) == want
