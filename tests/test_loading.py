"""Real meshes in: every test mesh loads (repairs reported) or fails with a message naming the
problem; regular meshes warn; --remesh gives meshes the core accepts; the vase and the teacup."""

import crackle.base.geometry
import crackle.mesh.read
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

import crackle
from conftest import needs_core
from crackle.base.errors import CrackleError
from crackle.mesh import meshes
from crackle.mesh import repair

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
FILES = sorted(p for p in DATA.glob("*") if p.suffix.lower() in crackle.mesh.read.MESH_SUFFIXES) if DATA.is_dir() else []


@needs_core
@pytest.mark.skipif(not FILES, reason="../shared/data not present")
@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_every_shared_mesh_loads_after_repair_or_says_why(path):
    from crackle._core import check_mesh

    try:
        m = crackle.load(path)
    except CrackleError as exc:  # a refusal must name the problem and the file
        assert path.name in str(exc) and ("face" in str(exc) or "edge" in str(exc))
        return
    report = check_mesh(m.vertices, m.faces)  # what the core would refuse is repaired
    assert report["merged_vertices"] == 0 and report["faces"] == len(m.faces)
    if "teapot" in path.name:  # a seamed patch tessellation: pinched poles and a regular grid
        assert any("non-manifold vertex" in n for n in m.notes)
        assert any(n.startswith("warning: the mesh looks regular") for n in m.notes)
    if "dragon" in path.name:  # duplicated two-sided faces, non-manifold edges: repaired, reported
        assert any("two-sided" in n for n in m.notes) and any("non-manifold edge" in n for n in m.notes)
    if "uv" in path.name:
        assert m.corner_uv is not None and m.corner_uv.shape == (len(m.faces), 3, 2)
        assert 0.0 <= m.corner_uv.min() and m.corner_uv.max() <= 1.0
    if path.name in ("bunny-4k.obj", "bunny-56k.obj"):
        assert m.notes == ()  # clean, closed, irregular: nothing to say


def _obj(path, V, F):
    path.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in V) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F))
    return path


@needs_core
def test_repairs_are_made_and_reported(tmp_path):
    from crackle._core import check_mesh

    ico = trimesh.creation.icosphere(2)
    V, F = np.asarray(ico.vertices), np.asarray(ico.faces)
    bad = F.copy()
    bad[::5] = bad[::5][:, ::-1]  # inconsistent orientation
    bad = np.vstack([bad, bad[:3], [[0, 0, 1]], [[1, 2, 3], [1, 3, 2]]])  # duplicates, a degenerate face, a flap
    Vx = np.vstack([V, [[5.0, 5.0, 5.0]]])  # an unused vertex
    m = crackle.load(_obj(tmp_path / "bad.obj", Vx, bad))
    text = " | ".join(m.notes)
    for word in ("use a vertex twice", "duplicate face", "two-sided", "flipped"):
        assert word in text, (word, text)
    directed = {tuple(e) for e in np.concatenate([m.faces[:, [0, 1]], m.faces[:, [1, 2]], m.faces[:, [2, 0]]]).tolist()}
    assert len(directed) == 3 * len(m.faces)  # consistently oriented
    vol = np.einsum("ij,ij->", m.vertices[m.faces[:, 0]], np.cross(m.vertices[m.faces[:, 1]], m.vertices[m.faces[:, 2]]))
    assert vol > 0  # closed: outward
    check_mesh(m.vertices, m.faces)
    _, _, _, notes = repair.repair(Vx, F)  # (trimesh drops unused vertices of OBJ files itself)
    assert notes == ["dropped 1 vertex no face uses"]


@needs_core
def test_a_pinched_vertex_is_split_and_the_core_accepts_it(tmp_path):
    from crackle._core import check_mesh

    # two cones (closed fans) sharing their apex
    ring = [(math.cos(t), math.sin(t), 0.0) for t in np.linspace(0, 2 * math.pi, 7)[:-1]]
    V = [(0.0, 0.0, 0.0)] + [(x, y, 1.0) for x, y, _ in ring] + [(x, y, -1.0) for x, y, _ in ring]
    F = [(0, 1 + i, 1 + (i + 1) % 6) for i in range(6)] + [(0, 7 + (i + 1) % 6, 7 + i) for i in range(6)]
    with pytest.raises(ValueError, match="non-manifold"):
        check_mesh(np.array(V), np.array(F))
    m = crackle.load(_obj(tmp_path / "pinch.obj", V, F))
    assert any("non-manifold vertex" in n for n in m.notes)
    assert check_mesh(m.vertices, m.faces)["vertices"] == 14


def test_what_cannot_be_repaired_fails_with_a_message(tmp_path):
    # a Möbius strip
    n = 12
    V = []
    for i in range(n):
        t = 2 * math.pi * i / n
        for s in (-0.3, 0.3):
            V.append(((1 + s * math.cos(t / 2)) * math.cos(t), (1 + s * math.cos(t / 2)) * math.sin(t), s * math.sin(t / 2)))
    F = []
    for i in range(n):
        a, b = 2 * i, 2 * i + 1
        c, d = (2 * (i + 1), 2 * (i + 1) + 1) if i < n - 1 else (1, 0)
        F += [(a, c, b), (b, c, d)]
    with pytest.raises(CrackleError, match="Möbius"):
        crackle.load(_obj(tmp_path / "moebius.obj", V, F))
    # a fan of many faces on one edge: too much to cut out
    V = [(0, 0, 0), (1, 0, 0)] + [(0.5, math.cos(t), math.sin(t)) for t in np.linspace(0, 3, 8)]
    F = [(0, 1, 2 + k) for k in range(8)]
    with pytest.raises(CrackleError, match=r"non-manifold.*faces \[0, 1, 2"):
        crackle.load(_obj(tmp_path / "fins.obj", V, F))
    (tmp_path / "nan.obj").write_text("v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(CrackleError, match="NaN"):
        crackle.load(tmp_path / "nan.obj")


def test_regular_meshes_warn_and_irregular_ones_do_not(tmp_path):
    g = meshes.grid48(30)
    m = crackle.load(_obj(tmp_path / "grid.obj", g.vertices, g.faces))
    assert any(n.startswith("warning:") and "regular" in n for n in m.notes)
    assert repair.regularity(g.vertices, g.faces) > 0.8
    p = meshes.plane(triangles=2000)
    assert repair.regularity_warning(p.vertices, p.faces) is None
    ico = trimesh.creation.icosphere(3)  # a subdivided icosahedron is regular too
    assert repair.regularity_warning(ico.vertices, ico.faces) is not None


@needs_core
def test_remesh_breaks_regularity_and_passes_validate(tmp_path):
    g = meshes.grid48(30)
    path = _obj(tmp_path / "grid.obj", g.vertices, g.faces)
    m = crackle.load(path, remesh=0.05)
    assert m.source == f"{path.resolve()}?remesh=0.05"
    assert any("remeshed" in n for n in m.notes)
    assert repair.regularity_warning(m.vertices, m.faces) is None
    q = meshes.quality(m.vertices, m.faces)
    assert q["min_angle_deg"] > 10 and q["share_below_25"] < 0.02
    sim = crackle.Simulation(m, {"iterations": 5, "toughness": 0.1, "initial_shrinkage": 0.5})
    sim.validate()
    sim.run(progress=False)
    sim.validate()
    again = crackle.load(f"{path}?remesh=0.05")  # the recorded source re-loads the same mesh
    assert np.array_equal(again.faces, m.faces) and np.array_equal(again.vertices, m.vertices)


def test_remesh_carries_texture_coordinates(tmp_path):
    g = meshes.grid48(12)
    uv = (g.vertices[:, :2] + 1) / 2
    path = tmp_path / "uv.obj"
    path.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in g.vertices) + "".join(f"vt {u} {v}\n" for u, v in uv)
                    + "".join(f"f {a}/{a} {b}/{b} {c}/{c}\n" for a, b, c in g.faces + 1))
    m = crackle.load(path, remesh=0.1)
    assert m.corner_uv is not None
    expect = (m.vertices[m.faces][:, :, :2] + 1) / 2
    assert np.allclose(m.corner_uv, expect, atol=1e-6)


@needs_core
def test_cli_remesh_option_and_clean_errors(tmp_path):
    from typer.testing import CliRunner

    import crackle.cli.main as cli

    g = meshes.grid48(20)
    path = _obj(tmp_path / "grid.obj", g.vertices, g.faces)
    runner = CliRunner()
    args = cli._normalize_argv(["run", str(path), "--remesh", "--set", "iterations=3", "--out", str(tmp_path / "o")])
    assert args[2:4] == ["--remesh", "auto"]
    r = runner.invoke(cli.app, args)
    assert r.exit_code == 0, r.output
    assert "remeshed" in r.output and "looks regular" not in r.output
    r = runner.invoke(cli.app, ["run", str(path), "--set", "iterations=3", "--out", str(tmp_path / "p")])
    assert r.exit_code == 0 and "warning: the mesh looks regular" in r.output
    (tmp_path / "fins.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 2 5\n")
    r = runner.invoke(cli.app, ["run", str(tmp_path / "fins.obj"), "--out", str(tmp_path / "q")])
    assert r.exit_code == 2 and "Traceback" not in r.output and "non-manifold" in r.output
    r = runner.invoke(cli.app, cli._normalize_argv(["run", "builtin:plane", "--remesh", "0.1"]))
    assert r.exit_code == 2 and "built-in" in r.output


@pytest.mark.parametrize("name", ["vase", "teacup"])
def test_surfaces_of_revolution(name):
    m = meshes.from_spec(f"builtin:{name}?triangles=4000")
    q = meshes.quality(m.vertices, m.faces)
    assert q["boundary_loops"] == 1 and q["euler_characteristic"] == 1  # a disk: one rim
    assert q["min_angle_deg"] > 18 and q["share_below_25"] < 0.01
    assert abs(len(m.faces) - 4000) <= 1
    loop = meshes._boundary_loops(m.faces)[0]
    rim = m.vertices[loop]
    rz = (0.42, 2.0) if name == "vase" else (0.4, 0.0)
    assert np.allclose(np.hypot(rim[:, 0], rim[:, 1]), rz[0]) and np.allclose(rim[:, 2], rz[1])
    # outward normals: a vase's point away from the axis on its belly; a cup's out of the
    # ceramic (into the cup on the inside wall, away from the axis on the outside)
    N, _ = crackle.base.geometry.face_normals(m.vertices, m.faces, areas=True)
    c = m.vertices[m.faces].mean(axis=1)
    radial = np.einsum("ij,ij->i", N[:, :2], c[:, :2] / np.linalg.norm(c[:, :2], axis=1, keepdims=True))
    if name == "vase":
        belly = (c[:, 2] > 0.4) & (c[:, 2] < 0.8)
        assert np.all(radial[belly] > 0.5)
    else:
        inner = (np.hypot(c[:, 0], c[:, 1]) < 0.61) & (c[:, 2] > 0.3) & (c[:, 2] < 0.4)
        outer = (np.hypot(c[:, 0], c[:, 1]) > 0.61) & (c[:, 2] > 0.3) & (c[:, 2] < 0.4)
        assert inner.any() and outer.any()
        assert np.all(radial[inner] < -0.5) and np.all(radial[outer] > 0.5)
