"""The add-on's arrays, without Blender: a run on a (vertices, triangles) pair and the mesh the
new object gets, with the attributes its materials read.

:func:`settings` turns the operator's values into a crackle configuration; :func:`start`
makes the :class:`crackle.api.simulation.Simulation`; :func:`object_mesh` turns the finished
result into the new object's arrays:

- ``vertices``, ``faces`` (triangles), ``smooth`` per face (walls flat);
- point attributes ``crack_distance`` (to the nearest crack, model units), ``glaze`` (eq. 6.1),
  ``crack_set`` (the joint set of the nearest crack, 0 for the first), ``crack_iteration``
  (the iteration at which the nearest crack opened: what an animation reveals), and
  ``rest`` (the position before widening: the animation's shape key);
- face attributes ``plate`` (the cell: connected surface faces; cracks separate plates) and
  ``crack_wall`` (1 on the walls of widened cracks).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from crackle.base.errors import InputError

#: the operator's main parameters: (property, crackle parameter, kind); factors scale the preset's value
MAIN = (("toughness", "toughness", "factor"), ("shrinkage", "initial_shrinkage", "factor"),
        ("iterations", "iterations", "count"))


def clean_triangles(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(vertices, faces, notes): unused vertices dropped and degenerate triangles (a repeated
    corner) removed; an :class:`InputError` naming the problem when nothing is left."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    notes = []
    if len(f) == 0:
        raise InputError("the mesh has no faces")
    if not np.isfinite(v).all():
        raise InputError("the mesh has vertices that are not finite numbers")
    bad = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    if bad.any():
        notes.append(f"{int(bad.sum())} degenerate triangles dropped")
        f = f[~bad]
        if len(f) == 0:
            raise InputError("the mesh has no faces with three distinct corners")
    keep = np.unique(f)
    if len(keep) < len(v):
        notes.append(f"{len(v) - len(keep)} loose vertices dropped")
        remap = np.full(len(v), -1, dtype=np.int64)
        remap[keep] = np.arange(len(keep))
        v, f = v[keep], remap[f]
    return np.ascontiguousarray(v), np.ascontiguousarray(f), notes


def settings(preset: str, spacing: float = 0.0, overrides: Mapping[str, float] | None = None,
             finish: bool = False) -> dict[str, Any]:
    """The configuration of a run: the preset, ``spacing`` (model units; 0: the preset's
    default), the main parameters (factors of the preset's values, or an iteration count; 0
    or 1 keeps the preset's)."""
    from crackle.config import presets

    config = presets.load(preset)
    params = dict(config["params"])
    for prop, key, kind in MAIN:
        value = (overrides or {}).get(prop)
        if value is None:
            continue
        if kind == "factor" and float(value) != 1.0:
            params[key] = float(params[key]) * float(value)
        elif kind == "count" and int(value) > 0:
            params[key] = int(value)
    config["params"] = params
    if spacing and spacing > 0:
        config["spacing"] = float(spacing)
    if finish:
        config["finish"] = True
    return config


def start(vertices: np.ndarray, faces: np.ndarray, config: Mapping[str, Any], seed: int):
    """A :class:`crackle.api.simulation.Simulation` of the triangles in model units. The
    object keeps its own mesh whenever it is finer than the pattern's resolution: where the
    sizing would return crackle's coarser remesh ("refine", docs/scale.md), the network is
    carried onto the object's triangles instead ("carry" on the same simulation mesh)."""
    from crackle.api.simulation import Simulation

    return Simulation((vertices, faces), config, seed=int(seed), keep_mesh=True)


def total_iterations(sim) -> int:
    """The iterations a run will step (joint sets' included)."""
    stepper = getattr(sim, "_stepper", None)
    total = getattr(stepper, "total_iterations", None)
    return int(total if total is not None else sim.config["params"]["iterations"])


def _plates(f: np.ndarray, n: int) -> np.ndarray:
    """(n,) cell id per vertex: connected components through shared vertices."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if len(f) == 0:
        return np.zeros(n, np.int64)
    i = np.concatenate([f[:, 0], f[:, 1]])
    j = np.concatenate([f[:, 1], f[:, 2]])
    _, label = connected_components(coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)), directed=False)
    return label.astype(np.int64)


def _nearest_crack(shaded: Mapping[str, Any], points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(set, iteration) of the nearest crack side's vertex for each point (0, 0 without cracks)."""
    sides = np.asarray(shaded["crack_sides"], dtype=np.int64).reshape(-1, 4)
    if len(sides) == 0:
        return np.zeros(len(points), np.int64), np.zeros(len(points), np.int64)
    from scipy.spatial import cKDTree

    v = np.asarray(shaded["vertices"], dtype=np.float64).reshape(-1, 3)
    ends = np.r_[sides[:, 0], sides[:, 1]]
    sets = np.r_[sides[:, 2], sides[:, 2]]
    its = np.r_[sides[:, 3], sides[:, 3]]
    order = np.lexsort((its, ends))  # per vertex: its earliest side first
    ends, sets, its = ends[order], sets[order], its[order]
    first = np.r_[True, ends[1:] != ends[:-1]]
    ends, sets, its = ends[first], sets[first], its[first]
    _, idx = cKDTree(v[ends]).query(points)
    return sets[idx], its[idx]


def object_mesh(result: Mapping[str, Any], config: Mapping[str, Any], widen: bool = True,
                curl: bool = False) -> dict[str, Any]:
    """The new object's arrays (module doc) from a finished result: the cracked surface, or the
    widened one with walls (``widen``), or the curled one (``curl``)."""
    from crackle.outputs import post

    params = config.get("params", {})
    shaded = post.shaded(result, params)
    sv = np.asarray(shaded["vertices"], dtype=np.float64).reshape(-1, 3)
    sf = np.asarray(shaded["faces"], dtype=np.int64).reshape(-1, 3)
    n_top = len(sv)
    if curl:
        widened = post.widen(shaded, params)
        mesh, _ = post.curl(shaded, widened, params)
    elif widen:
        mesh = post.widen(shaded, params)
    else:
        mesh = dict(shaded)
    v = np.asarray(mesh["vertices"], dtype=np.float64).reshape(-1, 3)
    f = np.asarray(mesh["faces"], dtype=np.int64).reshape(-1, 3)
    part = np.asarray(mesh.get("part", np.zeros(len(f), np.uint8)), dtype=np.int64)
    # rest: each vertex where it sat before widening (tops: the shaded position; bottoms stay)
    rest = v.copy()
    rest[: min(n_top, len(v))] = sv[: min(n_top, len(v))]
    if "crack_distance" in mesh:
        distance = np.asarray(mesh["crack_distance"], dtype=np.float64)
        glaze = np.asarray(mesh["glaze"], dtype=np.float64)
    else:
        distance = np.zeros(len(v))
        glaze = np.zeros(len(v))
        distance[:n_top] = shaded["crack_distance"]
        glaze[:n_top] = shaded["glaze"]
        glaze[n_top:] = 1.0
    crack_set, crack_it = _nearest_crack(shaded, rest)
    plate_v = _plates(sf, n_top)
    # a face's plate: that of its first corner on the surface (walls take their rim's)
    corner = np.where(f < n_top, f, -1)
    first = np.where(corner[:, 0] >= 0, corner[:, 0], np.where(corner[:, 1] >= 0, corner[:, 1], corner[:, 2]))
    plate = np.where(first >= 0, plate_v[np.maximum(first, 0)], -1)
    return {
        "vertices": v, "faces": f, "smooth": part == 0,
        "point": {"crack_distance": distance, "glaze": np.clip(glaze, 0.0, 1.0),
                  "crack_set": crack_set.astype(np.int64), "crack_iteration": crack_it.astype(np.int64)},
        "face": {"plate": plate.astype(np.int64), "crack_wall": (part == 1).astype(np.float64)},
        "rest": rest,
        "counts": dict(result.get("counts", {})),
    }
