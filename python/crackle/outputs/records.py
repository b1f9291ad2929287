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


def _rounded(a: Any) -> np.ndarray:
    """:func:`_round` as an array (same checks, same values); rows all alike (a plane's
    normals) rounded once."""
    a = np.asarray(a, dtype=np.float64)
    if not np.isfinite(a).all():
        raise InputError("refusing to write NaN or infinity to cracks.json")
    if a.ndim == 2 and len(a) > 1 and (a.view(np.int64) == a[:1].view(np.int64)).all():
        return np.repeat(_round_array(a[:1]), len(a), axis=0)
    return _round_array(a)


def _cracks_content(result: Mapping[str, Any]) -> dict[str, Any]:
    """cracks.json's content with nodes and normals as rounded (n, 3) arrays (the rest as in
    :func:`cracks_dict`)."""
    nodes = np.asarray(result["nodes"], dtype=np.float64).reshape(-1, 3)
    return {
        "nodes": _rounded(nodes),
        "normals": _rounded(np.asarray(result["normals"]).reshape(-1, 3)),
        "edges": np.asarray(result["edges"], dtype=np.int64).reshape(-1, 4).tolist(),
        "tips": np.asarray(result["tips"], dtype=np.int64).reshape(-1).tolist(),
        "outline": [_round(nodes[np.asarray(loop, dtype=np.int64)]) for loop in result["outline"]],
        "area": _round(float(result["area"])),
        "scale": _round(float(result["scale"])),
        **_periodic(result),
    }


def cracks_dict(result: Mapping[str, Any]) -> dict[str, Any]:
    """cracks.json's content: nodes, normals, edges, tips, outline, area, scale."""
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in _cracks_content(result).items()}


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


def _digit_groups() -> np.ndarray:
    """(2000, 3) uint16 cells of the 3-digit groups 0..999 (a digit's ASCII code in the low
    byte; the high byte is the "." slot after it, 0); rows 1000 + i are i's without its
    trailing zeros (all 0 for i = 0)."""
    t = np.zeros((2000, 3), dtype=np.uint16)
    for i in range(1000):
        d = [48 + i // 100, 48 + i // 10 % 10, 48 + i % 10]
        t[i] = d
        kept = 3 - len(f"{i:03d}") + len(f"{i:03d}".rstrip("0"))
        t[1000 + i, :kept] = d[:kept]
    return t


_GROUPS = _digit_groups()
#: digits a row of _GROUPS writes
_GROUP_DIGITS = (_GROUPS != 0).sum(axis=1).astype(np.int32)


#: rows per block of :func:`_float_rows_json` (its table and masks take ~150 bytes a value)
_JSON_ROWS = 1 << 14


def _float_rows_json(a: np.ndarray) -> bytes:
    """``json.dumps(a.tolist(), separators=(",", ":"))`` of an (n, c) float array whose values
    have at most 9 significant digits (:func:`_round_array`'s), encoded, vectorised: the same
    bytes (tests/test_fast_paths.py checks against json), 2.5x faster than json (the encoder's
    float repr is most of cracks.json's time; rows all alike, as a plane's normals, are written
    once).

    repr writes such a value as its 9 digits D without trailing zeros, in fixed notation for
    decimal exponents -4 < decpt <= 16 (value = 0.D x 10^decpt; "0." and zeros before D when
    decpt <= 0, a "." inside D, or zeros and ".0" after it) and as d.ddde±XX otherwise. Each
    number gets a row of bytes, 0 where nothing is written: [row separator] [open/comma] [sign]
    ["0."] [3 zeros] [9 digit slots, each followed by a "." slot] [zeros] [".0"] [close]; the
    digit slots are filled three at a time from a table of 3-digit groups (trailing zeros
    dropped from the last non-zero group); the rare exponent-notation values take Python's
    repr. The text is the table's non-zero bytes."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2:
        a = a.reshape(len(a), -1)
    if len(a) > 1 and (a.view(np.int64) == a[:1].view(np.int64)).all():  # one row, n times
        row = _float_rows_json(a[:1])[1:-1]
        return b"[" + b",".join([row] * len(a)) + b"]"
    if len(a) > _JSON_ROWS:  # in blocks of rows, joined as the rows are: the table below stays small (#16)
        return b"[" + b",".join(_float_rows_json(a[i:i + _JSON_ROWS])[1:-1] for i in range(0, len(a), _JSON_ROWS)) + b"]"
    c = a.shape[1]
    x = a.reshape(-1)
    m = len(x)
    if m == 0:
        return b"[]"
    ax = np.abs(x)
    zero = ax == 0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        e = np.floor(np.log10(np.where(zero, 1.0, ax))).astype(np.int64)
        for _ in range(2):  # log10 can be one off next to a power of ten
            k = 8 - e
            # x·10^k / 1 or x·1 / 10^-k: the product or the quotient exactly
            digits = np.rint(ax * _POW10[np.clip(k, 0, 22)] / _POW10[np.clip(-k, 0, 22)])
            up, down = (digits >= 1e9) & ~zero, (digits < 1e8) & ~zero
            if not (up.any() or down.any()):
                break
            e = e + up - down
    decpt = e + 1
    special = ~zero & ((decpt <= -4) | (decpt > 16) | (np.abs(k) > 22) | (digits >= 1e9) | (digits < 1e8))
    fixed = ~special & ~zero
    n = np.where(fixed, digits, 0).astype(np.int32)
    hi, mid, lo = n // 1_000_000, n // 1000 % 1000, n % 1000
    lo0 = lo == 0
    # the groups' rows: the last non-zero group without its trailing zeros, the ones after it empty
    gh, gm, gl = hi + 1000 * (lo0 & (mid == 0)), mid + 1000 * lo0, lo + 1000
    length = _GROUP_DIGITS[gh] + _GROUP_DIGITS[gm] + _GROUP_DIGITS[gl]  # digits written
    whole = fixed & (decpt >= length)  # D, zeros up to the units, ".0"
    gap = np.where(whole, decpt - length, 0)
    g = int(gap.max())
    W = 26 + g + 3
    W += W % 2
    R = np.zeros((m, W), dtype=np.uint8)
    cells = R[:, 8:26].view(np.uint16)  # (digit, "." slot) pairs
    cells[:, 0:3] = _GROUPS[gh]
    cells[:, 3:6] = _GROUPS[gm]
    cells[:, 6:9] = _GROUPS[gl]
    small = fixed & (decpt <= 0)  # 0.000D
    R[:, 3] = small * np.uint8(ord("0"))
    R[:, 4] = small * np.uint8(ord("."))
    for t in range(1, 4):
        R[:, 4 + t] = (small & (decpt <= -t)) * np.uint8(ord("0"))
    inside = np.flatnonzero(fixed & (decpt > 0) & (decpt < length))  # D[:decpt] . D[decpt:]
    R[inside, 7 + 2 * decpt[inside]] = ord(".")
    if g:
        R[:, 26:26 + g][np.arange(g)[None, :] < gap[:, None]] = ord("0")
    R[:, 25] |= zero * np.uint8(ord("0"))
    ends = whole | zero
    R[:, W - 3] = ends * np.uint8(ord("."))
    R[:, W - 2] = ends * np.uint8(ord("0"))
    R[:, 2] = (np.signbit(x) & ~special) * np.uint8(ord("-"))
    for i in np.flatnonzero(special).tolist():
        text = repr(float(x[i])).encode("ascii")
        R[i, 2:2 + len(text)] = np.frombuffer(text, dtype=np.uint8)
    R[::c, 1] = ord("[")
    for col in range(1, c):
        R[col::c, 1] = ord(",")
    R[c::c, 0] = ord(",")  # between rows
    R[c - 1::c, W - 1] = ord("]")
    flat = R.reshape(-1)
    return b"[" + flat[flat != 0].tobytes() + b"]"


def cracks_json_bytes(result: Mapping[str, Any]) -> bytes:
    """cracks.json: ``_json(cracks_dict(result))`` encoded, with nodes and normals written by
    :func:`_float_rows_json`."""
    content = _cracks_content(result)
    parts = []
    for key, value in content.items():
        if isinstance(value, np.ndarray):
            text = _float_rows_json(value)
        else:
            text = json.dumps(value, separators=(",", ":"), ensure_ascii=False, allow_nan=False).encode("utf-8")
        parts.append(json.dumps(key, ensure_ascii=False).encode("utf-8") + b":" + text)
    return b"{" + b",".join(parts) + b"}\n"


def write_cracks_json(path: str | os.PathLike, result: Mapping[str, Any]) -> Path:
    return atomic_write(path, cracks_json_bytes(result))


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
