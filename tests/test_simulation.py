"""crackle.Simulation / crackle.Result over the Rust core (skipped until it is built)."""

import crackle.outputs.folder
import crackle.outputs.ply
import numpy as np
import pytest

import crackle
from crackle.base.errors import CrackleError
from crackle.api.simulation import RESULT_KEYS
from conftest import needs_core

pytestmark = needs_core

SMALL = "builtin:plane?triangles=2000"
FEW = {"iterations": 15, "cracks_per_iteration": 6, "toughness": 0.1, "initial_shrinkage": 0.5, "relax_rate": 0.05,
       "stress_noise": 0.05}  # noise: the seed only matters where something is random


@pytest.fixture(scope="module")
def mesh():
    return crackle.meshes.from_spec(SMALL)


@pytest.fixture(scope="module")
def result(mesh):
    sim = crackle.Simulation(mesh, FEW, seed=3)
    sim.run(progress=False)
    return sim.result()


def test_result_exposes_the_core_arrays(result, mesh):
    for key in RESULT_KEYS:
        assert key in result and getattr(result, key) is result[key]
    v, f = result.vertices, result.faces
    assert v.shape[1] == 3 and f.shape[1] == 3 and f.max() < len(v)
    assert result.origin.shape == (len(v),) and result.face_stress.shape == (len(f), 6)
    assert result.crack_sides.shape[1] == 4 and result.edges.shape[1] == 4
    assert result.counts["triangles_in"] == len(mesh.faces) and result.counts["triangles_out"] == len(f)
    assert result.counts["iterations"] <= FEW["iterations"]
    assert result.seed == 3 and result.mesh_source == mesh.source
    assert result.config["params"]["iterations"] == 15
    # python timings wrap the core's
    assert {"mesh", "total"} <= set(result.timings) and result.timings["total"] >= result.timings["mesh"]
    with pytest.raises(AttributeError):
        result.no_such_array


def test_mesh_inputs_are_equivalent(mesh):
    a = crackle.Simulation(mesh, FEW, seed=1).run(progress=False).result()
    b = crackle.Simulation((mesh.vertices, mesh.faces), FEW, seed=1).run(progress=False).result()
    c = crackle.Simulation(SMALL, FEW, seed=1).run(progress=False).result()
    for key in ("vertices", "faces", "edges", "crack_sides"):
        assert np.array_equal(a[key], b[key]) and np.array_equal(a[key], c[key])


def test_same_seed_same_result_other_seed_other_result(mesh, result):
    again = crackle.Simulation(mesh, FEW, seed=3).run(progress=False).result()
    other = crackle.Simulation(mesh, FEW, seed=4).run(progress=False).result()
    assert np.array_equal(again.vertices, result.vertices) and np.array_equal(again.edges, result.edges)
    same = all(other[k].shape == result[k].shape and np.array_equal(other[k], result[k])
               for k in ("vertices", "edges", "face_stress"))
    assert not same


def test_step_and_progress_callback(mesh):
    sim = crackle.Simulation(mesh, dict(FEW, iterations=4), seed=0)
    assert sim.iteration == 0 and not sim.done
    assert sim.step() in (True, False)
    assert sim.iteration == 1
    calls = []
    sim.run(progress=lambda i, n: calls.append((i, n)))
    assert sim.done and not sim.step()
    assert calls and calls[-1][0] == sim.iteration and all(n == 4 for _, n in calls)


def test_preset_config_is_accepted(mesh):
    cfg = crackle.presets.load("mud")
    sim = crackle.Simulation(mesh, crackle.params.merge(cfg, {"params": {"iterations": 2}}))
    assert sim.config["params"]["propagation"] == 0.85 and sim.config["params"]["iterations"] == 2


def test_python_errors_are_crackle_errors(mesh):
    with pytest.raises(CrackleError, match="did you mean 'toughness'"):
        crackle.Simulation(mesh, {"toughnes": 0.1})
    with pytest.raises(CrackleError, match="seed"):
        crackle.Simulation(mesh, seed=-1)
    with pytest.raises(CrackleError, match=r"\(N, 3\)"):
        crackle.Simulation((np.zeros((3, 2)), [[0, 1, 2]]))
    with pytest.raises(CrackleError, match="fixed"):
        crackle.Simulation(mesh, fixed=np.zeros(3, bool))
    with pytest.raises(CrackleError, match="not found"):
        crackle.Simulation("/no/such/mesh.obj")
    assert issubclass(CrackleError, ValueError)


def test_core_errors_surface_with_the_core_message():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    with pytest.raises(ValueError) as exc:
        crackle.Simulation((v, np.array([[0, 1, 7]])))  # index out of range
    assert str(exc.value)  # the core's message, not empty
    v[1, 0] = np.nan
    with pytest.raises(ValueError):
        crackle.Simulation((v, np.array([[0, 1, 2]])))


def test_save_writes_the_output_folder(result, tmp_path):
    paths = result.save(tmp_path / "o")
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == sorted(crackle.outputs.folder.OUTPUT_FILES)
    ply = crackle.outputs.ply.read_ply(paths["cracked.ply"])
    from crackle.outputs import post

    shaded = post.shaded(result, result.config)  # cracked.ply is the shading split (§6.1)
    assert np.array_equal(ply["face"]["vertex_indices"], shaded["faces"])
    assert len(ply["crack_edge"]) == len(result.crack_sides)
    import json

    summary = json.loads(paths["summary.json"].read_text())
    assert summary["counts"] == shaded["counts"] and summary["seed"] == 3
    assert {k: v for k, v in summary["counts"].items() if k not in ("triangles_out", "vertices_out", "shading_splits")} \
        == {k: v for k, v in result.counts.items() if k not in ("triangles_out", "vertices_out")}
    assert result.timings == summary["seconds"] and "output" in result.timings
