"""Writers of the output folder and the mesh loader, on synthetic results of the contract's shape
(crackle/_core.pyi, Result): no Rust extension needed."""

import crackle.base.files
import crackle.mesh.read
import crackle.outputs.folder
import crackle.outputs.ply
import crackle.outputs.records
import json
import os
import tomllib

import numpy as np
import pytest
import trimesh
from PIL import Image

from crackle.base.errors import CrackleError
from conftest import needs_core
from crackle.outputs import crackmap


def synthetic_result(seed=0):
    """Two squares side by side, split into triangles, with a crack along x = 1 (two copies of
    the two vertices there): a small result with every key of the contract."""
    rng = np.random.default_rng(seed)
    # nodes 0..5: (0,0) (1,0) (2,0) (0,1) (1,1) (2,1); the crack runs from node 1 to node 4
    nodes = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0]], float)
    # vertices: nodes plus copies 6 (of 1) and 7 (of 4) for the right-hand side
    vertices = np.vstack([nodes, nodes[[1, 4]]]) * 0.5 + 0.1
    origin = np.array([0, 1, 2, 3, 4, 5, 1, 4], np.uint32)
    faces = np.array([[0, 1, 4], [0, 4, 3], [6, 2, 5], [6, 5, 7]], np.uint32)
    return {
        "vertices": vertices,
        "faces": faces,
        "origin": origin,
        "face_stress": rng.standard_normal((4, 6)),
        "crack_sides": np.array([[1, 4, 0, 3], [6, 7, 0, 3]], np.uint32),
        "nodes": nodes * 0.5 + 0.1,
        "normals": np.tile([0.0, 0.0, 1.0], (6, 1)),
        "edges": np.array([[1, 4, 0, 3]], np.uint32),
        "tips": np.array([], np.uint32),
        "outline": [np.array([0, 1, 2, 5, 4, 3], np.uint32)],
        "displacement": np.zeros((8, 3)),
        "area": 0.5,
        "scale": 1.5,
        "counts": {"triangles_in": 4, "triangles_out": 4, "vertices_out": 8, "crack_edges": 1,
                   "crack_events": 1, "noops": 0, "iterations": 4, "tips": 0},
        "seconds": {"setup": 0.1, "relax": 0.2, "separation": 0.0, "crack": 0.0, "total": 0.3},
        "stability_dt": 0.2,
    }


CONFIG = {"name": "mud", "figure": "Fig. 5.4", "description": "d", "preset": "mud",
          "params": {"toughness": 0.1, "iterations": 300, "relax_rate": 1 / 3},
          "stress": [{"kind": "shrinkage", "amount": 0.5}], "fixed": [], "stages": [], "sets": []}


# --- PLY --------------------------------------------------------------------------------------


def test_ply_round_trip_through_our_reader(tmp_path):
    r = synthetic_result()
    crackle.outputs.ply.write_ply(tmp_path / "c.ply", r)
    ply = crackle.outputs.ply.read_ply(tmp_path / "c.ply")
    assert list(ply) == ["vertex", "face", "crack_edge"]
    v = ply["vertex"]
    assert v.dtype.names == ("x", "y", "z", "origin")
    assert np.array_equal(np.c_[v["x"], v["y"], v["z"]], r["vertices"])
    assert np.array_equal(v["origin"], r["origin"]) and v["origin"].dtype == np.dtype("<u4")
    f = ply["face"]
    assert (f["vertex_indices_count"] == 3).all() and f["vertex_indices_count"].dtype == np.uint8
    assert np.array_equal(f["vertex_indices"], r["faces"])
    assert np.array_equal(np.c_[[f[k] for k in ("sxx", "sxy", "sxz", "syy", "syz", "szz")]].T, r["face_stress"])
    e = ply["crack_edge"]
    assert e.dtype.names == ("vertex1", "vertex2", "set", "iteration")
    assert np.array_equal(np.c_[e["vertex1"], e["vertex2"], e["set"], e["iteration"]], r["crack_sides"])


def test_ply_is_read_by_trimesh(tmp_path):
    r = synthetic_result()
    crackle.outputs.ply.write_ply(tmp_path / "c.ply", r)
    m = trimesh.load(tmp_path / "c.ply", process=False)
    assert np.allclose(m.vertices, r["vertices"])
    assert np.array_equal(m.faces, r["faces"])


def test_ply_header_is_exactly_the_documented_one():
    data = crackle.outputs.ply.ply_bytes(synthetic_result())
    header = data[: data.index(b"end_header\n")].decode().splitlines()
    assert header[:2] == ["ply", "format binary_little_endian 1.0"]
    body = [h for h in header if not h.startswith("comment")][2:]
    assert body == [
        "element vertex 8", "property double x", "property double y", "property double z", "property uint origin",
        "element face 4", "property list uchar uint vertex_indices", "property double sxx", "property double sxy",
        "property double sxz", "property double syy", "property double syz", "property double szz",
        "element crack_edge 2", "property uint vertex1", "property uint vertex2", "property uint set",
        "property uint iteration",
    ]
    # binary size: header + 8*(3*8+4) + 4*(1+12+48) + 2*16
    assert len(data) == data.index(b"end_header\n") + 11 + 8 * 28 + 4 * 61 + 2 * 16


def test_ply_bytes_are_deterministic_and_follow_the_data():
    assert crackle.outputs.ply.ply_bytes(synthetic_result(0)) == crackle.outputs.ply.ply_bytes(synthetic_result(0))
    assert crackle.outputs.ply.ply_bytes(synthetic_result(0)) != crackle.outputs.ply.ply_bytes(synthetic_result(1))


def test_files_are_written_from_pieces_as_their_bytes(tmp_path):
    # the writers hand atomic_write their headers and arrays' buffers (no joined copy, #16):
    # the file is the bytes function's, byte for byte, non-contiguous arrays included
    from crackle.base.files import atomic_write, raw_bytes
    from crackle.outputs import export

    r = synthetic_result()
    path = crackle.outputs.ply.write_ply(tmp_path / "c.ply", r)
    assert path.read_bytes() == crackle.outputs.ply.ply_bytes(r)
    a = np.arange(24, dtype="<f8").reshape(4, 6)[:, ::2]
    assert bytes(raw_bytes(a)) == a.tobytes() and bytes(raw_bytes(a[:0])) == b""
    parts = [export.part("t", r["vertices"], r["faces"], attributes={"_X": np.arange(len(r["vertices"]), dtype=float)})]
    atomic_write(tmp_path / "t.glb", export.glb_pieces(parts, z_up=True))
    assert (tmp_path / "t.glb").read_bytes() == export.glb_bytes(parts, z_up=True)
    assert int.from_bytes((tmp_path / "t.glb").read_bytes()[8:12], "little") == (tmp_path / "t.glb").stat().st_size


def test_ply_refuses_inconsistent_arrays():
    r = synthetic_result()
    r["origin"] = r["origin"][:-1]
    with pytest.raises(CrackleError, match="origins"):
        crackle.outputs.ply.ply_bytes(r)


# --- atomic writes ------------------------------------------------------------------------


def test_atomic_write_replaces_and_leaves_no_temporary_files(tmp_path):
    p = tmp_path / "a.txt"
    p.write_text("old")
    crackle.base.files.atomic_write(p, "new")
    assert p.read_text() == "new"
    assert os.listdir(tmp_path) == ["a.txt"]


def test_atomic_write_keeps_the_old_file_when_writing_fails(tmp_path):
    p = tmp_path / "a.txt"
    p.write_text("old")
    with pytest.raises(TypeError):
        crackle.base.files.atomic_write(p, 12345)  # not bytes: fails while writing the temporary file
    assert p.read_text() == "old"
    assert os.listdir(tmp_path) == ["a.txt"]


# --- cracks.json / params.toml / summary.json ---------------------------------------------


def test_cracks_json_content(tmp_path):
    r = synthetic_result()
    r["nodes"][0] = [1 / 3, -0.0, 2.0]
    crackle.outputs.records.write_cracks_json(tmp_path / "c.json", r)
    d = json.loads((tmp_path / "c.json").read_text())
    assert list(d) == ["nodes", "normals", "edges", "tips", "outline", "area", "scale"]
    assert d["nodes"][0] == [0.333333333, 0.0, 2.0]  # 9 significant digits, no -0
    assert "-0.0" not in (tmp_path / "c.json").read_text()
    assert np.allclose(d["nodes"], r["nodes"], atol=1e-9)
    assert d["edges"] == [[1, 4, 0, 3]] and d["tips"] == []
    assert len(d["outline"]) == 1 and np.allclose(d["outline"][0], r["nodes"][[0, 1, 2, 5, 4, 3]])
    assert d["area"] == 0.5 and d["scale"] == 1.5


def test_cracks_json_refuses_nan(tmp_path):
    r = synthetic_result()
    r["nodes"][2, 1] = np.nan
    with pytest.raises(CrackleError, match="NaN"):
        crackle.outputs.records.write_cracks_json(tmp_path / "c.json", r)
    assert not (tmp_path / "c.json").exists()


def test_params_toml_round_trips_exactly():
    text = crackle.outputs.records.params_toml(CONFIG, seed=42, mesh="builtin:plane?triangles=2000&seed=0", scale=1.25)
    d = tomllib.loads(text)
    assert d["params"] == CONFIG["params"]  # floats exact (1/3 survives)
    assert type(d["params"]["iterations"]) is int
    assert (d["seed"], d["mesh"], d["scale"], d["preset"], d["name"]) == (
        42, "builtin:plane?triangles=2000&seed=0", 1.25, "mud", "mud")
    assert d["stress"] == CONFIG["stress"] and d["version"]
    assert text == crackle.outputs.records.params_toml(dict(CONFIG), seed=42, mesh="builtin:plane?triangles=2000&seed=0", scale=1.25)


@needs_core
def test_save_writes_the_whole_folder(tmp_path):
    r = synthetic_result()
    paths = crackle.outputs.folder.save(tmp_path / "out", r, CONFIG, 5, "builtin:x", {"mesh": 0.5, "setup": 0.1, "total": 1.0})
    assert sorted(paths) == sorted(crackle.outputs.folder.OUTPUT_FILES)
    assert sorted(os.listdir(tmp_path / "out")) == sorted(crackle.outputs.folder.OUTPUT_FILES)
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["counts"] == r["counts"] and s["seed"] == 5 and s["preset"] == "mud" and s["version"]
    secs = s["seconds"]
    assert {"mesh", "setup", "output", "total"} <= set(secs)
    assert secs["total"] >= 1.0 + secs["output"] - 1e-6 and secs["output"] > 0
    assert list(secs) == ["mesh", "setup", "output", "simulation", "total"]  # phases in order, total last
    assert list(s["counts"]) == list(r["counts"])  # the contract's order
    # same inputs, same bytes (everything except the timings in summary.json)
    crackle.outputs.folder.save(tmp_path / "again", r, CONFIG, 5, "builtin:x", {"total": 1.0})
    for name in ("cracked.ply", "cracks.json", "params.toml", "crackmap.png"):
        assert (tmp_path / "out" / name).read_bytes() == (tmp_path / "again" / name).read_bytes(), name


def test_save_into_a_file_path_is_a_clear_error(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(CrackleError, match="output"):
        crackle.outputs.folder.save(tmp_path / "f", synthetic_result(), CONFIG, 0, "builtin:x")


# --- crackmap.png -------------------------------------------------------------------------


def test_crackmap_draws_cracks_black_outline_grey_background_white(tmp_path):
    r = synthetic_result()
    crackmap.write(tmp_path / "m.png", r)
    img = Image.open(tmp_path / "m.png")
    assert img.mode == "RGB" and max(img.size) == 1024
    w, h = img.size
    assert w == pytest.approx(2 * h, rel=0.05)  # the domain is 2:1 (x by y)
    a = np.asarray(img.convert("L")).astype(int)
    # the crack is the vertical line x = 1 (middle of the image), between y = 0 and 1
    col = a[h // 4 : 3 * h // 4, w // 2 - 3 : w // 2 + 3]
    assert col.min(axis=1).max() < 60  # dark on every row
    # the outline (bottom edge) is grey, not black, not white
    bottom = a[h - 40 :, w // 4]
    assert 90 < bottom.min() < 230
    # background white
    assert a[h // 2, w // 4] == 255 and a[h // 2, 3 * w // 4] == 255


def test_projection_of_planar_and_curved_points():
    xy = np.random.default_rng(0).random((50, 2))
    uv, planar = crackmap.projection(np.c_[xy, np.full(50, 3.0)])
    assert planar and np.array_equal(uv, xy)  # z = const: drawn in x, y as they are
    # a tilted plane is planar; its drawing preserves distances
    rot = np.linalg.qr(np.random.default_rng(1).standard_normal((3, 3)))[0]
    p = np.c_[xy, np.zeros(50)] @ rot.T
    uv, planar = crackmap.projection(p)
    assert planar
    d = lambda q: np.linalg.norm(q[:, None] - q[None], axis=-1)
    assert np.allclose(d(uv), d(xy))
    # a flattened ellipsoid: projected along its thin axis (z)
    s = np.random.default_rng(2).standard_normal((200, 3))
    s = s / np.linalg.norm(s, axis=1, keepdims=True) * [3.0, 2.0, 0.5]
    uv, planar = crackmap.projection(s)
    assert not planar
    assert np.ptp(uv, axis=0).min() > 3.0  # the two long axes kept, not the 1.0-thick one


# --- mesh loading --------------------------------------------------------------------------


def test_load_obj_merges_exact_duplicates(tmp_path):
    # two triangles that share an edge, written as a soup (6 vertices, 2 duplicated pairs)
    (tmp_path / "soup.obj").write_text(
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 4 5 6\n"
    )
    m = crackle.mesh.read.load(tmp_path / "soup.obj")
    assert m.vertices.shape == (4, 3) and m.faces.shape == (2, 3)
    assert np.array_equal(m.vertices, [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])  # first-occurrence order
    assert np.array_equal(m.faces, [[0, 1, 2], [0, 2, 3]])
    assert m.source == str((tmp_path / "soup.obj").resolve())


@pytest.mark.parametrize("ext", ["stl", "glb", "off", "ply"])
def test_load_other_formats(tmp_path, ext):
    box = trimesh.creation.box()
    path = tmp_path / f"box.{ext}"
    box.export(path)
    m = crackle.mesh.read.load(path)
    assert m.faces.shape == (12, 3) and m.vertices.shape == (8, 3)  # stl's soup merged back
    assert np.allclose(np.sort(m.vertices, axis=0), np.sort(box.vertices, axis=0))


def test_load_refuses_what_is_not_a_triangle_mesh(tmp_path):
    (tmp_path / "pc.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
        "end_header\n0 0 0\n1 0 0\n0 1 0\n"
    )
    with pytest.raises(CrackleError, match="not a triangle mesh|no triangle|empty"):
        crackle.mesh.read.load(tmp_path / "pc.ply")
    (tmp_path / "empty.obj").write_text("")
    with pytest.raises(CrackleError, match="no triangle|empty"):
        crackle.mesh.read.load(tmp_path / "empty.obj")
    with pytest.raises(CrackleError, match="not found"):
        crackle.mesh.read.load(tmp_path / "missing.obj")
    (tmp_path / "x.dae").write_text("")
    with pytest.raises(CrackleError, match="unsupported"):
        crackle.mesh.read.load(tmp_path / "x.dae")


def test_params_toml_without_a_mesh_source_names_no_mesh():
    assert "mesh" not in tomllib.loads(crackle.outputs.records.params_toml(CONFIG, seed=1, mesh=""))
