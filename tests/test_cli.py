"""The crackle command line: errors (exit 2, one message, no traceback), presets, and end to end
runs over the Rust core (those are skipped until it is built)."""

import crackle.outputs.folder
import crackle.outputs.ply
import importlib
import json
import os
import subprocess
import sys
import tomllib
import types

import pytest
from typer.testing import CliRunner

import crackle.cli.main as cli

runner = CliRunner()
SMALL = "builtin:plane?triangles=2000"
# few iterations; a little noise so that the seed matters
QUICK = ["--set", "iterations=12", "--set", "stress_noise=0.05"]


def invoke(*args):
    return runner.invoke(cli.app, [str(a) for a in args])


from conftest import needs_core  # noqa: E402




def assert_clean_error(r, *words):
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output
    assert isinstance(r.exception, SystemExit)
    err = r.stderr
    assert err.startswith("crackle: error: ") and err.count("\n") == 1, err
    for w in words:
        assert w in err, err


# --- without the core ----------------------------------------------------------------------


def test_presets_lists_mud_with_its_figure():
    r = invoke("presets")
    assert r.exit_code == 0
    line = next(l for l in r.stdout.splitlines() if l.startswith("mud "))
    assert "Fig. 5.4" in line and "mud" in line.split("Fig. 5.4")[1]


def test_unknown_preset_and_missing_files_are_clean_errors(tmp_path):
    assert_clean_error(invoke("run", "--preset", "mdu"), "unknown preset 'mdu'", "did you mean 'mud'")
    bad = tmp_path / "bad.toml"
    bad.write_text("[params\n")
    assert_clean_error(invoke("run", "--params", bad), "bad.toml", "TOML")
    assert_clean_error(invoke("run", "--params", tmp_path / "none.toml"), "not found")


def test_usage_errors_exit_2():
    r = invoke("run", "--seed", "notanumber")
    assert r.exit_code == 2 and "Traceback" not in r.output


def test_python_dash_m_crackle_runs_the_cli():
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    p = subprocess.run([sys.executable, "-m", "crackle", "--help"], capture_output=True, text=True, env=env,
                       timeout=120)
    assert p.returncode == 0
    for command in ("run", "demo", "presets"):
        assert command in p.stdout


def test_a_broken_analysis_module_does_not_break_the_cli(monkeypatch, capsys):
    broken = types.ModuleType("crackle.cli.analyze")

    def register(app):
        raise RuntimeError("boom")

    broken.register = register
    monkeypatch.setitem(sys.modules, "crackle.cli.analyze", broken)
    try:
        fresh = importlib.reload(cli)
        assert "analysis commands unavailable" in capsys.readouterr().err
        r = runner.invoke(fresh.app, ["presets"])
        assert r.exit_code == 0 and "mud" in r.stdout
    finally:
        monkeypatch.undo()
        importlib.reload(cli)


def test_analysis_commands_are_registered_when_the_module_provides_them(monkeypatch):
    mod = types.ModuleType("crackle.cli.analyze")

    def register(app):
        @app.command("analyze")
        def analyze_cmd():
            print("analysed")

    mod.register = register
    monkeypatch.setitem(sys.modules, "crackle.cli.analyze", mod)
    try:
        fresh = importlib.reload(cli)
        r = runner.invoke(fresh.app, ["analyze"])
        assert r.exit_code == 0 and "analysed" in r.stdout
    finally:
        monkeypatch.undo()
        importlib.reload(cli)


# --- with the core -------------------------------------------------------------------------


@needs_core
def test_bad_keys_and_values_are_clean_errors(tmp_path):
    assert_clean_error(invoke("run", SMALL, "--set", "toughnes=0.1", "--out", tmp_path),
                       "toughnes", "did you mean 'toughness'")
    assert_clean_error(invoke("run", SMALL, "--set", "iterations=-2", "--out", tmp_path), "iterations", "negative")
    assert_clean_error(invoke("run", SMALL, "--set", "toughness=x", "--out", tmp_path), "toughness", "number")
    assert_clean_error(invoke("run", tmp_path / "missing.obj", "--out", tmp_path), "not found")
    assert not list(tmp_path.iterdir())  # nothing written


@needs_core
def test_core_errors_are_clean_errors(tmp_path):
    (tmp_path / "deg.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")  # a zero-area triangle
    assert_clean_error(invoke("run", tmp_path / "deg.obj", "--out", tmp_path / "o"))


@needs_core
def test_core_parameter_errors_and_warnings_reach_stderr(tmp_path):
    # a value the core refuses (α > 1, §5.1): its message, exit 2
    assert_clean_error(invoke("run", SMALL, "--set", "propagation=2", "--out", tmp_path / "a"), "propagation")
    # a value the core warns about (Δt above the stability limit): printed, the run goes on
    r = invoke("run", SMALL, "--set", "relax_rate=1", "--set", "iterations=2", "--out", tmp_path / "b")
    assert r.exit_code == 0, r.output
    assert "crackle: warning:" in r.stderr and "relax_rate" in r.stderr
    assert (tmp_path / "b" / "cracked.ply").exists()


@needs_core
def test_presets_keys_lists_every_parameter():
    from crackle._core import param_specs

    r = invoke("presets", "--keys")
    assert r.exit_code == 0
    lines = r.stdout.splitlines()
    for s in param_specs():
        line = next(l for l in lines if l.split()[0] == s["name"])
        assert s["doc"] in line and (s["symbol"] or "-") in line


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "a"
    r = invoke("run", SMALL, "--preset", "mud", *QUICK, "--seed", "5", "--out", out)
    assert r.exit_code == 0, r.output
    return out, r


@needs_core
def test_run_writes_all_files(first_run):
    out, r = first_run
    assert sorted(os.listdir(out)) == sorted(crackle.outputs.folder.OUTPUT_FILES)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seed"] == 5 and summary["preset"] == "mud"
    assert summary["counts"]["iterations"] <= 12 and summary["counts"]["triangles_in"] == 2000
    assert {"mesh", "output", "total"} <= set(summary["seconds"])
    params = tomllib.loads((out / "params.toml").read_text())
    from crackle._core import param_specs

    assert set(params["params"]) == {s["name"] for s in param_specs()}
    assert params["params"]["iterations"] == 12 and params["params"]["propagation"] == 0.85
    assert params["seed"] == 5 and params["mesh"].startswith("builtin:plane") and params["scale"] > 0
    cracks = json.loads((out / "cracks.json").read_text())
    assert len(cracks["edges"]) == summary["counts"]["crack_edges"]
    ply = crackle.outputs.ply.read_ply(out / "cracked.ply")
    assert len(ply["face"]) == summary["counts"]["triangles_out"]
    assert str(summary["counts"]["crack_edges"]) in r.stdout


@needs_core
def test_params_toml_reproduces_the_result_byte_for_byte(first_run, tmp_path):
    out, _ = first_run
    r = invoke("run", "--params", out / "params.toml", "--out", tmp_path / "b")
    assert r.exit_code == 0, r.output
    for name in ("cracked.ply", "cracks.json", "params.toml", "crackmap.png"):
        assert (tmp_path / "b" / name).read_bytes() == (out / name).read_bytes(), name


@needs_core
def test_same_seed_same_bytes_other_seed_other_bytes(first_run, tmp_path):
    out, _ = first_run
    assert invoke("run", SMALL, *QUICK, "--seed", "5", "--out", tmp_path / "same").exit_code == 0
    assert invoke("run", SMALL, *QUICK, "--seed", "6", "--out", tmp_path / "other").exit_code == 0
    ply = (out / "cracked.ply").read_bytes()
    assert (tmp_path / "same" / "cracked.ply").read_bytes() == ply
    assert (tmp_path / "other" / "cracked.ply").read_bytes() != ply


@needs_core
def test_default_output_folder_is_named_after_the_preset(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = invoke("run", SMALL, "--set", "iterations=2")
    assert r.exit_code == 0, r.output
    assert sorted(os.listdir(tmp_path / "crackle-out" / "mud")) == sorted(crackle.outputs.folder.OUTPUT_FILES)


def test_a_missing_analysis_module_is_silent(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "crackle.cli.analyze", None)  # import raises ModuleNotFoundError
    try:
        fresh = importlib.reload(cli)
        assert capsys.readouterr().err == ""
        r = runner.invoke(fresh.app, ["presets"])
        assert r.exit_code == 0 and "mud" in r.stdout
    finally:
        monkeypatch.undo()
        importlib.reload(cli)
