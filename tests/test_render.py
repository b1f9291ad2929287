"""Renders (Mitsuba, crackle.render), texture maps (crackle.textures) and the animation
(crackle.animation) of an output folder."""

import crackle.outputs.ply
import json

import numpy as np
import pytest
from PIL import Image, ImageDraw

import crackle
from conftest import needs_core
from crackle.outputs import crackmap
from crackle.outputs import render
from crackle.outputs import textures
from crackle.cli.main import app  # main registers the commands on the app

pytestmark = needs_core

SMALL = "builtin:plane?triangles=2000"
FEW = {"iterations": 30, "cracks_per_iteration": 6, "toughness": 0.1, "initial_shrinkage": 0.5, "relax_rate": 0.05,
       "relax_steps": 3, "stress_noise": 0.05, "propagation": 0.85, "glaze_width": 0.5}


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    sim = crackle.Simulation(SMALL, FEW, seed=4)
    sim.run(progress=False, frames=10)
    out = tmp_path_factory.mktemp("out")
    sim.result().save(out)
    return out


def crack_lines(folder, cam, width=1):
    """The crack network of cracks.json projected through ``cam``, drawn as a mask."""
    cracks = json.loads((folder / "cracks.json").read_text())
    nodes = np.asarray(cracks["nodes"], float)
    px, _ = cam.project(nodes)
    img = Image.new("L", (cam.width, cam.height), 0)
    d = ImageDraw.Draw(img)
    for i, j, *_ in cracks["edges"]:
        d.line([tuple(px[i]), tuple(px[j])], fill=255, width=width)
    return np.asarray(img) > 0


def surface_mask(folder, cam, erode=3):
    """Pixels inside the projected outline of the surface (eroded by ``erode`` pixels)."""
    from scipy import ndimage

    cracks = json.loads((folder / "cracks.json").read_text())
    img = Image.new("L", (cam.width, cam.height), 0)
    for loop in cracks["outline"]:
        px, _ = cam.project(np.asarray(loop, float))
        ImageDraw.Draw(img).polygon([tuple(p) for p in px], fill=255)
    return ndimage.binary_erosion(np.asarray(img) > 0, iterations=erode)


def dilate(mask, r):
    from scipy import ndimage

    return ndimage.binary_dilation(mask, iterations=r)


mitsuba = pytest.importorskip("mitsuba")


@pytest.fixture(scope="module")
def glaze_render(folder):
    info = render.render(folder, folder / "glaze.png", (160, 160), 8, look="glaze", progress=False)
    return info, np.asarray(Image.open(info["path"]).convert("L"), float)


def test_render_is_not_blank_and_dark_pixels_lie_on_projected_cracks(folder, glaze_render):
    info, img = glaze_render
    assert info["look"] == "glaze" and img.shape == (160, 160)
    assert img.std() > 10  # not blank
    lines = crack_lines(folder, info["camera"])
    surface = surface_mask(folder, info["camera"])  # inside the projected outline
    assert surface.mean() > 0.3
    assert img[surface].mean() > img[~dilate(surface, 3)].mean() + 60  # ivory on a darker ground
    dark = surface & (img < 0.6 * np.median(img[surface]))
    assert dark.sum() > 100
    near = dilate(lines, 2)
    assert (dark & near).sum() > 0.9 * dark.sum()  # dark pixels are cracks ...
    assert img[lines & surface].mean() < img[~near & surface].mean() - 40  # ... and cracks are dark
    # a wrong camera would not line up: the same test against a shifted projection fails
    shifted = np.roll(near, 9, axis=1)
    assert (dark & shifted).sum() < 0.7 * dark.sum()


def test_mud_render_shows_gaps_on_the_cracks(folder):
    info = render.render(folder, folder / "mud.png", (128, 128), 4, look="mud", progress=False)
    img = np.asarray(Image.open(info["path"]).convert("L"), float)
    lines = crack_lines(folder, info["camera"])
    far = ~dilate(lines, 3)
    inside = np.zeros_like(lines)
    inside[30:100, 30:100] = True
    assert img[lines & inside].mean() < img[far & inside].mean() - 15


def test_mud_hairlines_draw_the_unopened_cracks_only(folder):
    """The mud look's ribbons (render._hairlines) run along crack edges whose nodes are open less
    than HAIRLINE_OPEN half-widths (where the gap alone would not show), and nowhere else."""
    shading = render._read_layer(folder / "cracked.ply")
    widened = render._read_layer(folder / "widened.ply")
    quad, faces = render._hairlines(folder / "cracked.ply", shading, widened)
    V, F, origin = shading["vertices"], shading["faces"], shading["origin"].astype(np.int64)
    edge = np.linalg.norm(V[F[:, [1, 2, 0]]] - V[F], axis=2).mean()
    hw = render.HAIRLINE_HALF_WIDTH * edge
    spread = {}
    W = widened["vertices"][: len(V)]
    for o in np.unique(origin):
        P = W[origin == o]
        spread[o] = float(np.linalg.norm(P.max(axis=0) - P.min(axis=0)))
    e = crackle.outputs.ply.read_ply(folder / "cracked.ply")["crack_edge"]
    ab = np.c_[e["vertex1"], e["vertex2"]].astype(np.int64)
    narrow = {o for o, g in spread.items() if g < render.HAIRLINE_OPEN * hw}
    wants = {tuple(sorted(origin[x])) for x in ab if origin[x[0]] in narrow or origin[x[1]] in narrow}
    assert len(wants) > 0 and len(quad) == 4 * len(wants) and len(faces) == 2 * len(wants)
    width = np.linalg.norm(quad[0::4] - quad[1::4], axis=1)  # at each ribbon's first end
    assert width.max() <= 2 * hw * (1 + 1e-9)
    assert len(wants) < len({tuple(sorted(origin[x])) for x in ab})  # some cracks are open wider


def test_render_cli_and_errors(folder, tmp_path):
    from typer.testing import CliRunner

    r = CliRunner().invoke(app, ["render", str(folder), "--out", str(tmp_path / "r.png"), "--size", "64x48", "--spp", "2"])
    assert r.exit_code == 0, r.output
    assert Image.open(tmp_path / "r.png").size == (64, 48)
    assert CliRunner().invoke(app, ["render", str(folder), "--size", "big"]).exit_code == 2
    assert CliRunner().invoke(app, ["render", str(tmp_path)]).exit_code == 2  # not an output folder
    assert CliRunner().invoke(app, ["render", str(folder), "--look", "chrome"]).exit_code == 2


def test_camera_frames_the_object():
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(500, 3)) * [3, 1, 0.5] + [10, -4, 2]
    cam = render.camera(pts, (200, 100))
    px, z = cam.project(pts)
    assert (z > 0).all()
    assert px[:, 0].min() >= 0 and px[:, 0].max() <= 200 and px[:, 1].min() >= 0 and px[:, 1].max() <= 100
    # tight: the object fills the frame in at least one direction
    assert max(np.ptp(px[:, 0]) / 200, np.ptp(px[:, 1]) / 100) > 0.85


# --- textures ---------------------------------------------------------------------------------


def test_texture_mask_matches_the_crack_map(folder, tmp_path):
    n = 512
    paths = textures.bake(folder, size=n, bits=8, out_dir=tmp_path)
    mask = textures.read_png(paths["crack_mask.png"]) > 0.5
    # crackmap.png of the same folder, resampled onto the texture's grid (crackle.crackmap framing)
    cm = np.asarray(Image.open(folder / "crackmap.png").convert("L"))
    nodes = np.asarray(json.loads((folder / "cracks.json").read_text())["nodes"])
    lo, hi = nodes[:, :2].min(axis=0), nodes[:, :2].max(axis=0)
    big = crackmap.SIZE * crackmap.SUPERSAMPLE
    margin, k = 0.02 * big, (big - 0.04 * big) / (hi - lo).max()
    h_big = round((hi - lo)[1] * k + 2 * margin)
    jj, ii = np.mgrid[0:n, 0:n]
    u, v = (ii + 0.5) / n, 1 - (jj + 0.5) / n
    cx = (margin + u * (hi - lo).max() * k) / crackmap.SUPERSAMPLE
    cy = (h_big - (margin + v * (hi - lo).max() * k)) / crackmap.SUPERSAMPLE
    dark = cm[np.clip(cy.astype(int), 0, cm.shape[0] - 1), np.clip(cx.astype(int), 0, cm.shape[1] - 1)] < 128
    assert mask.sum() > 500 and dark.sum() > 500
    from skimage.morphology import skeletonize

    centre = skeletonize(mask)  # the mask is as wide as the gaps; its centre lines are the cracks
    assert (dark & dilate(mask, 2)).sum() > 0.9 * dark.sum()
    assert (centre & dilate(dark, 2)).sum() > 0.9 * centre.sum()
    # a wrong framing does not match: the mask mirrored, or shifted by 1% of the texture
    for wrong in (centre[:, ::-1], centre[::-1], np.roll(centre, n // 100, axis=1)):
        assert (wrong & dilate(dark, 2)).sum() < 0.6 * wrong.sum()


def test_height_and_normal_maps_follow_the_mask(folder, tmp_path):
    paths = textures.bake(folder, size=256, bits=16, out_dir=tmp_path)
    data = paths["crack_height.png"].read_bytes()
    assert data[24] == 16  # bit depth in IHDR
    mask = textures.read_png(paths["crack_mask.png"])
    height = textures.read_png(paths["crack_height.png"])
    normal = textures.read_png(paths["crack_normal.png"])
    assert height.shape == (256, 256) and normal.shape == (256, 256, 3)
    assert np.allclose(height[mask == 0], 1.0) and height[mask == 1].mean() < 0.5
    n = normal * 2 - 1
    assert np.allclose(np.linalg.norm(n, axis=2), 1, atol=2e-3)
    flat = ~dilate(mask > 0, 2)
    assert np.allclose(n[flat][:, 2], 1, atol=1e-4) and n[mask == 1][:, 2].mean() < 0.99
    # the normals tilt away from the crack line on either side (a trough): +u side tilts +u
    gy, gx = np.gradient(height)
    steep = (mask > 0) & (np.abs(gx) > 0.05)
    assert steep.sum() > 50 and (np.sign(n[..., 0][steep]) == -np.sign(gx[steep])).mean() > 0.95
    meta = json.loads(paths["textures.json"].read_text())
    assert meta["uv"].startswith("top-down") and meta["bits"] == 16


def test_png_writer_round_trips_8_and_16_bit(tmp_path):
    rng = np.random.default_rng(0)
    for bits in (8, 16):
        for shape in ((5, 7), (5, 7, 3)):
            a = np.round(rng.random(shape) * ((1 << bits) - 1)) / ((1 << bits) - 1)
            p = tmp_path / f"a{bits}{len(shape)}.png"
            p.write_bytes(textures.png_bytes(a, bits))
            assert np.array_equal(textures.read_png(p), a)
            assert Image.open(p).size == (7, 5)


def test_textures_through_the_meshes_uvs(tmp_path):
    """A planar OBJ whose UVs are the top-down ones mirrored in u: the mask comes out mirrored."""
    import trimesh

    m = crackle.meshes.from_spec("builtin:plane?triangles=1500")
    v = m.vertices
    lo, span = v[:, :2].min(axis=0), np.ptp(v[:, :2], axis=0).max()
    uv = (v[:, :2] - lo) / span
    uv[:, 0] = 1 - uv[:, 0]
    tm = trimesh.Trimesh(v, m.faces, visual=trimesh.visual.TextureVisuals(uv=uv), process=False)
    path = tmp_path / "plane.obj"
    tm.export(path)
    sim = crackle.Simulation(str(path), FEW, seed=3)
    sim.run(progress=False)
    sim.result().save(tmp_path / "o")
    through_uv = textures.bake(tmp_path / "o", size=128, out_dir=tmp_path / "uv")
    meta = json.loads(through_uv["textures.json"].read_text())
    assert meta["uv"].startswith("uv of")
    a = textures.read_png(through_uv["crack_mask.png"]) > 0.5
    # the same folder baked top-down, by hiding the mesh file
    (tmp_path / "plane.obj").rename(tmp_path / "gone.obj")
    top = textures.read_png(textures.bake(tmp_path / "o", size=128, out_dir=tmp_path / "top")["crack_mask.png"]) > 0.5
    mirrored = top[:, ::-1]
    assert (a & dilate(mirrored, 1)).sum() > 0.9 * a.sum()
    assert (a & dilate(top, 1)).sum() < 0.6 * a.sum()


# --- animation --------------------------------------------------------------------------------


def test_animation_frames_show_the_cracks_growing(folder):
    frames = sorted((folder / "frames").glob("frame_*.png"))
    assert len(frames) == 4  # iterations 0, 10, 20, 30
    gif = Image.open(folder / "animation.gif")
    assert gif.n_frames == len(frames)
    dark = []
    for p in frames:
        a = np.asarray(Image.open(p).convert("L"), float)
        centre = a[128:384, 128:384]
        dark.append((centre < 0.7 * np.median(centre)).mean())
    assert dark[0] < 0.002 and all(b > a for a, b in zip(dark, dark[1:]))
    # the last frame shows the final cracks where the render camera puts them
    cam = render.camera(crackle.outputs.ply.read_ply(folder / "cracked.ply")["vertex"][["x", "y", "z"]].tolist(), (512, 512))
    last = np.asarray(Image.open(frames[-1]).convert("L"), float)
    lines = crack_lines(folder, cam)
    far = ~dilate(lines, 4)
    assert last[lines].mean() < last[far & (last > 60)].mean() - 20
