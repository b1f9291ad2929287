"""Mesh loading and the writers of the output folder (DESIGN §4).

Every file is written atomically (a temporary file in the same folder, then ``os.replace``)
and its bytes depend only on the result: no timestamps, no varying comments.

| file           | writer                |
|----------------|-----------------------|
| cracked.ply    | :func:`write_ply`     |
| cracks.json    | :func:`write_cracks_json` |
| params.toml    | :func:`write_params_toml` |
| summary.json   | :func:`write_summary_json` |
| crackmap.png   | :func:`crackle.crackmap.write` |
| cracked.glb widened.* curled.* underlayer.* *.obj | :func:`crackle.export.write_post` |
| frames/ animation.gif animation.mp4 | :func:`crackle.animation.write` |
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from crackle import CrackleError, __version__

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb")
OUTPUT_FILES = ("cracked.ply", "cracked.glb", "widened.ply", "widened.glb", "cracks.json", "params.toml",
                "summary.json", "crackmap.png")
#: written with --curl
CURL_FILES = ("curled.ply", "curled.glb", "underlayer.ply", "underlayer.glb")


# --------------------------------------------------------------------------- mesh loading


def load(path: str | os.PathLike, remesh: float | bool | None = None):
    """Loads a triangle mesh file (.obj .ply .stl .off .glb) with trimesh (``process=False``),
    repairs what can be repaired (:func:`crackle.repair.repair`: duplicate vertices, degenerate
    and duplicate faces, orientation, non-manifold vertices; each change is a line of the mesh's
    ``notes``), warns in ``notes`` when the triangulation looks regular (thesis §4.3), and
    returns a :class:`crackle.meshes.Mesh` whose ``source`` is the absolute path. Texture
    coordinates, where the file has them, are kept per face corner (``corner_uv``).

    ``remesh``: True (edge = the mean edge length) or an edge length in input units remeshes
    isotropically with ``remesh_botsch``; the source then reads ``PATH?remesh=EDGE`` (or
    ``?remesh``), which ``load`` also accepts as its path, so ``params.toml`` re-runs it.
    Refuses files with no triangles and what cannot be repaired with a CrackleError naming the
    problem."""
    import trimesh

    from crackle.meshes import Mesh
    from crackle import repair as _repair

    text = os.fspath(path)
    base, q, query = text.rpartition("?")
    if q and query.split("=")[0] == "remesh" and Path(base).suffix.lower() in MESH_SUFFIXES:
        text = base
        if remesh is None:
            value = query.partition("=")[2]
            try:
                remesh = float(value) if value else True
            except ValueError:
                raise CrackleError(f"cannot load {path}: remesh={value!r} is not an edge length") from None
    p = Path(text)
    if p.suffix.lower() not in MESH_SUFFIXES:
        raise CrackleError(
            f"cannot load {p}: unsupported mesh format '{p.suffix}' (use {' '.join(MESH_SUFFIXES)})"
        )
    if not p.is_file():
        raise CrackleError(f"mesh file not found: {p}")
    try:
        geom = trimesh.load(str(p), process=False)
    except Exception as exc:  # trimesh raises many kinds
        raise CrackleError(f"cannot load {p}: {type(exc).__name__}: {exc}") from None
    if isinstance(geom, trimesh.Scene):
        parts = [g for g in geom.dump() if isinstance(g, trimesh.Trimesh) and len(g.faces)]
        if not parts:
            raise CrackleError(f"cannot load {p}: it holds no triangle mesh")
        geom = trimesh.util.concatenate(parts) if len(parts) > 1 else parts[0]
    if not isinstance(geom, trimesh.Trimesh):
        raise CrackleError(f"cannot load {p}: it is a {type(geom).__name__}, not a triangle mesh")
    vertices = np.asarray(geom.vertices, dtype=np.float64)
    faces = np.asarray(geom.faces, dtype=np.int64)
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise CrackleError(f"cannot load {p}: faces are not triangles (shape {faces.shape})")
    if len(faces) == 0 or len(vertices) == 0:
        raise CrackleError(f"cannot load {p}: the mesh is empty (no triangles)")
    if not np.isfinite(vertices).all():
        raise CrackleError(f"cannot load {p}: vertex coordinates contain NaN or infinity")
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


def merge_duplicate_vertices(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merges vertices with exactly equal coordinates; kept vertices stay in first-occurrence
    order, unreferenced vertices are kept (the core reports them)."""
    _, first, inverse = np.unique(vertices, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    order = np.argsort(first, kind="stable")  # unique rows by first occurrence
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return vertices[np.sort(first)], rank[inverse][faces].astype(np.int64)


# --------------------------------------------------------------------------- atomic writes


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ""):
    """Yields a temporary path beside ``path`` (``.NAME.PID.tmp`` + ``suffix``, for writers that
    choose a format by extension); on success it replaces ``path``, on any error it is removed,
    so a reader never sees a half-written file."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp{suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write(path: str | os.PathLike, data: bytes | str) -> Path:
    """Writes ``data`` to ``path`` atomically (see :func:`atomic_path`)."""
    if isinstance(data, str):
        data = data.encode("utf-8")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
    return Path(path)


def remove_stale_temporaries(folder: Path) -> None:
    """Removes temporary files (``.NAME.PID.tmp*``) that a killed writer left in ``folder`` (and
    its ``frames/``): those whose process no longer runs."""
    for d in (folder, folder / "frames"):
        if not d.is_dir():
            continue
        for p in d.glob(".*.tmp*"):
            parts = p.name.split(".")
            try:
                pid = int(parts[parts.index("tmp") - 1])
            except (ValueError, IndexError):
                continue
            if pid == os.getpid():
                continue
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                p.unlink(missing_ok=True)
            except OSError:
                pass


# --------------------------------------------------------------------------- PLY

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
    v = np.asarray(result["vertices"], dtype="<f8").reshape(-1, 3)
    origin = np.asarray(result["origin"]).reshape(-1)
    f = np.asarray(result["faces"]).reshape(-1, 3)
    stress = np.asarray(result["face_stress"], dtype="<f8").reshape(-1, 6)
    sides = np.asarray(result["crack_sides"]).reshape(-1, 4)
    if len(origin) != len(v) or len(stress) != len(f):
        raise CrackleError(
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
    return header.encode("ascii") + vert.tobytes() + face.tobytes() + edge.tobytes()


def write_ply(path: str | os.PathLike, result: Mapping[str, Any]) -> Path:
    return atomic_write(path, ply_bytes(result))


def read_ply(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Reads a binary little-endian PLY into {element: structured array}. List properties must
    have the same length in every row (true of what :func:`write_ply` writes)."""
    data = Path(path).read_bytes()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise CrackleError(f"{path} is not a PLY file")
    lines = data[:end].decode("ascii").splitlines()
    if "format binary_little_endian 1.0" not in lines:
        raise CrackleError(f"{path}: only binary_little_endian PLY is supported")
    elements: list[tuple[str, int, list]] = []
    for line in lines:
        words = line.split()
        if words[:1] == ["element"]:
            elements.append((words[1], int(words[2]), []))
        elif words[:1] == ["property"]:
            elements[-1][2].append(words[1:])
    pos = end + len(b"end_header\n")
    out = {}
    for name, count, props in elements:
        fields = []
        for prop in props:
            if prop[0] == "list":
                n = int(np.frombuffer(data, dtype=_PLY_TYPES[prop[1]], count=1, offset=pos)[0]) if count else 0
                fields += [(prop[3] + "_count", _PLY_TYPES[prop[1]]), (prop[3], _PLY_TYPES[prop[2]], (n,))]
            else:
                fields.append((prop[1], _PLY_TYPES[prop[0]]))
        dtype = np.dtype(fields)
        arr = np.frombuffer(data, dtype=dtype, count=count, offset=pos)
        for prop in props:
            if prop[0] == "list" and count and not (arr[prop[3] + "_count"] == arr[prop[3] + "_count"][0]).all():
                raise CrackleError(f"{path}: list property {prop[3]} has rows of different lengths")
        out[name] = arr
        pos += dtype.itemsize * count
    if pos != len(data):
        raise CrackleError(f"{path}: {len(data) - pos} bytes after the last element")
    return out


# --------------------------------------------------------------------------- JSON


def _round(a: Any, digits: int = 9) -> Any:
    """Nested lists of floats rounded to ``digits`` significant digits (-0.0 written as 0.0)."""
    a = np.asarray(a, dtype=np.float64)
    if not np.isfinite(a).all():
        raise CrackleError("refusing to write NaN or infinity to cracks.json")
    fmt = f"{{:.{digits}g}}".format
    flat = [float(fmt(x)) + 0.0 for x in a.ravel().tolist()]
    if a.ndim == 0:
        return flat[0]
    return np.array(flat, dtype=object).reshape(a.shape).tolist()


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
    }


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
        "seconds": {k: round(float(v), 6) for k, v in seconds.items()},
    }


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


# --------------------------------------------------------------------------- the folder


def save(out_dir: str | os.PathLike, result: Mapping[str, Any], config: Mapping[str, Any], seed: int,
         mesh: str, seconds: Mapping[str, float] | None = None, curl: bool = False,
         obj: bool = False) -> dict[str, Path]:
    """Writes the output folder; returns {file name: path}. ``seconds`` are the timings known
    so far (phases and, if present, ``total`` so far); the time spent writing is added as
    ``output`` and to ``total``. cracked.ply is the shading split of the result with its crack
    distance and glaze falloff (crackle.post); ``curl`` adds curled.* and underlayer.*, ``obj``
    an OBJ of each mesh; a result with ``frames`` (Simulation.run(frames=K)) adds the animation."""
    from crackle import crackmap, export, post

    t0 = time.perf_counter()
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CrackleError(f"cannot create output folder {out}: {exc.strerror or exc}") from None
    if not out.is_dir():
        raise CrackleError(f"output path {out} is not a folder")
    remove_stale_temporaries(out)
    shaded = post.shaded(result, config)
    paths = {
        "cracked.ply": write_ply(out / "cracked.ply", shaded),
        "cracks.json": write_cracks_json(out / "cracks.json", shaded),
        "params.toml": write_params_toml(out / "params.toml", config, seed, mesh, result.get("scale")),
        "crackmap.png": crackmap.write(out / "crackmap.png", result),
    }
    paths.update(export.write_post(out, shaded, config, z_up=str(mesh).startswith("builtin:"), curl=curl, obj=obj))
    if getattr(result, "frames", None):
        from crackle import animation

        paths.update(animation.write(out, result.frames, config))
    result = shaded  # summary counts describe the files
    secs = dict(seconds or {})
    spent = time.perf_counter() - t0
    secs["output"] = spent
    secs["total"] = secs.get("total", 0.0) + spent
    paths["summary.json"] = write_summary_json(out / "summary.json", result, config, seed, mesh, secs)
    return paths

