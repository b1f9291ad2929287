"""Mesh files for other tools: glTF binary (.glb), OBJ and attribute PLY.

- :func:`glb_bytes` writes one glTF 2.0 binary with one node per part (e.g. a surface and its
  crack walls), each with positions (float32), smooth normals, vertex colours (COLOR_0, RGBA
  unsigned bytes) and application-specific attributes (``_CRACK_DISTANCE``, ``_GLAZE``,
  ``_ORIGIN``, float32 as glTF requires for custom attributes). Vertex coordinates are the
  input's; the file is always y up as glTF requires: a mesh whose up axis
  (:mod:`crackle.outputs.axes`, ``--up``) is z (the built-ins, by default) or x gets a root-node
  rotation to y up, so that a ground plane lies flat in viewers; a y-up file (OBJ, PLY, glTF
  by default) needs none.
- :func:`ply_mesh_bytes` writes a binary little-endian PLY with any per-vertex and per-face
  properties (``widened.ply`` and friends).
- :func:`obj_bytes` writes positions and triangles (``g`` groups per part), exact to the double.

Bytes depend only on the data (no timestamps), like every writer of the output folder.
"""

from __future__ import annotations

import io as _io
import json
import struct
from typing import Any, Mapping, Sequence

import numpy as np

from crackle.base.files import atomic_write, raw_bytes
from crackle.base.geometry import face_normals, vertex_normals
from crackle.base.threads import Beside
from crackle.base.version import __version__
from crackle.outputs import axes, looks, post

#: glTF component types
_FLOAT, _UBYTE, _UINT = 5126, 5121, 5125
#: root rotation taking z-up to glTF's y-up: −90° about x (quaternion x y z w)
Z_UP_TO_Y_UP = [-(0.5 ** 0.5), 0.0, 0.0, 0.5 ** 0.5]


def part(name: str, vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray | None = None,
         attributes: Mapping[str, np.ndarray] | None = None, material: Mapping[str, Any] | None = None,
         normals: np.ndarray | None = None, compact: bool = True, face_cross: np.ndarray | None = None) -> dict[str, Any]:
    """One mesh of a GLB/OBJ: the vertices ``faces`` uses (``compact``: unused ones dropped and
    faces renumbered), per-vertex colours (float [0, 1] RGB(A) or uint8) and attributes.
    ``face_cross``: the faces' ``face_normals(vertices, faces, unit=False)`` where the caller has
    them (the smooth normals from them: the same bits, as the compaction moves no coordinate)."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    keep = np.arange(len(v))
    if compact and len(f):
        used = np.zeros(len(v), dtype=bool)
        used[f.ravel()] = True
        keep = np.flatnonzero(used)  # np.unique(f), without the sort
        if len(keep) == len(v):  # every vertex used: the renumbering is the identity, no copies (#16)
            keep = slice(None)
        else:
            remap = np.full(len(v), -1, dtype=np.int64)
            remap[keep] = np.arange(len(keep))
            f = remap[f]
    elif compact:
        keep = keep[:0]
    out: dict[str, Any] = {"name": name, "vertices": v[keep], "faces": f,
                           "material": dict(material or {}), "attributes": {}}
    out["normals"] = (vertex_normals(v[keep], f, face_cross) if normals is None
                      else np.asarray(normals, dtype=np.float64).reshape(-1, 3)[keep])
    if colors is not None:
        c = np.asarray(colors)[keep]  # the kept rows only: each row converts alone
        if c.dtype != np.uint8:
            c = np.round(np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0) * 255.0).astype(np.uint8)
        if c.shape[1] == 3:
            rgba = np.empty((len(c), 4), dtype=np.uint8)
            rgba[:, :3] = c
            rgba[:, 3] = 255
            c = rgba
        out["colors"] = c
    for key, val in (attributes or {}).items():
        out["attributes"][key] = np.asarray(val, dtype=np.float64).reshape(len(v), -1)[keep]
    return out


def _pad(b: bytes, fill: bytes) -> bytes:
    return b + fill * (-len(b) % 4)


def glb_bytes(parts: Sequence[Mapping[str, Any]], z_up: bool = False, up: str | None = None) -> bytes:
    """A glTF 2.0 binary of ``parts`` (see :func:`part`), y up: ``up`` is the parts' up axis
    (x, y or z; without it z with ``z_up``, else y), rotated to y at the root node."""
    return b"".join(glb_pieces(parts, z_up=z_up, up=up))


def glb_pieces(parts: Sequence[Mapping[str, Any]], z_up: bool = False, up: str | None = None) -> list:
    """:func:`glb_bytes` as pieces (headers, JSON, each array's buffer, padding) for
    ``atomic_write``: the file written without assembling it in memory (issue #16)."""
    blob: list = []  # the binary chunk's pieces
    size = 0  # their length
    views, accessors, meshes, nodes, materials = [], [], [], [], []

    def add(arr: np.ndarray, ctype: int, kind: str, target: int | None, minmax: bool = False,
            normalized: bool = False) -> int:
        nonlocal size
        data = raw_bytes(arr)
        if size % 4:
            blob.append(b"\0" * (-size % 4))
            size += -size % 4
        view = {"buffer": 0, "byteOffset": size, "byteLength": data.nbytes}
        if target is not None:
            view["target"] = target
        views.append(view)
        blob.append(data)
        size += data.nbytes
        acc = {"bufferView": len(views) - 1, "componentType": ctype, "count": int(arr.shape[0]), "type": kind}
        if normalized:
            acc["normalized"] = True
        if minmax and len(arr):
            acc["min"] = [float(x) for x in arr.min(axis=0)]
            acc["max"] = [float(x) for x in arr.max(axis=0)]
        accessors.append(acc)
        return len(accessors) - 1

    for p in parts:
        if len(p["faces"]) == 0:
            continue
        v = np.asarray(p["vertices"], dtype="<f4")
        attrs = {"POSITION": add(v, _FLOAT, "VEC3", 34962, minmax=True)}
        if p.get("normals") is not None:
            attrs["NORMAL"] = add(np.asarray(p["normals"], dtype="<f4"), _FLOAT, "VEC3", 34962)
        if p.get("colors") is not None:
            attrs["COLOR_0"] = add(np.asarray(p["colors"], dtype=np.uint8), _UBYTE, "VEC4", 34962, normalized=True)
        for key, val in p.get("attributes", {}).items():
            val = np.asarray(val, dtype="<f4")
            kind = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}[val.shape[1]]
            attrs[key if key.startswith("_") else "_" + key.upper()] = add(val if val.shape[1] > 1 else val[:, 0],
                                                                           _FLOAT, kind, 34962)
        idx = add(np.asarray(p["faces"], dtype="<u4").reshape(-1), _UINT, "SCALAR", 34963)
        prim = {"attributes": attrs, "indices": idx, "mode": 4}
        mat = p.get("material") or {}
        if mat:
            m = {"name": mat.get("name", p["name"]), "pbrMetallicRoughness": {
                "baseColorFactor": [float(x) for x in mat.get("base_color", (1.0, 1.0, 1.0, 1.0))],
                "metallicFactor": float(mat.get("metallic", 0.0)),
                "roughnessFactor": float(mat.get("roughness", 0.8))}}
            if mat.get("double_sided", True):
                m["doubleSided"] = True
            if len(mat.get("base_color", ())) == 4 and float(mat["base_color"][3]) < 1.0:
                m["alphaMode"] = "BLEND"
            materials.append(m)
            prim["material"] = len(materials) - 1
        meshes.append({"name": p["name"], "primitives": [prim]})
        nodes.append({"name": p["name"], "mesh": len(meshes) - 1})
    root = {"name": "crackle", "children": list(range(len(nodes)))}
    rotation = axes.gltf_rotation(axes.check(up) or ("z" if z_up else "y"))
    if rotation is not None:
        root["rotation"] = rotation
    nodes.append(root)
    gltf: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": f"crackle {__version__}"},
        "scene": 0,
        "scenes": [{"nodes": [len(nodes) - 1]}],
        "nodes": nodes,
    }
    if meshes:
        gltf.update(meshes=meshes, accessors=accessors, bufferViews=views,
                    buffers=[{"byteLength": size + -size % 4}])
    if materials:
        gltf["materials"] = materials
    js = _pad(json.dumps(gltf, separators=(",", ":")).encode("utf-8"), b" ")
    chunks = [struct.pack("<II", len(js), 0x4E4F534A) + js]
    if meshes:
        padded = size + -size % 4
        chunks += [struct.pack("<II", padded, 0x004E4942)] + blob + [b"\0" * (padded - size)]
    total = 12 + sum(memoryview(c).nbytes for c in chunks)
    return [struct.pack("<III", 0x46546C67, 2, total)] + chunks


_PLY = {np.dtype("float64"): "double", np.dtype("float32"): "float", np.dtype("uint32"): "uint",
        np.dtype("int32"): "int", np.dtype("uint8"): "uchar", np.dtype("int64"): "int"}


def glb_up(path) -> str | None:
    """The up axis that a GLB written by :func:`glb_bytes` records (its root rotation): x, y
    or z; None when the file is missing or not crackle's."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(20)
            if len(head) < 20 or head[:4] != b"glTF":
                return None
            n, kind = struct.unpack("<II", head[12:20])
            gltf = json.loads(fh.read(n)) if kind == 0x4E4F534A else None
    except (OSError, ValueError):
        return None
    roots = [gltf["nodes"][i] for i in gltf.get("scenes", [{}])[0].get("nodes", [])] if gltf else []
    if not roots or roots[0].get("name") != "crackle":
        return None
    q = roots[0].get("rotation")
    for axis in axes.AXES:
        want = axes.gltf_rotation(axis)
        if (q is None and want is None) or (q is not None and want is not None and np.allclose(q, want, atol=1e-6)):
            return axis
    return None


def ply_mesh_bytes(vertices: np.ndarray, faces: np.ndarray, vertex_props: Mapping[str, np.ndarray] | None = None,
                   face_props: Mapping[str, np.ndarray] | None = None) -> bytes:
    """Binary little-endian PLY: vertex (x y z, then ``vertex_props``), face (vertex_indices,
    then ``face_props``). Property types follow the arrays' dtypes (double, float, uint, int, uchar)."""
    return b"".join(ply_mesh_pieces(vertices, faces, vertex_props, face_props))


def ply_mesh_pieces(vertices: np.ndarray, faces: np.ndarray, vertex_props: Mapping[str, np.ndarray] | None = None,
                    face_props: Mapping[str, np.ndarray] | None = None) -> list:
    """:func:`ply_mesh_bytes` as pieces (the header, then each element's table) for ``atomic_write``."""
    v = np.asarray(vertices, dtype="<f8").reshape(-1, 3)
    f = np.asarray(faces).reshape(-1, 3)

    def table(base: list, props: Mapping[str, np.ndarray], n: int):
        fields, cols = list(base), []
        for name, arr in (props or {}).items():
            arr = np.asarray(arr)
            dt = np.dtype("int32") if arr.dtype == np.int64 else arr.dtype.newbyteorder("=")
            if dt not in _PLY:
                raise ValueError(f"PLY property {name}: unsupported dtype {arr.dtype}")
            if len(arr) != n:
                raise ValueError(f"PLY property {name}: {len(arr)} values for {n} elements")
            fields.append((name, dt.newbyteorder("<")))
            cols.append((name, arr.astype(dt)))
        return fields, cols

    vf, vcols = table([("x", "<f8"), ("y", "<f8"), ("z", "<f8")], vertex_props or {}, len(v))
    ff, fcols = table([("n", "u1"), ("vertex_indices", "<u4", (3,))], face_props or {}, len(f))
    vert = np.empty(len(v), dtype=vf)
    vert["x"], vert["y"], vert["z"] = v[:, 0], v[:, 1], v[:, 2]
    for name, arr in vcols:
        vert[name] = arr
    face = np.empty(len(f), dtype=ff)
    face["n"] = 3
    face["vertex_indices"] = f
    for name, arr in fcols:
        face[name] = arr
    lines = ["ply", "format binary_little_endian 1.0", f"comment crackle {__version__}",
             f"element vertex {len(v)}", "property double x", "property double y", "property double z"]
    lines += [f"property {_PLY[np.dtype(t).newbyteorder('=')]} {n}" for n, t in vf[3:]]
    lines += [f"element face {len(f)}", "property list uchar uint vertex_indices"]
    lines += [f"property {_PLY[np.dtype(t).newbyteorder('=')]} {n}" for n, t in ff[2:]]
    header = "\n".join(lines + ["end_header"]) + "\n"
    return [header.encode("ascii"), raw_bytes(vert), raw_bytes(face)]


def obj_bytes(parts: Sequence[Mapping[str, Any]]) -> bytes:
    """Wavefront OBJ: ``v`` lines (17 significant digits: exact doubles) and ``f`` lines, one
    ``g`` group per part; parts share nothing (each carries its own vertices)."""
    buf = _io.StringIO()
    buf.write(f"# crackle {__version__}\n")
    base = 1
    for p in parts:
        v = np.asarray(p["vertices"], dtype=np.float64).reshape(-1, 3)
        f = np.asarray(p["faces"], dtype=np.int64).reshape(-1, 3)
        buf.write(f"g {p['name']}\n")
        if len(v):
            np.savetxt(buf, v, fmt="v %.17g %.17g %.17g")
        if len(f):
            np.savetxt(buf, f + base, fmt="f %d %d %d")
        base += len(v)
    return buf.getvalue().encode("ascii")


# --------------------------------------------------------------------------- the output folder's meshes


def _material(look: str, which: str) -> dict[str, Any]:
    lk = looks.get(look)
    base = (1.0, 1.0, 1.0, float(lk.get("alpha", 1.0)) if which == "surface" else 1.0)
    return {"name": f"{look}-{which}", "base_color": base, "roughness": lk["roughness"], "metallic": 0.0}


def _attrs(mesh: Mapping[str, Any]) -> dict[str, np.ndarray]:
    out = {"_ORIGIN": np.asarray(mesh["origin"], dtype=np.float64)}
    for key in ("crack_distance", "glaze"):
        if key in mesh:
            out["_" + key.upper()] = np.asarray(mesh[key], dtype=np.float64)
    return out


def layer_parts(mesh: Mapping[str, Any], look: str, name: str, colour: str = "surface",
                face_cross: np.ndarray | None = None) -> list[dict[str, Any]]:
    """GLB/OBJ parts of a post-processed mesh (``post.widen``/``post.curl`` dicts, or the shaded
    result, which has no walls): the surface, coloured by the glaze falloff (or plainly with
    ``colour`` = "under"), and its walls, shading from the wall colour at the top to the crack
    colour at the bottom. ``face_cross``: the mesh's face cross products (:func:`part`)."""
    lk = looks.get(look)
    v = np.asarray(mesh["vertices"], dtype=np.float64).reshape(-1, 3)
    f = np.asarray(mesh["faces"], dtype=np.int64).reshape(-1, 3)
    part_of = np.asarray(mesh.get("part", np.zeros(len(f), np.uint8)))
    if colour == "under":
        surf_col = np.tile(np.asarray(lk["under"]), (len(v), 1))
    else:
        surf_col = looks.surface_colors(look, mesh.get("glaze"), len(v))
    surface = part_of == 0
    whole = surface.all()
    parts = [part(f"{name}-surface", v, f if whole else f[surface], colors=surf_col, attributes=_attrs(mesh),
                  material=_material(look, "surface"),
                  face_cross=None if face_cross is None else face_cross if whole else face_cross[surface])]
    if (part_of == 1).any():
        n_top = int(mesh.get("n_top", len(v)))
        depth = np.array([0.0, 1.0])  # 0 at the top vertices, 1 at the bottoms: two colours
        pair = np.asarray(lk["wall"])[None, :] * (1 - depth[:, None]) + np.asarray(lk["crack"])[None, :] * depth[:, None]
        wall_col = pair[(np.arange(len(v)) >= n_top).view(np.uint8)]
        walls = part_of == 1
        parts.append(part(f"{name}-walls", v, f[walls], colors=wall_col, attributes=_attrs(mesh),
                          material=_material(look, "walls"), face_cross=None if face_cross is None else face_cross[walls]))
    return parts


def layer_ply_bytes(mesh: Mapping[str, Any]) -> bytes:
    """PLY of a post-processed mesh: vertex x y z origin [dx dy dz] [cx cy cz] [crack_distance
    glaze]; face vertex_indices part (0 surface, 1 wall)."""
    return b"".join(layer_ply_pieces(mesh))


def layer_ply_pieces(mesh: Mapping[str, Any]) -> list:
    """:func:`layer_ply_bytes` as pieces for ``atomic_write``."""
    vp: dict[str, np.ndarray] = {"origin": np.asarray(mesh["origin"], dtype=np.uint32)}
    for key, names in (("offset", ("dx", "dy", "dz")), ("curl", ("cx", "cy", "cz"))):
        if key in mesh:
            arr = np.asarray(mesh[key], dtype=np.float64)
            for i, n in enumerate(names):
                vp[n] = arr[:, i]
    for key in ("crack_distance", "glaze"):
        if key in mesh:
            vp[key] = np.asarray(mesh[key], dtype=np.float64)
    f = np.asarray(mesh["faces"])
    fp = {"part": np.asarray(mesh.get("part", np.zeros(len(f), np.uint8)), dtype=np.uint8)}
    return ply_mesh_pieces(mesh["vertices"], f, vp, fp)


def write_post(out, shaded: Mapping[str, Any], config: Mapping[str, Any], z_up: bool = False, curl: bool = False,
               obj: bool = False, up: str | None = None, on_ply=None, face_cross: np.ndarray | None = None) -> dict[str, Any]:
    """Writes cracked.glb, widened.ply/.glb, with ``curl`` curled.* and underlayer.*, with
    ``obj`` an OBJ of each; returns {file name: path}. ``up``: the mesh's up axis, GLBs being
    rotated from it to y (without it the configuration's ``up``, as ``crackle run --up`` sets
    it, else z with ``z_up``, else y). ``on_ply(name, path, vertices, faces, face_cross)`` is
    called as each PLY is written, with the arrays written and the faces' cross products (the
    output folder checks the mesh meanwhile). ``face_cross``: the shaded mesh's face cross
    products where the caller has them (its GLB's normals and the widening's untangling)."""
    from pathlib import Path

    out = Path(out)
    up = axes.check(up) or axes.check(config.get("up")) or ("z" if z_up else "y")
    look = looks.look_for(config)
    params = config.get("params", {})
    paths: dict[str, Any] = {}

    def write(stem: str, mesh: Mapping[str, Any] | None, parts_of) -> dict[str, Any]:
        """The layer's files; ``parts_of(face_cross)`` its GLB parts."""
        done: dict[str, Any] = {}
        cross = None
        if mesh is not None:
            done[f"{stem}.ply"] = atomic_write(out / f"{stem}.ply", layer_ply_pieces(mesh))
            # one product per face for the mesh check and the GLB's normals (#16)
            cross = face_normals(np.asarray(mesh["vertices"], dtype=np.float64).reshape(-1, 3),
                                 np.asarray(mesh["faces"]).reshape(-1, 3), unit=False)
            if on_ply is not None:
                on_ply(f"{stem}.ply", done[f"{stem}.ply"], mesh["vertices"], mesh["faces"], cross)
        parts = parts_of(cross)
        del cross
        done[f"{stem}.glb"] = atomic_write(out / f"{stem}.glb", glb_pieces(parts, z_up=z_up, up=up))
        if obj:
            done[f"{stem}.obj"] = atomic_write(out / f"{stem}.obj", obj_bytes(parts))
        return done

    # cracked.glb beside the widening (both mostly numpy, which releases the GIL); the shaded
    # mesh's cross products are held by the GLB's job (bound as a default) and the widening
    # only, not by this frame after it: they go once both are done (peak memory, #16)
    cracked = Beside(write, "cracked", None, lambda _, fc=face_cross: layer_parts(shaded, look, "cracked", face_cross=fc),
                     name="crackle-glb")
    try:
        widened = post.widen(shaded, params, face_cross=face_cross)
        face_cross = None
        later = write("widened", widened, lambda c: layer_parts(widened, look, "widened", face_cross=c))
        if curl:
            curled, under = post.curl(shaded, widened, params)
            later.update(write("curled", curled, lambda c: layer_parts(curled, look, "curled", face_cross=c)))
            later.update(write("underlayer", under, lambda c: layer_parts(under, look, "underlayer", colour="under",
                                                                            face_cross=c)))
        paths.update(cracked.result())
        paths.update(later)
    finally:
        cracked.wait()
    return paths
