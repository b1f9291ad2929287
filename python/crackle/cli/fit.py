"""``crackle fit PHOTO --preset NAME --out DIR``: a preset's parameters fitted to a photograph.

The photo's statistics (:mod:`crackle.analysis.network` on the extracted network) are the
target; each evaluation simulates the preset, with trial parameters, on a flat patch with the
photo's aspect ratio (``builtin:plane?aspect=W:H``, area 4), on `SEEDS` seeds, and measures the
mean pattern the same way. The distance is a weighted sum of normalised differences (`TERMS`:
junction fractions, corners per cell and spacing relative to the picture first; free-end share,
cell-area CV, straightness and orientation order less). Optuna's TPE sampler proposes trials, as
many at a time as there are Dask workers (local cluster or ``--scheduler``). The preset's
defaults are scored first, as the baseline and as the spacing's calibration: the search's
spacing is a factor on the guess that scales the defaults' measured spacing to the photo's, the
guess (with the preset's other values) is the first trial and one secant step on the spacing the
next.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Optional

import numpy as np

from crackle.base.errors import InputError, ParamError

#: what the fit can vary: name -> (low, high, log); spacing is a factor on the calibrated first
#: guess (the preset's spacing scaled by target / its defaults' measured spacing, see `fit`)
SPACES = {
    "spacing": (1 / 1.6, 1.6, True),
    "toughness": (0.02, 0.4, True),
    "stress_noise": (0.0, 0.2, False),
    "propagation": (0.2, 1.0, False),
    "residual_boost": (0.0, 0.6, False),
    "shrinkage_rate": (0.002, 0.05, True),
    "initial_shrinkage": (0.05, 0.6, False),
}
DEFAULT_VARY = ("spacing", "toughness", "stress_noise", "propagation", "residual_boost")
#: seeds averaged per evaluation
SEEDS = 2
#: the largest spacing (model units) the patch of area 4 holds a pattern of (crackle.sim.scale)
MAX_SPACING = 0.9

#: statistic -> (weight, scale of a unit difference). The scales are the targets' tolerances (T/Y
#: 0.1, corners 0.6, spacing 25%: log 1.25); the weights favour what a photograph measures as the
#: network's own (the round trip, tests/test_roundtrip.py: fractions, corners, spacing); the
#: free-end share and the cell-area CV of a photograph are not (a tip a crack width from a crack
#: touches it in the picture: glaze's own 0.45 free ends read 0.36, its area CV 0.85 reads 1.1),
#: so they only break ties.
TERMS = {"T": (1.0, 0.1), "Y": (1.0, 0.1), "X": (0.5, 0.1), "free_share": (0.15, 0.1),
         "corners": (1.0, 0.6), "area_cv": (0.1, 0.5), "spacing": (2.0, math.log(1.25)), "tortuosity": (0.3, 0.05),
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


def patch_spec(width: int, height: int, triangles: int = 8000) -> str:
    """The built-in mesh a fit simulates on: a flat rectangle with the photo's aspect ratio
    (``builtin:plane?aspect=W:H``, area 4), named in the fit's params.toml."""
    g = math.gcd(int(width), int(height)) or 1
    return f"builtin:plane?aspect={int(width) // g}:{int(height) // g}&triangles={int(triangles)}"


def patch(aspect, triangles: int = 8000):
    """(vertices, faces) of a flat rectangle of the given width/height ("W:H" or a number), area 4
    (``builtin:plane?aspect=...``; the simulation remeshes it at the pattern's resolution)."""
    from crackle.mesh.meshes import plane

    m = plane(triangles=triangles, aspect=aspect if isinstance(aspect, str) else repr(float(aspect)))
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)


def trial_config(preset: str, params: dict):
    """The preset's configuration with a trial's parameters (``spacing`` in model units on the
    patch of area 4; without it, the preset's own spacing, the defaults' baseline)."""
    from crackle.config import params as P

    config = P.resolve(preset=preset)
    over = {k: v for k, v in params.items() if k != "spacing"}
    top = {"params": P.check_params(over, "fit")}
    if "spacing" in params:
        top.update(spacing=float(params["spacing"]), units="spacing")
    config = P.finish(P.merge(config, top))
    config.pop("mesh", None)
    return config


def evaluate(preset: str, params: dict, mesh, seeds=(0,)) -> dict:
    """One evaluation (runs on a Dask worker): the summary of the pattern's statistics averaged
    over `seeds` (the seed scatter of one pattern is as large as a step of the search), or {"error"}."""
    try:
        runs = [_evaluate(preset, params, mesh, s) for s in seeds]
    except Exception as exc:
        return {"error": f"{type(exc).__name__}: {' '.join(str(exc).split())}"}
    out = {}
    for k in runs[0]:
        vals = [r[k] for r in runs]
        out[k] = None if any(v is None for v in vals) else float(np.mean(vals))
    return out


def _evaluate(preset, params, mesh, seed):
    from crackle.analysis.network import analyze_network
    from crackle.api.simulation import Simulation

    config = trial_config(preset, params)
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
    """Fit and write DIR/params.toml, DIR/fit.json, DIR/side-by-side.png; the fit dict."""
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
    spec = patch_spec(W, H)
    mesh = patch(f"{W}:{H}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=seed, multivariate=True, n_startup_trials=min(16, budget // 3))
    study = optuna.create_study(sampler=sampler, direction="minimize")
    seeds = tuple(range(seed, seed + SEEDS))
    evals = []
    from rich.progress import Progress

    with client(scheduler, workers) as c, Progress(disable=not progress, transient=True) as bar:
        task = bar.add_task("fitting", total=budget)
        mesh_f = c.scatter(mesh, broadcast=True)
        # the defaults first: the baseline, and the calibration of the spacing (measured spacing is
        # near proportional to the configured one, with a preset's own factor)
        s0 = c.submit(evaluate, preset, {}, mesh_f, seeds, pure=False).result()
        d0 = float("inf") if "error" in s0 else distance(target, s0)
        default = {"params": {}, "stats": s0, "distance": d0}
        evals.append(default)
        bar.update(task, completed=1)
        own = 2.0 * float(base.get("spacing_fraction") or 0.05)  # the preset's spacing on the patch (sqrt(area) = 2)
        ratio = s0["spacing"] / (own / 2.0) if s0.get("spacing") else 1.0
        guess = target["spacing"] * 2.0 / ratio
        space = dict(SPACES)
        lo, hi, lg = space["spacing"]
        space["spacing"] = (min(lo, 0.9 * MAX_SPACING / guess), min(hi, MAX_SPACING / guess), lg)
        dist = {n: optuna.distributions.FloatDistribution(space[n][0], space[n][1], log=space[n][2]) for n in names}
        first = {n: 1.0 if n == "spacing" else float(base["params"][n]) for n in names}
        calibrating = all(dist[n].low <= v <= dist[n].high for n, v in first.items())
        if calibrating:
            study.enqueue_trial(first)  # the calibrated guess with the preset's values

        def model(params):
            return {k: (v * guess if k == "spacing" else v) for k, v in params.items()}

        batch = max(1, n_workers(c))
        pending = {}
        from distributed import as_completed

        ac = as_completed()
        asked = 1
        while asked < budget and len(pending) < batch:
            tr = study.ask(dist)
            f = c.submit(evaluate, preset, model(tr.params), mesh_f, seeds, pure=False)
            pending[f] = (tr, model(tr.params))
            ac.add(f)
            asked += 1
        done_n = 1
        for f in ac:
            tr, params = pending.pop(f)
            try:
                s = f.result()
                d = float("inf") if "error" in s else distance(target, s)
            except Exception as exc:  # a failed evaluation scores as bad, the fit goes on
                s, d = {"error": f"{type(exc).__name__}: {exc}"}, float("inf")
            study.tell(tr, d if math.isfinite(d) else 1e9)
            evals.append({"params": params, "stats": s, "distance": d})
            if calibrating and tr.params == first and s.get("spacing") and "spacing" in names:
                # one secant step on the spacing alone: the guess measured s["spacing"]
                step = dict(first, spacing=float(np.clip(target["spacing"] / s["spacing"], dist["spacing"].low,
                                                         dist["spacing"].high)))
                study.enqueue_trial(step)
                calibrating = False
            done_n += 1
            bar.update(task, completed=done_n)
            if asked < budget:
                tr = study.ask(dist)
                nf = c.submit(evaluate, preset, model(tr.params), mesh_f, seeds, pure=False)
                pending[nf] = (tr, model(tr.params))
                ac.add(nf)
                asked += 1
    best = min(evals, key=lambda e: e["distance"])
    if not math.isfinite(best["distance"]):
        raise InputError(f"every evaluation failed ({evals[0]['stats'].get('error')})")
    seconds = time.perf_counter() - t0
    report = {"photo": str(photo), "preset": preset, "vary": names, "target": target, "default": default,
              "best": best, "evaluations": evals, "budget": budget, "seconds": seconds,
              "workers": batch, "scheduler": scheduler or "local"}
    report["mesh"] = spec
    _write(out, report, preset, mesh, spec, geom, seed)
    return report


def _write(out: Path, report: dict, preset: str, mesh, spec: str, geom, seed: int):
    """All files into a temporary sibling folder, then renamed: nothing half-written. The
    params.toml names the patch as the built-in `spec`, so `crackle run --params` redoes the fit's
    best pattern with no other argument."""
    import shutil
    import tempfile

    from crackle.outputs.records import params_toml

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        config = trial_config(preset, report["best"]["params"])
        config["mesh"] = spec
        (tmp / "params.toml").write_text(params_toml(config, seed, spec))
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
