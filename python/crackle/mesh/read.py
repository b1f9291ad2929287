"""Reading mesh files: trimesh loads them, :mod:`crackle.mesh.repair` repairs them, and the
result is a :class:`crackle.mesh.meshes.Mesh`."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from crackle.base.errors import MeshError
from crackle.mesh import repair as _repair
from crackle.mesh.meshes import Mesh

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb")



_OBJ_ZERO = re.compile(rb"(?m)^[ \t]*f[ \t][^\n]*?(?<=[ \t])0(?=[/ \t\r\n]|$)")


def _checked_source(p: Path):
    """Checks a mesh file before trimesh reads it; returns a file object to read instead of
    the path (a text mesh not in UTF-8, re-encoded), or None.

    - OBJ: a face index 0 is refused with its line (indices start at 1).
    - OBJ/OFF not in UTF-8 (a Latin-1 comment): decoded as Latin-1, which reads any bytes,
      so the numbers are unaffected.
    - PLY: a header that declares more rows than the file could hold is refused.
    """
    import io

    suffix = p.suffix.lower()
    if suffix == ".ply":
        _check_ply_header(p)
        return None
    if suffix not in (".obj", ".off"):
        return None
    data = p.read_bytes()
    if suffix == ".obj" and _OBJ_ZERO.search(data):
        for no, line in enumerate(data.splitlines(), 1):
            words = line.split()
            if words[:1] == [b"f"] and any(w.split(b"/")[0] == b"0" for w in words[1:]):
                raise MeshError(f"cannot load {p}: line {no}: face index 0 (OBJ vertex indices start at 1; "
                                f"negative ones count back from the last vertex)")
    try:
        data.decode("utf-8")
        return None
    except UnicodeDecodeError:
        return io.BytesIO(data.decode("latin-1").encode("utf-8"))


def _check_ply_header(p: Path) -> None:
    """Refuses a PLY whose header declares more vertices or faces than its size allows
    (≥ 1 byte per ASCII value, the type's size for binary)."""
    with open(p, "rb") as f:
        head = f.read(65536)
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        return  # trimesh's own message
    size = p.stat().st_size
    sizes = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
             "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}
    binary = b"binary" in head[:end]
    need = 0
    name, count = None, 0
    for line in head[:end].decode("latin-1").splitlines():
        w = line.split()
        if w[:1] == ["element"] and len(w) >= 3:
            try:
                name, count = w[1], int(w[2])
            except ValueError:
                raise MeshError(f"cannot load {p}: bad PLY header line {line.strip()!r}") from None
            if count < 0:
                raise MeshError(f"cannot load {p}: the PLY header declares {count} {name} rows")
        elif w[:1] == ["property"] and len(w) >= 3 and count:
            if w[1] == "list":  # at least the count
                need += count * (sizes.get(w[2], 1) if binary else 2)
            else:
                need += count * (sizes.get(w[1], 1) if binary else 2)
    if need > size:
        raise MeshError(f"cannot load {p}: its PLY header declares more data ({need} bytes at least) than the "
                        f"file holds ({size} bytes): truncated or corrupt")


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
    if p.is_dir():
        raise MeshError(f"cannot load {p}: it is a folder, not a mesh file")
    if not p.is_file():
        raise MeshError(f"mesh file not found: {p}")
    try:
        source = _checked_source(p)
        geom = trimesh.load(source if source is not None else str(p), process=False,
                            **({"file_type": p.suffix.lower()[1:],
                                "resolver": trimesh.resolvers.FilePathResolver(str(p))} if source is not None else {}))
    except MeshError:
        raise
    except OSError as exc:
        raise MeshError(f"cannot load {p}: {exc.strerror or exc}") from None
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
        if faces.size == 0:
            raise MeshError(f"cannot load {p}: no faces could be read (the file may be truncated or corrupt)")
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
