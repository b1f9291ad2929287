"""Texture maps for game engines: ``crackle textures DIR --size N [--bits 8|16]``.

Writes into the output folder (or ``--out``):

| file | content |
|---|---|
| ``crack_mask.png``   | grey: 1 (white) on a crack, 0 elsewhere, antialiased |
| ``crack_height.png`` | grey: 1 on the surface, 0 at the deepest point of a crack |
| ``crack_normal.png`` | RGB tangent-space normal map of that height (OpenGL convention: green = +v) |
| ``textures.json``    | size, bits, texel size and crack depth in input units, UV source |

The maps are baked through the input mesh's texture coordinates (the mesh that ``params.toml``
names, loaded again; each cracked triangle takes the UVs of the input triangle under its
centre), or top-down for planar meshes without UVs: u along x, v along y, the longer side of the
bounding box spanning [0, 1] (the crackmap.png framing, without its margin).

Crack geometry comes from the widening (``widened.ply``): a crack is as wide as the gap between
the copies of its nodes (at least 1.5 texels, so that every crack shows), and its profile is a
smooth trough, height = sin²(π/2 · d/half-width) inside and 1 outside, d the distance to the
crack line; the trough's depth is ``crack_depth`` mean edges (as the side walls). A texel's
distance to its crack is exact to the segment found by a Euclidean distance transform over the
rasterised cracks.
"""

from __future__ import annotations

import json
import os
import struct
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from crackle.base.errors import CrackleError
from crackle.base.files import atomic_write
from crackle.base.geometry import barycentric, face_areas, is_planar  # noqa: F401
from crackle.mesh.read import load
from crackle.outputs import post
from crackle.outputs.crackmap import projection
from crackle.outputs.ply import read_ply

MIN_WIDTH_TEXELS = 1.5


#: zlib level of the maps: 2 writes a 2048² map about 3× faster than the default 6, for files
#: about a tenth larger (measured on mud, issue 13)
PNG_LEVEL = 2


def png_bytes(a: np.ndarray, bits: int = 8, level: int = PNG_LEVEL) -> bytes:
    """PNG of an (H, W) grey or (H, W, 3) RGB image of floats in [0, 1] (or of integers already
    quantised to ``bits``: uint8 for 8, uint16 for 16), 8- or 16-bit, rows unfiltered. Quantised
    and compressed a block of rows at a time (small arrays: no fresh memory per temporary)."""
    if bits not in (8, 16):
        raise CrackleError(f"--bits must be 8 or 16, got {bits}")
    a = np.asarray(a)
    h, w = a.shape[:2]
    channels = 1 if a.ndim == 2 else a.shape[2]
    colour = {1: 0, 3: 2}[channels]
    top = (1 << bits) - 1
    row = w * channels * bits // 8
    ready = a.dtype == (np.uint8 if bits == 8 else np.uint16)
    ft = a.dtype if a.dtype in (np.float32, np.float64) else np.float64  # float32 maps stay float32
    comp = zlib.compressobj(level)
    parts = []
    step = max(1, (1 << 19) // max(row, 1))
    for r0 in range(0, h, step):
        block = a[r0:r0 + step]
        if ready:
            q = block
        else:
            x = np.multiply(block, top, dtype=ft)
            np.nan_to_num(x, copy=False, nan=0.0)
            np.clip(x, 0, top, out=x)
            q = np.rint(x, out=x)
        q = q.astype(">u2" if bits == 16 else "u1", copy=False).reshape(len(block), w * channels)
        raw = np.zeros((len(block), row + 1), np.uint8)  # filter byte 0: none
        raw[:, 1:] = q.view(np.uint8).reshape(len(block), row)
        parts.append(comp.compress(raw.data))
    parts.append(comp.flush())

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, bits, colour, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", b"".join(parts)) + chunk(b"IEND", b"")


# --------------------------------------------------------------------------- UVs


def planar_uv(points: np.ndarray, frame_points: np.ndarray) -> np.ndarray:
    """Top-down UVs (module doc) of ``points``, framed by ``frame_points``."""
    both, _ = projection(np.concatenate([frame_points, points]))
    ref, p = both[: len(frame_points)], both[len(frame_points):]
    lo, hi = ref.min(axis=0), ref.max(axis=0)
    return (p - lo) / max(float((hi - lo).max()), 1e-300)


def source_uv(path: str, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray | None:
    """(F, 3, 2) per-corner UVs of the cracked faces from the input mesh's own UVs (loaded
    again from its source, ``?remesh`` included, by :func:`crackle.mesh.read.load`), or None when it
    has none. Each cracked face takes the input triangle nearest its centre and interpolates
    that triangle's corner UVs barycentrically."""
    from scipy.spatial import cKDTree

    try:
        mesh = load(path)
    except (CrackleError, OSError):
        return None
    if getattr(mesh, "corner_uv", None) is None:
        return None
    tv = np.asarray(mesh.vertices, dtype=np.float64)
    tf = np.asarray(mesh.faces, dtype=np.int64)
    tuv = np.asarray(mesh.corner_uv, dtype=np.float64).reshape(len(tf), 3, 2)
    tri = tv[tf]  # (M, 3, 3)
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    c = v[f].mean(axis=1)
    k = min(8, len(tf))
    _, cand = cKDTree(tri.mean(axis=1)).query(c, k=k)
    cand = cand.reshape(len(c), k)

    def bary(p: np.ndarray, t: np.ndarray) -> np.ndarray:
        a, b, cc = t[..., 0, :], t[..., 1, :], t[..., 2, :]
        v0, v1, v2 = b - a, cc - a, p - a
        d00 = np.einsum("...i,...i", v0, v0)
        d01 = np.einsum("...i,...i", v0, v1)
        d11 = np.einsum("...i,...i", v1, v1)
        d20 = np.einsum("...i,...i", v2, v0)
        d21 = np.einsum("...i,...i", v2, v1)
        den = np.where(np.abs(d00 * d11 - d01 * d01) > 1e-300, d00 * d11 - d01 * d01, 1e-300)
        lv = (d11 * d20 - d01 * d21) / den
        lw = (d00 * d21 - d01 * d20) / den
        return np.stack([1 - lv - lw, lv, lw], axis=-1)

    lam = bary(c[:, None, :], tri[cand])  # (F, k, 3)
    inside = np.clip(lam, 0, 1)
    inside /= np.maximum(inside.sum(axis=-1, keepdims=True), 1e-300)
    closest = np.einsum("fkj,fkjd->fkd", inside, tri[cand])
    best = cand[np.arange(len(c)), np.argmin(np.linalg.norm(closest - c[:, None, :], axis=-1), axis=1)]
    lam_c = bary(v[f], tri[best][:, None, :, :])  # (F, 3 corners, 3)
    return np.einsum("fcj,fjd->fcd", lam_c, tuv[best])


# --------------------------------------------------------------------------- baking


def _segments_uv(faces: np.ndarray, corner_uv: np.ndarray, sides: np.ndarray, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """(S, 2, 2) UVs of each crack side's ends, taken from the face it borders, and the side index."""
    f = np.asarray(faces, dtype=np.int64)
    he_a = f.reshape(-1)
    he_b = f[:, [1, 2, 0]].reshape(-1)
    key = he_a * nv + he_b
    order = np.argsort(key)
    skey = key[order]
    out = np.zeros((len(sides), 2, 2))
    ok = np.zeros(len(sides), bool)
    for a, b, flip in ((sides[:, 0], sides[:, 1], False), (sides[:, 1], sides[:, 0], True)):
        q = a * nv + b
        pos = np.minimum(np.searchsorted(skey, q), len(skey) - 1)
        hit = (skey[pos] == q) & ~ok
        he = order[pos[hit]]
        fi, ci = he // 3, he % 3
        ua, ub = corner_uv[fi, ci], corner_uv[fi, (ci + 1) % 3]
        out[hit] = np.stack([ub, ua] if flip else [ua, ub], axis=1)
        ok |= hit
    return out[ok], np.flatnonzero(ok)


def bake_arrays(vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray, sides: np.ndarray,
                corner_uv: np.ndarray, top: np.ndarray, depth: float, size: int) -> dict[str, Any]:
    """The maps as float arrays: {"mask", "height", "normal", "texel"} (module doc). ``top``:
    widened positions of the vertex copies (their gaps give the crack widths)."""
    from PIL import Image, ImageDraw
    from scipy import ndimage

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    sides = np.asarray(sides, dtype=np.int64).reshape(-1, 4)
    origin = np.asarray(origin, dtype=np.int64)
    n = int(size)
    if n < 4 or n > 16384:
        raise CrackleError(f"--size must be between 4 and 16384, got {size}")
    # world length per texel: surface area over UV area
    area3 = face_areas(v, f).sum()
    e1, e2 = corner_uv[:, 1] - corner_uv[:, 0], corner_uv[:, 2] - corner_uv[:, 0]
    area2 = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()
    texel = float(np.sqrt(area3 / max(area2, 1e-300))) / n
    ones = {"mask": np.zeros((n, n)), "height": np.ones((n, n)), "normal": np.tile([0.5, 0.5, 1.0], (n, n, 1)),
            "texel": texel}
    if len(sides) == 0:
        return ones
    # the gap at each crack node: the widest spread of its copies' widened positions
    cv = np.unique(sides[:, :2])
    o = origin[cv]
    order = np.argsort(o, kind="stable")
    cv, o = cv[order], o[order]
    uo, start = np.unique(o, return_index=True)
    lo_b = np.minimum.reduceat(top[cv], start, axis=0)
    hi_b = np.maximum.reduceat(top[cv], start, axis=0)
    gap_node = np.linalg.norm(hi_b - lo_b, axis=1)
    gap_of = lambda verts: gap_node[np.searchsorted(uo, origin[verts])]  # noqa: E731
    seg_uv, seg_idx = _segments_uv(f, corner_uv, sides, len(v))
    width = 0.5 * (gap_of(sides[seg_idx, 0]) + gap_of(sides[seg_idx, 1]))
    half_px = np.maximum(0.5 * width / texel, 0.5 * MIN_WIDTH_TEXELS)
    # pixel coordinates: u right, v up (row 0 at v = 1); pixel centres at +0.5
    pp = np.stack([seg_uv[..., 0] * n, (1.0 - seg_uv[..., 1]) * n], axis=-1)
    label = Image.new("I", (n, n), 0)
    d = ImageDraw.Draw(label)
    for k, (a, b) in enumerate(pp.tolist()):
        d.line([(a[0] - 0.5, a[1] - 0.5), (b[0] - 0.5, b[1] - 0.5)], fill=k + 1, width=1)
    lab = np.asarray(label, dtype=np.int64)
    if not lab.any():
        return ones
    _, (iy, ix) = ndimage.distance_transform_edt(lab == 0, return_indices=True)
    seg = lab[iy, ix] - 1
    yy, xx = np.mgrid[0:n, 0:n]
    p = np.stack([xx + 0.5, yy + 0.5], axis=-1).astype(np.float64)
    a, b = pp[seg, 0], pp[seg, 1]
    ab = b - a
    t = np.clip(np.einsum("...i,...i", p - a, ab) / np.maximum(np.einsum("...i,...i", ab, ab), 1e-300), 0, 1)
    dist = np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)  # texels
    hw = half_px[seg]
    mask = np.clip(hw - dist + 0.5, 0.0, 1.0)
    x = np.clip(dist / hw, 0.0, 1.0)
    height = np.sin(0.5 * np.pi * x) ** 2
    # normal from the height field in input units: H = −depth · (1 − height)
    hgt = -depth * (1.0 - height)
    gy, gx = np.gradient(hgt, texel)  # rows grow downward: dH/dv = −gy
    nrm = np.stack([-gx, gy, np.ones_like(gx)], axis=-1)
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    return {"mask": mask, "height": height, "normal": 0.5 * (nrm + 1.0), "texel": texel}


def bake(folder: str | os.PathLike, size: int = 1024, bits: int = 8, out_dir: str | os.PathLike | None = None,
         normal_convention: str = "gl", material: bool = False) -> dict[str, Path]:
    """Bakes the maps of an output folder (module doc); returns {file name: path}. A tile's
    folder (``builtin:tile``: cracks.json has a period) gets the seamless set of
    :mod:`crackle.outputs.seamless`. ``normal_convention``: gl (+v green) or dx (−v green);
    ``material``: also the material files (:mod:`crackle.outputs.material`)."""
    import tomllib

    folder = Path(folder)
    if bits not in (8, 16):
        raise CrackleError(f"--bits must be 8 or 16, got {bits}")
    if normal_convention not in ("gl", "dx"):
        raise CrackleError(f"--normal-convention must be gl or dx, got {normal_convention!r}")
    if not (folder / "cracked.ply").is_file():
        raise CrackleError(f"{folder} is not a crackle output folder (no cracked.ply)")
    period = None
    if (folder / "cracks.json").is_file():
        period = json.loads((folder / "cracks.json").read_text()).get("period")
    if period is not None:
        return _bake_tile(folder, period, size, bits, out_dir, normal_convention, material)
    config = tomllib.loads((folder / "params.toml").read_text()) if (folder / "params.toml").is_file() else {}
    v, f, sides, origin, top = _folder_mesh(folder)
    mesh = str(config.get("mesh", ""))
    corner_uv, uv_source = None, ""
    if mesh and not mesh.startswith("builtin:") and Path(mesh.split("?")[0]).is_file():
        corner_uv = source_uv(mesh, v, f)
        uv_source = f"uv of {mesh}" if corner_uv is not None else ""
    if corner_uv is None:
        if not is_planar(v):
            raise CrackleError("textures need the mesh's UVs (this mesh has none) or a planar mesh")
        corner_uv = planar_uv(v, v)[f]
        uv_source = "top-down (planar)"
    scale = float(config.get("scale", 0.0) or 0.0)
    me = post.mean_edge({"vertices": v, "faces": f, "scale": scale})
    depth = float(config.get("params", {}).get("crack_depth", 0.5)) * me
    maps = bake_arrays(v, f, origin, sides, corner_uv, top, depth, size)
    out = Path(out_dir) if out_dir is not None else folder
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "crack_mask.png": atomic_write(out / "crack_mask.png", png_bytes(maps["mask"], bits)),
        "crack_height.png": atomic_write(out / "crack_height.png", png_bytes(maps["height"], bits)),
        "crack_normal.png": atomic_write(out / "crack_normal.png", png_bytes(maps["normal"], bits)),
    }
    if normal_convention == "dx":
        paths["crack_normal.png"] = atomic_write(out / "crack_normal.png", png_bytes(
            maps["normal"] * np.array([1.0, -1.0, 1.0]) + np.array([0.0, 1.0, 0.0]), bits))
    meta = {"size": int(size), "bits": int(bits), "uv": uv_source, "texel": maps["texel"], "depth": depth,
            "normal_convention": _CONVENTIONS[normal_convention],
            "height": "1 = surface, 0 = crack_depth below it"}
    paths["textures.json"] = atomic_write(out / "textures.json", json.dumps(meta, indent=2) + "\n")
    if material:
        from crackle.outputs import material as _material

        paths.update(_material.write(out, maps["mask"], png_bytes, bits))
    return paths


_CONVENTIONS = {"gl": "OpenGL (+v green), tangent space = (u, v, surface normal)",
                "dx": "DirectX (-v green), tangent space = (u, v, surface normal)"}


def _bake_tile(folder: Path, period, size: int, bits: int, out_dir, normal_convention: str,
               material: bool) -> dict[str, Path]:
    """The seamless set of a tile's folder (crackle.outputs.seamless)."""
    import tomllib

    from crackle.outputs import seamless

    config = tomllib.loads((folder / "params.toml").read_text()) if (folder / "params.toml").is_file() else {}
    v, f, sides, origin, top = _folder_mesh(folder)
    scale = float(config.get("scale", 0.0) or 0.0)
    me = post.mean_edge({"vertices": v, "faces": f, "scale": scale})
    depth = float(config.get("params", {}).get("crack_depth", 0.5)) * me
    seed = int(config.get("seed", 0) or 0)
    maps = seamless.bake_periodic(v, origin, sides, top, tuple(period), depth, size, normal_convention, seed=seed,
                                  bits=bits)
    out = Path(out_dir) if out_dir is not None else folder
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name in ("mask", "height", "normal", "distance", "cells"):
        paths[f"crack_{name}.png"] = atomic_write(out / f"crack_{name}.png", png_bytes(maps[name], bits))
    tile = maps["tile"] if bits == 8 else np.rint(maps["tile"] * (255 / 65535)).astype(np.uint8)
    paths["tile.png"] = atomic_write(out / "tile.png", png_bytes(tile, 8))
    H, W = maps["shape"]
    meta = {"size": int(size), "width": int(W), "height_px": int(H), "bits": int(bits),
            "uv": "periodic: u along x, v along y over one period, u = 0 and v = 1 at seams.origin",
            "period": [float(x) for x in period],
            "seamless": True, "texel": maps["texel"], "depth": depth,
            "normal_convention": _CONVENTIONS[normal_convention],
            "height": "1 = surface, 0 = crack_depth below it",
            "distance_range": maps["distance_range"],
            "distance": "distance to the nearest crack edge / distance_range (input units), 1 beyond",
            "cells": f"{maps.get('plates', 0)} plates, one random colour each",
            "seams": {**maps["seams"], **{name: seamless.seam_figures(maps[name])
                                          for name in ("mask", "height", "normal", "distance", "cells")}}}
    paths["textures.json"] = atomic_write(out / "textures.json", json.dumps(meta, indent=2) + "\n")
    if material:
        from crackle.outputs import material as _material

        paths.update(_material.write(out, maps["mask"], png_bytes, bits))
    return paths


def _folder_mesh(folder: Path):
    """(vertices, faces, crack sides, origins, widened positions of the same vertices) of an
    output folder's cracked.ply (and widened.ply, when there is one)."""
    ply = read_ply(folder / "cracked.ply")
    vx = ply["vertex"]
    v = np.c_[vx["x"], vx["y"], vx["z"]].astype(np.float64)
    f = np.asarray(ply["face"]["vertex_indices"], dtype=np.int64)
    e = ply["crack_edge"]
    sides = np.c_[e["vertex1"], e["vertex2"], e["set"], e["iteration"]].astype(np.int64)
    origin = np.asarray(vx["origin"], dtype=np.int64)
    top = v
    if (folder / "widened.ply").is_file():
        w = read_ply(folder / "widened.ply")["vertex"]
        top = np.c_[w["x"], w["y"], w["z"]][: len(v)].astype(np.float64)
    return v, f, sides, origin, top


def read_png(path: str | os.PathLike) -> np.ndarray:
    """A PNG as floats in [0, 1]: exact for what :func:`png_bytes` writes (8/16-bit grey or RGB,
    no filtering), through Pillow otherwise."""
    data = Path(path).read_bytes()
    pos, idat, hdr = 8, b"", None
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        tag, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + length]
        if tag == b"IHDR":
            hdr = struct.unpack(">IIBBBBB", body)
        elif tag == b"IDAT":
            idat += body
        pos += 12 + length
    w, h, bits, colour = hdr[:4] if hdr else (0, 0, 0, -1)
    channels = {0: 1, 2: 3}.get(colour)
    raw = zlib.decompress(idat) if idat else b""
    row = w * (channels or 1) * bits // 8 + 1 if channels else 0
    if channels and bits in (8, 16) and len(raw) == row * h and all(raw[r * row] == 0 for r in range(h)):
        body = np.frombuffer(raw, np.uint8).reshape(h, row)[:, 1:]
        q = body.copy().view(">u2" if bits == 16 else "u1").astype(np.float64) / ((1 << bits) - 1)
        return q.reshape(h, w) if channels == 1 else q.reshape(h, w, 3)
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB" if im.mode not in ("L", "I;16", "I") else im.mode), dtype=np.float64) / (
            65535.0 if im.mode.startswith("I") else 255.0)
