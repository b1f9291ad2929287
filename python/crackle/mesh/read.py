"""Reading mesh files: trimesh loads them, :mod:`crackle.mesh.repair` repairs them, and the
result is a :class:`crackle.mesh.meshes.Mesh`."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from crackle.base.errors import MeshError
from crackle.mesh import repair as _repair
from crackle.mesh.meshes import Mesh

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb")



def load(path: str | os.PathLike, remesh: float | bool | None = None):
    """Loads a triangle mesh file (.obj .ply .stl .off .glb) with trimesh (``process=False``),
    repairs what can be repaired (:func:`crackle.mesh.repair.repair`: duplicate vertices, degenerate
    and duplicate faces, orientation, non-manifold vertices; each change is a line of the mesh's
    ``notes``), warns in ``notes`` when the triangulation looks regular (thesis §4.3), and
    returns a :class:`crackle.mesh.meshes.Mesh` whose ``source`` is the absolute path. Texture
    coordinates, where the file has them, are kept per face corner (``corner_uv``).

    ``remesh``: True (edge = the mean edge length) or an edge length in input units remeshes
    isotropically with ``remesh_botsch``; the source then reads ``PATH?remesh=EDGE`` (or
    ``?remesh``), which ``load`` also accepts as its path, so ``params.toml`` re-runs it.
    Refuses files with no triangles and what cannot be repaired with a MeshError naming the
    problem."""
    import trimesh


    text = os.fspath(path)
    base, q, query = text.rpartition("?")
    if q and query.split("=")[0] == "remesh" and Path(base).suffix.lower() in MESH_SUFFIXES:
        text = base
        if remesh is None:
            value = query.partition("=")[2]
            try:
                remesh = float(value) if value else True
            except ValueError:
                raise MeshError(f"cannot load {path}: remesh={value!r} is not an edge length") from None
    p = Path(text)
    if p.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(
            f"cannot load {p}: unsupported mesh format '{p.suffix}' (use {' '.join(MESH_SUFFIXES)})"
        )
    if not p.is_file():
        raise MeshError(f"mesh file not found: {p}")
    try:
        geom = trimesh.load(str(p), process=False)
    except Exception as exc:  # trimesh raises many kinds
        raise MeshError(f"cannot load {p}: {type(exc).__name__}: {exc}") from None
    if isinstance(geom, trimesh.Scene):
        parts = [g for g in geom.dump() if isinstance(g, trimesh.Trimesh) and len(g.faces)]
        if not parts:
            raise MeshError(f"cannot load {p}: it holds no triangle mesh")
        geom = trimesh.util.concatenate(parts) if len(parts) > 1 else parts[0]
    if not isinstance(geom, trimesh.Trimesh):
        raise MeshError(f"cannot load {p}: it is a {type(geom).__name__}, not a triangle mesh")
    vertices = np.asarray(geom.vertices, dtype=np.float64)
    faces = np.asarray(geom.faces, dtype=np.int64)
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise MeshError(f"cannot load {p}: faces are not triangles (shape {faces.shape})")
    if len(faces) == 0 or len(vertices) == 0:
        raise MeshError(f"cannot load {p}: the mesh is empty (no triangles)")
    if not np.isfinite(vertices).all():
        raise MeshError(f"cannot load {p}: vertex coordinates contain NaN or infinity")
    uv = getattr(getattr(geom, "visual", None), "uv", None)
    corner_uv = None
    if uv is not None and len(uv) == len(vertices) and np.isfinite(uv).all():
        corner_uv = np.asarray(uv, dtype=np.float64)[:, :2][faces]
    vertices, faces, corner_uv, notes = _repair.repair(vertices, faces, corner_uv, name=p.name)
    source = str(p.resolve())
    if remesh is not None and remesh is not False:
        edge = None if remesh is True else float(remesh)
        vertices, faces, corner_uv, note = _repair.remesh(vertices, faces, edge, corner_uv)
        notes.append(note)
        source += "?remesh" if edge is None else f"?remesh={edge:g}"
    else:
        warning = _repair.regularity_warning(vertices, faces)
        if warning:
            notes.append("warning: " + warning)
    return Mesh(vertices=vertices, faces=faces, source=source, corner_uv=corner_uv, notes=tuple(notes))
