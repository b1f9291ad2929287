"""The output folder's meshes (cracked/widened/curled/underlayer as PLY, GLB, OBJ), their round
trip through trimesh, atomic writes, and the run options --curl --obj --frames --finish."""

import crackle.base.files
import crackle.outputs.folder
import crackle.outputs.ply
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import trimesh

import crackle
from conftest import needs_core
from crackle.cli.main import app  # main registers the commands on the app
from crackle.outputs import export
from crackle.outputs import post

pytestmark = needs_core

SMALL = "builtin:plane?triangles=2000"
FEW = {"iterations": 30, "cracks_per_iteration": 6, "toughness": 0.1, "initial_shrinkage": 0.5, "relax_rate": 0.05,
       "relax_steps": 3, "stress_noise": 0.05, "propagation": 0.85}


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    sim = crackle.Simulation(SMALL, FEW, seed=4)
    sim.run(progress=False, frames=10)
    res = sim.result()
    out = tmp_path_factory.mktemp("out")
    paths = res.save(out, curl=True, obj=True)
    return res, out, paths


def ply_raw(path):
    m = trimesh.load(path, process=False)
    return m, {k: v["data"] for k, v in m.metadata["_ply_raw"].items()}


def test_all_files_are_written(saved):
    _, out, paths = saved
    names = set(os.listdir(out))
    assert set(crackle.outputs.folder.OUTPUT_FILES) | set(crackle.outputs.folder.CURL_FILES) <= names
    assert {"cracked.obj", "widened.obj", "curled.obj", "underlayer.obj", "animation.gif", "frames"} <= names
    assert not [n for n in names if n.endswith(".tmp") or ".tmp." in n]


def test_cracked_ply_round_trips_through_trimesh(saved):
    res, out, _ = saved
    sh = post.shaded(res, res.config)
    m, raw = ply_raw(out / "cracked.ply")
    assert np.array_equal(m.vertices, sh["vertices"]) and np.array_equal(m.faces, sh["faces"])
    vx = raw["vertex"]
    assert np.array_equal(vx["origin"], sh["origin"])
    assert np.array_equal(vx["crack_distance"], sh["crack_distance"]) and np.array_equal(vx["glaze"], sh["glaze"])
    fc = raw["face"]
    assert np.array_equal(np.c_[[fc[k] for k in ("sxx", "sxy", "sxz", "syy", "syz", "szz")]].T, sh["face_stress"])
    ce = raw["crack_edge"]
    assert np.array_equal(np.c_[ce["vertex1"], ce["vertex2"], ce["set"], ce["iteration"]], sh["crack_sides"])
    # cracks.json's nodes are indexed by origin, including the split points
    cracks = json.loads((out / "cracks.json").read_text())
    assert len(cracks["nodes"]) == len(sh["nodes"]) > vx["origin"].max()


@pytest.mark.parametrize("stem", ["widened", "curled", "underlayer"])
def test_layer_ply_round_trips_through_trimesh(saved, stem):
    res, out, _ = saved
    sh = post.shaded(res, res.config)
    w = post.widen(sh, res.config)
    layer = {"widened": w, "curled": post.curl(sh, w, res.config)[0], "underlayer": post.curl(sh, w, res.config)[1]}[stem]
    m, raw = ply_raw(out / f"{stem}.ply")
    assert np.array_equal(m.vertices, layer["vertices"]) and np.array_equal(m.faces, layer["faces"])
    vx, fc = raw["vertex"], raw["face"]
    assert np.array_equal(vx["origin"], layer["origin"]) and np.array_equal(fc["part"], layer["part"])
    for key, names in (("offset", ("dx", "dy", "dz")), ("curl", ("cx", "cy", "cz"))):
        if key in layer:
            assert np.array_equal(np.c_[[vx[n] for n in names]].T, layer[key])
    assert np.array_equal(vx["crack_distance"], layer["crack_distance"]) and np.array_equal(vx["glaze"], layer["glaze"])


@pytest.mark.parametrize("stem", ["cracked", "widened", "curled", "underlayer"])
def test_glb_round_trips_through_trimesh(saved, stem):
    res, out, _ = saved
    sh = post.shaded(res, res.config)
    w = post.widen(sh, res.config)
    curled, under = post.curl(sh, w, res.config)
    mesh = {"cracked": sh, "widened": w, "curled": curled, "underlayer": under}[stem]
    parts = export.layer_parts(mesh, "mud", stem, colour="under" if stem == "underlayer" else "surface")
    scene = trimesh.load(out / f"{stem}.glb", process=False)
    assert set(scene.geometry) == {p["name"] for p in parts}
    assert len(parts) == (1 if stem == "cracked" else 2)
    for p in parts:
        g = scene.geometry[p["name"]]
        assert np.array_equal(g.vertices, p["vertices"].astype(np.float32))
        assert np.array_equal(g.faces, p["faces"])
        for key, val in p["attributes"].items():
            assert np.array_equal(np.asarray(g.vertex_attributes[key]).reshape(val.shape), val.astype(np.float32))
        assert np.array_equal(np.asarray(g.visual.vertex_attributes["color"]), p["colors"])
    # a builtin mesh (z up) is turned to glTF's y up by the root node
    node = scene.graph.nodes_geometry[0]
    m = scene.graph[node][0]
    assert np.allclose(m[:3, :3] @ [0, 0, 1], [0, 1, 0])
    # the surface's colours follow the glaze falloff: dark at cracks
    if stem != "underlayer":
        surf = parts[0]
        g = surf["attributes"]["_GLAZE"].ravel()
        lum = surf["colors"][:, :3].astype(float).mean(axis=1)
        assert lum[g > 0.99].mean() < lum[g < 0.01].mean() - 50


def test_glb_of_a_user_file_keeps_its_frame():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    b = export.glb_bytes([export.part("t", v, np.array([[0, 1, 2]]))], z_up=False)
    scene = trimesh.load(trimesh.util.wrap_as_stream(b), file_type="glb", process=False)
    assert np.allclose(scene.to_geometry().vertices, v)


def test_obj_is_exact(saved):
    res, out, _ = saved
    m = trimesh.load(out / "cracked.obj", process=False, force="mesh")
    sh = post.shaded(res, res.config)
    assert np.array_equal(m.vertices, sh["vertices"]) and np.array_equal(m.faces, sh["faces"])


def test_outputs_are_in_input_units(tmp_path):
    v = np.array([[x, y, 0.0] for y in np.linspace(0, 50, 31) for x in np.linspace(0, 50, 31)])
    rng = np.random.default_rng(0)
    v[:, :2] += rng.uniform(-0.3, 0.3, (len(v), 2)) * ((v[:, :2] > 0) & (v[:, :2] < 50))
    f = []
    for j in range(30):
        for i in range(30):
            a = j * 31 + i
            f += [[a, a + 1, a + 32], [a, a + 32, a + 31]]
    sim = crackle.Simulation((v, np.array(f)), FEW, seed=1)
    sim.run(progress=False)
    sim.result().save(tmp_path)
    for stem in ("cracked", "widened"):
        m = trimesh.load(tmp_path / f"{stem}.ply", process=False)
        assert m.vertices[:, :2].min() > -1 and m.vertices[:, :2].max() < 51  # not simulation units
        assert np.ptp(m.vertices[:, 0]) > 49


# --- atomic writes --------------------------------------------------------------------------


def folder_bytes(out):
    return {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}


def assert_complete(out):
    for name in os.listdir(out):
        p = out / name
        if name.endswith(".ply"):
            crackle.outputs.ply.read_ply(p)
        elif name.endswith(".json"):
            json.loads(p.read_text())
        elif name.endswith(".glb"):
            trimesh.load(p, process=False)


@pytest.mark.skip(reason="superseded: a save now replaces the whole folder at once (tests/test_reliability.py)")
@pytest.mark.parametrize("nth", [1, 3, 5, 8])
def test_an_interrupted_save_leaves_every_file_old_or_new(tmp_path, monkeypatch, nth):
    sim = crackle.Simulation(SMALL, FEW, seed=1)
    sim.run(progress=False)
    old = sim.result()
    old.save(tmp_path)
    before = folder_bytes(tmp_path)
    sim2 = crackle.Simulation(SMALL, FEW, seed=2)
    sim2.run(progress=False)
    new = sim2.result()
    calls = {"n": 0}
    real = os.replace

    def flaky(src, dst):
        calls["n"] += 1
        if calls["n"] == nth:
            raise KeyboardInterrupt  # killed between writing a temporary file and renaming it
        return real(src, dst)

    monkeypatch.setattr(crackle.base.files.os, "replace", flaky)
    with pytest.raises(KeyboardInterrupt):
        new.save(tmp_path)
    monkeypatch.setattr(crackle.base.files.os, "replace", real)
    after = folder_bytes(tmp_path)
    assert set(after) == set(before)  # no temporary file left, nothing missing
    assert sum(after[k] != before[k] for k in after) == nth - 1  # the files renamed before the kill
    assert_complete(tmp_path)


@pytest.mark.skip(reason="superseded: a save now replaces the whole folder at once (tests/test_reliability.py)")
def test_killing_a_run_mid_write_leaves_the_previous_outputs_intact(tmp_path):
    def cmd(seed, out):
        return [sys.executable, "-m", "crackle", "run", SMALL, "--set", "iterations=30", "--seed", str(seed),
                "--out", str(out)]

    out, new_out = tmp_path / "o", tmp_path / "new"
    for seed, where in ((1, out), (2, new_out)):
        assert subprocess.run(cmd(seed, where), capture_output=True).returncode == 0
    before, new = folder_bytes(out), folder_bytes(new_out)
    killed = False
    for _ in range(3):
        proc = subprocess.Popen(cmd(2, out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while proc.poll() is None:
            if any(".tmp" in n for n in os.listdir(out)):  # a file is being written: kill now
                proc.send_signal(signal.SIGKILL)
                killed = True
                break
            time.sleep(0.0005)
        proc.wait()
        after = {k: v for k, v in folder_bytes(out).items() if ".tmp" not in k}
        assert set(after) == set(before)
        for k, data in after.items():  # each file is the old one or the complete new one
            assert k == "summary.json" or data in (before[k], new[k]), k
        assert_complete(out)
        if killed:
            break
        before = after
    assert killed


@pytest.mark.skip(reason="superseded: a save now replaces the whole folder at once (tests/test_reliability.py)")
def test_stale_temporary_files_are_cleaned_on_the_next_save(tmp_path):
    sim = crackle.Simulation(SMALL, FEW, seed=1)
    sim.run(progress=False)
    (tmp_path / ".cracked.ply.999999999.tmp").write_bytes(b"half")
    sim.result().save(tmp_path)
    assert not (tmp_path / ".cracked.ply.999999999.tmp").exists()


# --- run options ------------------------------------------------------------------------------


def invoke(*args):
    from typer.testing import CliRunner

    return CliRunner().invoke(app, [str(a) for a in args])


def test_run_curl_obj_frames_and_finish(tmp_path):
    r = invoke("run", SMALL, "--set", "iterations=20", "--curl", "--obj", "--frames", "5", "--out", tmp_path)
    assert r.exit_code == 0, r.output
    names = set(os.listdir(tmp_path))
    assert {"curled.ply", "underlayer.glb", "widened.obj", "animation.gif"} <= names
    # 0 5 10 15 20, and one more for the finished state: the mud preset finishes (§6.4)
    extra = 1 if crackle.presets.load("mud").get("finish") else 0
    assert sorted(os.listdir(tmp_path / "frames")) == [f"frame_{k:04d}.png" for k in range(5 + extra)]
    assert invoke("run", SMALL, "--frames", "0", "--out", tmp_path / "x").exit_code == 2
    r = invoke("run", SMALL, "--set", "iterations=20", "--finish", "--out", tmp_path / "f")
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "f" / "cracks.json").read_text())["tips"] == []


def test_a_part_using_every_vertex_holds_no_copies():
    # memory (#16): the cracked mesh uses every vertex, so its GLB part is views of the mesh's
    # arrays; a part that drops vertices is compacted (copies, renumbered faces)
    from crackle.outputs import export

    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5]])
    d = np.arange(4, dtype=np.float64)
    whole = export.part("t", v[:3], np.array([[0, 1, 2]]), attributes={"_D": d[:3]})
    assert np.shares_memory(whole["vertices"], v) and np.shares_memory(whole["attributes"]["_D"], d)
    some = export.part("t", v, np.array([[0, 1, 3]]), attributes={"_D": d})
    assert not np.shares_memory(some["vertices"], v)
    assert some["faces"].tolist() == [[0, 1, 2]] and some["vertices"].tolist() == [[0, 0, 0], [1, 0, 0], [5, 5, 5]]


# --- fast writers against the straightforward ones (issue #16: the same bytes) -----------------


def _mud_like(seed):
    sim = crackle.Simulation(SMALL, FEW, seed=seed)
    sim.run(progress=False)
    return sim.result()


@pytest.fixture(scope="module")
def results(saved):
    """Results of a few shapes: the module's run, two more seeds, a tilted plane (non-planar
    projection and an odd image height) and a tile (periodic edges)."""
    tile = crackle.Simulation("builtin:tile?triangles=2000", FEW, seed=1)
    tile.run(progress=False)
    return [saved[0], _mud_like(1), _mud_like(2), tile.result()]


def test_crackmap_in_strips_is_the_whole_image_encoded_at_once(results):
    from crackle.outputs import crackmap

    for r in results:
        assert crackmap.png_bytes(r) == crackmap._png_rgb(crackmap._gray(r))
        for size in (64, 333):  # strips of a few rows, odd sizes
            assert crackmap.png_bytes(r, size) == crackmap._png_rgb(crackmap._gray(r, size))
    # an image with an odd height (2h + 1 rows downsampled to h): encoded whole, same bytes
    odd = dict(results[0])
    for squash in np.linspace(0.5, 0.51, 11):  # the first y scale that gives an odd height
        odd["nodes"] = np.asarray(results[0]["nodes"]) * [1.0, squash, 1.0]
        if crackmap._drawing(odd).size[1] % 2:
            break
    assert crackmap._drawing(odd).size[1] % 2 == 1
    assert crackmap.png_bytes(odd) == crackmap._png_rgb(crackmap._gray(odd))
    # no points: a white map
    empty = {**dict(results[0]), "nodes": np.zeros((0, 3)), "vertices": np.zeros((0, 3)), "edges": np.zeros((0, 4)),
             "outline": []}
    assert crackmap.png_bytes(empty) == crackmap._png_rgb(crackmap._gray(empty))


def test_mesh_checks_and_normals_from_shared_cross_products_are_the_read_back_ones(saved):
    """The folder checks each PLY from the arrays it wrote, with the face cross products its GLB
    normals use: the counts of reading the files back, and the GLB parts' bytes unchanged."""
    from crackle.base.geometry import degenerate_counts, face_normals, vertex_normals
    from crackle.outputs import folder

    res, out, _ = saved
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["mesh_quality"]) == {"cracked.ply", "widened.ply", "curled.ply", "underlayer.ply"}
    assert summary["mesh_quality"] == folder.mesh_quality(out)  # read back
    for name in summary["mesh_quality"]:
        V, F = crackle.outputs.ply.read_ply_mesh(out / name)
        cross = face_normals(V, F, unit=False)
        assert degenerate_counts(V, F, cross) == degenerate_counts(V, F)
        assert np.array_equal(vertex_normals(V, F, cross).view(np.int64), vertex_normals(V, F).view(np.int64))
    shaded = post.shaded(res, res.config)
    widened = post.widen(shaded, res.config["params"])
    assert np.array_equal(post.widen(shaded, res.config["params"],
                                     face_cross=face_normals(shaded["vertices"], shaded["faces"], unit=False))["vertices"],
                          widened["vertices"])
    for mesh in (shaded, widened):
        cross = face_normals(mesh["vertices"], mesh["faces"], unit=False)
        assert (b"".join(export.glb_pieces(export.layer_parts(mesh, "mud", "m", face_cross=cross)))
                == b"".join(export.glb_pieces(export.layer_parts(mesh, "mud", "m"))))


def test_shade_split_children_sit_where_their_parent_was_and_tile_it(results):
    """The split's faces are placed at their parents' running counts (no sort): parents in
    order, and each parent's children cover its area."""
    from crackle.base.geometry import face_areas

    for r in results:
        s = post.shade_split(r)
        parent = s["face_parent"].astype(np.int64)
        assert (np.diff(parent) >= 0).all() and parent[0] == 0 and parent[-1] == len(r["faces"]) - 1
        got = np.bincount(parent, weights=face_areas(s["vertices"], s["faces"]), minlength=len(r["faces"]))
        assert np.allclose(got, face_areas(np.asarray(r["vertices"]), np.asarray(r["faces"])), rtol=1e-9, atol=1e-15)
        assert np.array_equal(s["face_stress"], np.asarray(r["face_stress"]).reshape(-1, 6)[parent])


def test_row_norms_are_numpys_bit_for_bit():
    from crackle.base.geometry import row_norms

    rng = np.random.default_rng(11)
    x = rng.standard_normal((100_000, 3)) * 10.0 ** rng.uniform(-160, 160, (100_000, 1))
    x[::7, 1] = -0.0
    x[:12] = [[np.inf, 1, 2], [np.nan, 0, 0], [5e-324, 5e-324, 0], [1e200, 1e200, 1e200], [0, 0, 0],
              [-1e-170, 3e-170, 1e-300], [1.0, 1e-17, 1e-17], [3.0, 4.0, 12.0], [-np.inf, np.nan, 1],
              [2.0**-1074, 0, 2.0**1023], [1, 2, 3], [1e-8, 1e8, 1.0]]
    with np.errstate(over="ignore", invalid="ignore"):
        want = np.linalg.norm(x, axis=1)
        assert np.array_equal(row_norms(x).view(np.int64), want.view(np.int64))
        assert np.array_equal(row_norms(x[:, :2]), np.linalg.norm(x[:, :2], axis=1), equal_nan=True)  # numpy's


def test_crackmap_lines_are_image_draws_lines(results):
    """The crack map's lines by Pillow's C call are ImageDraw.line's, pixel for pixel."""
    from PIL import Image, ImageDraw

    from crackle.outputs import crackmap

    rng = np.random.default_rng(2)
    rows = (rng.uniform(-20, 420, (3000, 4))).tolist() + [[5.5, 5.5, 5.5, 5.5], [10, 10, 300, 10], [7, 3, 7, 390]]
    for width in (1, 3, 4):
        a, b = Image.new("L", (400, 400), 255), Image.new("L", (400, 400), 255)
        crackmap._lines(ImageDraw.Draw(a), rows, 0, width)
        d = ImageDraw.Draw(b)
        for x0, y0, x1, y1 in rows:
            d.line([(x0, y0), (x1, y1)], fill=0, width=width)
        assert a.tobytes() == b.tobytes(), width
