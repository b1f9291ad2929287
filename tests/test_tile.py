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
    for first, last in ((mask[:, 0], mask[:, -1]), (mask[0], mask[-1]), (mask[:, -1], mask[:, 0]), (mask[-1], mask[0])):
        # a crack texel (over half covered) at one edge has a covered texel (a quarter or more)
        # within 2 texels at the other: a shallow crossing spreads its coverage along the seam
        hits, other = np.flatnonzero(first > 0.5), np.flatnonzero(last > 0.25)
        assert len(hits)
        assert all(np.abs(other - i).min() <= 2 for i in hits)
    tile = textures.read_png(tmp_path / "tile.png")
    assert tile.shape == mask.shape
    meta = json.loads((tmp_path / "textures.json").read_text())
    assert meta["seamless"] and meta["normal_convention"].startswith("DirectX")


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
