"""The text records of the output folder: ``cracks.json`` (the crack network), ``summary.json``
(counts and timings) and ``params.toml`` (what re-runs the result exactly). Their bytes depend
only on the result: no timestamps, no varying comments."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from crackle.base.errors import InputError
from crackle.base.files import atomic_write
from crackle.base.version import __version__

# --------------------------------------------------------------------------- JSON


def _round(a: Any, digits: int = 9) -> Any:
    """Nested lists of floats rounded to ``digits`` significant digits (-0.0 written as 0.0):
    exactly ``float(f"{x:.{digits}g}")`` for every element (:func:`_round_array`)."""
    a = np.asarray(a, dtype=np.float64)
    if not np.isfinite(a).all():
        raise InputError("refusing to write NaN or infinity to cracks.json")
    return _round_array(a, digits).tolist()


_POW10 = 10.0 ** np.arange(0, 23)


def _round_array(a: np.ndarray, digits: int = 9) -> np.ndarray:
    """``float(f"{x:.{digits}g}") + 0.0`` elementwise, vectorised: n = rint(x · 10^k) with k =
    digits − 1 − ⌊log10 |x|⌋, then n / 10^k (or n · 10^−k), both powers exact below 10^23, so the
    quotient is the double nearest the decimal. Only the rint of the inexact product can differ
    from the exact decimal rounding, and only next to a half: those elements (and any out of the
    exact range) go through the string formatting. (8× faster on cracks.json's nodes.)"""
    x = np.asarray(a, dtype=np.float64).ravel()
    out = np.zeros(len(x))
    nz = np.flatnonzero(x != 0)
    if len(nz):
        xs = x[nz]
        e = np.floor(np.log10(np.abs(xs))).astype(np.int64)
        for _ in range(2):  # log10 can be one off next to a power of ten
            k = (digits - 1) - e
            m = xs * _POW10[np.clip(k, 0, 22)] / _POW10[np.clip(-k, 0, 22)]
            n = np.rint(m)
            big = np.abs(n) >= 10.0 ** digits
            small = np.abs(n) < 10.0 ** (digits - 1)
            if not (big.any() or small.any()):
                break
            e = e + big - small
        with np.errstate(over="ignore", invalid="ignore"):
            r = np.where(k >= 0, n / _POW10[np.clip(k, 0, 22)], n * _POW10[np.clip(-k, 0, 22)]) + 0.0
            unsure = (np.abs(np.abs(m - np.trunc(m)) - 0.5) < 1e-6) | (np.abs(k) > 22) | big | small
        if unsure.any():
            fmt = f"{{:.{digits}g}}".format
            idx = np.flatnonzero(unsure)
            r[idx] = [float(fmt(v)) + 0.0 for v in xs[idx].tolist()]
        out[nz] = r
    return out.reshape(np.shape(a))


def cracks_dict(result: Mapping[str, Any]) -> dict[str, Any]:
    """cracks.json's content: nodes, normals, edges, tips, outline, area, scale."""
    nodes = np.asarray(result["nodes"], dtype=np.float64).reshape(-1, 3)
    return {
        "nodes": _round(nodes),
        "normals": _round(np.asarray(result["normals"]).reshape(-1, 3)),
        "edges": np.asarray(result["edges"], dtype=np.int64).reshape(-1, 4).tolist(),
        "tips": np.asarray(result["tips"], dtype=np.int64).reshape(-1).tolist(),
        "outline": [_round(nodes[np.asarray(loop, dtype=np.int64)]) for loop in result["outline"]],
        "area": _round(float(result["area"])),
        "scale": _round(float(result["scale"])),
        **_periodic(result),
    }


def _periodic(result: Mapping[str, Any]) -> dict[str, Any]:
    """A periodic result's (``builtin:tile``) extra keys: ``period`` [Px, Py] and, per edge, the
    translation in periods of its second node (``edge_offsets``): edge [i, j, ...] runs from
    nodes[i] to nodes[j] + edge_offsets · period, so every edge has its true length."""
    period = result.get("period")
    if period is None:
        return {}
    k = np.asarray(result.get("edge_offsets", []), dtype=np.int64).reshape(-1, 2)
    return {"period": _round(np.asarray(period, dtype=np.float64)), "edge_offsets": k.tolist()}


def _json(obj: Any) -> str:
    return json.dumps(obj, separators=(",", ":"), ensure_ascii=False, allow_nan=False) + "\n"


def write_cracks_json(path: str | os.PathLike, result: Mapping[str, Any]) -> Path:
    return atomic_write(path, _json(cracks_dict(result)))


#: the order summary.json lists counts and phases in (others follow in the core's order)
COUNT_ORDER = ("triangles_in", "triangles_out", "vertices_out", "crack_edges", "crack_events", "noops",
               "iterations", "tips")
PHASE_ORDER = ("mesh", "setup", "relax", "separation", "crack", "output", "total")


def _ordered(d: Mapping[str, Any], order: tuple[str, ...]) -> dict[str, Any]:
    first = [k for k in order if k in d]
    return {k: d[k] for k in first + [k for k in d if k not in order]}


def summary_dict(result: Mapping[str, Any], config: Mapping[str, Any], seed: int, mesh: str,
                 seconds: Mapping[str, float]) -> dict[str, Any]:
    seconds = _ordered(seconds, PHASE_ORDER)
    if "total" in seconds:  # total last
        seconds["total"] = seconds.pop("total")
    return {
        "version": __version__,
        "preset": config.get("preset", config.get("name", "")),
        "mesh": mesh,
        "seed": int(seed),
        "counts": {k: int(v) for k, v in _ordered(result["counts"], COUNT_ORDER).items()},
        **({"pattern": _pattern(result["pattern"])} if result.get("pattern") else {}),
        "seconds": {k: round(float(v), 6) for k, v in seconds.items()},
    }


def _pattern(p: Mapping[str, Any]) -> dict[str, Any]:
    """summary.json's record of how the run was sized (crackle.sim.scale): units, mode, the
    requested and achieved spacing, the simulation mesh's size."""
    out = {k: (round(float(v), 9) if isinstance(v, float) else v) for k, v in p.items()}
    if "spacing" in out:
        out["spacing"] = {"requested": out.pop("spacing"), "achieved": out.pop("achieved_spacing", None)}
    return out


def write_summary_json(path, result, config, seed, mesh, seconds) -> Path:
    return atomic_write(path, json.dumps(summary_dict(result, config, seed, mesh, seconds), indent=2) + "\n")


# --------------------------------------------------------------------------- params.toml

_PARAMS_HEADER = (
    "# crackle run parameters: `crackle run --params params.toml` reproduces this result.\n"
    "# scale (simulation units per input unit) and version are recorded, not read.\n"
)


def params_dict(config: Mapping[str, Any], seed: int, mesh: str, scale: float | None) -> dict[str, Any]:
    """params.toml's content: the resolved configuration with seed, mesh source, scale, version."""
    out: dict[str, Any] = {}
    for key in ("name", "figure", "description", "preset"):
        if key in config:
            out[key] = config[key]
    if mesh:  # arrays passed from Python have no source to record
        out["mesh"] = mesh
    out["seed"] = int(seed)
    if config.get("finish"):
        out["finish"] = True
    for key in ("units", "spacing", "spacing_fraction", "edges_per_spacing"):
        if key in config:
            out[key] = config[key]
    if scale is not None:
        out["scale"] = float(scale)
    out["version"] = __version__
    out["params"] = dict(config["params"])
    for key in ("stress", "fixed", "stages", "sets"):
        out[key] = list(config.get(key, []))
    return out


def params_toml(config, seed, mesh, scale=None) -> str:
    import tomli_w

    return _PARAMS_HEADER + tomli_w.dumps(params_dict(config, seed, mesh, scale))


def write_params_toml(path, config, seed, mesh, scale=None) -> Path:
    return atomic_write(path, params_toml(config, seed, mesh, scale))
