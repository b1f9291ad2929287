"""builtin:tile (issue 13): the periodic domain, runs on it, seamless texture sets, the material."""

from __future__ import annotations

import json

import numpy as np
import pytest

from crackle.base.errors import CrackleError, MeshError, ParamError
from crackle.mesh import meshes

SMALL = "builtin:tile?triangles=2000"


def test_tile_spec_period_and_whole_faces():
    m = meshes.from_spec(SMALL)
    assert m.period == (2.0, 2.0) and len(m.faces) == 2000
    e = m.vertices[m.faces[:, [1, 2, 0]]] - m.vertices[m.faces]
    assert np.linalg.norm(e, axis=2).max() < 0.3  # no face spans a period
    r = meshes.from_spec("builtin:tile?triangles=2000&aspect=2:1")
    assert r.period[0] == pytest.approx(2 * r.period[1]) and r.period[0] * r.period[1] == pytest.approx(4.0)
    assert meshes.from_spec(r.source).period == r.period


@pytest.mark.parametrize("spec, words", [
    ("builtin:tile?aspect=0:1", "positive"), ("builtin:tile?aspect=-2:1", "positive"),
    ("builtin:tile?aspect=100:1", "elongated"), ("builtin:tile?triangles=10", "at least"),
    ("builtin:tile?triangles=100000000", "at most"), ("builtin:tile?aspect=wide", "W:H")])
def test_bad_tiles_are_one_line_errors(spec, words):
    with pytest.raises(MeshError, match=words) as e:
        meshes.from_spec(spec)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("preset, words", [("curvature-directions", "curved surface"),
                                           ("expanding", "curved surface"), ("impact-glass", "outline")])
def test_presets_that_need_a_curved_surface_or_an_outline_are_refused(preset, words):
    import crackle

    with pytest.raises(ParamError, match=words) as e:
        crackle.Simulation(SMALL, crackle.presets.load(preset))
    assert "\n" not in str(e.value) and "instead" not in str(e.value) or "use" in str(e.value)


@pytest.fixture(scope="module")
def tile_folder(tmp_path_factory):
    import crackle

    cfg = crackle.presets.load("mud")
    # enough cells (about 200) that the seam statistic measures seams, not where one crack runs:
    # with a dozen cells a single crack running along a seam moved the mask's ratio to 1.57
    cfg["spacing"] = 0.2
    sim = crackle.Simulation("builtin:tile?triangles=6000", cfg, seed=1)
    sim.run(progress=False)
    sim.finish()
    sim.validate()
    out = tmp_path_factory.mktemp("tile") / "mud"
    sim.result().save(out)
    return out


def test_tile_result_has_a_period_no_outline_and_true_edge_lengths(tile_folder):
    from crackle.analysis import network
    from crackle.base.geometry import network_segments

    d = json.loads((tile_folder / "cracks.json").read_text())
    assert d["period"] == [2.0, 2.0] and d["outline"] == []
    assert len(d["edge_offsets"]) == len(d["edges"])
    assert any(k != [0, 0] for k in d["edge_offsets"]), "no crack crossed a seam"
    seg = network_segments(d)
    length = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
    assert length.max() < 0.3, "an edge measured across a seam"
    nodes = np.asarray(d["nodes"])
    assert (np.abs(nodes[:, :2]) <= 1.0).all()
    stats = network.analyze_network(d)
    assert stats["spacing_mean"] == pytest.approx(2 * 4.0 / length.sum(), rel=0.03)  # analysis measures its polylines
    assert stats["fractions"]["T"] > 0.5


def test_tile_textures_wrap_seamlessly(tile_folder, tmp_path):
    from crackle.outputs import seamless, textures

    paths = textures.bake(tile_folder, size=256, out_dir=tmp_path, normal_convention="dx", material=True)
    for name in ("crack_mask.png", "crack_height.png", "crack_normal.png", "crack_distance.png", "crack_cells.png",
                 "tile.png"):
        assert name in paths
    for name in ("mask", "height", "normal", "distance", "cells"):
        a = textures.read_png(tmp_path / f"crack_{name}.png")
        f = seamless.seam_figures(a)
        assert f["ratio"] <= 1.5, (name, f)
    mask = textures.read_png(tmp_path / "crack_mask.png")
    # the literal check: a crack texel in the first column has one within 2 texels in the
    # last (and rows, both ways), at any coverage taken for "a crack texel". Between two adjacent
    # columns anywhere it fails for about 1 in 100 crack texels (a crack's edge crossing at a
    # shallow angle), so the maps start where it holds: place_seam_lines
    for level in (0.0, 0.5):
        for m in (mask, mask.T):
            for a, b in ((m[:, 0], m[:, -1]), (m[:, -1], m[:, 0])):
                bad, hits = _unmatched(a, b, level)
                assert hits > 10 and bad == 0, (level, bad, hits)
    meta = json.loads((tmp_path / "textures.json").read_text())
    assert meta["seams"]["unmatched"] == [0, 0]
    tile = textures.read_png(tmp_path / "tile.png")
    assert tile.shape == mask.shape
    meta = json.loads((tmp_path / "textures.json").read_text())
    assert meta["seamless"] and meta["normal_convention"].startswith("DirectX")


def _unmatched(a, b, level=0.5):
    """(texels of the line ``a`` covered over ``level`` with none within 2 texels along the line
    in ``b``, texels of ``a`` covered over ``level``)."""
    a, b = a > level, b > level
    near = np.zeros_like(b)
    for k in range(-2, 3):
        near |= np.roll(b, k)
    return int((a & ~near).sum()), int(a.sum())


def test_tile_maps_move_with_the_network(tile_folder):
    """The network moved by whole texels (an even number, so that the distance map's coarse
    field keeps its grid) bakes the maps rolled by as many: no line of texels is special, the
    seam is baked as every interior one. With the seams placed (the default) the maps are that
    bake rolled to start at ``seams.origin_texels``, exactly."""
    from crackle.outputs import seamless, textures

    period = json.loads((tile_folder / "cracks.json").read_text())["period"]
    v, _, sides, origin, top = textures._folder_mesh(tile_folder)
    base = seamless.bake_periodic(v, origin, sides, top, tuple(period), 0.01, 256, place_seams=False)
    H, W = base["shape"]
    placed = seamless.bake_periodic(v, origin, sides, top, tuple(period), 0.01, 256)
    c, r = placed["seams"]["origin_texels"]
    assert (r, c) != (0, 0) and placed["seams"]["unmatched"] == [0, 0]
    assert placed["seams"]["origin"] == pytest.approx([-1 + c * base["texel"], 1 - r * base["texel"]])
    for name in ("mask", "height", "normal", "distance", "cells"):
        assert np.array_equal(placed[name], np.roll(base[name], (-r, -c), axis=(0, 1))), name
    for kx, ky in ((2, 0), (0, 2), (W // 2 + 2, 2 * (H // 6))):
        shift = np.array([kx, -ky, 0.0]) * base["texel"]  # row 0 is the top (v = 1)
        moved = seamless.bake_periodic(v + shift, origin, sides, top + shift, tuple(period), 0.01, 256,
                                       place_seams=False)
        for name in ("mask", "distance"):
            diff = np.abs(moved[name] - np.roll(base[name], (ky, kx), axis=(0, 1))).max()
            assert diff < 0.01, (name, kx, ky, diff)
        # the plates: the same partition off the cracks (their colours follow their labels)
        off = (moved["mask"] == 0).reshape(-1)
        a = moved["cells"].reshape(-1, 3)[off]
        b = np.roll(base["cells"], (ky, kx), axis=(0, 1)).reshape(-1, 3)[off]
        assert len(np.unique(np.c_[a, b], axis=0)) == len(np.unique(a, axis=0)) == len(np.unique(b, axis=0))


def test_material_round_trip(tile_folder, tmp_path):
    from crackle.outputs import material, textures

    textures.bake(tile_folder, size=64, out_dir=tmp_path, material=True)
    meta = material.read(tmp_path)
    assert meta["roughness"]["crack"] > meta["roughness"]["surface"]
    gltf = json.loads((tmp_path / "material.gltf").read_text())
    assert gltf["asset"]["version"] == "2.0"
    uris = [im["uri"] for im in gltf["images"]]
    assert "crack_normal.png" in uris and all((tmp_path / u).is_file() for u in uris)
    mr = textures.read_png(tmp_path / "crack_roughness.png")
    mask = textures.read_png(tmp_path / "crack_mask.png")
    assert mr[..., 1][mask > 0.9].mean() > mr[..., 1][mask < 0.1].mean()
    (tmp_path / "crack_normal.png").unlink()
    with pytest.raises(CrackleError, match="missing"):
        material.read(tmp_path)


# ----------------------------------------------------------------------------- image stress, tiled


def test_image_lookup_wraps_on_a_tile():
    from crackle.sim.images import sample_image

    img = np.zeros((4, 8))
    img[:, 0] = 1.0  # the first column bright
    same = sample_image(img, np.array([[0.03, 0.4], [1.03, 0.4], [-0.97, 1.4]]), wrap=True)
    assert same == pytest.approx([same[0]] * 3) and same[0] > 0.5
    # the seam u = 0 = 1 is the edge between the last column and the first: half of each
    assert sample_image(img, np.array([[0.0, 0.5], [1.0, 0.5]]), wrap=True) == pytest.approx([0.5, 0.5])
    # on the plane (clamped) u = 1 is the last column's centre, and beyond it stays there
    assert sample_image(img, np.array([[1.0, 0.5], [1.03, 0.5]])) == pytest.approx([0.0, 0.0])


def _tile_driver(cfg, spec):
    import crackle
    from crackle.sim import driver as _driver
    from crackle.sim import scale as _scale

    sim = crackle.Simulation(spec, cfg, seed=0)
    rc = _scale.scaled_config(sim.config, sim.sizing)
    return sim.sim_mesh, _driver.Driver(_driver.plan(rc), sim.sim_mesh, rc)


@pytest.mark.parametrize("projection", ["auto", "planar"])
def test_image_stress_is_periodic_on_a_tile(tmp_path, projection):
    """The image's grey at a face corner is the same at every image of that corner's vertex
    (the corners a period apart across a seam): the stress the image defines has no seam, by
    the default projection and by an explicit planar one."""
    import crackle
    from PIL import Image

    noise = np.random.default_rng(3).uniform(0, 255, (48, 64)).astype(np.uint8)  # grey up to the edges
    Image.fromarray(noise).save(tmp_path / "noise.png")
    cfg = crackle.presets.load("image-stress")
    cfg["stress"][0]["image"] = str(tmp_path / "noise.png")
    cfg["stages"] = []
    mesh, drv = _tile_driver(cfg, SMALL)
    V, F = mesh.vertices, mesh.faces
    px, py = mesh.period
    corner = np.repeat(np.arange(len(F)), 3)
    which = np.tile(np.arange(3), len(F))
    dark = drv.darkness(str(tmp_path / "noise.png"), corner, np.eye(3)[which], projection)
    p = V[F.reshape(-1), :2]
    wrapped = np.round(((p + [0.5 * px, 0.5 * py]) % [px, py]) * 1e6).astype(np.int64)
    key = wrapped[:, 0] * 10**8 + wrapped[:, 1]
    order = np.argsort(key, kind="stable")
    k, d = key[order], dark[order]
    split = np.flatnonzero(np.diff(k)) + 1
    spread = np.maximum.reduceat(d, np.r_[0, split]) - np.minimum.reduceat(d, np.r_[0, split])
    across = np.diff(np.r_[0, split, len(k)]) > 1
    images = p[order]
    seam = np.add.reduceat((np.abs(images[:, 0]) > 0.5 * px) | (np.abs(images[:, 1]) > 0.5 * py),
                           np.r_[0, split]) > 0
    assert (seam & across).sum() > 20, "no vertex has images across a seam"
    assert spread.max() < 1e-9, f"a point reads {spread.max():.3f} apart in grey at its images across a seam"
    assert dark.std() > 0.1  # the image is there


def test_a_tileable_image_gives_a_seamless_pattern(tmp_path):
    """A dark disc around the image's corners (a tileable image): its fine cracks gather in the
    four corners of the tile (one disc across the seams), and the maps wrap."""
    import crackle
    from PIL import Image

    from crackle.outputs import textures

    n = 128
    yy, xx = np.mgrid[0:n, 0:n] + 0.5
    r = np.hypot((xx + n / 2) % n - n / 2, (yy + n / 2) % n - n / 2)  # from the nearest image corner
    Image.fromarray(np.where(r < 0.3 * n, 0, 255).astype(np.uint8)).save(tmp_path / "disc.png")
    cfg = crackle.presets.load("image-stress")
    cfg["stress"][0]["image"] = str(tmp_path / "disc.png")
    cfg["stages"] = []
    cfg["spacing"] = 0.25
    sim = crackle.Simulation("builtin:tile?triangles=4000", cfg, seed=1)
    sim.run(progress=False)
    sim.finish()
    sim.validate()
    out = tmp_path / "run"
    sim.result().save(out)
    d = json.loads((out / "cracks.json").read_text())
    seg = network_segments_wrapped(d)
    mid = 0.5 * (seg[:, 0] + seg[:, 1])
    length = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
    rc = np.hypot(1.0 - np.abs(mid[:, 0]), 1.0 - np.abs(mid[:, 1]))  # from the nearest tile corner
    inside = rc < 0.6
    disc_area = np.pi * 0.6**2
    dens_in = length[inside].sum() / disc_area
    dens_out = length[~inside].sum() / (4.0 - disc_area)
    assert dens_in > 3 * dens_out, (dens_in, dens_out)
    quarter = [length[inside & (np.sign(mid[:, 0]) == sx) & (np.sign(mid[:, 1]) == sy)].sum()
               for sx in (-1, 1) for sy in (-1, 1)]
    assert min(quarter) > 0.5 * max(quarter), quarter  # the disc whole across the seams, not one corner
    textures.bake(out, size=256, out_dir=tmp_path / "maps")
    for name in ("mask", "height", "normal", "distance", "cells"):
        a = textures.read_png(tmp_path / "maps" / f"crack_{name}.png")
        # the seams run through the disc's dense cracks: against the lines beside them (the
        # whole map's mean is mostly the open ground's)
        a = a[..., None] if a.ndim == 2 else a
        seam = 0.5 * (np.abs(a[:, -1] - a[:, 0]).mean() + np.abs(a[-1] - a[0]).mean())
        near = np.mean([np.abs(a[:, k + 1] - a[:, k]).mean() + np.abs(a[k + 1] - a[k]).mean()
                        for k in (0, 1, 2, -4, -3, -2)]) / 2
        assert seam <= 1.5 * near, (name, seam, near)


def network_segments_wrapped(d):
    """A periodic network's edges (true length) with their midpoints brought into the cell."""
    from crackle.base.geometry import network_segments

    seg = network_segments(d)[:, :, :2]
    px, py = d["period"]
    mid = 0.5 * (seg[:, 0] + seg[:, 1])
    shift = np.floor((mid + [0.5 * px, 0.5 * py]) / [px, py]) * [px, py]
    return seg - shift[:, None, :]


# ----------------------------------------------------------------------------- frames, curl, joint sets


def _longest_face_edge(mesh) -> float:
    v = np.asarray(mesh["vertices"], dtype=np.float64)
    f = np.asarray(mesh["faces"], dtype=np.int64)
    return float(np.linalg.norm(v[f[:, [1, 2, 0]]] - v[f], axis=2).max())


@pytest.fixture(scope="module")
def framed_tile():
    """rock-crosscut (two joint sets, the first merged while the second runs) on a small tile,
    with frames."""
    import crackle

    cfg = crackle.presets.load("rock-crosscut")
    cfg["spacing"] = 0.4
    sim = crackle.Simulation("builtin:tile?triangles=3000", cfg, seed=2)
    sim.run(progress=False, frames=25)
    sim.finish()
    sim.validate()
    return sim, sim.result()


def test_frames_on_a_tile_keep_the_seams(framed_tile):
    """Each frame knows the tile's period: its widened faces and its crack lines (a merged joint
    set is drawn as lines) keep their true size across a seam instead of spanning the period."""
    from crackle.base.geometry import network_segments
    from crackle.outputs import animation, post

    sim, res = framed_tile
    params = sim.config["params"]
    assert len(res.frames) >= 3
    merged_lines = 0
    for _, st in res.frames:
        assert st["period"] == pytest.approx((2.0, 2.0), rel=1e-12)  # through the core's scale and back
        seg = network_segments(st)
        if len(seg):
            assert np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1).max() < 0.5
        assert _longest_face_edge(post.widen(st, params)) < 0.5
        merged_lines += int((~animation._open(np.asarray(st["edges"]).reshape(-1, 4), st)).sum())
    assert merged_lines > 0, "no frame shows a merged joint set"
    assert len(np.unique(np.asarray(res["edges"]).reshape(-1, 4)[:, 2])) == 2  # both joint sets cracked


def test_curl_wraps_on_a_tile(framed_tile):
    """The curl's one-ring smoothing (eqs. 6.4-6.5) runs over the periodic mesh: a vertex's
    images across a seam curl alike (they differed by up to half the largest curl)."""
    from crackle.outputs import post

    sim, _ = framed_tile
    r = sim._sim.result()
    params = dict(sim.config["params"])
    d = post.curl_displacement(r, post.widen(r, params)["offset"], params)
    o = np.asarray(r["origin"])
    plain = np.flatnonzero(~post.crack_vertex_mask(r))  # one copy per node: same origin, same copy
    oo = o[plain]
    order = np.argsort(oo, kind="stable")
    oo, dz = oo[order], d[plain[order], 2]
    split = np.r_[0, np.flatnonzero(np.diff(oo)) + 1]
    images = np.diff(np.r_[split, len(oo)]) > 1
    spread = (np.maximum.reduceat(dz, split) - np.minimum.reduceat(dz, split))[images]
    assert images.sum() > 20 and np.abs(d[:, 2]).max() > 0
    assert spread.max() < 1e-9 * max(1.0, np.abs(d).max())
    curled, _ = post.curl(r, None, params)
    assert _longest_face_edge(curled) < 0.5


# ----------------------------------------------------------------------------- the same material as the plane


#: seeds of the comparison, and the tolerances on the difference of their means: 3x the seed
#: scatter of a difference of two 3-seed means, from the single-run standard deviations measured
#: on other seeds (4-10, spacing 0.15; tile / plane: T 0.0049 / 0.0061 (interior), corners
#: 0.031 / 0.035 (interior), area CV 0.037 / 0.073 (interior), spacing 2.4% / 1.8% (whole))
MATERIAL_SEEDS = (1, 2, 3)
MATERIAL_TOL = {"T": 0.014, "corners": 0.08, "spacing_rel": 0.05, "area_cv": 0.14}


def _wrapped_length_points(d, step=0.002):
    """Points every ``step`` along a periodic network's edges, wrapped into the cell, and the
    crack length each stands for."""
    from crackle.base.geometry import network_segments

    seg = network_segments(d)[:, :, :2]
    length = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
    k = np.maximum(np.ceil(length / step).astype(int), 1)
    idx = np.repeat(np.arange(len(seg)), k)
    t = (np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k) + 0.5) / np.repeat(k, k)
    p = seg[idx, 0] + t[:, None] * (seg[idx, 1] - seg[idx, 0])
    px, py = d["period"]
    return (p + [0.5 * px, 0.5 * py]) % [px, py] - [0.5 * px, 0.5 * py], (length / k)[idx]


def test_mud_on_a_tile_is_the_planes_material(tmp_path):
    """Mud on the tile against mud on the plane, over a few seeds, within the seed scatter: T
    fraction, corners per cell and cell-area CV against the plane's interior (cells and junctions
    more than one spacing inside the outline: ``analyze --interior 1``), the spacing against the
    whole plane's; and the tile has no crack density excess anywhere: no block of a 4 x 4 grid
    far above the mean, no excess along the seams (where a cut patch has its outline).

    Why the spacing is the whole plane's (docs/scale.md, "On a tile"): on a plane 27 spacings
    across (spacing 0.075) the interior has the tile's spacing within 2% at every margin from 1
    to 8; on smaller planes mud's sliding outline still leaves it sparser at every margin
    (3.1-5.4% at 13 spacings across, 2.2-5.2% at 18), a finite-size effect (η, the cracks
    started per iteration, is one count for the whole surface; the outline band takes more than
    its share). The whole plane gets the same count over the same area: its spacing is within
    0.9% of the tile's at 13, 18 and 27 spacings across. This test runs 13 across (spacing
    0.15), for time."""
    import crackle
    from crackle.analysis import network

    figs = {"tile": [], "plane": []}
    blocks, seams = [], []
    for seed in MATERIAL_SEEDS:
        for dom in ("tile", "plane"):
            cfg = crackle.presets.load("mud")
            cfg["spacing"] = 0.15
            sim = crackle.Simulation(f"builtin:{dom}?triangles=20000", cfg, seed=seed)
            sim.run(progress=False)
            sim.finish()
            out = tmp_path / f"{dom}{seed}"
            sim.result().save(out)
            d = json.loads((out / "cracks.json").read_text())
            s = network.analyze_network(d, interior=1.0 if dom == "plane" else None)
            whole = network.analyze_network(d) if dom == "plane" else s
            figs[dom].append([s["fractions"]["T"], s["cells"]["corners_mean"], whole["spacing_mean"],
                              s["cells"]["area_cv"]])
            if dom == "tile":
                p, w = _wrapped_length_points(d)
                mean = w.sum() / 4.0
                h, _, _ = np.histogram2d(p[:, 0], p[:, 1], bins=4, range=[[-1, 1], [-1, 1]], weights=w)
                blocks.append(h.max() / 0.25 / mean)
                sp = s["spacing_mean"]
                near = (np.abs(p) > 1.0 - 0.5 * sp).any(axis=1)  # within half a spacing of a seam
                seams.append(w[near].sum() / (4.0 - (2.0 - sp) ** 2) / mean)
    t, pl = np.mean(figs["tile"], axis=0), np.mean(figs["plane"], axis=0)
    report = {"tile": t.round(4).tolist(), "plane (interior; whole for the spacing)": pl.round(4).tolist()}
    assert abs(t[0] - pl[0]) <= MATERIAL_TOL["T"], report
    assert abs(t[1] - pl[1]) <= MATERIAL_TOL["corners"], report
    assert abs(t[2] / pl[2] - 1.0) <= MATERIAL_TOL["spacing_rel"], report
    assert abs(t[3] - pl[3]) <= MATERIAL_TOL["area_cv"], report
    # no excess: blocks measured 1.22 +- 0.05 x the mean (seeds 1-10, at most 1.32); the seams
    # 1.05 +- 0.04, as interior lines (0.99, 1.04, 0.98); the plane's outline, the same way, 1.1-1.3
    assert max(blocks) <= 1.45, blocks
    assert np.mean(seams) <= 1.15, seams


def test_interior_network_clips_to_the_inset_outline():
    """``analyze --interior``'s region: a grid of cracks (x, y = ±0.25, ±0.75) in the square
    [-1, 1]² clipped 0.3 inside its outline keeps the nodes inside, ends the crossing edges on
    the inset square and has the inset's area; the junctions, cells and crack length near the
    old outline drop out of the statistics."""
    from crackle.analysis import network

    xs = np.linspace(-1.0, 1.0, 41)
    lines = (5, 15, 25, 35)  # x = -0.75, -0.25, 0.25, 0.75
    nodes, edges, index = [], [], {}
    for i, x in enumerate(xs):
        for j, y in enumerate(xs):
            index[i, j] = len(nodes)
            nodes.append([x, y, 0.0])
    for i in range(41):
        for j in range(40):
            if i in lines:
                edges.append([index[i, j], index[i, j + 1], 0, 0])
                edges.append([index[j, i], index[j + 1, i], 0, 0])
    box = [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]
    d = {"nodes": nodes, "edges": edges, "outline": [box]}
    inner = network.interior_network(d, 0.3)
    assert inner["area"] == pytest.approx(1.4**2)
    P = np.asarray(inner["nodes"])[np.unique(np.asarray(inner["edges"])[:, :2])]
    assert np.abs(P[:, :2]).max() == pytest.approx(0.7)
    whole = network.analyze_network(d)
    assert whole["junctions"]["X"] == 16 and whole["cells"]["count"] == 9
    s = network.analyze_network(d, interior=0.3 / whole["spacing_mean"])
    assert s["interior"]["margin"] == pytest.approx(0.3)
    assert s["junctions"]["X"] == 4 and s["junctions"]["border"] == 8  # the lines at ±0.25 end on the inset
    assert s["cells"]["count"] == 1 and s["cells"]["area_mean"] == pytest.approx(0.25)
    assert s["spacing_mean"] == pytest.approx(2 * 1.4**2 / (4 * 1.4))
    with pytest.raises(CrackleError, match="leaves nothing"):
        network.analyze_network(d, interior=100.0)
