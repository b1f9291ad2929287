"""Seamless texture sets from a periodic result (``builtin:tile``): every map wraps.

The maps come from the periodic network itself: the crack sides of the unwrapped cracked mesh
(``cracked.ply``) are drawn with their 3 × 3 images on a canvas with a margin, so a texel near
one edge sees the cracks across the seam exactly as an interior texel sees its neighbours;
distances are exact to the nearest segment (a Euclidean distance transform finds it), gradients
are periodic differences, plates are joined across the seams. Nothing is mirrored or
cross-faded.

| file | content |
|---|---|
| ``crack_mask.png``     | grey: anti-aliased crack coverage (1 on a crack) |
| ``crack_height.png``   | grey: 1 on the surface, 0 at the deepest point of a crack (``crack_depth``) |
| ``crack_normal.png``   | RGB tangent-space normal of that height, ``gl`` (+v green) or ``dx`` (−v green) |
| ``crack_distance.png`` | grey: distance to the nearest crack edge over ``distance_range`` (textures.json), 1 beyond |
| ``crack_cells.png``    | RGB: one random colour per plate (cells joined across the seams) |
| ``tile.png``           | the mask repeated 2 × 2 (at half resolution: the size of one map) |

u runs along x and v along y over one period (u = 0 at x = −Px/2, row 0 at v = 1). For a
non-square tile the longer period spans ``size`` texels and texels stay square.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from crackle.base.errors import CrackleError

#: cracks are at least this many texels wide, so that every crack shows
MIN_WIDTH_TEXELS = 1.5


def _canvas_segments(P: np.ndarray, period: tuple[float, float], W: int, H: int, M: int):
    """Segments (S, 2, 2) in canvas pixels (margin M) for each of the 3 × 3 images that touch
    the canvas, and per drawn segment its source index."""
    px, py = period
    sx, sy = W / px, H / py
    out, src = [], []
    for kx in (-1, 0, 1):
        for ky in (-1, 0, 1):
            q = P + np.array([kx * px, ky * py])
            u = (q[..., 0] + 0.5 * px) * sx + M
            v = (0.5 * py - q[..., 1]) * sy + M  # row 0 at the top (v = 1)
            c = np.stack([u, v], axis=-1)
            lo, hi = c.min(axis=1), c.max(axis=1)
            ok = (hi[:, 0] >= -2) & (lo[:, 0] <= W + 2 * M + 2) & (hi[:, 1] >= -2) & (lo[:, 1] <= H + 2 * M + 2)
            out.append(c[ok])
            src.append(np.flatnonzero(ok))
    return np.concatenate(out), np.concatenate(src)


def _periodic_labels(solid: np.ndarray) -> np.ndarray:
    """4-connected labels of ``solid`` (H, W) joined across the wrap; 0 where not solid."""
    from scipy import ndimage
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    lab, n = ndimage.label(solid, structure=[[0, 1, 0], [1, 1, 1], [0, 1, 0]])
    if n == 0:
        return lab
    pairs = []
    for a, b in ((lab[:, 0], lab[:, -1]), (lab[0, :], lab[-1, :])):
        ok = (a > 0) & (b > 0)
        pairs.append(np.c_[a[ok], b[ok]])
    pr = np.concatenate(pairs)
    g = coo_matrix((np.ones(len(pr)), (pr[:, 0], pr[:, 1])), shape=(n + 1, n + 1))
    _, comp = connected_components(g, directed=False)
    first = np.zeros(comp.max() + 1, np.int64)
    order = np.unique(comp[1:], return_index=True)  # components numbered by first label
    first[order[0]] = np.arange(1, len(order[0]) + 1)
    out = first[comp]
    out[0] = 0
    return out[lab]


def bake_periodic(vertices: np.ndarray, origin: np.ndarray, sides: np.ndarray, top: np.ndarray,
                  period: tuple[float, float], depth: float, size: int, normal_convention: str = "gl",
                  distance_range: float | None = None, seed: int = 0) -> dict[str, Any]:
    """The maps as float arrays (module doc): mask, height, normal, distance, cells, tile, and
    the texel size, distance range and image shape."""
    from PIL import Image, ImageDraw
    from scipy import ndimage

    if normal_convention not in ("gl", "dx"):
        raise CrackleError(f"--normal-convention must be gl or dx, got {normal_convention!r}")
    n = int(size)
    if n < 4 or n > 16384:
        raise CrackleError(f"--size must be between 4 and 16384, got {size}")
    px, py = (float(x) for x in period)
    W, H = (n, max(4, int(round(n * py / px)))) if px >= py else (max(4, int(round(n * px / py))), n)
    texel = px / W
    v = np.asarray(vertices, dtype=np.float64)
    sides = np.asarray(sides, dtype=np.int64).reshape(-1, 4)
    origin = np.asarray(origin, dtype=np.int64)
    drange = float(distance_range) if distance_range else 0.25 * min(px, py)
    if len(sides) == 0:
        flat = {"mask": np.zeros((H, W)), "height": np.ones((H, W)), "normal": np.tile([0.5, 0.5, 1.0], (H, W, 1)),
                "distance": np.ones((H, W)), "cells": np.tile([0.5, 0.5, 0.5], (H, W, 1))}
        flat["tile"] = np.tile(flat["mask"][::2, ::2], (2, 2))
        return {**flat, "texel": texel, "distance_range": drange, "shape": (H, W)}
    # the crack width at each node: the widest spread of its copies' widened positions, each
    # copy brought to its node's first image (images across a seam are a period apart)
    cv = np.unique(sides[:, :2])
    o = origin[cv]
    order = np.argsort(o, kind="stable")
    cv, o = cv[order], o[order]
    uo, start = np.unique(o, return_index=True)
    ref = v[cv[np.repeat(start, np.diff(np.r_[start, len(cv)]))]]
    per = np.array([px, py, 0.0])
    shift = np.round((v[cv] - ref) / np.where(per > 0, per, 1.0)) * per
    tw = top[cv] - shift
    gap = np.linalg.norm(np.maximum.reduceat(tw, start, axis=0) - np.minimum.reduceat(tw, start, axis=0), axis=1)
    gap_of = lambda vv: gap[np.searchsorted(uo, origin[vv])]  # noqa: E731
    width = 0.5 * (gap_of(sides[:, 0]) + gap_of(sides[:, 1]))
    half = np.maximum(0.5 * width / texel, 0.5 * MIN_WIDTH_TEXELS)  # texels
    P = v[sides[:, :2], :2]  # (S, 2, 2) unwrapped model coordinates
    M = max(16, n // 16)  # widened below when a texel's nearest crack lies farther
    while True:
        seg, src = _canvas_segments(P, (px, py), W, H, M)
        label = Image.new("I", (W + 2 * M, H + 2 * M), 0)
        d = ImageDraw.Draw(label)
        for k, (a, b) in enumerate(seg.tolist()):
            d.line([(a[0] - 0.5, a[1] - 0.5), (b[0] - 0.5, b[1] - 0.5)], fill=k + 1, width=1)
        lab = np.asarray(label, dtype=np.int64)
        _, (iy, ix) = ndimage.distance_transform_edt(lab == 0, return_indices=True)
        iy, ix = iy[M:M + H, M:M + W], ix[M:M + H, M:M + W]
        near = lab[iy, ix] - 1
        reach = np.hypot(iy - np.arange(M, M + H)[:, None], ix - np.arange(M, M + W)[None, :]).max()
        if reach < M - 2 or M >= 4 * n:
            break
        M *= 2  # a texel's nearest crack may lie beyond the margin: widen it
    # exact distance to the nearest segment (float32 components: a texel is far coarser)
    seg32 = seg.astype(np.float32)
    px_ = (np.arange(M, M + W, dtype=np.float32) + 0.5)[None, :]
    py_ = (np.arange(M, M + H, dtype=np.float32) + 0.5)[:, None]
    ax, ay = seg32[near, 0, 0], seg32[near, 0, 1]
    bx, by = seg32[near, 1, 0] - ax, seg32[near, 1, 1] - ay
    qx, qy = px_ - ax, py_ - ay
    t = np.clip((qx * bx + qy * by) / np.maximum(bx * bx + by * by, np.float32(1e-30)), 0, 1)
    dist = np.hypot(qx - t * bx, qy - t * by).astype(np.float64)  # texels
    hw = half[src[near]]
    mask = np.clip(hw - dist + 0.5, 0.0, 1.0)
    height = np.sin(0.5 * np.pi * np.clip(dist / hw, 0.0, 1.0)) ** 2
    # normal of H = −depth (1 − height), periodic central differences (input units)
    hgt = -depth * (1.0 - height)
    gx = (np.roll(hgt, -1, axis=1) - np.roll(hgt, 1, axis=1)) / (2 * texel)
    gy = (np.roll(hgt, -1, axis=0) - np.roll(hgt, 1, axis=0)) / (2 * texel)  # rows grow downward: dH/dv = −gy
    green = gy if normal_convention == "gl" else -gy
    nrm = np.stack([-gx, green, np.ones_like(gx)], axis=-1)
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    # distance to the crack's edge, in input units over the range
    edge_dist = np.maximum(dist - hw, 0.0) * texel
    distance = np.clip(edge_dist / drange, 0.0, 1.0)
    # plates: the texels off every crack, joined across the seams; crack texels take the nearest
    plates = _periodic_labels(dist > hw)
    if plates.max() > 0:
        r = int(min(np.ceil(half.max()) + 4, min(H, W) // 2))  # cracks are at most this wide
        big = np.pad(plates, r, mode="wrap")
        _, (jy, jx) = ndimage.distance_transform_edt(big == 0, return_indices=True)
        plates = big[jy, jx][r:r + H, r:r + W]
    rng = np.random.default_rng(seed)
    colours = rng.uniform(0.15, 0.95, size=(int(plates.max()) + 1, 3))
    cells = colours[plates]
    tile = np.tile(mask[::2, ::2], (2, 2))
    return {"mask": mask, "height": height, "normal": 0.5 * (nrm + 1.0), "distance": distance, "cells": cells,
            "tile": tile, "texel": texel, "distance_range": drange, "shape": (H, W), "plates": int(plates.max())}


def seam_figures(a: np.ndarray) -> dict[str, float]:
    """How a map wraps: the mean absolute difference across the seam (last column against the
    first, last row against the first) against the mean between adjacent interior columns and
    rows; ``ratio`` ≤ 1.5 is the target."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 2:
        a = a[..., None]
    seam = 0.5 * (np.abs(a[:, -1] - a[:, 0]).mean() + np.abs(a[-1] - a[0]).mean())
    inner = 0.5 * (np.abs(np.diff(a, axis=1)).mean() + np.abs(np.diff(a, axis=0)).mean())
    return {"seam": float(seam), "interior": float(inner), "ratio": float(seam / inner) if inner > 0 else 0.0}
