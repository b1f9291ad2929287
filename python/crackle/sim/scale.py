"""Sizing a run by its pattern: `spacing`, the simulation mesh, and the counts that follow
(docs/scale.md).

The thesis's method has no length of its own: relaxation relieves stress about one ring of
triangles per step and every crack event adds about one edge, so a preset tuned on one mesh
makes cracks a fixed number of *edges* apart. crackle therefore runs each pattern on a mesh at
the resolution the preset was tuned for — ``edges_per_spacing`` mesh edges per crack spacing —
whatever the user's tessellation, and:

* when the user's mesh is at about that resolution (within ``DIRECT``), simulates on it;
* when it is coarser, or only a little finer, simulates on the surface remeshed at that
  resolution and returns that mesh ("refine");
* when it is finer by ``CARRY`` or more, simulates on the remeshed surface and carries the
  finished network onto the user's mesh (:mod:`crackle.sim.carry`), so finer meshes buy finer
  crack geometry, not a different pattern.

The number of cracks started per iteration (η) is a count per pattern cell, so it scales with
the cells the surface holds: η · f² · area / spacing², f the preset's ``spacing_fraction``
(the default spacing is f · √area, where the factor is 1). ``units = "thesis"`` skips all of
this: the mesh is the user's, the counts are as given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, asdict
from typing import Any, Mapping

import numpy as np

from crackle.base.errors import ParamError
from crackle.base.geometry import face_areas, network_segments
from crackle.base.memo import Memo, digest
from crackle.mesh import meshes
from crackle.mesh.repair import remesh

#: simulate on the user's mesh when its mean edge is within this factor of the one needed
DIRECT = 1.07
#: carry the network onto the user's mesh when it is at least this much finer
CARRY = 1.5
#: a built-in simulation mesh within this fraction of its default size is the default one
SNAP = 0.1
#: the largest simulation mesh a spacing may ask for
MAX_TRIANGLES = 4_000_000
#: the largest spacing, as a fraction of √area (a coarser pattern has no cells to speak of)
MAX_SPACING_FRACTION = 0.5


@dataclass(frozen=True)
class Sizing:
    """How a run is sized: ``units``, the requested ``spacing`` (model units), the surface
    ``area``, the user's ``mesh_edge``, the simulation mesh's target ``edge``, ``mode``
    (thesis, direct, refine, carry) and ``cells`` (the factor on η)."""

    units: str
    spacing: float | None
    area: float
    mesh_edge: float
    edge: float | None
    mode: str
    cells: float

    def record(self) -> dict[str, Any]:
        return {k: v for k, v in asdict(self).items() if v is not None}


def mean_edge(V: np.ndarray, F: np.ndarray) -> float:
    """The mean length of the faces' edges (each face's three, so interior edges count twice):
    ``np.linalg.norm(V[F[:, [1, 2, 0]]] - V[F], axis=2).mean()`` bit for bit (the same squares
    summed in the same order, the same (m, 3) array averaged), from coordinate columns (2x)."""
    V = np.asarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F)
    G = np.ascontiguousarray(F[:, [1, 2, 0]])  # C order, so that the mean adds as norm's result did
    x, y, z = np.ascontiguousarray(V.T)
    dx, dy, dz = x[G] - x[F], y[G] - y[F], z[G] - z[F]
    return float(np.sqrt(dx * dx + dy * dy + dz * dz).mean())


#: kept between calls (crackle.base.memo: a slider's previews size the same mesh every time):
#: a mesh's (area, mean edge) by its arrays, a built-in simulation mesh by its spec, a remeshed
#: one by the input's arrays and the edge
_MEASURES = Memo(8)
_BUILTINS = Memo(4)
_REMESHED = Memo(2)


def sizing(mesh: meshes.Mesh, config: Mapping[str, Any], preview: bool = False, keep_mesh: bool = False) -> Sizing:
    """The sizing of ``config`` on ``mesh`` (see the module doc). ``preview``: never carry;
    ``keep_mesh``: carry onto any mesh finer than the simulation's, so the result is always
    on the user's triangles when it can be (a host application's object keeps its mesh)."""
    V, F = mesh.vertices, mesh.faces
    area, h = _MEASURES.get(digest(V, F), lambda: (float(face_areas(V, F).sum()), mean_edge(V, F)))
    units = config.get("units", "thesis")
    if units == "thesis":
        return Sizing("thesis", None, area, h, None, "thesis", 1.0)
    fraction = float(config.get("spacing_fraction", 0.0) or 0.0)
    per = float(config["edges_per_spacing"])
    root = math.sqrt(area)
    if "spacing" in config:
        spacing = float(config["spacing"])
    elif fraction > 0:
        spacing = fraction * root
    else:
        raise ParamError("units = \"spacing\" needs a spacing (--set spacing=...) or the preset's spacing_fraction")
    if spacing > MAX_SPACING_FRACTION * root:
        raise ParamError(f"spacing {spacing:g} is too large for this mesh (√area = {root:.4g}): at most "
                         f"{MAX_SPACING_FRACTION * root:.4g} leaves room for a pattern; the preset's default is "
                         f"{fraction * root:.4g}")
    edge = spacing / per
    triangles = 4.0 * area / (math.sqrt(3.0) * edge * edge)
    if triangles > MAX_TRIANGLES:
        finest = per * math.sqrt(4.0 * area / (math.sqrt(3.0) * MAX_TRIANGLES))
        raise ParamError(f"spacing {spacing:g} needs a simulation mesh of about {triangles:.3g} triangles "
                         f"({per:g} edges per spacing); the finest spacing on this mesh is about {finest:.3g}")
    cells = fraction * fraction * area / (spacing * spacing) if fraction > 0 else 1.0
    q = h / edge
    if 1 / DIRECT <= q <= DIRECT:
        mode = "direct"
    elif not preview and (q <= 1 / CARRY or (keep_mesh and q < 1)):
        mode = "carry"
    else:
        mode = "refine"
    return Sizing("spacing", spacing, area, h, edge, mode, cells)


def simulation_mesh(mesh: meshes.Mesh, sz: Sizing) -> meshes.Mesh:
    """The mesh the simulation runs on: the user's (thesis, direct), or the same surface at the
    edge length ``sz.edge`` — a built-in regenerated with the matching triangle count, any
    other mesh remeshed (its texture coordinates carried over)."""
    if sz.mode in ("thesis", "direct"):
        return mesh
    q = sz.mesh_edge / sz.edge
    spec = _builtin_with_triangles(mesh.source, round(len(mesh.faces) * q * q))
    if spec is not None:
        return _BUILTINS.get(spec, lambda: meshes.from_spec(spec))

    def remeshed() -> meshes.Mesh:
        V, F, uv, note = remesh(mesh.vertices, mesh.faces, sz.edge, mesh.corner_uv)
        return meshes.Mesh(vertices=V, faces=F, source=mesh.source, corner_uv=uv,
                           notes=mesh.notes + (f"simulated on the surface remeshed at edge {sz.edge:.4g} "
                                               f"({len(F)} triangles, {note})",))

    return _REMESHED.get(digest(mesh.vertices, mesh.faces, mesh.corner_uv, sz.edge, mesh.source, mesh.notes), remeshed)


def _builtin_with_triangles(source: str, triangles: int) -> str | None:
    """``source`` (a built-in spec with a ``triangles`` option) asking for ``triangles``; within
    ``SNAP`` of the built-in's default size, the default itself (the preset's own mesh, cached,
    so a fine mesh's final carries exactly the pattern a run on the preset's mesh makes)."""
    import inspect

    if not source or not source.startswith("builtin:"):
        return None
    name, _, query = source[len("builtin:"):].partition("?")
    fn = meshes.BUILTINS.get(name.strip())
    if fn is None:
        return None
    default = inspect.signature(fn).parameters.get("triangles")
    if default is None:
        return None
    items = [i for i in query.split("&") if i and i.partition("=")[0].strip() != "triangles"]
    if abs(triangles / default.default - 1.0) > SNAP:
        items.append(f"triangles={max(int(triangles), 16)}")
    return f"builtin:{name.strip()}" + ("?" + "&".join(items) if items else "")


def scaled_config(config: Mapping[str, Any], sz: Sizing) -> dict[str, Any]:
    """``config`` with η (cracks_per_iteration) scaled by the cells the surface holds, in the
    top level and in each joint set's own parameters: its whole part in ``cracks_per_iteration``
    (at least 1), its fraction in ``cracks_fraction`` (one crack more on that share of the
    iterations), so the count follows the cells smoothly instead of in whole steps."""
    out = dict(config)
    if sz.units == "thesis" or sz.cells == 1.0:
        return out

    def scale(params: Mapping[str, Any]) -> dict[str, Any]:
        p = dict(params)
        if "cracks_per_iteration" in p:
            eta = (p["cracks_per_iteration"] + p.get("cracks_fraction", 0.0)) * sz.cells
            whole = int(math.floor(eta + 1e-9))  # an η that lands on a whole number stays one
            if whole < 1:
                p["cracks_per_iteration"], p["cracks_fraction"] = 1, 0.0
            else:
                p["cracks_per_iteration"] = whole
                p["cracks_fraction"] = min(max(eta - whole, 0.0), 0.999999)
        return p

    out["params"] = scale(config["params"])
    out["sets"] = [{**s, "params": scale(s["params"])} if isinstance(s.get("params"), Mapping) else dict(s)
                   for s in config.get("sets", [])]
    return out


def achieved_spacing(result: Mapping[str, Any]) -> float:
    """The finished pattern's mean crack spacing, 2 · area / total crack length (0: no cracks)."""
    seg = network_segments(result)  # true lengths on a periodic result too
    length = float(np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1).sum())
    return 2.0 * float(result["area"]) / length if length > 0 else 0.0
