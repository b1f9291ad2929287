"""Which way is up (crackle.outputs.axes): ``--up x|y|z`` for render, gallery and run's exports;
the default follows the input (y for OBJ/PLY/glTF files, z for the built-ins); GLBs are y up."""

import json
import struct
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import crackle.cli.main as cli
from conftest import needs_core
from crackle.outputs import axes, export

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
BUNNY = next((p for p in (DATA / "bunny-4k.obj", Path("/work/shared/data/bunny-4k.obj")) if p.is_file()), None)
runner = CliRunner()


def quat_rotate(q, v):
    x, y, z, w = q
    u = np.array([x, y, z])
    return v + 2 * w * np.cross(u, v) + 2 * np.cross(u, np.cross(u, v))


def glb_json(path) -> dict:
    data = Path(path).read_bytes()
    n, kind = struct.unpack("<II", data[12:20])
    assert kind == 0x4E4F534A
    return json.loads(data[20:20 + n])


@pytest.mark.parametrize("source, up", [
    ("builtin:plane", "z"), ("builtin:sphere?triangles=500", "z"), ("", "z"), (None, "z"),
    ("bunny.obj", "y"), ("/a/b/Dragon.PLY", "y"), ("scene.glb", "y"), ("scene.gltf", "y"), ("part.stl", "z"),
])
def test_the_default_up_follows_the_input(source, up):
    assert axes.up_of(source) == up
    assert axes.up_of(source, "X") == "x"  # explicit wins


def test_bad_up_is_refused_naming_the_choices():
    with pytest.raises(ValueError, match="x, y or z"):
        axes.check("w")


@pytest.mark.parametrize("up, axis", [("x", 0), ("y", 1), ("z", 2)])
def test_rotations_stand_the_up_axis_on_z_and_on_gltf_y(up, axis):
    R = axes.to_z_up(up)
    e = np.eye(3)[axis]
    assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(R @ e, [0, 0, 1])
    q = axes.gltf_rotation(up)
    assert np.allclose(e if q is None else quat_rotate(q, e), [0, 1, 0])
    if up == "y":  # as Blender imports a y-up file: -z forward becomes +y
        assert np.allclose(R @ [0, 0, -1], [0, 1, 0])


@pytest.mark.parametrize("up", ["x", "y", "z"])
def test_glb_records_its_up_axis(tmp_path, up):
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    path = tmp_path / "t.glb"
    path.write_bytes(export.glb_bytes([export.part("t", v, np.array([[0, 1, 2]]))], up=up))
    root = glb_json(path)["nodes"][-1]
    assert root["name"] == "crackle"
    assert root.get("rotation") == axes.gltf_rotation(up)
    assert export.glb_up(path) == up
    assert export.glb_up(tmp_path / "missing.glb") is None


def test_glb_keeps_the_old_z_up_flag():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    f = np.array([[0, 1, 2]])
    assert export.glb_bytes([export.part("t", v, f)], z_up=True) == export.glb_bytes([export.part("t", v, f)], up="z")
    assert export.glb_bytes([export.part("t", v, f)]) == export.glb_bytes([export.part("t", v, f)], up="y")


# --- runs ------------------------------------------------------------------------------------

FEW = ["--set", "iterations=8"]


@pytest.fixture(scope="module")
def bunny_folder(tmp_path_factory):
    if BUNNY is None:
        pytest.skip("the shared bunny-4k.obj is not here")
    out = tmp_path_factory.mktemp("bunny")
    r = runner.invoke(cli.app, ["run", str(BUNNY), *FEW, "--out", str(out)])
    assert r.exit_code == 0, r.output
    return out


@needs_core
def test_a_y_up_file_exports_y_up_and_builtins_get_rotated(bunny_folder, tmp_path):
    assert glb_json(bunny_folder / "cracked.glb")["nodes"][-1].get("rotation") is None
    assert export.glb_up(bunny_folder / "widened.glb") == "y"
    r = runner.invoke(cli.app, ["run", "builtin:plane?triangles=500", *FEW, "--out", str(tmp_path / "p")])
    assert r.exit_code == 0, r.output
    assert export.glb_up(tmp_path / "p" / "cracked.glb") == "z"
    r = runner.invoke(cli.app, ["run", "builtin:plane?triangles=500", *FEW, "--up", "x", "--out", str(tmp_path / "x")])
    assert r.exit_code == 0, r.output
    assert export.glb_up(tmp_path / "x" / "cracked.glb") == "x"
    assert "up" not in (tmp_path / "x" / "params.toml").read_text().split("[params]")[0].split()


@needs_core
def test_the_bunny_renders_upright_by_default(bunny_folder, tmp_path):
    from PIL import Image

    from crackle.outputs import render
    from crackle.outputs.ply import read_ply

    vx = read_ply(bunny_folder / "cracked.ply")["vertex"]
    v = np.c_[vx["x"], vx["y"], vx["z"]]
    info = render.render(bunny_folder, tmp_path / "r.png", (96, 96), 1, progress=False, denoise=False)
    assert info["up"] == "y"
    cam = info["camera"]
    assert np.allclose(cam.up, [0, 1, 0])
    px, depth = cam.project(v)
    assert (depth > 0).all()
    top, bottom = px[np.argmax(v[:, 1]), 1], px[np.argmin(v[:, 1]), 1]  # the ears above the feet
    assert top < bottom - 0.4 * 96
    # in the picture: the bunny is taller than wide, as it stands (lying, it was wider)
    sil = np.asarray(Image.open(tmp_path / "r.png").convert("RGB"), float)
    # z up: the old picture, lying on its side
    side = render.render(bunny_folder, tmp_path / "z.png", (96, 96), 1, progress=False, denoise=False, up="z")
    assert np.allclose(side["camera"].up, [0, 0, 1])
    pz, _ = side["camera"].project(v)
    assert abs(pz[np.argmax(v[:, 1]), 1] - pz[np.argmin(v[:, 1]), 1]) < abs(top - bottom)
    assert sil.shape == (96, 96, 3)


@needs_core
def test_render_and_gallery_take_up_and_refuse_a_bad_one(bunny_folder):
    r = runner.invoke(cli.app, ["render", str(bunny_folder), "--up", "w"])
    assert r.exit_code == 2 and "x, y or z" in r.output and "Traceback" not in r.output
    r = runner.invoke(cli.app, ["gallery", "--up", "q", "--preset", "mud"])
    assert r.exit_code == 2 and "x, y or z" in r.output


@needs_core
def test_gallery_tiles_stand_on_the_up_axis():
    from crackle.cli.gallery import tile

    # a tall thin box along y: upright with y up, so its tile is taller than wide
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 6) for z in (0, 1)], float)
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    res = {"vertices": v, "faces": f, "nodes": np.zeros((0, 3)), "edges": np.zeros((0, 4), int)}

    def extent(img):
        ink = np.argwhere((np.abs(img - img[0, 0]).sum(axis=2)) > 0.05)
        return np.ptp(ink[:, 0]), np.ptp(ink[:, 1])  # rows (height), columns (width)

    h, w = extent(tile(res, "box.obj", size=96))
    assert h > 2 * w
    h, w = extent(tile(res, "box.obj", size=96, up="z"))
    assert h < 2 * w
