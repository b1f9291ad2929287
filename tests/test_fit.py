"""crackle fit: bad input (one line, exit 2, nothing written) and recovery of a crackle-rendered
target with known parameters (a tiny budget on a small patch; the full figures are in the note)."""

import json
import socket

import numpy as np
import pytest
from PIL import Image

from crackle.cli import fit as F

from conftest import needs_core


@pytest.fixture
def cli():
    import typer
    from typer.testing import CliRunner

    app = typer.Typer()
    F.register(app)
    app.command("noop")(lambda: None)  # keeps `fit` a subcommand
    runner = CliRunner()
    return lambda *args: runner.invoke(app, [str(a) for a in args])


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _grid_image(path, n=4, size=240):
    img = np.full((size, size), 235, np.uint8)
    for k in range(1, n):
        c = k * size // n
        img[c - 1:c + 2, :] = 30
        img[:, c - 1:c + 2] = 30
    Image.fromarray(img).save(path)
    return path


def _one_line(r):
    text = r.output if "error:" in r.output else getattr(r, "stderr", "")
    lines = [ln for ln in text.splitlines() if ln.strip()]
    return len(lines) == 1 and lines[0].startswith("crackle: error: ") and "Traceback" not in text


def test_bad_input(tmp_path, cli):
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"\x00not an image")
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    white = tmp_path / "white.png"
    Image.fromarray(np.full((200, 300), 255, np.uint8)).save(white)
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    line = tmp_path / "line.png"
    a = np.full((200, 300), 240, np.uint8)
    a[98:102, 20:280] = 20
    Image.fromarray(a).save(line)
    grid = _grid_image(tmp_path / "grid.png")
    port = _free_port()
    cases = [
        (junk, "--preset", "glaze"), (text, "--preset", "glaze"), (tmp_path / "missing.png", "--preset", "glaze"),
        (white, "--preset", "glaze"), (empty, "--preset", "glaze"), (line, "--preset", "glaze"),
        (grid, "--preset", "glaze", "--vary", "spacing,iterations"),  # not a parameter the fit varies
        (grid, "--preset", "glaze", "--vary", "shrinkage_rate,nonsense"),
        (grid, "--preset", "no-such-preset"),
        (grid, "--preset", "glaze", "--budget", "1"),
        (grid, "--preset", "glaze", "--budget", "4", "--scheduler", f"tcp://127.0.0.1:{port}"),
    ]
    for i, args in enumerate(cases):
        out = tmp_path / f"out{i}"
        r = cli("fit", *args, "--out", out)
        assert r.exit_code == 2, (args, r.output)
        assert _one_line(r), (args, r.output)
        assert not out.exists(), args
    # nothing left beside the output folders either (no temporaries)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    # a folder that is not empty is refused and left as it was
    full = tmp_path / "full"
    full.mkdir()
    (full / "mine.txt").write_text("keep")
    r = cli("fit", grid, "--preset", "glaze", "--out", full)
    assert r.exit_code == 2 and _one_line(r) and [p.name for p in full.iterdir()] == ["mine.txt"]


def _target_photo(path, preset="glaze", spacing=0.18, seeds=(0, 1, 2, 3, 4, 5), width=1600):
    """A crackle-rendered target with known parameters: the preset at `spacing` (model units, on
    the fit's own patch of area 4; about 42 cells) photographed as the round trip does (120 px per
    spacing, tests/test_roundtrip.py); (path, the network's own summary for each seed, seed 0's
    photographed)."""
    import crackle
    from crackle.analysis.image import photograph
    from crackle.analysis.network import analyze_network
    from crackle.outputs.records import cracks_dict

    v, f = F.patch("1:1")
    own = []
    for seed in seeds:
        cr = cracks_dict(crackle.preview((v, f), preset, seed, spacing=spacing, units="spacing"))
        own.append(F.summary(analyze_network(cr)))
        if seed == seeds[0]:
            Image.fromarray(photograph(cr, width, seed=seed + 1)).save(path)
    return path, own


@needs_core
def test_fit_recovers_a_rendered_target(tmp_path):
    photo, own = _target_photo(tmp_path / "target.png")
    keys = ("T", "Y", "corners", "spacing")
    mean = {k: float(np.mean([o[k] for o in own])) for k in keys}
    # the seed scatter of the known pattern's own statistics (six seeds): what one seed may differ by
    sd = {k: float(np.std([o[k] for o in own], ddof=1)) for k in keys}
    r = F.fit(photo, "glaze", tmp_path / "fit", budget=8, vary="spacing", workers=2, progress=False)
    t, b = r["target"], r["best"]["stats"]
    # the photo's statistics are the network's own (the round trip) ...
    assert t["T"] == pytest.approx(own[0]["T"], abs=0.1) and t["spacing"] == pytest.approx(own[0]["spacing"], rel=0.1)
    # ... and the fit's best pattern has the known network's own statistics within the seed scatter
    # (three of its standard deviations: T ~0.02, corners ~0.6, spacing ~5%), and within the fit's
    # targets for a photo (fractions 0.1, corners 0.6)
    for k in keys:
        assert abs(b[k] - mean[k]) <= 3 * sd[k], (k, b[k], mean[k], sd[k])
    assert b["T"] == pytest.approx(mean["T"], abs=0.1) and b["Y"] == pytest.approx(mean["Y"], abs=0.1)
    assert b["corners"] == pytest.approx(mean["corners"], abs=0.6)
    assert r["best"]["distance"] < r["default"]["distance"]
    assert len(r["evaluations"]) == 8 and r["evaluations"][0]["params"] == {}
    for name in ("params.toml", "fit.json", "side-by-side.png"):
        assert (tmp_path / "fit" / name).is_file()
    assert not (tmp_path / "fit" / "patch.ply").exists()
    saved = json.loads((tmp_path / "fit" / "fit.json").read_text())
    assert set(saved) >= {"target", "default", "best", "evaluations"}
    # params.toml names the patch as a built-in: `crackle run --params` needs no other argument
    import tomllib

    toml = tomllib.loads((tmp_path / "fit" / "params.toml").read_text())
    assert toml["mesh"] == "builtin:plane?aspect=1:1&triangles=8000"
    assert toml["spacing"] == pytest.approx(r["best"]["params"]["spacing"])


@needs_core
def test_params_toml_reruns_the_fit(tmp_path):
    """`crackle run --params DIR/params.toml --out X` with no other argument: the fitted material
    on the photo's rectangle (builtin:plane?aspect=W:H)."""
    from typer.testing import CliRunner

    from crackle.cli.main import app
    from crackle.outputs.records import params_toml

    config = F.trial_config("glaze", {"spacing": 0.3, "propagation": 0.6})
    spec = F.patch_spec(300, 200, triangles=2000)
    assert spec == "builtin:plane?aspect=3:2&triangles=2000"
    (tmp_path / "params.toml").write_text(params_toml(config, 0, spec))
    r = CliRunner().invoke(app, ["run", "--params", str(tmp_path / "params.toml"), "--out", str(tmp_path / "x")])
    assert r.exit_code == 0, r.output
    cr = json.loads((tmp_path / "x" / "cracks.json").read_text())
    xy = np.asarray([p for loop in cr["outline"] for p in loop], float)
    w, h = np.ptp(xy[:, 0]), np.ptp(xy[:, 1])
    assert w / h == pytest.approx(1.5, rel=0.01) and w * h == pytest.approx(4.0, rel=0.01)
    assert len(cr["edges"]) > 50


def test_plane_aspect():
    """builtin:plane?aspect=W:H: the rectangle of that width to height, area 4, the same triangles
    as the square; a bad aspect is a one-line MeshError."""
    from crackle.base.errors import MeshError
    from crackle.mesh.meshes import from_spec

    def quality(m):
        V, Fc = np.asarray(m.vertices), np.asarray(m.faces)
        P = V[Fc]
        e = np.stack([np.linalg.norm(P[:, (k + 1) % 3] - P[:, (k + 2) % 3], axis=1) for k in range(3)], axis=1)
        area = 0.5 * np.abs(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])[:, 2])
        # 4 sqrt(3) area / (sum of squared edges): 1 for an equilateral triangle
        q = 4 * np.sqrt(3) * area / (e**2).sum(axis=1)
        return len(Fc), float(area.sum()), np.ptp(V[:, 0]) / np.ptp(V[:, 1]), np.percentile(q, 5), np.median(q)

    n0, a0, r0, q5, q50 = quality(from_spec("builtin:plane?triangles=4000"))
    for spec, ratio in (("builtin:plane?aspect=3:2&triangles=4000", 1.5), ("builtin:plane?aspect=1:4&triangles=4000", 0.25),
                        ("builtin:plane?aspect=0.5&triangles=4000", 0.5)):
        n, a, r, p5, p50 = quality(from_spec(spec))
        assert n == n0 and a == pytest.approx(4.0) and r == pytest.approx(ratio, rel=1e-9)
        assert p5 >= q5 - 0.05 and p50 >= q50 - 0.02, (spec, p5, q5, p50, q50)
    m = from_spec("builtin:plane?aspect=3:2&triangles=4000")
    assert from_spec(m.source).faces.shape == m.faces.shape  # the recorded source builds it again
    assert r0 == pytest.approx(1.0) and from_spec("builtin:plane?aspect=1:1&triangles=4000").source == \
        from_spec("builtin:plane?triangles=4000").source
    for bad in ("0:1", "-3:2", "2:0", "abc", "1:100", "nan", "inf:1", "3:"):
        with pytest.raises(MeshError) as e:
            from_spec(f"builtin:plane?aspect={bad}")
        assert "\n" not in str(e.value) and "aspect" in str(e.value)


def test_plane_aspect_cli_error(tmp_path):
    from typer.testing import CliRunner

    from crackle.cli.main import app

    r = CliRunner().invoke(app, ["run", "builtin:plane?aspect=0:1", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and _one_line(r) and "aspect" in r.output, r.output
    assert not (tmp_path / "x").exists()
