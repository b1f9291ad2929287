"""The ``crackle`` command line (DESIGN §4).

    crackle run [MESH] [--preset NAME] [--params FILE] [--set KEY=VALUE]... [--seed N] [--out DIR]
    crackle demo [--out DIR]
    crackle presets [--keys]

Errors print one line on stderr and exit with status 2.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from crackle import CrackleError, __version__

app = typer.Typer(
    name="crackle",
    help="Surface crack patterns on triangle meshes (Iben 2007, Generating Surface Crack Patterns).",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
)


def fail(message: str, code: int = 2):
    typer.echo(f"crackle: error: {message}", err=True)
    raise typer.Exit(code)


def clean_errors(fn):
    """Turns expected errors (bad input, core errors, I/O) into one line on stderr + exit 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except typer.Exit:
            raise
        except (CrackleError, ValueError, RuntimeError) as exc:
            fail(str(exc))
        except OSError as exc:
            where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
            fail(f"{exc.strerror or exc}{where}")
        except KeyboardInterrupt:
            fail("interrupted", 130)

    return wrapper


def run_job(mesh: Optional[str], preset: Optional[str], params_file: Optional[Path], sets: list[str],
            seed: Optional[int], out: Optional[Path], default_out: Optional[str] = None) -> tuple[Any, Path]:
    """Resolves, runs and saves one simulation; prints warnings first and a summary after."""
    from crackle import params as _params
    from crackle.simulation import Simulation

    config = _params.resolve(preset=preset, params_file=params_file, sets=sets)
    if seed is None:
        seed = config.get("seed", 0)
    if seed < 0:
        raise CrackleError(f"--seed must not be negative, got {seed}")
    spec = mesh if mesh is not None else config.get("mesh")
    if not spec:
        raise CrackleError("no mesh: give MESH (a file or builtin:NAME) or use a preset that names one")
    out_dir = out if out is not None else Path("crackle-out") / (default_out or config["name"])
    sim = Simulation(spec, config, seed=seed)
    for w in sim.warnings:
        typer.echo(f"crackle: warning: {w}", err=True)
    sim.run()
    result = sim.result()
    result.save(out_dir)
    c = result.counts
    typer.echo(
        f"{config['name']} on {sim.mesh_source} (seed {seed}): "
        f"{c.get('triangles_in', '?')} -> {c.get('triangles_out', '?')} triangles, "
        f"{c.get('crack_edges', '?')} crack edges, {c.get('crack_events', '?')} crack events, "
        f"{c.get('iterations', '?')} iterations, {result.timings.get('total', 0.0):.2f} s"
    )
    return result, out_dir


OutOption = Annotated[Optional[Path], typer.Option("--out", "-o", help="Output folder.")]


@app.command()
@clean_errors
def run(
    mesh: Annotated[Optional[str], typer.Argument(
        help="Mesh file (.obj .ply .stl .off .glb) or builtin:NAME[?options]; default: the preset's mesh.")] = None,
    preset: Annotated[Optional[str], typer.Option("--preset", "-p", help="Preset name (default: mud).")] = None,
    params_file: Annotated[Optional[Path], typer.Option(
        "--params", help="A params.toml (re-runs that result) or any preset-shaped TOML file, "
                         "applied over --preset (default: the preset the file names, else mud).")] = None,
    set_: Annotated[Optional[list[str]], typer.Option(
        "--set", help="KEY=VALUE override, dotted paths allowed (toughness=0.1, stress.0.amount=0.6).")] = None,
    seed: Annotated[Optional[int], typer.Option("--seed", help="Random seed (default: the params file's, else 0).")] = None,
    out: OutOption = None,
):
    """Crack a mesh with a preset and overrides; writes the output folder."""
    _, out_dir = run_job(mesh, preset, params_file, set_ or [], seed, out)
    typer.echo(f"files in {out_dir}/")


@app.command()
@clean_errors
def demo(out: OutOption = None):
    """Dried mud on the built-in plane (the mud preset), into crackle-out/demo."""
    from crackle.io import OUTPUT_FILES

    _, out_dir = run_job(None, "mud", None, [], None, out, default_out="demo")
    typer.echo(f"files in {out_dir}/: {' '.join(OUTPUT_FILES)}")


@app.command()
@clean_errors
def presets(keys: Annotated[bool, typer.Option("--keys", help="List every parameter instead.")] = False):
    """List the presets (name, figure, description), or with --keys every parameter."""
    if keys:
        from crackle.params import specs

        rows = [("name", "symbol", "default", "eq.", "doc")]
        for s in specs():
            d = s["default"]
            default = str(int(d)) if s["kind"] == "int" else f"{d:g}"
            rows.append((s["name"], s["symbol"] or "-", default, s["equation"] or "-", s["doc"]))
    else:
        from crackle import presets as _presets

        rows = []
        for name in _presets.names():
            data = _presets.raw(name)
            rows.append((name, str(data.get("figure", "")), str(data.get("description", ""))))
    if not rows:
        typer.echo("no presets found")
        return
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    for r in rows:
        typer.echo("  ".join(c.ljust(w) for c, w in zip(r, widths)) + "  " + r[-1])


@app.callback(invoke_without_command=True)
def _root(version: Annotated[bool, typer.Option("--version", help="Print the version and exit.")] = False):
    if version:
        typer.echo(f"crackle {__version__}")
        raise typer.Exit(0)


@app.command()
@clean_errors
def bench(
    quick: Annotated[bool, typer.Option("--quick", help="Skip the 1M-triangle scene.")] = False,
    json_out: Annotated[Optional[Path], typer.Option("--json", help="Write the report as JSON.")] = None,
    scene: Annotated[Optional[list[str]], typer.Option("--scene", help="Run only these scenes.")] = None,
):
    """The benchmark suite: seconds per phase, relaxation throughput and bandwidth ratio,
    crack events per second, peak memory per triangle, and the work each scene did."""
    import json

    from rich.console import Console

    from crackle import bench as _bench
    from crackle.io import atomic_write

    report = _bench.run_suite(quick=quick, names=scene, echo=lambda m: typer.echo(m, err=True))
    Console().print(_bench.table(report))
    if json_out is not None:
        atomic_write(json_out, json.dumps(report, indent=2))


def _register_extras() -> None:
    """The analysis commands live in crackle.analyze (another module); if it is missing the
    rest of the CLI works without them, and if it is broken a one-line note says why."""
    import importlib

    try:
        analyze = importlib.import_module("crackle.analyze")
        analyze.register(app)
    except ModuleNotFoundError as exc:
        if exc.name != "crackle.analyze":
            typer.echo(f"crackle: note: analysis commands unavailable ({exc})", err=True)
    except Exception as exc:  # a broken optional module must not take the CLI down
        typer.echo(f"crackle: note: analysis commands unavailable ({type(exc).__name__}: {exc})", err=True)


_register_extras()


def main() -> None:
    app(prog_name="crackle")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
