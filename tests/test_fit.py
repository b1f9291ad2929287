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


def _target_photo(path, preset="glaze", spacing=0.35, seed=0, aspect=1.0):
    """A crackle-rendered target with known parameters: the preset at `spacing` (model units, on
    the fit's own patch of area 4) photographed; (path, the network's own summary)."""
    import crackle
    from crackle.analysis.image import photograph
    from crackle.analysis.network import analyze_network
    from crackle.outputs.records import cracks_dict

    v, f = F.patch(aspect, triangles=4000)
    cr = cracks_dict(crackle.preview((v, f), preset, seed, spacing=spacing, units="spacing"))
    Image.fromarray(photograph(cr, 480, seed=seed + 1)).save(path)
    return path, F.summary(analyze_network(cr))


@needs_core
def test_fit_recovers_a_rendered_target(tmp_path):
    photo, own = _target_photo(tmp_path / "target.png")
    r = F.fit(photo, "glaze", tmp_path / "fit", budget=8, vary="spacing,propagation", workers=2, progress=False)
    t, b = r["target"], r["best"]["stats"]
    # the photo's statistics are the network's own (the round trip), the fit's best is near them
    assert t["T"] == pytest.approx(own["T"], abs=0.1) and t["spacing"] == pytest.approx(own["spacing"], rel=0.1)
    # ... and the fit's best pattern is near the known network's own statistics
    assert b["T"] == pytest.approx(own["T"], abs=0.1) and b["Y"] == pytest.approx(own["Y"], abs=0.1)
    assert b["spacing"] == pytest.approx(own["spacing"], rel=0.25)
    assert r["best"]["distance"] <= r["default"]["distance"]
    assert len(r["evaluations"]) == 8
    for name in ("params.toml", "fit.json", "side-by-side.png", "patch.ply"):
        assert (tmp_path / "fit" / name).is_file()
    saved = json.loads((tmp_path / "fit" / "fit.json").read_text())
    assert set(saved) >= {"target", "default", "best", "evaluations"}
