"""The ``crackle`` command line: run, demo, render, textures, presets, gallery, bench.

    crackle run [MESH] [--preset NAME] [--params FILE] [--set KEY=VALUE]... [--seed N] [--out DIR]
                [--finish] [--curl] [--frames K] [--obj]
    crackle demo [--out DIR]
    crackle render DIR [--out FILE] [--size WxH] [--spp N] [--look mud|glaze|glass] [--up x|y|z] [--no-denoise]
    crackle textures DIR [--size N] [--bits 8|16] [--out DIR]
    crackle presets [--keys]

Errors print one line on stderr and exit with status 2.
"""

from __future__ import annotations

import os
import re
import sys
import time
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from crackle.base.errors import InputError
from crackle.base.files import atomic_write
from crackle.cli.app import app, clean_errors, fail  # noqa: F401
from crackle.config import catalog
from crackle.config import params as _params

#: when the command started: summary.json's seconds.total runs from here to the last file
_T0 = time.perf_counter()

#: upper bounds of the command line's sizes (one-line errors above them)
MAX_SPP = 65536
MAX_IMAGE_SIDE = 16384
MAX_IMAGE_PIXELS = 64 * 1024 * 1024
MAX_SEED = 2**64 - 1
_NAME_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9._-]*$")


def _folder_name(name: str) -> str:
    """The run's ``name`` as the folder under crackle-out/: one plain path component."""
    if not isinstance(name, str) or not _NAME_RE.match(name) or ".." in name or len(name) > 200:
        raise InputError(f"name {name!r} cannot name the output folder (letters, digits, '.', '_', '-' only; "
                         "no '/', '\\' or '..'): set another name or choose the folder with --out DIR")
    return name


def _check_mesh_hash(params_file: Optional[Path], spec: Optional[str]) -> None:
    """Warns when a params.toml's recorded mesh file no longer has the recorded SHA-256."""
    if params_file is None or not spec:
        return
    try:
        recorded = _params.read_toml(params_file).get("mesh_sha256")
    except Exception:  # already read and checked by resolve
        return
    if not isinstance(recorded, str):
        return
    from crackle.outputs.folder import mesh_sha256

    now = mesh_sha256(spec)
    if now is not None and now != recorded:
        typer.echo(f"crackle: warning: {spec} has changed since {params_file} was written (SHA-256 "
                   f"{now[:12]}... instead of {recorded[:12]}...): the result will differ", err=True)

def run_job(mesh: Optional[str], preset: Optional[str], params_file: Optional[Path], sets: list[str],
            seed: Optional[int], out: Optional[Path], default_out: Optional[str] = None, finish: bool = False,
            curl: bool = False, frames: Optional[int] = None, obj: bool = False,
            remesh: Optional[str] = None, preview: bool = False, up: Optional[str] = None) -> tuple[Any, Path]:
    """Resolves, runs and saves one simulation; prints warnings first and a summary after."""
    from crackle.api.simulation import Simulation  # lazy: the core loads only for a run
    from crackle.outputs import axes as _axes

    up = _axes.check(up)
    config = _params.resolve(preset=preset, params_file=params_file, sets=sets)
    if seed is None:
        seed = config.get("seed", 0)
    if not 0 <= seed <= MAX_SEED:
        raise InputError(f"--seed must be an integer in 0..2**64-1, got {seed}")
    if frames is not None and frames < 1:
        raise InputError(f"--frames must be at least 1, got {frames}")
    spec = mesh if mesh is not None else config.get("mesh")
    if not spec:
        raise InputError("no mesh: give MESH (a file or builtin:NAME) or use a preset that names one")
    out_dir = out if out is not None else Path("crackle-out") / _folder_name(default_out or config["name"])
    _check_mesh_hash(params_file, spec)
    t_load = time.perf_counter()
    loaded = load_mesh(spec, remesh)
    t_load = time.perf_counter() - t_load
    sim = Simulation(loaded, config, seed=seed, preview=preview)
    for note in getattr(sim.mesh, "notes", ()):
        kind, _, text = note.partition("warning: ")
        typer.echo(f"crackle: warning: {text}" if not kind else f"crackle: note: {note}", err=True)
    shown = sim.warnings
    for w in shown:
        typer.echo(f"crackle: warning: {w}", err=True)
    # what writing the folder imports (crackle's writers, Pillow, tomli_w), while the core simulates
    _prefetch("crackle.outputs.folder", "PIL.Image", "PIL.ImageDraw", "tomli_w", "glob")
    sim.run(frames=frames)
    if finish or config.get("finish"):
        # recorded in params.toml, so that --params re-runs it
        sim.config["finish"] = True
        sim.finish()
    for w in sim.warnings[len(shown):]:  # from the run itself (e.g. Δt lowered after a divergence)
        typer.echo(f"crackle: warning: {w}", err=True)
    result = sim.result()
    mesh_source = sim.mesh_source
    del sim, loaded  # the core's state (and the input mesh) are not needed to write the folder: freed first
    from crackle.outputs import folder as _folder
    # loading or generating the mesh is part of the run's time
    result.timings["mesh"] = result.timings.get("mesh", 0.0) + t_load
    if up is not None:  # the GLBs' orientation (crackle.outputs.export), which crackle render then reads
        result.config["up"] = up
    _folder.save(out_dir, result, result.config, result.seed, result.mesh_source, result.timings, curl=curl,
                 obj=obj, started=_T0)
    import json

    result.timings = json.loads((Path(out_dir) / "summary.json").read_text())["seconds"]
    c = result.counts
    typer.echo(
        f"{config['name']} on {mesh_source} (seed {seed}): "
        f"{c.get('triangles_in', '?')} -> {c.get('triangles_out', '?')} triangles, "
        f"{c.get('crack_edges', '?')} crack edges, {c.get('crack_events', '?')} crack events, "
        f"{c.get('iterations', '?')} iterations, {result.timings.get('total', 0.0):.2f} s"
    )
    pattern = result.get("pattern") or {}
    if pattern.get("units") == "spacing":
        how = {"direct": "simulated on it", "refine": "simulated on crackle's mesh of the same surface",
               "carry": "simulated at the pattern's resolution and carried onto it"}[pattern["mode"]]
        typer.echo(f"spacing {pattern['spacing']:.4g} requested, {pattern['achieved_spacing']:.4g} achieved "
                   f"({how}; {pattern['simulation_triangles']} simulation triangles)")
    return result, out_dir


def _prefetch(*modules: str) -> None:
    """Imports ``modules`` in a thread while the core simulates (it releases the GIL), so that
    writing the outputs finds them loaded (crackle's writers, Pillow and tomli_w: 30-50 ms of CPU
    off the run's critical path). A module that fails to import is left to fail where it is used."""
    from crackle.base.threads import Beside

    def work() -> None:
        import importlib

        for name in modules:
            try:
                importlib.import_module(name)
            except Exception:
                pass

    Beside(work, name="crackle-prefetch")  # not waited for: the imports' own locks order them


def load_mesh(spec: str, remesh: Optional[str] = None):
    """The mesh of a run: a ``builtin:`` spec or a file, remeshed with ``--remesh [EDGE]``."""
    from crackle.api.simulation import as_mesh

    if remesh is None:
        return as_mesh(spec)
    edge: Any = True
    if remesh != "auto":
        try:
            edge = float(remesh)
        except ValueError:
            raise InputError(f"--remesh takes an edge length (input units) or nothing, got {remesh!r}") from None
    if str(spec).startswith("builtin:"):
        raise InputError("--remesh is for mesh files; built-in meshes are remeshed already "
                           "(set their size with ?triangles=N)")
    from crackle.mesh.read import load

    return load(spec, remesh=edge)


def _normalize_argv(argv: list[str]) -> list[str]:
    """``--remesh`` takes an optional value: a bare ``--remesh`` (last, or before another option
    or a non-number) becomes ``--remesh auto``."""
    out = []
    for i, tok in enumerate(argv):
        out.append(tok)
        if tok == "--remesh":
            nxt = argv[i + 1] if i + 1 < len(argv) else None
            try:
                float(nxt) if nxt is not None else None
                is_number = nxt is not None
            except ValueError:
                is_number = False
            if not is_number:
                out.append("auto")
    return out


OutOption = Annotated[Optional[Path], typer.Option("--out", "-o", help="Output folder.")]
UpOption = Annotated[Optional[str], typer.Option(
    "--up", metavar="x|y|z", help="The axis that points up (default: the mesh's convention: y for OBJ, PLY and "
                                  "glTF files, z for the built-ins); GLB files are written y-up.")]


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
    finish: Annotated[bool, typer.Option("--finish", help="Finish cracks (§6.4): tips run on until they end on a crack or the boundary.")] = False,
    curl: Annotated[bool, typer.Option("--curl", help="Also write the curled layer and the under-layer (§6.3).")] = False,
    frames: Annotated[Optional[int], typer.Option("--frames", help="Animation: the crack state every K iterations (frames/, animation.gif).")] = None,
    obj: Annotated[bool, typer.Option("--obj", help="Also write OBJ files of the meshes.")] = False,
    remesh: Annotated[Optional[str], typer.Option(
        "--remesh", metavar="[EDGE]", help="Remesh the file isotropically (remesh_botsch) to edge length EDGE "
                                           "(input units; default: its mean edge), breaking regular triangulations (§4.3).")] = None,
    preview: Annotated[bool, typer.Option(
        "--preview", help="The same material on crackle's own mesh at the pattern's resolution, not carried onto "
                          "MESH: quick to iterate on seed, spacing and preset; drop the flag for the final.")] = False,
    up: UpOption = None,
):
    """Crack a mesh with a preset and overrides; writes the output folder."""
    _, out_dir = run_job(mesh, preset, params_file, set_ or [], seed, out, finish=finish, curl=curl, frames=frames,
                         obj=obj, remesh=remesh, preview=preview, up=up)
    typer.echo(f"files in {out_dir}/")


@app.command()
@clean_errors
def demo(out: OutOption = None):
    """Dried mud on the built-in plane (the mud preset): widened, animated and rendered, into crackle-out/demo."""
    from crackle.outputs import render as _render  # lazy: rendering is heavy

    _, out_dir = run_job(None, "mud", None, [], None, out, default_out="demo", frames=DEMO_FRAMES)
    info = _render.render(out_dir, size=(512, 512), spp=16)
    typer.echo(f"render.png: {info['triangles']} triangles, 512x512, 16 spp, {info['seconds']:.1f} s")
    names = sorted(p.name + ("/" if p.is_dir() else "") for p in out_dir.iterdir() if not p.name.startswith("."))
    typer.echo(f"files in {out_dir}/: {' '.join(names)}")


DEMO_FRAMES = 10


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--size must be WxH (e.g. 512x512), got {text!r}") from None
    if not (1 <= w <= MAX_IMAGE_SIDE and 1 <= h <= MAX_IMAGE_SIDE) or w * h > MAX_IMAGE_PIXELS:
        raise InputError(f"--size must be between 1x1 and {MAX_IMAGE_SIDE}x{MAX_IMAGE_SIDE} with at most "
                         f"{MAX_IMAGE_PIXELS} pixels, got {text!r}")
    return w, h


def _result_folder(folder: Path) -> Path:
    """An existing output folder of crackle run (named in the error otherwise)."""
    if not folder.exists():
        raise InputError(f"result folder {folder} does not exist")
    if not folder.is_dir():
        raise InputError(f"{folder} is not a folder (give the output folder of crackle run)")
    return folder


@app.command()
@clean_errors
def render(
    folder: Annotated[Path, typer.Argument(help="An output folder of crackle run.")],
    out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Image file (default: FOLDER/render.png).")] = None,
    size: Annotated[str, typer.Option("--size", help="Image size WxH.")] = "512x512",
    spp: Annotated[int, typer.Option("--spp", help="Samples per pixel.")] = 16,
    look: Annotated[Optional[str], typer.Option("--look", help="mud | glaze | glass (default: from the preset).")] = None,
    up: UpOption = None,
    denoise: Annotated[bool, typer.Option("--denoise/--no-denoise", help="Denoise with Intel Open Image Denoise "
                                                                      "(albedo and normal guides).")] = True,
):
    """Path-trace an output folder with Mitsuba 3 (CPU), denoised: render.png."""
    from crackle.outputs import render as _render  # lazy: rendering is heavy
    from crackle.outputs.folder import add_to_manifest

    if not 1 <= spp <= MAX_SPP:
        raise InputError(f"--spp must be between 1 and {MAX_SPP}, got {spp}")
    wh = _size(size)
    _result_folder(folder)
    info = _render.render(folder, out, wh, spp, look, up=up, denoise=denoise)
    add_to_manifest(folder, [info["path"]])
    if denoise and not info["denoised"]:
        typer.echo(f"crackle: warning: {info['note']}", err=True)
    typer.echo(f"{info['path']}: {info['look']} look, {info['triangles']} triangles, "
               f"{size}, {spp} spp{', denoised' if info['denoised'] else ''}, {info['up']} up, {info['seconds']:.1f} s")


@app.command()
@clean_errors
def textures(
    folder: Annotated[Path, typer.Argument(help="An output folder of crackle run.")],
    size: Annotated[int, typer.Option("--size", help="Texture size in pixels (square; on a non-square tile "
                                                     "the longer side).")] = 1024,
    bits: Annotated[int, typer.Option("--bits", help="8 or 16 bits per channel.")] = 8,
    out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Folder for the maps (default: FOLDER).")] = None,
    normal_convention: Annotated[str, typer.Option("--normal-convention",
                                                   help="gl (+v green: Blender, Unity, glTF) or dx (-v green: Unreal).")] = "gl",
    material: Annotated[bool, typer.Option("--material", help="Also write material.json, material.gltf and the "
                                                              "base colour and roughness maps.")] = False,
):
    """Bake crack mask, height and normal maps (PNG) through the mesh's UVs, or top-down for planar meshes;
    a builtin:tile result gets a seamless set (plus crack_distance, crack_cells and tile.png)."""
    from crackle.outputs import textures as _textures
    from crackle.outputs.folder import add_to_manifest

    if not 1 <= size <= MAX_IMAGE_SIDE:
        raise InputError(f"--size must be between 1 and {MAX_IMAGE_SIDE} pixels, got {size}")
    if bits not in (8, 16):
        raise InputError(f"--bits must be 8 or 16, got {bits}")
    _result_folder(folder)
    if normal_convention not in ("gl", "dx"):
        raise InputError(f"--normal-convention must be gl or dx, got {normal_convention!r}")
    paths = _textures.bake(folder, size=size, bits=bits, out_dir=out, normal_convention=normal_convention,
                           material=material)
    add_to_manifest(out if out is not None else folder, paths.values())
    import json

    meta = json.loads(paths["textures.json"].read_text()) if "textures.json" in paths else {}
    typer.echo(f"{meta.get('width', size)}x{meta.get('height_px', size)}, {bits}-bit: "
               + " ".join(str(p) for p in paths.values()))


@app.command()
@clean_errors
def presets(keys: Annotated[bool, typer.Option("--keys", help="List every parameter instead.")] = False):
    """List the presets (name, figure, description), or with --keys every parameter."""
    if keys:
        rows = [("name", "symbol", "default", "eq.", "doc")]
        for s in _params.specs():
            d = s["default"]
            default = str(int(d)) if s["kind"] == "int" else f"{d:g}"
            rows.append((s["name"], s["symbol"] or "-", default, s["equation"] or "-", s["doc"]))
    else:
        rows = []
        for name in catalog.names():
            data = _params.read_toml(catalog.path(name))
            rows.append((name, str(data.get("figure", "")), str(data.get("description", ""))))
    if not rows:
        typer.echo("no presets found")
        return
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    for r in rows:
        typer.echo("  ".join(c.ljust(w) for c, w in zip(r, widths)) + "  " + r[-1])


@app.command()
@clean_errors
def gallery(
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder: gallery.png and one folder per preset.")] = Path("crackle-out/gallery"),
    preset: Annotated[Optional[list[str]], typer.Option("--preset", "-p", help="Only these presets.")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Random seed for every run.")] = 0,
    size: Annotated[int, typer.Option("--size", help="Tile size in pixels.")] = 480,
    up: UpOption = None,
):
    """Every preset on its own mesh, one contact sheet (gallery.png) of line drawings."""
    from crackle.cli.gallery import run_gallery
    from crackle.outputs.axes import check

    sheet = run_gallery(out, names=preset or None, seed=seed, size=size, up=check(up),
                        log=lambda m: typer.echo(f"  {m}", err=True))
    typer.echo(f"gallery: {sheet}")


@app.command()
@clean_errors
def bench(
    quick: Annotated[bool, typer.Option("--quick", help="Skip the 1M-triangle scene.")] = False,
    json_out: Annotated[Optional[Path], typer.Option("--json", help="Write the report as JSON.")] = None,
    scene: Annotated[Optional[list[str]], typer.Option("--scene", help="Run only these scenes.")] = None,
    scale: Annotated[bool, typer.Option("--scale", help="The scale suite: presets as materials at 5k-1M triangles (docs/scale.md).")] = False,
):
    """The benchmark suite: seconds per phase, relaxation throughput and bandwidth ratio,
    crack events per second, peak memory per triangle, and the work each scene did."""
    import json

    from rich.console import Console

    from crackle.cli import bench as _bench

    report = _bench.run_suite(quick=quick, names=scene, echo=lambda m: typer.echo(m, err=True),
                              group="scale" if scale else "performance")
    Console().print(_bench.table(report))
    for key, g in report.get("scale_goals", {}).items():
        typer.echo(f"{'met   ' if g['met'] else 'MISSED'} {key}: {g['value']}")
    if json_out is not None:
        atomic_write(json_out, json.dumps(report, indent=2))


def _register_extras() -> None:
    """The analysis commands (crackle.cli.analyze); if their libraries are missing the rest of
    the CLI works without them, and if the module is broken a one-line note says why."""
    import importlib

    try:
        importlib.import_module("crackle.cli.analyze").register(app)
        for name in ("crackle.cli.fit", "crackle.cli.batch"):
            try:
                importlib.import_module(name).register(app)
            except ModuleNotFoundError as exc:
                if exc.name != name:
                    raise
    except ModuleNotFoundError as exc:
        if exc.name != "crackle.cli.analyze":
            typer.echo(f"crackle: note: analysis commands unavailable ({exc})", err=True)
    except Exception as exc:  # a broken optional module must not take the CLI down
        typer.echo(f"crackle: note: analysis commands unavailable ({type(exc).__name__}: {exc})", err=True)


#: the commands defined in this file: a `crackle` process running one of them does not import the
#: analysis commands (they import numpy and the statistics; a run needs neither at start-up)
_OWN_COMMANDS = frozenset({"run", "demo", "render", "textures", "presets", "gallery", "bench"})


def _runs_own_command(argv: list[str]) -> bool:
    """True when this process is the ``crackle`` command (console script or ``python -m crackle``)
    and its command is one of ``_OWN_COMMANDS``; importers (tests, ``--help``) get every command."""
    if len(argv) < 2:
        return False
    exe = Path(argv[0])
    if not (exe.name == "crackle" or (exe.name == "__main__.py" and exe.parent.name == "crackle")):
        return False
    return argv[1] in _OWN_COMMANDS


if not _runs_own_command(sys.argv):
    _register_extras()


def _on_sigterm(signum, frame):  # pragma: no cover - exercised through subprocesses
    raise KeyboardInterrupt


#: commands after whose success the ``crackle`` process ends at once, without the interpreter's
#: teardown of every module and object (~30 ms of CPU, more wall on a loaded machine, of a
#: 0.5 s run): when they return, their files are closed and renamed into place and their threads
#: joined, and the only exit hooks a run registers (Pillow's cache, logging with no handlers)
#: have nothing to do
_EXIT_AT_ONCE = frozenset({"run", "presets"})


def _exit_at_once(code: int = 0) -> None:  # pragma: no cover - exercised through subprocesses
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: nothing more can be said there
            pass
    os._exit(code)


def main() -> None:
    import signal

    try:  # SIGTERM stops a run like Ctrl-C: within a second, the output folder untouched
        signal.signal(signal.SIGTERM, _on_sigterm)
    except (ValueError, OSError):  # not the main thread
        pass
    try:
        rv = app(args=_normalize_argv(sys.argv[1:]), prog_name="crackle", standalone_mode=False)
    except KeyboardInterrupt:
        typer.echo("crackle: error: interrupted", err=True)
        sys.exit(130)
    except Exception as exc:
        if not (hasattr(exc, "format_message") and hasattr(exc, "exit_code")):  # not a usage error
            raise
        # a usage error (click's, as Typer raises it): one line, like every other error
        ctx = getattr(exc, "ctx", None)
        hint = f" (see {ctx.command_path} --help)" if ctx is not None else ""
        if type(exc).__name__ == "Abort":
            typer.echo("crackle: error: interrupted", err=True)
            sys.exit(130)
        message = exc.format_message()
        if not message:  # `crackle` alone: the help was the answer
            sys.exit(exc.exit_code)
        typer.echo(f"crackle: error: {message}{hint}", err=True)
        sys.exit(2)
    if isinstance(rv, int) and rv:
        sys.exit(rv)
    if _runs_own_command(sys.argv) and sys.argv[1] in _EXIT_AT_ONCE:
        _exit_at_once(0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
