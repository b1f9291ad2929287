"""Every mesh crackle writes is free of degenerate faces and vanishing edges (issue 12): every
preset, finished (§6.4), through the shading split, widening and curling, on seeded runs; and
the output folder records the check in summary.json."""

import json

import numpy as np
import pytest

from conftest import needs_core

pytestmark = needs_core

import crackle  # noqa: E402
from crackle.base.geometry import degenerate_counts  # noqa: E402
from crackle.config import params as P  # noqa: E402
from crackle.outputs import post  # noqa: E402


def finished(name: str, seed: int, coarser: float = 1.0):
    """The preset's finished result; `coarser` > 1 runs a coarser pattern (fewer triangles)."""
    cfg = P.resolve(preset=name)
    if coarser != 1.0 and cfg.get("spacing_fraction"):
        cfg["spacing_fraction"] = float(cfg["spacing_fraction"]) * coarser
    sim = crackle.Simulation(cfg["mesh"], cfg, seed=seed)
    sim.run(progress=False)
    sim.finish()
    sim.validate()  # the core's check includes degenerate faces
    return sim.result(), cfg


def assert_clean(what: str, mesh) -> None:
    d = degenerate_counts(mesh["vertices"], mesh["faces"])
    assert d["faces"] == 0 and d["edges"] == 0, f"{what}: {d}"


def check_all_layers(res, cfg, label: str) -> None:
    shaded = post.shaded(res, cfg)
    assert_clean(f"{label} cracked", res)
    assert_clean(f"{label} shading split", shaded)
    widened = post.widen(shaded, cfg["params"])
    assert_clean(f"{label} widened", widened)
    curled, under = post.curl(shaded, widened, cfg["params"])
    assert_clean(f"{label} curled", curled)
    assert_clean(f"{label} under-layer", under)


#: the two largest runs a little coarser still, to keep the suite quick
COARSER = {"image-stress": 2.5, "glaze-teacup": 2.2}


@pytest.mark.parametrize("name", crackle.presets.names())
def test_every_preset_finished_writes_clean_meshes(name):
    res, cfg = finished(name, seed=3, coarser=COARSER.get(name, 1.6))
    check_all_layers(res, cfg, name)


def test_mud_at_its_default_size_finishes_without_stacked_vertices():
    # Where finishing used to stack ~16 node ids 1e-11 apart (two tips running at each other).
    res, cfg = finished("mud", seed=0)
    check_all_layers(res, cfg, "mud")
    assert len(res["tips"]) <= 2


def test_the_output_folder_records_the_mesh_check(tmp_path):
    res, cfg = finished("mud", seed=1, coarser=2.0)
    paths = res.save(tmp_path / "out")
    s = json.loads(paths["summary.json"].read_text())
    q = s["mesh_quality"]
    assert {"cracked.ply", "widened.ply"} <= set(q)
    assert all(v == {"degenerate_faces": 0, "vanishing_edges": 0} for v in q.values()), q


def test_mud_meets_the_clean_network_targets():
    """Issue 12's targets on mud (default size, seed 5): doubled cracks <= 3% of the length, X
    <= 3% of the junctions, the outline band 0.7-1.3x the inside's density, T >= 0.85 and
    3.6-4.8 corners per cell."""
    from crackle.analysis import clean, network
    from crackle.outputs.records import cracks_dict

    res, _ = finished("mud", seed=5)
    net = cracks_dict(res)
    s = network.analyze_network(net)
    c = clean.network_measures(net)
    assert c["doubled"]["share"] <= 0.03, c["doubled"]
    assert s["fractions"]["X"] <= 0.03 and s["fractions"]["T"] >= 0.85, s["fractions"]
    assert 0.7 <= c["outline_band"]["ratio"] <= 1.3, c["outline_band"]
    assert 3.6 <= s["cells"]["corners_mean"] <= 4.8, s["cells"]
