"""``cracked.ply`` and the other PLY files of the output folder: binary little-endian PLY with
the per-face and per-vertex fields of a result (thesis Ch. 8 outputs), and reading them back."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from crackle.base.errors import InputError
from crackle.base.files import atomic_write, raw_bytes
from crackle.base.version import __version__

_STRESS = ("sxx", "sxy", "sxz", "syy", "syz", "szz")
_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "<i2", "int16": "<i2", "ushort": "<u2", "uint16": "<u2",
    "int": "<i4", "int32": "<i4", "uint": "<u4", "uint32": "<u4",
    "float": "<f4", "float32": "<f4", "double": "<f8", "float64": "<f8",
}


#: optional per-vertex properties of cracked.ply, written after origin where the result has them
VERTEX_EXTRAS = ("crack_distance", "glaze")


def ply_bytes(result: Mapping[str, Any]) -> bytes:
    """The binary little-endian PLY of a result: vertex (x y z origin [crack_distance glaze]),
    face (vertex_indices, world stress sxx sxy sxz syy syz szz), crack_edge (vertex1 vertex2
    set iteration)."""
    return b"".join(ply_pieces(result))


def ply_pieces(result: Mapping[str, Any]) -> list:
    """:func:`ply_bytes` as pieces (the header, then each element's table) for
    ``atomic_write``: the file written without one more copy of it in memory."""
    v = np.asarray(result["vertices"], dtype="<f8").reshape(-1, 3)
    origin = np.asarray(result["origin"]).reshape(-1)
    f = np.asarray(result["faces"]).reshape(-1, 3)
    stress = np.asarray(result["face_stress"], dtype="<f8").reshape(-1, 6)
    sides = np.asarray(result["crack_sides"]).reshape(-1, 4)
    if len(origin) != len(v) or len(stress) != len(f):
        raise InputError(
            f"inconsistent result: {len(v)} vertices / {len(origin)} origins, {len(f)} faces / {len(stress)} stresses"
        )
    extra = [k for k in VERTEX_EXTRAS if k in result]  # §6.1 shading, where computed
    vert = np.empty(len(v), dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("origin", "<u4")]
                    + [(k, "<f8") for k in extra])
    vert["x"], vert["y"], vert["z"] = v[:, 0], v[:, 1], v[:, 2]
    vert["origin"] = origin
    for k in extra:
        vert[k] = np.asarray(result[k], dtype="<f8").reshape(-1)
    face = np.empty(len(f), dtype=[("n", "u1"), ("vertex_indices", "<u4", (3,))] + [(s, "<f8") for s in _STRESS])
    face["n"] = 3
    face["vertex_indices"] = f
    for i, s in enumerate(_STRESS):
        face[s] = stress[:, i]
    edge = np.empty(len(sides), dtype=[(k, "<u4") for k in ("vertex1", "vertex2", "set", "iteration")])
    for i, k in enumerate(("vertex1", "vertex2", "set", "iteration")):
        edge[k] = sides[:, i]
    header = "\n".join(
        [
            "ply",
            "format binary_little_endian 1.0",
            f"comment crackle {__version__}",
            f"element vertex {len(v)}",
            "property double x",
            "property double y",
            "property double z",
            "property uint origin",
            *[f"property double {k}" for k in extra],
            f"element face {len(f)}",
            "property list uchar uint vertex_indices",
            *[f"property double {s}" for s in _STRESS],
            f"element crack_edge {len(sides)}",
            "property uint vertex1",
            "property uint vertex2",
            "property uint set",
            "property uint iteration",
            "end_header",
        ]
    ) + "\n"
    return [header.encode("ascii"), raw_bytes(vert), raw_bytes(face), raw_bytes(edge)]


def write_ply(path: str | os.PathLike, result: Mapping[str, Any]) -> Path:
    return atomic_write(path, ply_pieces(result))


def read_ply(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Reads a binary little-endian PLY into {element: structured array}. List properties must
    have the same length in every row (true of what :func:`write_ply` writes)."""
    try:
        data = Path(path).read_bytes()
    except IsADirectoryError:
        raise InputError(f"{path} is a folder, not a PLY file") from None
    except FileNotFoundError:
        raise InputError(f"{path} does not exist (is this the output folder of crackle run?)") from None
    try:
        return _parse_ply(path, data)
    except InputError:
        raise
    except (ValueError, IndexError, KeyError, UnicodeDecodeError, TypeError) as exc:
        raise InputError(f"{path} is truncated or corrupt ({exc})") from None


def _parse_ply(path, data: bytes) -> dict[str, np.ndarray]:
    pos, elements = _header(path, data, lambda at, t: np.frombuffer(data, dtype=t, count=1, offset=at)[0])
    out = {}
    for name, count, dtype, lists in elements:
        if pos + dtype.itemsize * count > len(data):
            raise InputError(f"{path} is truncated: its header declares {count} {name} rows "
                             f"({dtype.itemsize * count} bytes) but {len(data) - pos} bytes follow")
        arr = np.frombuffer(data, dtype=dtype, count=count, offset=pos)
        for key in lists:
            if count and not (arr[key + "_count"] == arr[key + "_count"][0]).all():
                raise InputError(f"{path}: list property {key} has rows of different lengths")
        out[name] = arr
        pos += dtype.itemsize * count
    if pos != len(data):
        raise InputError(f"{path}: {len(data) - pos} bytes after the last element")
    return out


def _header(path, data: bytes, peek) -> tuple[int, list]:
    """The header of a PLY whose bytes ``data`` begin with it: (offset of the first element,
    [(name, count, row dtype, names of list properties)]); a list's length is its first row's,
    ``peek(offset, dtype)`` the value there."""
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise InputError(f"{path} is not a PLY file")
    lines = data[:end].decode("ascii").splitlines()
    if "format binary_little_endian 1.0" not in lines:
        raise InputError(f"{path}: only binary_little_endian PLY is supported")
    declared: list[tuple[str, int, list]] = []
    for line in lines:
        words = line.split()
        if words[:1] == ["element"]:
            declared.append((words[1], int(words[2]), []))
        elif words[:1] == ["property"]:
            declared[-1][2].append(words[1:])
    pos = start = end + len(b"end_header\n")
    elements = []
    for name, count, props in declared:
        fields, lists = [], []
        for prop in props:
            if prop[0] == "list":
                n = int(peek(pos, _PLY_TYPES[prop[1]])) if count else 0
                fields += [(prop[3] + "_count", _PLY_TYPES[prop[1]]), (prop[3], _PLY_TYPES[prop[2]], (n,))]
                lists.append(prop[3])
            else:
                fields.append((prop[1], _PLY_TYPES[prop[0]]))
        dtype = np.dtype(fields)
        elements.append((name, count, dtype, lists))
        pos += dtype.itemsize * count
    return start, elements


#: rows per block of :func:`read_ply_mesh`
_BLOCK_ROWS = 1 << 16


def read_ply_mesh(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """The (V, 3) float64 positions and (F, 3) uint32 vertex indices of a PLY that
    :func:`write_ply` or ``export.ply_mesh_bytes`` wrote (vertex x y z first, then face with
    vertex_indices first, each table after the other), read in blocks of rows: the values
    :func:`read_ply` gives, without holding the whole file (the output folder's check of each
    PLY it writes; issue #16)."""
    path = Path(path)
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(1 << 16)
        while b"end_header\n" not in head and len(head) < size:
            head += f.read(1 << 16)
        def peek(at: int, t: str):
            f.seek(at)
            one = np.fromfile(f, dtype=t, count=1)
            if not len(one):
                raise InputError(f"{path} is truncated")
            return one[0]

        start, elements = _header(path, head, peek)
        by_name = {name: (count, dtype) for name, count, dtype, _ in elements}
        if list(by_name)[:2] != ["vertex", "face"]:
            raise InputError(f"{path}: expected vertex then face elements")
        total = start + sum(dtype.itemsize * count for _, count, dtype, _ in elements)
        if total != size:
            raise InputError(f"{path} is truncated or corrupt ({size} bytes, its header declares {total})")
        f.seek(start)
        nv, vdt = by_name["vertex"]
        V = np.empty((nv, 3))
        for i in range(0, nv, _BLOCK_ROWS):
            rows = np.fromfile(f, dtype=vdt, count=min(_BLOCK_ROWS, nv - i))
            V[i:i + len(rows)] = np.column_stack([rows["x"], rows["y"], rows["z"]])
        nf, fdt = by_name["face"]
        F = np.empty((nf, 3), dtype=np.uint32)
        for i in range(0, nf, _BLOCK_ROWS):
            rows = np.fromfile(f, dtype=fdt, count=min(_BLOCK_ROWS, nf - i))
            if len(rows) and not (rows["vertex_indices_count"] == 3).all():
                raise InputError(f"{path}: faces must be triangles")
            F[i:i + len(rows)] = rows["vertex_indices"]
    return V, F
