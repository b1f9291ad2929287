"""``crackle batch [MESH] --preset NAME --seeds 0-63 [--set k=v1,v2,...] --out DIR``: a sweep on Dask.

One task per combination of seed and ``--set`` values; each runs as ``crackle run`` does and
writes its folder ``DIR/<run>/`` (the usual files) on the worker, which must therefore see DIR
(a local cluster always does; on other machines use a shared file system). A failed task is
reported in ``DIR/batch.json`` with its parameters and the rest finish. ``DIR/contact-sheet.png``
tiles the runs' crack maps.
"""

from __future__ import annotations

import itertools
import json
import time
from pathlib import Path
from typing import Optional

from crackle.base.errors import InputError, ParamError


def parse_seeds(text: str) -> list[int]:
    """'0-63', '1,5,9' or '0-3,10' -> seeds."""
    out = []
    for part in filter(None, (p.strip() for p in str(text).split(","))):
        a, dash, b = part.partition("-")
        try:
            lo, hi = int(a), int(b) if dash else int(a)
        except ValueError:
            raise InputError(f"--seeds must look like 0-63 or 1,5,9, got {text!r}") from None
        if lo < 0 or hi < lo:
            raise InputError(f"--seeds range {part!r} is empty or negative")
        out.extend(range(lo, hi + 1))
    if not out:
        raise InputError("--seeds names no seed")
    return list(dict.fromkeys(out))


def parse_sets(sets: list[str]) -> dict[str, list[str]]:
    """['k=v1,v2', ...] -> {k: [v1, v2]} (values stay strings: `--set` parses them)."""
    out = {}
    for s in sets or []:
        k, eq, v = s.partition("=")
        if not eq or not k.strip() or not v.strip():
            raise ParamError(f"--set must be key=value[,value...], got {s!r}")
        out[k.strip()] = [x.strip() for x in v.split(",") if x.strip()]
    return out


def plan(preset: str, seeds: list[int], sweep: dict[str, list[str]]):
    """The runs: [{"name", "seed", "sets": ["k=v", ...]}], each checked against the preset first."""
    from crackle.config import params as P

    keys = list(sweep)
    runs = []
    for combo in itertools.product(*(sweep[k] for k in keys)):
        sets = [f"{k}={v}" for k, v in zip(keys, combo)]
        try:  # a bad value fails its runs here, before any task; the others go ahead
            P.resolve(preset=preset, sets=sets)
            error = None
        except Exception as exc:
            error = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
        tag = "-".join(f"{k.split('.')[-1]}{v}" for k, v in zip(keys, combo))
        for seed in seeds:
            run = {"name": f"{tag + '-' if tag else ''}seed{seed}", "seed": seed, "sets": sets}
            if error:
                run.update(ok=False, error=error)
            runs.append(run)
    if runs and all(r.get("ok") is False for r in runs):
        raise ParamError(runs[0]["error"].partition(": ")[2])
    return runs


def run_one(mesh: Optional[str], preset: str, seed: int, sets: list[str], out_dir: str) -> dict:
    """One run (on a Dask worker): the folder written; a summary, or the error with the parameters."""
    t0 = time.perf_counter()
    try:
        from crackle.api.simulation import Simulation
        from crackle.config import params as P
        from crackle.outputs import folder

        config = P.resolve(preset=preset, sets=sets)
        spec = mesh or config.get("mesh")
        if not spec:
            raise InputError(f"preset {preset!r} names no mesh: give MESH")
        sim = Simulation(spec, config, seed=seed)
        sim.run(progress=False)
        if config.get("finish"):
            sim.finish()
        r = sim.result()
        folder.save(out_dir, r, r.config, r.seed, r.mesh_source, r.timings)
        c = r.counts
        return {"ok": True, "seconds": time.perf_counter() - t0, "crack_edges": c.get("crack_edges"),
                "triangles": c.get("triangles_out")}
    except Exception as exc:
        return {"ok": False, "seconds": time.perf_counter() - t0, "error": f"{type(exc).__name__}: {' '.join(str(exc).split())}"}


def batch(mesh, preset: str, seeds: str, sets, out, scheduler=None, workers=None, progress=True) -> dict:
    from rich.progress import Progress

    from crackle.cli.engine import client, n_workers

    runs = plan(preset, parse_seeds(seeds), parse_sets(sets))
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise InputError(f"{out}: exists and is not empty")
    t0 = time.perf_counter()
    with client(scheduler, workers) as c:
        out.mkdir(parents=True, exist_ok=True)
        futs = {c.submit(run_one, mesh, preset, r["seed"], r["sets"], str((out / r["name"]).resolve()),
                         pure=False): r for r in runs if "error" not in r}
        from distributed import as_completed

        with Progress(disable=not progress, transient=True) as bar:
            task = bar.add_task("batch", total=len(runs))
            for f in as_completed(futs):
                r = futs[f]
                try:
                    r.update(f.result())
                except Exception as exc:  # a worker lost mid-task
                    r.update(ok=False, error=f"{type(exc).__name__}: {exc}")
                bar.advance(task)
        nw = n_workers(c)
    report = {"preset": preset, "mesh": mesh, "scheduler": scheduler or "local", "workers": nw,
              "seconds": time.perf_counter() - t0, "runs": runs,
              "ok": sum(1 for r in runs if r.get("ok")), "failed": sum(1 for r in runs if not r.get("ok"))}
    (out / "batch.json").write_text(json.dumps(report, indent=2) + "\n")
    _contact_sheet(out, runs)
    return report


def _contact_sheet(out: Path, runs: list[dict], tile: int = 256):
    from PIL import Image, ImageDraw

    maps = [(r["name"], out / r["name"] / "crackmap.png") for r in runs if r.get("ok")]
    maps = [(n, p) for n, p in maps if p.is_file()]
    if not maps:
        return None
    cols = min(8, len(maps))
    rows = -(-len(maps) // cols)
    sheet = Image.new("RGB", (cols * tile, rows * (tile + 14)), "white")
    d = ImageDraw.Draw(sheet)
    for i, (name, p) in enumerate(maps):
        with Image.open(p) as im:
            im = im.convert("RGB")
            im.thumbnail((tile, tile))
            x, y = (i % cols) * tile, (i // cols) * (tile + 14)
            sheet.paste(im, (x, y))
            d.text((x + 2, y + tile), name, fill="black")
    sheet.save(out / "contact-sheet.png")
    return out / "contact-sheet.png"


def register(app) -> None:
    import typer

    from crackle.cli.app import fail

    @app.command("batch")
    def batch_cmd(
        mesh: Optional[str] = typer.Argument(None, help="mesh file or builtin:NAME (default: the preset's)"),
        preset: str = typer.Option("mud", "--preset"),
        seeds: str = typer.Option("0", "--seeds", help="e.g. 0-63 or 1,5,9"),
        set_: Optional[list[str]] = typer.Option(None, "--set", help="key=v1,v2,... (a sweep over the values)"),
        out: Path = typer.Option(..., "--out", help="output folder (new or empty)"),
        scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler tcp://host:port (default: a local cluster)"),
        workers: Optional[int] = typer.Option(None, "--workers", help="local cluster size"),
    ):
        """Many runs (seeds x --set values) on Dask: DIR/<run>/, DIR/batch.json, DIR/contact-sheet.png."""
        from crackle.base.errors import CrackleError

        try:
            r = batch(mesh, preset, seeds, set_, out, scheduler, workers)
        except CrackleError as exc:
            fail(" ".join(str(exc).split()))
        except typer.Exit:
            raise
        except Exception as exc:
            fail(f"batch failed: {type(exc).__name__}: {' '.join(str(exc).split())}")
        typer.echo(f"{r['ok']} of {len(r['runs'])} runs in {r['seconds']:.1f} s on {r['workers']} workers "
                   f"({r['scheduler']}) -> {out}")
        for x in r["runs"]:
            if not x.get("ok"):
                typer.echo(f"crackle: warning: {x['name']} (seed {x['seed']}, {' '.join(x['sets']) or 'defaults'}) failed: {x['error']}", err=True)
