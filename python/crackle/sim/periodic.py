"""What runs on a periodic domain (``builtin:tile``, :mod:`crackle.mesh.tile`).

The tile is flat and has no outline, so everything that makes sense on a plane runs on it
unchanged (uniform and directional shrinkage, stages, joint sets, image stress), and a
configuration that needs a curved surface or an outline is refused with a one-line error that
says why and what to use instead. A ``[[fixed]] where = "boundary"`` selection (mud holds its
outline on the plane) selects nothing on a tile: there is no boundary to hold.
"""

from __future__ import annotations

from typing import Any, Mapping

from crackle.base.errors import ParamError

#: stress kinds that need a curved surface
_CURVED = ("curvature",)
#: stress kinds that need an outline (a held pane's edge)
_OUTLINE = ("impact", "concentric")


def _stresses(config: Mapping[str, Any]):
    for e in config.get("stress", []) or []:
        yield e
    for st in config.get("stages", []) or []:
        for e in (st.get("stress", []) or []) if isinstance(st, Mapping) else []:
            yield e
    for s in config.get("sets", []) or []:
        for e in (s.get("stress", []) or []) if isinstance(s, Mapping) else []:
            yield e


def check(config: Mapping[str, Any]) -> dict[str, Any]:
    """``config`` for a run on a tile: refused if it needs a curved surface or an outline;
    ``where = "boundary"`` holds dropped (the tile has none)."""
    name = config.get("preset", config.get("name", "")) or "this configuration"
    for e in _stresses(config):
        kind = e.get("kind") if isinstance(e, Mapping) else None
        if kind in _CURVED or (kind == "scale" and not e.get("image")):
            raise ParamError(f"{name} needs a curved surface ({kind} stress) and builtin:tile is flat; "
                             f"run it on builtin:torus, builtin:cylinder or your own mesh, or use mud, glaze "
                             f"or wood-grain on the tile")
        if kind in _OUTLINE:
            raise ParamError(f"{name} needs an outline ({kind} stress on a held edge) and builtin:tile has none; "
                             f"run it on builtin:plane, or use mud, glaze or rock-crosscut on the tile")
    fixed = []
    for sel in config.get("fixed", []) or []:
        where = str(sel.get("where", "")) if isinstance(sel, Mapping) else ""
        if where.strip() == "boundary":
            continue
        if "boundary" in where:
            raise ParamError(f"fixed selection {where!r} uses the boundary, and builtin:tile has none; "
                             f"select by position instead (e.g. \"x < -0.5\")")
        fixed.append(sel)
    out = dict(config)
    if "fixed" in config:
        out["fixed"] = fixed
    return out
