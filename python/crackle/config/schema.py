"""Schema checks of a configuration's heuristic tables: ``[[stress]]`` and ``[[stages]]``
(thesis §4.2; the joint sets' ``[[sets]]`` are checked in :mod:`crackle.config.sets`).

=============  =================================================================================
kind           ``shrinkage`` | ``direction`` | ``concentric`` | ``impact`` | ``curvature`` |
               ``image`` | ``scale``
when           ``initial`` (once, before the first iteration) | ``every_iteration`` (after every
               iteration, like the core's ``shrinkage_rate``); ``scale`` is initial only
amount         1.0: the stress (or scale) amount; ``direction`` also takes a list, one per direction
where          a region: an expression over the face centroid ``x y z`` (input units), ``dark``
               (the image's darkness there, 0 white .. 1 black), ``kmax kmin`` (principal
               curvatures, input units); faces outside get nothing. Default: everywhere
direction      [x, y, z], or ``directions`` = [[x, y, z], ...] (several at once, eq. 4.9 each)
center, axis   ``concentric``: hoop stress around the line through ``center`` (default origin)
               along ``axis`` (default [0, 0, 1]); ``impact``: the impact point ``center``
power          ``concentric``: the stress grows as (distance from the axis / its largest)^power,
               0.0 (uniform)
radius         ``impact``: the radius r where the falloff reaches zero (required)
hoop           ``impact``: the concentric factor of eq. 4.12, 1.25
positive       ``curvature``: add only the positive part K⁺ (expanding material, Fig. 4.15)
image          ``image``: ``builtin:letters`` (made by the package; ``builtin:letters?text=ABC``,
               ``&blur=PIXELS`` blurs it: a margin around the letters) or an image file; grey
               level at the face's texture coordinates, black = most
projection     ``image``: ``auto`` (the mesh's UVs if it has them, else planar), ``uv``, ``planar``
               (the two longest bounding-box axes of the mesh, mapped to [0, 1])
measure        ``scale``: ``frobenius`` | ``sum_squares`` | ``mean_positive`` | ``convex`` |
               ``max_positive`` | ``image``
base           ``scale``: added to the scale everywhere, 0.0 (s = base + amount · m / m_ref)
=============  =================================================================================

Stages (``[[stages]]``): ``after`` = k (applied once k iterations have run), then in order
``reset_stress = true`` (σ = 0 everywhere, and the per-iteration heuristics so far stop),
``reduce = {where = "...", factor = f}`` (σ *= f in the region; f < 1 reduces), ``stress = [...]``
(more ``[[stress]]`` tables: ``initial`` ones are added at the stage, ``every_iteration`` ones
from then on; a ``scale`` table replaces the separation-tensor scale), ``params = {...}``
(parameters that change from this stage on, e.g. α or τ; the state is kept).
"""


from __future__ import annotations

import math
import numbers
from typing import Any, Mapping

from crackle.base.errors import ParamError
from crackle.base.geometry import unit_vector
from crackle.base.suggest import suggest as _suggest
from crackle.config import params as _params

KINDS = ("shrinkage", "direction", "concentric", "impact", "curvature", "image", "scale")
WHEN = ("initial", "every_iteration")
MEASURES = ("frobenius", "sum_squares", "mean_positive", "convex", "max_positive", "image")
PROJECTIONS = ("auto", "uv", "planar")
_COMMON = ("kind", "when", "where", "amount", "image")
_KEYS = {
    "shrinkage": (),
    "direction": ("direction", "directions"),
    "concentric": ("center", "axis", "power"),
    "impact": ("center", "radius", "hoop"),
    "curvature": ("positive",),
    "image": ("projection",),
    "scale": ("measure", "base", "projection"),
}
STAGE_KEYS = ("after", "reset_stress", "reduce", "stress", "params")


#: the largest stress amount accepted (beyond it relaxation's arithmetic overflows long before
#: any pattern forms)
MAX_AMOUNT = 1e6


def _number(v: Any, what: str, positive: bool = False, limit: float = math.inf) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
        raise ParamError(f"{what} must be a number, got {v!r}")
    if abs(v) > limit:
        raise ParamError(f"{what} must be at most {limit:g} in size, got {v!r}")
    if positive and not v > 0:
        raise ParamError(f"{what} must be positive, got {v!r}")
    return float(v)


def _vector(v: Any, what: str) -> list[float]:
    if (not isinstance(v, (list, tuple)) or len(v) != 3
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)):
        raise ParamError(f"{what} must be a vector [x, y, z], got {v!r}")
    return [float(x) for x in v]


def check_entry(entry: Mapping[str, Any], where: str) -> dict[str, Any]:
    """A ``[[stress]]`` table checked, with its defaults filled in."""
    if not isinstance(entry, Mapping):
        raise ParamError(f"{where} must be a table, got {entry!r}")
    kind = entry.get("kind")
    if kind not in KINDS:
        hint = _suggest(str(kind), KINDS) if isinstance(kind, str) else ""
        raise ParamError(f"{where}.kind must be one of {', '.join(KINDS)}, got {kind!r}{hint}")
    valid = _COMMON + _KEYS[kind]
    for key in entry:
        if key not in valid:
            raise ParamError(f"unknown key '{key}' in {where} (kind = \"{kind}\"){_suggest(key, valid)}; "
                               f"valid keys: {', '.join(valid)}")
    e: dict[str, Any] = {"kind": kind}
    e["when"] = entry.get("when", "initial")
    if e["when"] not in WHEN:
        raise ParamError(f"{where}.when must be \"initial\" or \"every_iteration\", got {e['when']!r}")
    if kind == "scale" and e["when"] != "initial":
        raise ParamError(f"{where}: a scale applies once (when = \"initial\"); change it in a [[stages]] table")
    if "where" in entry and not isinstance(entry["where"], str):
        raise ParamError(f"{where}.where must be an expression string such as \"x > 0\"")
    e["where"] = entry.get("where")
    if "image" in entry and not isinstance(entry["image"], str):
        raise ParamError(f"{where}.image must be 'builtin:letters' or an image file name")
    e["image"] = entry.get("image")
    amount = entry.get("amount", 1.0)
    if kind == "direction":
        dirs = entry.get("directions")
        if dirs is not None and "direction" in entry:
            raise ParamError(f"{where}: give either direction or directions, not both")
        if dirs is None:
            if "direction" not in entry:
                raise ParamError(f"{where}: kind = \"direction\" needs direction = [x, y, z] "
                                   "(or directions = [[x, y, z], ...])")
            dirs = [entry["direction"]]
        if not isinstance(dirs, list) or not dirs:
            raise ParamError(f"{where}.directions must be a list of [x, y, z] vectors")
        e["directions"] = [_vector(d, f"{where}.directions.{i}") for i, d in enumerate(dirs)]
        for i, d in enumerate(e["directions"]):
            unit_vector(d, f"{where}.directions.{i}")
        amounts = amount if isinstance(amount, list) else [amount] * len(dirs)
        if len(amounts) != len(dirs):
            raise ParamError(f"{where}.amount: {len(amounts)} amounts for {len(dirs)} directions")
        e["amount"] = [_number(a, f"{where}.amount", limit=MAX_AMOUNT) for a in amounts]
    else:
        e["amount"] = _number(amount, f"{where}.amount", limit=MAX_AMOUNT)
    if kind in ("concentric", "impact"):
        e["center"] = _vector(entry.get("center", [0.0, 0.0, 0.0]), f"{where}.center")
    if kind == "concentric":
        e["axis"] = _vector(entry.get("axis", [0.0, 0.0, 1.0]), f"{where}.axis")
        unit_vector(e["axis"], f"{where}.axis")
        e["power"] = _number(entry.get("power", 0.0), f"{where}.power")
        if e["power"] < 0:
            raise ParamError(f"{where}.power must be ≥ 0, got {e['power']}")
    if kind == "impact":
        if "radius" not in entry:
            raise ParamError(f"{where}: kind = \"impact\" needs radius = r (where the falloff reaches zero)")
        e["radius"] = _number(entry["radius"], f"{where}.radius", positive=True)
        e["hoop"] = _number(entry.get("hoop", 1.25), f"{where}.hoop")
    if kind == "curvature":
        pos = entry.get("positive", False)
        if not isinstance(pos, bool):
            raise ParamError(f"{where}.positive must be true or false")
        e["positive"] = pos
    if kind in ("image", "scale"):
        proj = entry.get("projection", "auto")
        if proj not in PROJECTIONS:
            raise ParamError(f"{where}.projection must be one of {', '.join(PROJECTIONS)}, got {proj!r}")
        e["projection"] = proj
    if kind == "image" and not e["image"]:
        e["image"] = "builtin:letters"
    if kind == "scale":
        m = entry.get("measure")
        if m not in MEASURES:
            raise ParamError(f"{where}.measure must be one of {', '.join(MEASURES)}, got {m!r}"
                               + (_suggest(m, MEASURES) if isinstance(m, str) else ""))
        e["measure"] = m
        e["base"] = _number(entry.get("base", 0.0), f"{where}.base")
    return e


def check_stage(stage: Mapping[str, Any], where: str) -> dict[str, Any]:
    if not isinstance(stage, Mapping):
        raise ParamError(f"{where} must be a table")
    for key in stage:
        if key not in STAGE_KEYS:
            raise ParamError(f"unknown key '{key}' in {where}{_suggest(key, STAGE_KEYS)}; "
                               f"valid keys: {', '.join(STAGE_KEYS)}")
    after = stage.get("after")
    if isinstance(after, bool) or not isinstance(after, int) or after < 0:
        raise ParamError(f"{where}.after must be a whole number of iterations ≥ 0, got {after!r}")
    reset = stage.get("reset_stress", False)
    if not isinstance(reset, bool):
        raise ParamError(f"{where}.reset_stress must be true or false")
    out: dict[str, Any] = {"after": after, "reset_stress": reset, "reduce": None, "stress": [], "params": {}}
    if "params" in stage:
        ps = stage["params"]
        if not isinstance(ps, Mapping):
            raise ParamError(f"{where}.params must be a table of parameters")

        names = [sp["name"] for sp in _params.specs()]
        for k, v in ps.items():
            if k not in names:
                raise ParamError(f"unknown parameter '{k}' in {where}.params{_suggest(k, names)}")
            out["params"][k] = _number(v, f"{where}.params.{k}")
    if "reduce" in stage:
        red = stage["reduce"]
        if not isinstance(red, Mapping) or set(red) - {"where", "factor", "image"} or "factor" not in red:
            raise ParamError(f"{where}.reduce must be a table {{where = \"...\", factor = f}} (where optional)")
        if "where" in red and not isinstance(red["where"], str):
            raise ParamError(f"{where}.reduce.where must be an expression string")
        out["reduce"] = {"where": red.get("where"), "image": red.get("image"),
                         "factor": _number(red["factor"], f"{where}.reduce.factor")}
    stress = stage.get("stress", [])
    if not isinstance(stress, list):
        raise ParamError(f"{where}.stress must be a list of stress tables")
    out["stress"] = [check_entry(s, f"{where}.stress.{i}") for i, s in enumerate(stress)]
    return out


