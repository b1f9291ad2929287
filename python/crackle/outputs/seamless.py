"""Seamless texture sets from a periodic result (``builtin:tile``): every map wraps.

The maps come from the periodic network itself: the crack edges of the unwrapped cracked mesh
(``cracked.ply``) are segments on a periodic canvas, every index wrapping, so a texel near one
edge sees the cracks across the seam exactly as an interior texel sees its neighbours. A crack is
as wide at each node as the gap between the node's widened copies, tapering linearly between
nodes; the cracks are the union of these troughs. Distances to a crack's edge are exact (float32)
within :data:`BAND_TEXELS` of every edge and come from a coarse field beyond, gradients
are periodic differences, plates are joined across the seams. Nothing is mirrored or
cross-faded, and no step loops over segments or texels in Python.

| file | content |
|---|---|
| ``crack_mask.png``     | grey: anti-aliased crack coverage (1 on a crack) |
| ``crack_height.png``   | grey: 1 on the surface, 0 at the deepest point of a crack (``crack_depth``) |
| ``crack_normal.png``   | RGB tangent-space normal of that height, ``gl`` (+v green) or ``dx`` (−v green) |
| ``crack_distance.png`` | grey: distance to the nearest crack edge over ``distance_range`` (textures.json), 1 beyond |
| ``crack_cells.png``    | RGB: one random colour per plate (cells joined across the seams) |
| ``tile.png``           | the mask repeated 2 × 2 (at half resolution: the size of one map) |

u runs along x and v along y over one period. A period has no edge, so where the maps start is
free: the seam lines are put where no crack runs along them (:func:`place_seam_lines`), and
``textures.json``'s ``seams.origin`` is the model point at the maps' top-left corner (u = 0,
v = 1). For a non-square tile the longer period spans ``size`` texels and texels stay square.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from crackle.base.errors import CrackleError
from crackle.outputs import post

#: cracks are at least this many texels wide, so that every crack shows
MIN_WIDTH_TEXELS = 1.5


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
    out = first[comp].astype(np.int32)
    out[0] = 0
    return out[lab]


#: every texel within this many texels of a crack's edge gets its exact distance to the crack
#: lines (beyond, the distance comes from a coarse field, :func:`_far_field`)
BAND_TEXELS = 2.0
#: the far field's raster is at most this many coarse texels across (at least 2 texels each):
#: it is smooth, and its error stays a fixed share of the period, under one 8-bit level of the
#: distance map at any size
FAR_TEXELS = 1024
#: candidate texels per batch of the band: small enough that a batch's arrays stay in cache
_BATCH = 1 << 18
#: texels per strip of the per-texel work (the same reason)
STRIP_TEXELS = 1 << 17
#: a texel's key in :func:`_band`: (edge distance + offset) in 1/65536 texel above the low 32
#: bits, the segment's index in them
_KEY_SCALE = 65536.0
_KEY_OFFSET = 16384.0
_NONE = np.int64(0x7FFFFFFFFFFFFFFF)


class _Segments:
    """The crack segments in texel coordinates (float32): start (ax, ay), direction (bx, by),
    1 / |b|², and the half-width at either end (h0, h1; texels)."""

    def __init__(self, seg: np.ndarray, half: np.ndarray):
        f32 = np.float32
        self.seg = seg.astype(f32)
        self.ax, self.ay = self.seg[:, 0, 0].copy(), self.seg[:, 0, 1].copy()
        self.bx, self.by = self.seg[:, 1, 0] - self.ax, self.seg[:, 1, 1] - self.ay
        self.il2 = f32(1) / np.maximum(self.bx * self.bx + self.by * self.by, f32(1e-30))
        self.h0, self.h1 = half[:, 0].astype(f32), half[:, 1].astype(f32)
        self.dh = self.h1 - self.h0

    def edge(self, qx, qy, s):
        """(signed distance to the crack's edge d − h(t), d, h(t)) of points (qx, qy) relative to
        the start of segments ``s``, h interpolated along the segment."""
        bx, by = self.bx[s], self.by[s]
        t = np.clip((qx * bx + qy * by) * self.il2[s], 0, 1)
        dx, dy = qx - t * bx, qy - t * by
        d = np.sqrt(dx * dx + dy * dy)
        h = self.h0[s] + t * self.dh[s]
        return d - h, d, h


class _Upsampler:
    """Bilinear, periodic interpolation of a coarse (Hc, Wc) field at the centres of (H, W)
    texels, a strip of rows at a time."""

    def __init__(self, coarse: np.ndarray, H: int, W: int):
        self.c, self.H = coarse, H
        Hc, Wc = coarse.shape
        x = (np.arange(W) + 0.5) * (Wc / W) - 0.5
        x0 = np.floor(x).astype(np.int64)
        self.x0, self.x1 = x0 % Wc, (x0 + 1) % Wc
        self.fx = (x - x0).astype(np.float32)[None, :]

    def rows(self, r0: int, r1: int) -> np.ndarray:
        """(r1 − r0, W) float32: the field at texel rows r0 .. r1 − 1."""
        Hc = self.c.shape[0]
        y = (np.arange(r0, r1) + 0.5) * (Hc / self.H) - 0.5
        y0 = np.floor(y).astype(np.int64)
        fy = (y - y0).astype(np.float32)[:, None]
        first = int(y0.min())
        band = self.c[np.arange(first, int(y0.max()) + 2) % Hc]
        band = band[:, self.x0] * (1 - self.fx) + band[:, self.x1] * self.fx
        return band[y0 - first] * (1 - fy) + band[y0 + 1 - first] * fy


def _far_field(sg: _Segments, key_cols: np.ndarray, col_start: np.ndarray, W: int) -> _Upsampler:
    """The signed distance (texels) of every texel centre to the nearest crack's edge, from a
    coarse periodic raster (half the resolution, coarser above 2048²: :data:`FAR_TEXELS`; used
    only beyond :data:`BAND_TEXELS` of every crack, where it is smooth). A coarse texel is a
    crack where one of its texels is (the band's least key over its block: ``key_cols`` has the
    least over each block of columns, row by row, ``col_start`` their first columns); a coarse
    texel's nearest crack texel (a Euclidean feature transform of the raster padded by wrapping;
    the padding grows until no texel's nearest crack lies beyond it) names a segment, and the
    distance to that segment's edge, or to its own block's segment where it has one, whichever
    is less, is computed exactly at the coarse texel's centre and interpolated bilinearly (and
    periodically) to the texels."""
    from scipy import ndimage

    f32 = np.float32
    H = len(key_cols)
    Wc = len(col_start)
    f = max(1, W // Wc)
    Hc = max(2, H // f)
    row_start = (np.arange(Hc) * H) // Hc
    e_c, near_c = _unpack(np.minimum.reduceat(key_cols, row_start, axis=0).reshape(-1))
    e_c, near_c = e_c.reshape(Hc, Wc), near_c.reshape(Hc, Wc)
    crack = e_c <= 0
    qx0 = ((np.arange(Wc, dtype=f32) + f32(0.5)) * f32(W / Wc))[None, :]  # coarse centres, texels
    qy0 = ((np.arange(Hc, dtype=f32) + f32(0.5)) * f32(H / Hc))[:, None]

    def edge(s: np.ndarray) -> np.ndarray:
        qx, qy = qx0 - sg.ax[s], qy0 - sg.ay[s]
        qx -= f32(W) * np.rint(qx / f32(W))  # the nearest image
        qy -= f32(H) * np.rint(qy / f32(H))
        return sg.edge(qx, qy, s)[0]

    if crack.any():
        M = max(8, max(Hc, Wc) // 16)
        rows, cols = np.arange(Hc)[:, None], np.arange(Wc)[None, :]
        while True:
            big = np.pad(~crack, M, mode="wrap")
            iy, ix = ndimage.distance_transform_edt(big, return_distances=False, return_indices=True)
            iy, ix = iy[M:M + Hc, M:M + Wc], ix[M:M + Hc, M:M + Wc]
            reach = float(np.sqrt(((iy - M - rows) ** 2 + (ix - M - cols) ** 2).max()))
            if reach < M - 1 or M >= max(Hc, Wc):
                break
            M *= 2
        e = edge(near_c[(iy - M) % Hc, (ix - M) % Wc])
        del big, iy, ix
    else:
        e = np.full((Hc, Wc), np.inf, f32)
    own = near_c >= 0
    e[own] = np.minimum(e[own], edge(near_c)[own])
    return _Upsampler(e, H, W)


def _band(sg: _Segments, W: int, H: int) -> np.ndarray:
    """The union of the cracks, exactly, for every texel within ``max(h0, h1) + BAND_TEXELS + ½``
    of a segment (its capsule; all segments at once, row by row, in cache-sized batches; the
    wrap by index arithmetic): (H·W,) int64 keys, the least signed distance to a crack's edge
    over the segments, packed with the index of the segment that gives it (:func:`_unpack`;
    ``_NONE`` where no segment reaches)."""
    f32 = np.float32
    N = len(sg.seg)
    R = (np.maximum(sg.h0, sg.h1) + f32(BAND_TEXELS + 0.5)).astype(f32)
    ax, ay, bx, by = sg.ax, sg.ay, sg.bx, sg.by
    y_lo = np.floor(np.minimum(ay, ay + by) - R - 0.5).astype(np.int64) + 1
    y_hi = np.floor(np.maximum(ay, ay + by) + R - 0.5).astype(np.int64)
    ny = np.maximum(y_hi - y_lo + 1, 0)
    # rows: (segment, texel row) pairs, and each row's x extent of the capsule
    rs = np.repeat(np.arange(N), ny)
    ry = (y_lo[rs] + np.arange(int(ny.sum())) - np.repeat(np.cumsum(ny) - ny, ny)).astype(np.int64)
    qy = (ry + 0.5).astype(f32) - ay[rs]  # the row's centre relative to the segment's start
    Rr, bxr, byr = R[rs], bx[rs], by[rs]
    lo = np.full(len(rs), np.inf, f32)
    hi = np.full(len(rs), -np.inf, f32)
    for cy, cx in ((qy, f32(0)), (qy - byr, bxr)):  # the end discs
        h2 = Rr * Rr - cy * cy
        ok = h2 >= 0
        h = np.sqrt(np.where(ok, h2, 0))
        lo = np.where(ok, np.minimum(lo, cx - h), lo)
        hi = np.where(ok, np.maximum(hi, cx + h), hi)
    L = np.sqrt(bxr * bxr + byr * byr)
    ux, uy = bxr / np.maximum(L, f32(1e-30)), byr / np.maximum(L, f32(1e-30))
    # the strip: |ux·qy − uy·x| ≤ R and 0 ≤ ux·x + uy·qy ≤ L, each an interval of x (relative to the start)
    s_lo, s_hi = np.full(len(rs), -np.inf, f32), np.full(len(rs), np.inf, f32)
    empty = L <= 0
    for coef, c, lim_lo, lim_hi in ((-uy, ux * qy, -Rr, Rr), (ux, uy * qy, f32(0) * Rr, L)):
        nz = np.abs(coef) > 1e-12  # lim_lo ≤ coef·x + c ≤ lim_hi
        safe = np.where(nz, coef, 1)
        a1, a2 = (lim_lo - c) / safe, (lim_hi - c) / safe
        s_lo = np.where(nz, np.maximum(s_lo, np.minimum(a1, a2)), s_lo)
        s_hi = np.where(nz, np.minimum(s_hi, np.maximum(a1, a2)), s_hi)
        empty |= ~nz & ((c < lim_lo) | (c > lim_hi))
    strip = ~empty & (s_lo <= s_hi)
    lo = np.where(strip, np.minimum(lo, s_lo), lo)
    hi = np.where(strip, np.maximum(hi, s_hi), hi)
    some = hi >= lo
    axr = ax[rs]
    x_lo = np.floor(axr + np.where(some, lo, 0) - 0.5).astype(np.int64) + 1
    nx = np.where(some, np.maximum(np.floor(axr + np.where(some, hi, 0) - 0.5).astype(np.int64) - x_lo + 1, 0), 0)
    base = (ry % H) * W
    key = np.full(H * W, _NONE, np.int64)
    ends = np.cumsum(nx)
    first = 0
    while first < len(rs):
        last = max(first + 1, int(np.searchsorted(ends, (ends[first - 1] if first else 0) + _BATCH)))
        r = np.arange(first, last)
        c = nx[r]
        ri = np.repeat(r, c)
        ix = x_lo[ri] + (np.arange(int(c.sum())) - np.repeat(np.cumsum(c) - c, c))
        s = rs[ri]
        e, _, _ = sg.edge((ix + 0.5).astype(f32) - ax[s], qy[ri], s)
        q = np.rint((e + f32(_KEY_OFFSET)) * f32(_KEY_SCALE)).astype(np.int64)
        np.minimum.at(key, base[ri] + ix % W, (q << 32) | s)
        first = last
    return key


def _unpack(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(edge distance in texels, float32, +inf where none; segment index, −1 where none) of
    :func:`_band`'s keys."""
    none = key == _NONE
    e = ((key >> 32).astype(np.float32) * np.float32(1.0 / _KEY_SCALE) - np.float32(_KEY_OFFSET))
    e[none] = np.inf
    near = (key & 0xFFFFFFFF).astype(np.int32)
    near[none] = -1
    return e, near


def _side_plates(sg: _Segments, plates: np.ndarray) -> np.ndarray:
    """(S, 2) the plate beside each segment on its left (cross > 0) and right: the first
    plate texel met at a few points along the segment, stepped out past the crack's edge
    (0 where none is met)."""
    H, W = plates.shape
    L = np.maximum(np.hypot(sg.bx, sg.by), 1e-30)
    nx_, ny_ = -sg.by / L, sg.bx / L  # cross(b, n) > 0
    out = np.zeros((len(sg.seg), 2), plates.dtype)
    for t in (0.5, 0.3, 0.7, 0.15, 0.85):
        for step in (1.5, 3.0, 6.0):
            off = sg.h0 + t * sg.dh + step
            for k, sgn in ((0, 1.0), (1, -1.0)):
                x = sg.ax + t * sg.bx + sgn * off * nx_
                y = sg.ay + t * sg.by + sgn * off * ny_
                lab = plates[np.floor(y).astype(np.int64) % H, np.floor(x).astype(np.int64) % W]
                out[:, k] = np.where(out[:, k] == 0, lab, out[:, k])
    return out


def _fill_cracks(plates: np.ndarray, limit: int) -> np.ndarray:
    """``plates`` with every 0 (crack) texel given a plate: grown from the plates one texel ring at
    a time (4-neighbours, across the wrap; where two plates meet, the larger label)."""
    H, W = plates.shape
    flat = plates.reshape(-1).copy()
    z = np.flatnonzero(flat == 0)
    r, c = z // W, z % W
    nb = np.stack([((r - 1) % H) * W + c, ((r + 1) % H) * W + c, r * W + (c - 1) % W, r * W + (c + 1) % W])
    for _ in range(limit):
        if len(z) == 0:
            break
        val = flat[nb].max(axis=0)
        got = val > 0
        flat[z[got]] = val[got]
        z, nb = z[~got], nb[:, ~got]
    return flat.reshape(H, W)


def bake_periodic(vertices: np.ndarray, origin: np.ndarray, sides: np.ndarray, top: np.ndarray,
                  period: tuple[float, float], depth: float, size: int, normal_convention: str = "gl",
                  distance_range: float | None = None, seed: int = 0, bits: int | None = None,
                  place_seams: bool = True) -> dict[str, Any]:
    """The maps (module doc): mask, height, normal, distance, cells, tile, and the texel size,
    distance range and image shape. The maps are float32 in [0, 1], or with ``bits`` (8 or 16)
    already quantised as the PNG stores them (uint8 or uint16: a quarter or half the memory).

    A crack is as wide at each node as the gap between the widened copies of that node, the
    width running linearly along each crack edge between them (at least
    :data:`MIN_WIDTH_TEXELS`); the cracks are the union of these tapered troughs. A texel's
    distance to a crack's edge is the least over the segments, exact (float32) for every texel
    within :data:`BAND_TEXELS` of an edge (:func:`_band`) and from a coarse field beyond
    (:func:`_far_field`; the distance map's 8-bit level is 2 texels at 2048²); its coverage,
    trough depth and plate come from the segment whose edge is nearest. No Python loop over
    segments or texels.

    ``place_seams``: the maps start where :func:`place_seam_lines` puts the seams (no crack runs
    along one); ``seams`` gives that start (``origin_texels`` [column, row] of the unshifted
    bake, ``origin`` the model point at the top-left corner of texel (0, 0)) and the crack texels
    left unmatched across them (:func:`seam_unmatched`). Off, texel (0, 0) starts at
    (−Px/2, Py/2)."""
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
    f32 = np.float32
    if len(sides) == 0:
        flat = {"mask": np.zeros((H, W), f32), "height": np.ones((H, W), f32),
                "normal": np.tile(np.array([0.5, 0.5, 1.0], f32), (H, W, 1)), "distance": np.ones((H, W), f32),
                "cells": np.tile(np.array([0.5, 0.5, 0.5], f32), (H, W, 1))}
        flat["tile"] = np.tile(flat["mask"][::2, ::2], (2, 2))
        return {**flat, "texel": texel, "distance_range": drange, "shape": (H, W), "plates": 0,
                "seams": {"origin_texels": [0, 0], "unmatched": [0, 0], "origin": [-0.5 * px, 0.5 * py]}}
    # the crack width at each node: how far it opened (the spread of its widened copies)
    uo, gap = post.node_gaps(v, top, origin, sides[:, :2], (px, py))
    # the two sides of a crack edge are one segment (their copies share the unwidened position)
    _, one = np.unique(np.sort(origin[sides[:, :2]], axis=1), axis=0, return_index=True)
    sides = sides[np.sort(one)]
    node_half = np.maximum(0.5 * gap / texel, 0.5 * MIN_WIDTH_TEXELS)  # texels
    half = node_half[np.searchsorted(uo, origin[sides[:, :2]])]  # (S, 2): at either end
    # segments in texel coordinates: u = 0 at x = −Px/2, row 0 at the top (v = 1)
    P = v[sides[:, :2], :2]
    sg = _Segments(np.stack([(P[..., 0] + 0.5 * px) * (W / px), (0.5 * py - P[..., 1]) * (H / py)], axis=-1), half)
    # the union of the cracks: exact near them (one pass over the segments), a coarse
    # field beyond; then the maps a strip of rows at a time (small arrays: fast, and no fresh
    # memory for every temporary of a 4096² map)
    key = _band(sg, W, H)
    step = max(1, STRIP_TEXELS // W)
    strips = [(r0, min(H, r0 + step)) for r0 in range(0, H, step)]
    if bits not in (None, 8, 16):
        raise CrackleError(f"--bits must be 8 or 16, got {bits}")
    out_t = f32 if bits is None else (np.uint8 if bits == 8 else np.uint16)
    top_q = f32((1 << bits) - 1) if bits else f32(1)

    def q(x: np.ndarray) -> np.ndarray:  # a strip as stored: float32, or quantised as png_bytes does
        return x if bits is None else np.rint(np.clip(x, 0, 1) * top_q).astype(out_t)

    mask, distance = (np.empty((H, W), out_t) for _ in range(2))
    height = np.empty((H, W), f32)
    solid = np.empty((H, W), bool)
    f = max(2, -(-max(H, W) // FAR_TEXELS))  # texels per coarse texel of the far field
    col_start = (np.arange(max(2, W // f)) * W) // max(2, W // f)
    key_cols = np.empty((H, len(col_start)), np.int64)
    cracks = []  # per strip: the crack texels' flat indices, segments and positions relative to them
    for r0, r1 in strips:
        ks = key[r0 * W:r1 * W].reshape(r1 - r0, W)
        key_cols[r0:r1] = np.minimum.reduceat(ks, col_start, axis=1)
        e, nr = _unpack(ks.reshape(-1))
        e = e.reshape(r1 - r0, W)
        mask[r0:r1] = q(np.clip(f32(0.5) - e, 0, 1))
        solid[r0:r1] = e > 0
        # the trough (d < h), texel by texel of the cracks only
        zi = np.flatnonzero(e <= 0)
        sz = nr[zi]
        qx = (zi % W).astype(f32) + f32(0.5) - sg.ax[sz]
        qy = (zi // W + r0).astype(f32) + f32(0.5) - sg.ay[sz]
        qx -= f32(W) * np.rint(qx / f32(W))
        qy -= f32(H) * np.rint(qy / f32(H))
        _, d, h = sg.edge(qx, qy, sz)
        hs = height[r0:r1].reshape(-1)
        hs[:] = 1
        hs[zi] = np.sin(f32(0.5 * np.pi) * np.minimum(d / h, f32(1))) ** 2
        cracks.append((zi + r0 * W, sz, sg.bx[sz] * qy - sg.by[sz] * qx))
    # distance to the nearest crack's edge, in input units over the range: the band's where it is
    # exact, the far field's beyond (never below the band's reach: it is beyond)
    far = _far_field(sg, key_cols, col_start, W)
    del key_cols
    for r0, r1 in strips:
        e, _ = _unpack(key[r0 * W:r1 * W])
        e = e.reshape(r1 - r0, W)
        beyond = e > f32(BAND_TEXELS)
        e[beyond] = np.maximum(np.minimum(e[beyond], far.rows(r0, r1)[beyond]), f32(BAND_TEXELS))
        distance[r0:r1] = q(np.clip(e * f32(texel / drange), 0, 1))
    del key, far
    # normal of H = −depth (1 − height), periodic central differences (input units)
    k = f32(depth / (2 * texel))
    green = f32(1) if normal_convention == "gl" else f32(-1)  # rows grow downward: dH/dv = −gy
    nrm = np.empty((H, W, 3), out_t)
    height_out = np.empty((H, W), out_t) if bits else height
    for r0, r1 in strips:
        hh = height[np.arange(r0 - 1, r1 + 1) % H]
        gx = (np.roll(hh[1:-1], -1, axis=1) - np.roll(hh[1:-1], 1, axis=1)) * k
        gy = (hh[2:] - hh[:-2]) * k
        inv = f32(0.5) / np.sqrt(gx * gx + gy * gy + f32(1))
        nrm[r0:r1, :, 0] = q(f32(0.5) - gx * inv)
        nrm[r0:r1, :, 1] = q(f32(0.5) + green * gy * inv)
        nrm[r0:r1, :, 2] = q(f32(0.5) + inv)
        if bits:
            height_out[r0:r1] = q(hh[1:-1])
    height = height_out
    # plates: the texels off every crack, joined across the seams; a crack texel takes the plate
    # on its side of the segment whose edge is nearest it
    plates = _periodic_labels(solid)
    del solid
    if plates.max() > 0:
        side = _side_plates(sg, plates)
        flat = plates.reshape(-1)
        for zi, sz, cross in cracks:
            flat[zi] = side[sz, (cross <= 0).astype(np.int64)]
        if any((flat[zi] == 0).any() for zi, _, _ in cracks):  # a step out met no plate (cracks crowd)
            plates = _fill_cracks(plates, H + W)
    del cracks
    rng = np.random.default_rng(seed)
    colours = rng.uniform(0.15, 0.95, size=(int(plates.max()) + 1, 3)).astype(f32)
    colours = q(colours)
    cells = np.empty((H, W, 3), out_t)
    for r0, r1 in strips:
        cells[r0:r1] = colours[plates[r0:r1]]
    maps = {"mask": mask, "height": height, "normal": nrm, "distance": distance, "cells": cells}
    r = c = 0
    if place_seams:
        r, c = place_seam_lines(mask, (height, nrm, distance, cells))
        if r or c:
            maps = {k: np.roll(a, (-r, -c), axis=(0, 1)) for k, a in maps.items()}
    seams = {"origin_texels": [c, r], "unmatched": seam_unmatched(maps["mask"]) if place_seams else [0, 0]}
    seams["origin"] = [-0.5 * px + seams["origin_texels"][0] * texel, 0.5 * py - seams["origin_texels"][1] * texel]
    maps["tile"] = np.tile(maps["mask"][::2, ::2], (2, 2))
    return {**maps, "texel": texel, "distance_range": drange, "shape": (H, W), "plates": int(plates.max()),
            "seams": seams}


#: "a crack texel" at each of these coverages; the seam lines are placed so that at every one a
#: crack texel on one side of a seam has one within :data:`SEAM_REACH` texels on the other
SEAM_LEVELS = (0.0, 0.25, 0.5, 0.75)
SEAM_REACH = 2


def _unmatched_lines(m: np.ndarray, axis: int = 1) -> np.ndarray:
    """For each pair of adjacent lines (k−1, k) of the boolean image ``m`` (columns, or rows for
    ``axis`` 0; wrapping, k = 0 is the seam): the texels of either line with none within
    :data:`SEAM_REACH` texels along the line in the other."""
    along = 1 - axis
    near = m.copy()
    for k in range(1, SEAM_REACH + 1):
        near |= np.roll(m, k, axis=along) | np.roll(m, -k, axis=along)
    left = (m & ~np.roll(near, 1, axis=axis)).sum(axis=along)  # line k against k − 1
    right = (m & ~np.roll(near, -1, axis=axis)).sum(axis=along)  # line k against k + 1
    return left + np.roll(right, 1)


def _levels(mask: np.ndarray) -> list[np.ndarray]:
    top = np.iinfo(mask.dtype).max if mask.dtype.kind in "ui" else 1.0
    return [mask > t * top for t in SEAM_LEVELS]


def seam_unmatched(mask: np.ndarray) -> list[int]:
    """[columns, rows]: the crack texels (at any of :data:`SEAM_LEVELS`) in the first or last
    column (row) with none within :data:`SEAM_REACH` texels in the other."""
    ms = _levels(mask)
    return [int(sum(_unmatched_lines(m[:, [-1, 0]], 1)[0] for m in ms)),
            int(sum(_unmatched_lines(m[[-1, 0]], 0)[0] for m in ms))]


def place_seam_lines(mask: np.ndarray, maps: tuple[np.ndarray, ...] = ()) -> tuple[int, int]:
    """(row, column) to become row and column 0: where a tile's map starts is a free choice (the
    network has no edge), and the straight seam lines are put where no crack runs along them.
    A crack texel next to a line of texels has one within 2 texels across it unless a crack's edge
    crosses the line at a shallow angle (it moves more than 2 texels per texel), which happens
    between about 1 in 100 crack texels of adjacent columns wherever they are; the line chosen is
    one with no such texel at any of :data:`SEAM_LEVELS` (the fewest, where none has none), of
    those the one whose largest difference across, over ``mask`` and ``maps`` each against its
    mean between adjacent lines, is least (not down a crack's middle, where the plates part)."""
    ms = _levels(mask)
    out = []
    for axis in (0, 1):  # rows, then columns
        bad = sum(_unmatched_lines(m, axis) for m in ms)
        cand = np.flatnonzero(bad == bad.min())
        cand = cand[np.linspace(0, len(cand) - 1, min(len(cand), 64)).astype(np.int64)]
        every = np.arange(0, mask.shape[axis], 16)
        worst = np.zeros(len(cand))
        for a in (mask, *maps):
            def step(k, a=a):  # mean |difference| across the lines before k, one per k
                d = np.abs(np.take(a, k, axis=axis).astype(np.float32) - np.take(a, k - 1, axis=axis))
                return d.mean(axis=tuple(i for i in range(d.ndim) if i != axis))
            worst = np.maximum(worst, step(cand) / max(float(step(every).mean()), 1e-12))
        out.append(int(cand[np.argmin(worst)]))
    return out[0], out[1]


def seam_figures(a: np.ndarray) -> dict[str, float]:
    """How a map wraps: the mean absolute difference across the seam (last column against the
    first, last row against the first) against the mean between adjacent interior columns and
    rows; ``ratio`` ≤ 1.5 is the target. Quantised maps (uint8/uint16) count in fractions of
    full scale. (Summed a strip of rows at a time.)"""
    a = np.asarray(a)
    unit = 1.0 / np.iinfo(a.dtype).max if a.dtype.kind in "ui" else 1.0
    if a.ndim == 2:
        a = a[..., None]
    H, W, C = a.shape
    ft = a.dtype if a.dtype.kind == "f" else np.float32
    seam = 0.5 * (np.abs(a[:, -1].astype(ft) - a[:, 0]).mean(dtype=np.float64)
                  + np.abs(a[-1].astype(ft) - a[0]).mean(dtype=np.float64))
    cols = rows = 0.0
    step = max(1, STRIP_TEXELS // max(W * C, 1))
    for r0 in range(0, H, step):
        b = a[r0:min(H, r0 + step + 1)].astype(ft, copy=False)  # one row of overlap
        cols += float(np.abs(np.diff(b[:step], axis=1)).sum(dtype=np.float64))
        rows += float(np.abs(np.diff(b, axis=0)).sum(dtype=np.float64))
    inner = 0.5 * (cols / max(H * (W - 1) * C, 1) + rows / max((H - 1) * W * C, 1)) * unit
    seam *= unit
    return {"seam": float(seam), "interior": float(inner), "ratio": float(seam / inner) if inner > 0 else 0.0}
