"""Resolving a run's configuration: preset TOML + ``--params FILE`` + ``--set KEY=VALUE``.

Parameter names, defaults, symbols, equations and docs come from the Rust core
(``crackle._core.param_specs()``): this module only resolves and checks them.

A configuration is a dict shaped like a preset file::

    name, figure, description, mesh     strings
    params                              {parameter: number}, every parameter once resolved
    stress, fixed, stages, sets         lists of tables (heuristics; kept, not yet checked inside)
    seed, preset, scale, version        recorded by ``params.toml`` so that it re-runs exactly

Layers are merged in order (:func:`resolve`): top-level values replace, ``params`` merges key by key, the list
sections (``stress`` ...) replace as a whole. ``--set`` takes dotted paths into the result.
"""

from __future__ import annotations

import copy
import math
import numbers
import tomllib
from pathlib import Path
from typing import Any, Iterable, Mapping

from crackle.base.errors import CrackleError, ParamError
from crackle.base.suggest import suggest
from crackle.config import catalog

#: top-level keys of a preset file
PRESET_KEYS = ("name", "figure", "description", "mesh", "finish", "units", "spacing", "spacing_fraction",
               "edges_per_spacing", "draft_iterations", "params", "stress", "fixed", "stages", "sets")
#: how a run is sized (docs/scale.md): "spacing" (a pattern of a physical size, the default) or
#: "thesis" (the thesis's own parameterisation: mean edge 0.75, counts and rates as given)
UNITS = ("spacing", "thesis")
#: positive numbers at the top level: the requested spacing (model units) and the preset's
#: default spacing as a fraction of √area and its resolution in mesh edges per spacing
SIZE_KEYS = ("spacing", "spacing_fraction", "edges_per_spacing")
#: extra top-level keys that a written ``params.toml`` records
RECORD_KEYS = ("preset", "seed", "scale", "version", "mesh_sha256")
TOP_KEYS = PRESET_KEYS + RECORD_KEYS
STRING_KEYS = ("name", "figure", "description", "mesh", "preset", "version", "units", "mesh_sha256")
LIST_KEYS = ("stress", "fixed", "stages", "sets")

_SPECS: list[dict] | None = None


def core():
    """The Rust extension, or a CrackleError saying how to build it."""
    try:
        from crackle import _core
    except ImportError as exc:  # pragma: no cover - depends on the build
        raise CrackleError(
            f"the Rust extension crackle._core is not available ({exc}); build it with `make build`"
        ) from None
    return _core


def specs() -> list[dict]:
    """Every parameter's spec (name, symbol, default, kind, equation, doc), in the core's order."""
    global _SPECS
    if _SPECS is None:
        _SPECS = [dict(s) for s in core().param_specs()]
    return _SPECS


def spec_map(specs_: Iterable[Mapping] | None = None) -> dict[str, dict]:
    return {s["name"]: dict(s) for s in (specs() if specs_ is None else specs_)}


def defaults(specs_: Iterable[Mapping] | None = None) -> dict[str, float | int]:
    """Every parameter at its default (ints for integer parameters)."""
    return {n: _typed(s, s["default"]) for n, s in spec_map(specs_).items()}


def _typed(spec: Mapping, value: float) -> float | int:
    return int(value) if spec["kind"] == "int" else float(value)


def check_value(key: str, value: Any, spec: Mapping, where: str = "") -> float | int:
    """A parameter value checked against its spec: a finite number; integer parameters
    (counts) integral and not negative. Returns it as int or float."""
    at = f" in {where}" if where else ""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):  # numpy numbers too
        raise ParamError(f"parameter '{key}'{at} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ParamError(f"parameter '{key}'{at} must be finite, got {value!r}")
    if spec["kind"] == "int":
        if float(value) != int(value):
            raise ParamError(f"parameter '{key}'{at} is a count and must be a whole number, got {value!r}")
        if value < 0:
            raise ParamError(f"parameter '{key}'{at} is a count and must not be negative, got {value!r}")
        return int(value)
    return float(value)


def check_params(values: Mapping[str, Any], where: str = "", specs_=None) -> dict[str, float | int]:
    """Checked copy of a {parameter: value} table; unknown names are refused naming the nearest."""
    sm = spec_map(specs_)
    out = {}
    for key, value in values.items():
        if key not in sm:
            at = f" in {where}" if where else ""
            raise ParamError(
                f"unknown parameter '{key}'{at}{suggest(key, sm)}; `crackle presets --keys` lists them all"
            )
        out[key] = check_value(key, value, sm[key], where)
    return out


def check_config(data: Mapping[str, Any], where: str = "", specs_=None) -> dict[str, Any]:
    """Checked deep copy of a (partial) configuration: known top-level keys, string fields
    strings, ``params`` checked, list sections lists of tables, seed a non-negative integer."""
    at = f" in {where}" if where else ""
    out: dict[str, Any] = {}
    sm = spec_map(specs_)
    for key, value in data.items():
        if key not in TOP_KEYS:
            hint = suggest(key, TOP_KEYS) or (
                f" (did you mean 'params.{key}'?)" if key in sm else ""
            )
            raise ParamError(f"unknown key '{key}'{at}{hint}; valid keys: {', '.join(TOP_KEYS)}")
        if key in STRING_KEYS:
            if not isinstance(value, str):
                raise ParamError(f"'{key}'{at} must be a string, got {value!r}")
            if key == "units" and value not in UNITS:
                raise ParamError(f"'units'{at} must be one of {', '.join(UNITS)}, got {value!r}{suggest(value, UNITS)}")
            out[key] = value
        elif key in SIZE_KEYS:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                what = "the mean crack spacing in the mesh's units" if key == "spacing" else "a positive number"
                raise ParamError(f"'{key}'{at} must be {what} (> 0), got {value!r}")
            out[key] = float(value)
        elif key == "params":
            if not isinstance(value, Mapping):
                raise ParamError(f"'params'{at} must be a table of parameters, got {value!r}")
            out[key] = check_params(value, where, specs_)
        elif key in LIST_KEYS:
            if not isinstance(value, list) or not all(isinstance(v, Mapping) for v in value):
                raise ParamError(f"'{key}'{at} must be a list of tables ([[{key}]]), got {value!r}")
            out[key] = copy.deepcopy([dict(v) for v in value])
        elif key == "seed":
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not 0 <= value < 2**64:
                raise ParamError(f"'seed'{at} must be a non-negative integer below 2**64 (0..2**64-1), got {value!r}")
            out[key] = int(value)
        elif key == "scale":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParamError(f"'scale'{at} must be a number, got {value!r}")
            out[key] = float(value)
        elif key == "finish":
            if not isinstance(value, bool):
                raise ParamError(f"'finish'{at} must be true or false (finishing, §6.4), got {value!r}")
            out[key] = value
        elif key == "draft_iterations":
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
                raise ParamError(f"'draft_iterations'{at} must be a whole number ≥ 0 (the iterations of a draft "
                                 f"preview; 0 keeps the preset's schedule), got {value!r}")
            out[key] = int(value)
    return out


def read_toml(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ParamError(f"parameter file not found: {path}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParamError(f"{path} is not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ParamError(f"{path} is not UTF-8 text (TOML files must be UTF-8): {exc.reason} at byte {exc.start}") from None
    except IsADirectoryError:
        raise ParamError(f"{path} is a folder, not a parameter file") from None
    except OSError as exc:
        raise ParamError(f"cannot read {path}: {exc}") from None


def merge(base: Mapping[str, Any], overlay: Mapping[str, Any]) -> dict[str, Any]:
    """``overlay`` on top of ``base``: ``params`` merge key by key, everything else replaces."""
    out = copy.deepcopy(dict(base))
    for key, value in overlay.items():
        if key == "params":
            out["params"] = {**out.get("params", {}), **copy.deepcopy(dict(value))}
        else:
            out[key] = copy.deepcopy(value)
    return out


def parse_value(text: str) -> Any:
    """A ``--set`` value: a TOML value if it parses as one (0.1, 12, true, [1, 0, 0], "x"),
    otherwise the text itself as a string (so ``mesh=builtin:disk`` needs no quotes)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_set(data: dict[str, Any], assignment: str, specs_=None) -> dict[str, Any]:
    """Applies one ``KEY=VALUE`` (dotted path) to a configuration, in place; returns it.

    ``toughness=0.1`` and ``params.toughness=0.1`` set a parameter; ``stress.0.amount=0.6``
    sets a key of the first ``[[stress]]`` table (index = current length appends a table),
    ``stages=[]`` replaces a whole list;
    ``mesh=builtin:disk``, ``name=...`` set top-level strings."""
    if "=" not in assignment:
        raise ParamError(f"--set expects KEY=VALUE, got {assignment!r}")
    path, _, text = assignment.partition("=")
    path = path.strip()
    value = parse_value(text.strip())
    parts = path.split(".")
    if not path or any(p == "" for p in parts):
        raise ParamError(f"--set: bad key {path!r}")
    sm = spec_map(specs_)
    where = "--set"
    head = parts[0]
    if head in sm or head == "params":
        if head == "params":
            if len(parts) != 2:
                raise ParamError(f"--set {path}: expected params.NAME")
            name = parts[1]
        else:
            if len(parts) != 1:
                raise ParamError(f"--set {path}: parameter '{head}' has no sub-keys")
            name = head
        if name not in sm:
            raise ParamError(
                f"unknown parameter '{name}' in --set{suggest(name, sm)}; `crackle presets --keys` lists them all"
            )
        data.setdefault("params", {})[name] = check_value(name, value, sm[name], where)
        return data
    if head in LIST_KEYS:
        if len(parts) == 1 and isinstance(value, list):  # stages=[] : the whole list
            data.update(check_config({head: value}, f"--set {path}", specs_))
            return data
        if len(parts) < 3:
            raise ParamError(f"--set {path}: expected {head}.INDEX.KEY (e.g. {head}.0.amount=0.6)")
        node: Any = data.setdefault(head, [])
        for i, part in enumerate(parts[1:], start=1):
            last = i == len(parts) - 1
            sofar = ".".join(parts[:i])
            if isinstance(node, list):
                if not part.isdigit():
                    raise ParamError(f"--set {path}: '{sofar}' is a list; '{part}' must be an index")
                idx = int(part)
                if idx > len(node):
                    raise ParamError(
                        f"--set {path}: '{sofar}' has {len(node)} entries (indices from 0; {len(node)} appends)"
                    )
                if last:
                    if idx == len(node):
                        node.append(value)
                    else:
                        node[idx] = value
                    return data
                if idx == len(node):
                    node.append({})
                node = node[idx]
            elif isinstance(node, dict):
                if last:
                    node[part] = value
                    return data
                node = node.setdefault(part, {})
            else:
                raise ParamError(f"--set {path}: '{sofar}' is a value, not a table or list")
        return data
    if head in TOP_KEYS:
        if len(parts) != 1:
            raise ParamError(f"--set {path}: '{head}' has no sub-keys")
        if head in STRING_KEYS and not isinstance(value, str):
            value = text.strip()
        data.update(check_config({head: value}, f"--set {path}", specs_))
        return data
    raise ParamError(
        f"unknown key '{path}' in --set{suggest(head, list(sm) + list(TOP_KEYS))}; "
        "parameters are listed by `crackle presets --keys`"
    )


def finish(data: Mapping[str, Any], specs_=None) -> dict[str, Any]:
    """A checked configuration with every parameter present (defaults filled in), in the
    order: name, figure, description, mesh, seed, params, then the list sections."""
    data = check_config(data, "", specs_)
    out: dict[str, Any] = {
        "name": data.get("name", data.get("preset", "custom")),
        "figure": data.get("figure", ""),
        "description": data.get("description", ""),
    }
    if "mesh" in data:
        out["mesh"] = data["mesh"]
    if "preset" in data:
        out["preset"] = data["preset"]
    if "seed" in data:
        out["seed"] = data["seed"]
    if "finish" in data:
        out["finish"] = data["finish"]
    if "draft_iterations" in data:
        out["draft_iterations"] = data["draft_iterations"]
    # a preset states its resolution (edges_per_spacing) and runs sized by spacing; a bare
    # table of parameters has nothing to size by and runs as the thesis does
    out["units"] = data.get("units", "spacing" if "edges_per_spacing" in data else "thesis")
    for key in SIZE_KEYS:
        if key in data:
            out[key] = data[key]
    if out["units"] == "spacing" and "edges_per_spacing" not in data:
        raise ParamError("units = \"spacing\" needs the preset's resolution 'edges_per_spacing' (mesh edges per crack "
                         "spacing; every shipped preset states it): set it, or run with units=thesis")
    if out["units"] == "thesis" and "spacing" in data:
        raise ParamError("'spacing' needs units = \"spacing\": with units = \"thesis\" the pattern's size follows "
                         "the mesh and the counts (drop spacing, or set units=spacing)")
    params = defaults(specs_)
    params.update(data.get("params", {}))
    out["params"] = params
    for key in LIST_KEYS:
        out[key] = copy.deepcopy(data.get(key, []))
    return out


def read_preset(name: str, specs_=None) -> dict[str, Any]:
    """Preset ``name`` as written (checked, defaults not filled in)."""
    p = catalog.path(name)
    data = check_config(read_toml(p), f"preset '{name}' ({p})", specs_)
    data.setdefault("name", name)
    return data


def resolve(
    preset: str | None = None,
    params_file: str | Path | None = None,
    sets: Iterable[str] = (),
    specs_=None,
) -> dict[str, Any]:
    """The configuration of a run, every parameter present. Layers, each over the one before:
    the parameter defaults; the preset (``preset``, else the one ``params_file`` names with
    ``preset = ...``, else ``mud``); ``params_file``; each ``--set`` in order. A complete
    ``params.toml`` sets everything, so the base preset does not change what it re-runs."""
    overlay: dict[str, Any] = {}
    if params_file is not None:
        overlay = check_config(read_toml(params_file), str(params_file), specs_)
        # a params.toml records scale/version for the reader; they are outputs, not inputs
        overlay.pop("scale", None)
        overlay.pop("version", None)
        overlay.pop("mesh_sha256", None)  # checked by the command line (crackle.cli.main)
        # files written before `units` existed ran in the thesis's parameterisation
        overlay.setdefault("units", "thesis")
    if preset is None:
        preset = overlay.get("preset", "mud")
    data = read_preset(preset, specs_)
    data["preset"] = data.get("name", preset)
    data = merge(data, overlay)
    for assignment in sets:
        apply_set(data, assignment, specs_)
    return finish(data, specs_)


def simulation_params(params: Mapping[str, Any] | None, specs_=None) -> dict[str, Any]:
    """Accepts what ``crackle.Simulation(params=...)`` takes: None (defaults), a flat
    {parameter: value} dict of overrides, or a configuration (a dict with a ``params`` table,
    such as ``crackle.presets.load(name)``). Returns a finished configuration."""
    if params is None:
        return finish({}, specs_)
    if not isinstance(params, Mapping):
        raise ParamError(f"params must be a dict of parameters or a preset, got {type(params).__name__}")
    if "params" in params and isinstance(params["params"], Mapping):
        return finish(params, specs_)
    top = {k: params[k] for k in ("units",) + SIZE_KEYS if k in params}
    rest = {k: v for k, v in params.items() if k not in top}
    return finish({**top, "params": check_params(rest, "params", specs_)}, specs_)


def as_core_params(config: Mapping[str, Any]) -> dict[str, float]:
    """The flat {name: float} dict the core takes."""
    return {k: float(v) for k, v in config["params"].items()}
