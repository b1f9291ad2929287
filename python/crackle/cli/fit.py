"""``crackle fit PHOTO --preset NAME --out DIR``: a preset's parameters fitted to a photograph.

The photo's statistics (:mod:`crackle.analysis.network` on the extracted network) are the
target; each evaluation simulates the preset, with trial parameters, on a flat patch with the
photo's aspect ratio and measures the pattern the same way. The distance is a weighted sum of
normalised differences (junction fractions, free-end share, corners per cell, cell-area CV,
spacing relative to the picture, straightness, orientation order). Optuna's TPE sampler proposes
trials, a batch at a time, as many as there are Dask workers (local cluster or ``--scheduler``);
the preset's defaults are scored first, as the baseline.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Optional

import numpy as np

from crackle.base.errors import InputError, ParamError

#: what the fit can vary: name -> (low, high, log); spacing is relative to the photo's
SPACES = {
    "spacing": (0.5, 3.0, True),
    "toughness": (0.02, 0.4, True),
    "stress_noise": (0.0, 0.2, False),
    "propagation": (0.2, 1.0, False),
    "residual_boost": (0.0, 0.6, False),
    "shrinkage_rate": (0.002, 0.05, True),
    "initial_shrinkage": (0.05, 0.6, False),
}
DEFAULT_VARY = ("spacing", "toughness", "stress_noise", "propagation", "residual_boost")

#: statistic -> (weight, scale of a unit difference)
TERMS = {"T": (1.0, 0.1), "Y": (1.0, 0.1), "X": (0.5, 0.1), "free_share": (0.5, 0.1),
         "corners": (1.0, 0.6), "area_cv": (0.3, 0.5), "spacing": (1.0, 0.25), "tortuosity": (0.3, 0.05),
         "order": (0.3, 0.2)}


def summary(stats: dict) -> dict:
    """The scale-free statistics a fit compares (None where a pattern has none)."""
    j, f, c = stats["junctions"], stats["fractions"], stats["cells"]
    nodes = j["free_ends"] + j["T"] + j["Y"] + j["X"]
    area = stats.get("area") or 0.0
    sp = stats.get("spacing_mean")
    return {"T": f["T"], "Y": f["Y"], "X": f["X"],
            "free_share": j["free_ends"] / nodes if nodes else None,
            "corners": c.get("corners_mean"), "area_cv": c.get("area_cv"), "cells": c.get("count"),
            "spacing": sp / math.sqrt(area) if sp and area else None,
            "tortuosity": stats["segments"].get("tortuosity"),
            "order": (stats.get("orientation") or {}).get("order_cos2")}


def distance(target: dict, got: dict) -> float:
    d = 0.0
    for k, (w, s) in TERMS.items():
        a, b = target.get(k), got.get(k)
        if a is None:
            continue
        if b is None:
            d += w * 4.0
            continue
        diff = math.log(b / a) if k == "spacing" and a > 0 and b > 0 else b - a
        d += w * min((diff / s) ** 2, 16.0)
    return float(d)


def patch(aspect: float, triangles: int = 8000):
    """(vertices, faces) of a flat rectangle of the given width/height, area 4 (the built-in plane
    stretched; the simulation remeshes it at the pattern's resolution)."""
    from crackle.mesh.meshes import plane

    m = plane(triangles=triangles)
    v = np.array(m.vertices, dtype=np.float64)
    v[:, 0] *= math.sqrt(aspect)
    v[:, 1] /= math.sqrt(aspect)
    return v, np.asarray(m.faces, dtype=np.int64)


def trial_config(preset: str, params: dict, target_spacing: float):
    """The preset's configuration with a trial's parameters (spacing relative -> model units, area 4)."""
    from crackle.config import params as P

    config = P.resolve(preset=preset)
    over = {k: v for k, v in params.items() if k != "spacing"}
    top = {"params": P.check_params(over, "fit")}
    if "spacing" in params:  # without it, the preset's own spacing (the defaults' baseline)
        top.update(spacing=float(params["spacing"] * target_spacing * 2.0), units="spacing")  # sqrt(area) = 2
    config = P.finish(P.merge(config, top))
    config.pop("mesh", None)
    return config


def evaluate(preset: str, params: dict, target_spacing: float, mesh, seed: int = 0) -> dict:
    """One evaluation (runs on a Dask worker): the pattern's statistics' summary, or {"error"}."""
    try:
        return _evaluate(preset, params, target_spacing, mesh, seed)
    except Exception as exc:
        return {"error": f"{type(exc).__name__}: {' '.join(str(exc).split())}"}


def _evaluate(preset, params, target_spacing, mesh, seed):
    from crackle.analysis.network import analyze_network
    from crackle.api.simulation import Simulation

    config = trial_config(preset, params, target_spacing)
    sim = Simulation(mesh, config, seed=seed, preview=True)
    sim.run(progress=False)
    if config.get("finish"):
        sim.finish()
    res = sim.result()
    return summary(analyze_network(res))


def _check_vary(preset: str, vary):
    from crackle.config import params as P

    config = P.resolve(preset=preset)
    names = list(DEFAULT_VARY if not vary else [v.strip() for v in vary.split(",") if v.strip()])
    for n in names:
        if n not in SPACES:
            raise ParamError(f"the fit cannot vary {n!r} (it can vary: {', '.join(SPACES)})")
        if n != "spacing" and n not in config["params"]:
            raise ParamError(f"preset {preset!r} has no parameter {n!r} to vary")
    return config, names


def fit(photo, preset: str, out, budget: int = 64, scheduler=None, vary=None, seed: int = 0, workers=None,
        progress=True) -> dict:
    """Fit and write DIR/params.toml, DIR/fit.json, DIR/side-by-side.png, DIR/patch.ply; the fit dict."""
    import optuna

    from crackle.analysis.network import measure
    from crackle.cli.engine import client, n_workers

    if budget < 2:
        raise InputError(f"--budget must be at least 2, got {budget}")
    base, names = _check_vary(preset, vary)
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise InputError(f"{out}: exists and is not empty")
    t0 = time.perf_counter()
    stats, geom = measure(photo)
    if stats.get("units") != "px":
        raise InputError(f"{photo}: not an image")
    target = summary(stats)
    if not target["spacing"]:
        raise InputError(f"{photo}: no crack network to fit")
    H, W = stats["image"]["height"], stats["image"]["width"]
    mesh = patch(W / H)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=seed, multivariate=True, n_startup_trials=min(16, budget // 3))
    study = optuna.create_study(sampler=sampler, direction="minimize")
    space = dict(SPACES)
    # the patch (area 4) holds a pattern of spacing up to about 1 model unit (crackle.sim.scale)
    lo, hi, lg = space["spacing"]
    space["spacing"] = (min(lo, 0.9 * 0.45 / target["spacing"]), min(hi, 0.45 / target["spacing"]), lg)
    dist = {n: optuna.distributions.FloatDistribution(space[n][0], space[n][1], log=space[n][2]) for n in names}
    evals = []
    from rich.progress import Progress

    with client(scheduler, workers) as c, Progress(disable=not progress, transient=True) as bar:
        task = bar.add_task("fitting", total=budget)
        mesh_f = c.scatter(mesh, broadcast=True)
        default_params = {}
        fut0 = c.submit(evaluate, preset, default_params, target["spacing"], mesh_f, seed, pure=False)
        batch = max(1, n_workers(c))
        pending = {}
        done_n = 0
        from distributed import as_completed

        ac = as_completed([fut0])
        pending[fut0] = (None, default_params)
        asked = 1
        while asked < budget and len(pending) < batch:
            tr = study.ask(dist)
            f = c.submit(evaluate, preset, dict(tr.params), target["spacing"], mesh_f, seed, pure=False)
            pending[f] = (tr, dict(tr.params))
            ac.add(f)
            asked += 1
        default = None
        for f in ac:
            tr, params = pending.pop(f)
            try:
                s = f.result()
                d = float("inf") if "error" in s else distance(target, s)
            except Exception as exc:  # a failed evaluation scores as bad, the fit goes on
                s, d = {"error": f"{type(exc).__name__}: {exc}"}, float("inf")
            if tr is None:
                default = {"params": params, "stats": s, "distance": d}
            else:
                study.tell(tr, d if math.isfinite(d) else 1e9)
            evals.append({"params": params, "stats": s, "distance": d})
            done_n += 1
            bar.update(task, completed=done_n)
            if asked < budget:
                tr = study.ask(dist)
                nf = c.submit(evaluate, preset, dict(tr.params), target["spacing"], mesh_f, seed, pure=False)
                pending[nf] = (tr, dict(tr.params))
                ac.add(nf)
                asked += 1
    best = min(evals, key=lambda e: e["distance"])
    if not math.isfinite(best["distance"]):
        raise InputError(f"every evaluation failed ({evals[0]['stats'].get('error')})")
    seconds = time.perf_counter() - t0
    report = {"photo": str(photo), "preset": preset, "vary": names, "target": target, "default": default,
              "best": best, "evaluations": evals, "budget": budget, "seconds": seconds,
              "workers": batch, "scheduler": scheduler or "local"}
    _write(out, report, preset, mesh, stats, geom, seed)
    return report


def _write(out: Path, report: dict, preset: str, mesh, stats, geom, seed: int):
    """All files into a temporary sibling folder, then renamed: nothing half-written."""
    import shutil
    import tempfile

    import trimesh

    from crackle.outputs.records import params_toml

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        trimesh.Trimesh(mesh[0], mesh[1], process=False).export(tmp / "patch.ply")
        config = trial_config(preset, report["best"]["params"], report["target"]["spacing"])
        config["mesh"] = str((out / "patch.ply").resolve())
        (tmp / "params.toml").write_text(params_toml(config, seed, config["mesh"]))
        from crackle.analysis.network import _jsonable

        (tmp / "fit.json").write_text(json.dumps(_jsonable(report), indent=2) + "\n")
        _side_by_side(tmp / "side-by-side.png", geom, config, mesh, seed, report)
        if out.exists():
            out.rmdir()
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _side_by_side(path, geom, config, mesh, seed, report):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    from crackle.api.simulation import Simulation
    from crackle.outputs.records import cracks_dict

    sim = Simulation(mesh, config, seed=seed, preview=True)
    sim.run(progress=False)
    if config.get("finish"):
        sim.finish()
    cr = cracks_dict(sim.result())
    fig = Figure(figsize=(12, 6.5), dpi=110)
    FigureCanvasAgg(fig)
    a0, a1 = fig.subplots(1, 2)
    a0.imshow(geom["image"], cmap="gray", vmin=0, vmax=1)
    a0.set_title(f"photo (target: T {report['target']['T']:.2f}, corners {report['target']['corners'] or 0:.2f})")
    P = np.asarray(cr["nodes"], float)
    E = np.asarray(cr["edges"], int)[:, :2]
    if len(E):
        a1.add_collection(LineCollection(P[E][:, :, :2], colors="k", linewidths=0.8))
    v = mesh[0]
    a1.set_xlim(v[:, 0].min(), v[:, 0].max())
    a1.set_ylim(v[:, 1].min(), v[:, 1].max())
    a1.set_aspect("equal")
    b = report["best"]
    a1.set_title(f"fitted {report['preset']} (distance {b['distance']:.2f}; defaults {report['default']['distance']:.2f})")
    for a in (a0, a1):
        a.set_xticks([])
        a.set_yticks([])
    fig.tight_layout()
    fig.savefig(path, format="png")


def register(app) -> None:
    import typer


    from crackle.cli.app import fail

    @app.command("fit")
    def fit_cmd(
        photo: Path = typer.Argument(..., help="photograph (or mask) of a crack pattern"),
        preset: str = typer.Option(..., "--preset", help="the material whose parameters are fitted"),
        out: Path = typer.Option(..., "--out", help="output folder (new or empty)"),
        budget: int = typer.Option(64, "--budget", help="number of evaluations"),
        scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler tcp://host:port (default: a local cluster)"),
        vary: Optional[str] = typer.Option(None, "--vary", help=f"parameters to vary (default {','.join(DEFAULT_VARY)})"),
        seed: int = typer.Option(0, "--seed"),
        workers: Optional[int] = typer.Option(None, "--workers", help="local cluster size"),
    ):
        """Fit a preset's parameters so its pattern's statistics match a photograph's."""
        from crackle.base.errors import CrackleError

        try:
            r = fit(photo, preset, out, budget, scheduler, vary, seed, workers)
        except CrackleError as exc:
            fail(" ".join(str(exc).split()))
        except typer.Exit:
            raise
        except Exception as exc:
            fail(f"fit failed: {type(exc).__name__}: {' '.join(str(exc).split())}")
        typer.echo(f"target {json.dumps({k: (round(v, 3) if isinstance(v, float) else v) for k, v in r['target'].items()})}")
        typer.echo(f"defaults: distance {r['default']['distance']:.3f}; best: distance {r['best']['distance']:.3f} "
                   f"with {json.dumps({k: round(v, 4) for k, v in r['best']['params'].items()})}")
        typer.echo(f"{len(r['evaluations'])} evaluations in {r['seconds']:.0f} s on {r['workers']} workers -> {out}")
