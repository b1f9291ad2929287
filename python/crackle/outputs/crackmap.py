"""crackmap.png: the crack network drawn flat (a file of the output folder, crackle.outputs.folder).

Planar meshes are drawn top-down (orthographic along their normal; a mesh in a plane z = const
is drawn with x to the right and y up); other meshes are projected orthographically along
their smallest principal axis. Crack edges black, the surface's boundary loops thin grey,
white background, antialiased by drawing at twice the size and downsampling.
"""

from __future__ import annotations

import io as _io
import os
from typing import Any, Mapping

import numpy as np

from crackle.base.files import atomic_write
from crackle.base.geometry import plane_frame

SIZE = 1024  # pixels on the long side
SUPERSAMPLE = 2


def projection(points: np.ndarray) -> tuple[np.ndarray, bool]:
    """(2D coordinates, planar?) for (N, 3) points. For points in a plane z = const the axes are
    x and y; otherwise the two largest principal axes (signs fixed so the result is stable)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    planar, axes, centre = plane_frame(p)
    if np.array_equal(axes, np.eye(3)):  # a plane z = const (or no points): x and y as they are
        return p[:, :2].copy(), planar
    return (p - centre) @ axes[:2].T, planar


def _gray(result: Mapping[str, Any], size: int = SIZE) -> np.ndarray:
    """The crack map as an (h, w) uint8 array: drawn at SUPERSAMPLE× the size, then downsampled
    (Lanczos, antialiasing)."""
    from PIL import Image, ImageDraw

    nodes = np.asarray(result["nodes"], dtype=np.float64).reshape(-1, 3)
    edges = np.asarray(result["edges"], dtype=np.int64).reshape(-1, 4)
    uv, _ = projection(nodes if len(nodes) else np.asarray(result["vertices"]).reshape(-1, 3))
    if len(uv) == 0:
        return np.full((size, size), 255, dtype=np.uint8)
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    span = np.maximum(hi - lo, 1e-12)
    big = size * SUPERSAMPLE
    margin = 0.02 * big
    k = (big - 2 * margin) / span.max()
    w = max(1, int(round(span[0] * k + 2 * margin)))
    h = max(1, int(round(span[1] * k + 2 * margin)))
    # image y grows downward: flip so +y is up
    px = np.empty_like(uv)
    px[:, 0] = margin + (uv[:, 0] - lo[0]) * k
    px[:, 1] = h - (margin + (uv[:, 1] - lo[1]) * k)
    img = Image.new("L", (w, h), 255)
    d = ImageDraw.Draw(img)
    outline_w = max(1, SUPERSAMPLE)
    for loop in result["outline"]:
        ids = np.asarray(loop, dtype=np.int64)
        if len(ids) >= 2:
            pts = [tuple(q) for q in px[np.r_[ids, ids[:1]]].tolist()]
            d.line(pts, fill=150, width=outline_w)
    crack_w = max(1, int(round(1.5 * SUPERSAMPLE)))
    line = d.line
    ends = px[edges[:, 1]]
    if result.get("period") is not None and len(edges):  # a tile: each edge at its true length
        from crackle.base.geometry import network_segments

        seg = network_segments(result)
        ends = ends + (seg[:, 1, :2] - nodes[edges[:, 1], :2]) * np.array([k, -k])
    for x0, y0, x1, y1 in np.c_[px[edges[:, 0]], ends].tolist():
        line([(x0, y0), (x1, y1)], fill=0, width=crack_w)
    # Lanczos (a box filter, Image.reduce, is 30x faster but greys the 1.5-pixel lines: the
    # texture-mask test's dark pixels no longer cover the cracks)
    small = img.resize((max(1, w // SUPERSAMPLE), max(1, h // SUPERSAMPLE)), Image.LANCZOS)
    return np.asarray(small, dtype=np.uint8)


def draw(result: Mapping[str, Any], size: int = SIZE):
    """The crack map of a result as a PIL image (RGB)."""
    from PIL import Image

    return Image.fromarray(_gray(result, size), mode="L").convert("RGB")


def _png_rgb(gray: np.ndarray) -> bytes:
    """An 8-bit RGB PNG of a grey (h, w) array (rows unfiltered, zlib level 3): 3-5× faster
    than PIL's encoder on a crack map, and smaller."""
    import struct
    import zlib

    h, w = gray.shape
    raw = np.empty((h, 1 + 3 * w), dtype=np.uint8)
    raw[:, 0] = 0  # filter type 0 (none) on every row
    raw[:, 1:].reshape(h, w, 3)[...] = gray[:, :, None]  # R = G = B, without np.repeat's temporary

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw.tobytes(), 3))
            + chunk(b"IEND", b""))


def png_bytes(result: Mapping[str, Any], size: int = SIZE) -> bytes:
    return _png_rgb(_gray(result, size))


def write(path: str | os.PathLike, result: Mapping[str, Any], size: int = SIZE):
    return atomic_write(path, png_bytes(result, size))
