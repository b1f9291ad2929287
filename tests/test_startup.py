"""What a `crackle run` process loads and how its command line is coerced (performance issue
#16): a plain run imports nothing it does not need, and crackle's pydantic-free coercion of
plain parameters gives exactly what Typer's own adapters give."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import typer.main
import typer.testing

import crackle.cli.app as app_mod
import crackle.cli.main as cli
from conftest import needs_core

#: a value of each form a command line (or a default) hands to a parameter
VALUES = [None, "", "0", "5", "-5", "+5", " 5", "05", "1_000", "5.0", "1e3", "abc", "a b", "/tmp", "x.toml",
          "-", "18446744073709551615", "99999999999999999999999999999999", 16, 0, True, False, 2.5,
          Path("p"), ("a",), ("a", "b"), (), ["1", "2"]]


def _outcome(runtime, value, param):
    try:
        out = runtime.coerce(value, param=param, ctx=None)
        return ("ok", type(out).__name__, repr(out))
    except Exception as exc:  # both sides must fail alike (a BadParameter with one message)
        return ("error", type(exc).__name__, str(exc))


def _params():
    cmd = typer.main.get_command(cli.app)
    yield "crackle", cmd.params
    for name, sub in sorted(cmd.commands.items()):
        yield name, sub.params


@pytest.mark.skipif(not app_mod.PLAIN_COERCION, reason="this Typer has no coercion hook")
def test_plain_coercion_matches_typers_adapters():
    import typer.core

    original = typer.core.build_runtime_param.original
    checked = 0
    for command, params in _params():
        for p in params:
            d = p.type_descriptor
            ours = typer.core.build_runtime_param(d)
            if type(ours).__name__ != "PlainRuntimeParam":
                continue
            for value in VALUES:
                fresh = typer.core.build_runtime_param(d)  # delegating replaces a param's runtime
                want = _outcome(original(d), value, p)
                got = _outcome(fresh, value, p)
                assert got == want, f"{command} {p.name} ({d.annotation}) given {value!r}"
                checked += 1
    assert checked > 300  # every plain parameter of every command, every value form


@pytest.mark.skipif(not app_mod.PLAIN_COERCION, reason="this Typer has no coercion hook")
def test_coercion_errors_read_as_before():
    r = typer.testing.CliRunner().invoke(cli.app, ["run", "--seed", "abc"])
    assert r.exit_code == 2 and "valid integer" in r.output
    r = typer.testing.CliRunner().invoke(cli.app, ["run", "--frames", "2.5"])
    assert r.exit_code == 2 and "valid integer" in r.output


#: what a plain `crackle run` must not import (each costs start-up time and none is used)
NOT_FOR_A_RUN = ("pydantic", "scipy", "trimesh", "matplotlib", "rich", "gpytoolbox", "numpy.ma",
                 "crackle.analysis", "crackle.cli.analyze", "crackle.cli.fit", "crackle.cli.batch",
                 "crackle.cli.bench", "crackle.outputs.render", "crackle.outputs.animation",
                 "crackle.outputs.textures", "mitsuba", "crackle.mesh.read", "crackle.sim.carry", "crackle.sim.frames")


@needs_core
def test_a_plain_run_imports_only_what_it_uses(tmp_path):
    from crackle.mesh import meshes

    meshes.plane()  # cached, so that the run loads it (building it imports gpytoolbox)
    listing = tmp_path / "modules.txt"
    code = (  # the process ends by os._exit (crackle.cli.main._exit_at_once): list the modules there
        "import os, runpy, sys\n"
        "end = os._exit\n"
        f"os._exit = lambda code: (open({str(listing)!r}, 'w').write('\\n'.join(sorted(sys.modules))), end(code))\n"
        f"sys.argv = ['crackle', 'run', '--preset', 'mud', '--set', 'iterations=5', "
        f"'--out', {str(tmp_path / 'out')!r}]\n"
        "runpy.run_module('crackle', run_name='__main__', alter_sys=True)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out" / "summary.json").is_file()
    assert "files in" in r.stdout and r.stdout.endswith("/\n")  # flushed before the process ended
    loaded = set(listing.read_text().split())
    assert "crackle.outputs.crackmap" in loaded and "crackle._core" in loaded  # it did run and write
    bad = sorted(m for m in loaded if any(m == n or m.startswith(n + ".") for n in NOT_FOR_A_RUN))
    assert not bad, f"a plain run imported {bad}"



def test_the_progress_bar_starts_late_and_then_shows():
    """A terminal run's bar (and rich) wait BAR_AFTER seconds; after that the bar follows the run."""
    from crackle.base import progress as P

    cb, ctx = P.progress_callback(False)
    assert cb is None
    cb, ctx = P.progress_callback(True, total=10)
    with ctx:
        cb(1, 10)  # at once: no bar yet
        assert ctx.bar is None
        ctx.start -= P.BAR_AFTER  # as if a second had passed
        cb(2, 10)
        assert ctx.bar is not None and ctx.bar.tasks[0].completed == 2
        cb(7, 10)
        assert ctx.bar.tasks[0].completed == 7
