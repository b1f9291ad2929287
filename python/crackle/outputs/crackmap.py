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


def draw(result: Mapping[str, Any], size: int = SIZE):
    """The crack map of a result as a PIL image (RGB)."""
    from PIL import Image, ImageDraw

    nodes = np.asarray(result["nodes"], dtype=np.float64).reshape(-1, 3)
    edges = np.asarray(result["edges"], dtype=np.int64).reshape(-1, 4)
    uv, _ = projection(nodes if len(nodes) else np.asarray(result["vertices"]).reshape(-1, 3))
    if len(uv) == 0:
        return Image.new("RGB", (size, size), "white")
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
    if result.get("period") is not None and len(edges):  # a tile: each edge at its true length
        from crackle.base.geometry import network_segments

        seg = network_segments(result)
        step = px[edges[:, 1]] + (seg[:, 1, :2] - nodes[edges[:, 1], :2]) * np.array([k, -k])
        for i, q in zip(edges[:, 0].tolist(), step.tolist()):
            d.line([tuple(px[i]), tuple(q)], fill=0, width=crack_w)
    else:
        for i, j in edges[:, :2].tolist():
            d.line([tuple(px[i]), tuple(px[j])], fill=0, width=crack_w)
    small = img.resize((max(1, w // SUPERSAMPLE), max(1, h // SUPERSAMPLE)), Image.LANCZOS)
    return small.convert("RGB")


def png_bytes(result: Mapping[str, Any], size: int = SIZE) -> bytes:
    buf = _io.BytesIO()
    draw(result, size).save(buf, format="PNG", optimize=False)
    return buf.getvalue()


def write(path: str | os.PathLike, result: Mapping[str, Any], size: int = SIZE):
    return atomic_write(path, png_bytes(result, size))
