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


def _drawing(result: Mapping[str, Any], size: int = SIZE):
    """The crack map drawn at SUPERSAMPLE× the size (a PIL "L" image), None for a result
    without points (a white map)."""
    from PIL import Image, ImageDraw

    nodes = np.asarray(result["nodes"], dtype=np.float64).reshape(-1, 3)
    edges = np.asarray(result["edges"], dtype=np.int64).reshape(-1, 4)
    uv, _ = projection(nodes if len(nodes) else np.asarray(result["vertices"]).reshape(-1, 3))
    if len(uv) == 0:
        return None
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
    ends = px[edges[:, 1]]
    if result.get("period") is not None and len(edges):  # a tile: each edge at its true length
        from crackle.base.geometry import network_segments

        seg = network_segments(result)
        ends = ends + (seg[:, 1, :2] - nodes[edges[:, 1], :2]) * np.array([k, -k])
    _lines(d, np.c_[px[edges[:, 0]], ends].tolist(), 0, crack_w)
    return img


def _lines(d, rows: list, fill: int, width: int) -> None:
    """``d.line([(x0, y0), (x1, y1)], fill=fill, width=width)`` for each row [x0, y0, x1, y1]:
    the C call that ImageDraw.line makes, without its Python per line (4,000 lines: 5 -> 1 ms;
    #16). Where Pillow lacks it, ImageDraw.line itself."""
    draw_lines = getattr(getattr(d, "draw", None), "draw_lines", None)
    getink = getattr(d, "_getink", None)
    if draw_lines is None or getink is None:
        for x0, y0, x1, y1 in rows:
            d.line([(x0, y0), (x1, y1)], fill=fill, width=width)
        return
    ink = getink(fill)[0]
    for row in rows:
        draw_lines(row, ink, width)


def _small_size(img) -> tuple[int, int]:
    w, h = img.size
    return max(1, w // SUPERSAMPLE), max(1, h // SUPERSAMPLE)


def _gray(result: Mapping[str, Any], size: int = SIZE) -> np.ndarray:
    """The crack map as an (h, w) uint8 array: drawn at SUPERSAMPLE× the size, then downsampled
    (Lanczos, antialiasing)."""
    from PIL import Image

    img = _drawing(result, size)
    if img is None:
        return np.full((size, size), 255, dtype=np.uint8)
    # Lanczos (a box filter, Image.reduce, is 30x faster but greys the 1.5-pixel lines: the
    # texture-mask test's dark pixels no longer cover the cracks)
    return np.asarray(img.resize(_small_size(img), Image.LANCZOS), dtype=np.uint8)


def draw(result: Mapping[str, Any], size: int = SIZE):
    """The crack map of a result as a PIL image (RGB)."""
    from PIL import Image

    return Image.fromarray(_gray(result, size), mode="L").convert("RGB")


def _png_rows(gray: np.ndarray) -> np.ndarray:
    """The PNG scanlines of a grey (h, w) array as 8-bit RGB: a filter byte 0 (none) and R = G
    = B on every row."""
    h, w = gray.shape
    raw = np.empty((h, 1 + 3 * w), dtype=np.uint8)
    raw[:, 0] = 0
    rgb = raw[:, 1:].reshape(h, w, 3)
    for c in range(3):  # a channel at a time: 3x faster than one broadcast assignment
        rgb[:, :, c] = gray
    return raw


def _chunk(tag: bytes, *pieces) -> list:
    """A PNG chunk (length, tag, data, CRC) as pieces for ``atomic_write``."""
    import struct
    import zlib

    crc = zlib.crc32(tag)
    for p in pieces:
        crc = zlib.crc32(p, crc)
    size = sum(memoryview(p).nbytes for p in pieces)
    return [struct.pack(">I", size) + tag, *pieces, struct.pack(">I", crc & 0xFFFFFFFF)]


def _png(w: int, h: int, idat: list) -> list:
    """The pieces of an 8-bit RGB PNG whose IDAT data (zlib level 3, rows unfiltered) is ``idat``."""
    import struct

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return [b"\x89PNG\r\n\x1a\n", *_chunk(b"IHDR", ihdr), *_chunk(b"IDAT", *idat), *_chunk(b"IEND")]


def _png_rgb(gray: np.ndarray) -> bytes:
    """An 8-bit RGB PNG of a grey (h, w) array (rows unfiltered, zlib level 3): 3-5× faster
    than PIL's encoder on a crack map, and smaller: the straightforward encoder that
    :func:`png_pieces` is tested against."""
    import zlib

    h, w = gray.shape
    return b"".join(_png(w, h, [zlib.compress(_png_rows(gray), 3)]))


#: horizontal strips that :func:`png_pieces` downsamples in threads beside each other
STRIPS = 4


def png_pieces(result: Mapping[str, Any], size: int = SIZE) -> list:
    """``_png_rgb(_gray(result, size))`` as pieces, made in strips (issue #16): each strip of
    rows is downsampled in its own thread (Pillow's resampling releases the GIL) by a resize
    with a box, whose filter reads the rows beyond the box as the whole image's does (the same
    pixels, bit for bit), and zlib takes the strips' rows in order as they come (one stream:
    the same bytes as one call). Images whose height is not SUPERSAMPLE× the map's go whole."""
    import zlib

    from PIL import Image

    from crackle.base.threads import Beside

    img = _drawing(result, size)
    if img is None:
        return [_png_rgb(np.full((size, size), 255, dtype=np.uint8))]
    img.load()  # before the threads share it
    (w, h), (ow, oh) = img.size, _small_size(img)
    n = max(1, min(STRIPS, oh)) if h == oh * SUPERSAMPLE else 1
    cuts = [oh * i // n for i in range(n + 1)]

    def strip(i: int) -> np.ndarray:
        y0, y1 = cuts[i], cuts[i + 1]
        box = (0, y0 * SUPERSAMPLE, w, y1 * SUPERSAMPLE) if n > 1 else None
        return _png_rows(np.asarray(img.resize((ow, y1 - y0), Image.LANCZOS, box=box), dtype=np.uint8))

    others = [Beside(strip, i, name="crackle-crackmap") for i in range(1, n)]
    try:
        z = zlib.compressobj(3)
        idat = [z.compress(strip(0))]
        idat += [z.compress(job.result()) for job in others]
        idat.append(z.flush())
    finally:
        for job in others:
            job.wait()
    return _png(ow, oh, idat)


def png_bytes(result: Mapping[str, Any], size: int = SIZE) -> bytes:
    return b"".join(png_pieces(result, size))


def write(path: str | os.PathLike, result: Mapping[str, Any], size: int = SIZE):
    return atomic_write(path, png_pieces(result, size))
