"""The round-trip self-check of photo extraction (issue 14): crackle's own network, simulated on a
flat patch, photographed (`crackle.analysis.image.photograph`: anti-aliased cracks of varying
width and darkness, grain and mottle, uneven light, blur, JPEG; a drawing, not Mitsuba, which
takes far longer than a test may), analysed as an image; its statistics match the network's own:
T/Y/X fractions within 0.10, corners per cell and spacing (relative to the picture) within 10%.

Every preset on three seeds (0, 1, 2: the first three, not picked), each at a spacing that gives
40-95 interior cells (a mean of corners over a dozen cells moves by 10% from one cell to the
next), photographed with 120-160 px per spacing and cracks 2-4 px wide: two T's facing across a
crack half a mesh edge apart (0.08 spacing, what a clean network allows) are then 10 px or more
apart, which the picture resolves; at 640 px (40-80 px per spacing) they are one blob, read as a
crossing (docs/junctions.md, "What a picture resolves")."""

import numpy as np
import pytest

from conftest import needs_core

pytestmark = needs_core

#: preset -> (spacing in preview units: 40-95 cells on the patch, photo width: 120-160 px per spacing)
SETUP = {"mud": (0.25, 1280), "glaze": (0.18, 1600), "crackle-glass": (0.2, 1280)}
CASES = [(p, sp, w, seed) for p, (sp, w) in SETUP.items() for seed in (0, 1, 2)]


def _patch():
    from crackle.mesh.meshes import plane

    m = plane(triangles=8000)
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def round_trip(preset, spacing, seed, width):
    import crackle
    from crackle.analysis.image import photograph
    from crackle.analysis.network import analyze, analyze_network
    from crackle.cli.fit import summary
    from crackle.outputs.records import cracks_dict

    cr = cracks_dict(crackle.preview(_patch(), preset, seed, spacing=spacing, units="spacing"))
    img = photograph(cr, width, seed=seed + 1)
    return summary(analyze_network(cr)), summary(analyze(img))


@pytest.mark.parametrize("preset,spacing,width,seed", CASES)
def test_round_trip(preset, spacing, width, seed):
    net, img = round_trip(preset, spacing, seed, width)
    for k in ("T", "Y", "X"):
        assert img[k] == pytest.approx(net[k], abs=0.10), (k, net, img)
    assert img["corners"] == pytest.approx(net["corners"], rel=0.10), (net, img)
    assert img["spacing"] == pytest.approx(net["spacing"], rel=0.10), (net, img)


def test_photograph_is_a_photograph():
    """Not a two-level drawing: grain, uneven light, JPEG; cracks dark on a lighter ground."""
    from crackle.analysis.image import photograph
    from crackle.analysis.photo import is_two_level

    cr = {"nodes": [[0, 0, 0], [1, 1, 0], [0, 1, 0], [1, 0, 0]], "edges": [[0, 1, 0, 0], [2, 3, 0, 0]],
          "outline": [[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]]}
    img = photograph(cr, 200, seed=3)
    assert img.shape == (200, 200) and img.dtype == np.uint8
    assert not is_two_level(img / 255.0)
    assert img[100, 100] < np.median(img) - 40  # the crossing is dark
    assert np.std(img[5:40, 80:120]) > 3  # grain on the ground


def rendered_round_trip(preset, spacing, seed, width, tmp, spp=4):
    """The same round trip with the photograph path-traced (Mitsuba, `crackle.outputs.render`, the
    preset's look) from straight above, then the camera's grain, uneven light, blur and JPEG
    (`crackle.analysis.image.camera_effects`): (network summary, photo summary, the photo)."""
    import crackle
    from PIL import Image

    from crackle.analysis.image import camera_effects
    from crackle.analysis.network import analyze, analyze_network
    from crackle.cli.fit import summary
    from crackle.outputs.records import cracks_dict
    from crackle.outputs.render import Camera, render

    res = crackle.preview(_patch(), preset, seed, spacing=spacing, units="spacing")
    res.save(tmp)
    D = 40.0  # far above the patch [-1, 1]^2 with a narrow field: nearly orthographic, the patch fills it
    cam = Camera(np.array([0.0, 0.0, D]), np.zeros(3), np.array([0.0, 1.0, 0.0]),
                 float(np.degrees(2 * np.arctan(1.0 / D))), width, width)
    info = render(tmp, tmp / "render.png", size=(width, width), spp=spp, cam=cam, progress=False)
    with Image.open(info["path"]) as im:
        grey = np.asarray(im.convert("L"), float) / 255.0
    photo = camera_effects(grey, np.random.default_rng(seed + 1))
    return summary(analyze_network(cracks_dict(res))), summary(analyze(photo)), photo


@pytest.mark.parametrize("preset,spacing,width,seed", [("glaze", 0.18, 1600, 0), ("glaze", 0.18, 1600, 1)])
def test_rendered_round_trip(preset, spacing, width, seed, tmp_path):
    """Slow (a path-traced 1600 x 1600 picture, about a minute and a half): the round trip through
    a Mitsuba render of the glaze look instead of the drawing. The look draws each crack as a dim
    fuzzy band (the glaze falloff) around a thin core, whose junction blobs put the nodes a crack
    width off; the T's are read on the branches past the blob (docs/junctions.md). The mud and
    crackle-glass looks are not here: they do not pass yet (docs/junctions.md, the end: the mud
    render does not draw a crack's unopened last stretch before the crack it meets, so cells
    merge and corners read +9-25%; crackle-glass's light band around a dark core reads as two
    cracks, and on the checkerboard's light squares as none)."""
    pytest.importorskip("mitsuba")
    net, img, _ = rendered_round_trip(preset, spacing, seed, width, tmp_path)
    for k in ("T", "Y", "X"):
        assert img[k] == pytest.approx(net[k], abs=0.10), (k, net, img)
    assert img["corners"] == pytest.approx(net["corners"], rel=0.10), (net, img)
    assert img["spacing"] == pytest.approx(net["spacing"], rel=0.10), (net, img)
