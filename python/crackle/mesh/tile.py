"""``builtin:tile``: a flat periodic domain (a flat torus) for seamless, tileable textures.

A rectangle of area 4 (``aspect=1:1``: the square [-1, 1)², like ``builtin:plane``) whose opposite
edges are identified: there is no outline, and a crack that leaves on the right enters on the
left. The mesh is a periodic Delaunay triangulation of points cut from a Poisson-disk plane a
little larger than the tile (``builtin:plane``'s fast construction), relaxed by over-relaxed
periodic Lloyd steps (each point towards its Voronoi cell's centroid): it has the plane's mesh
statistics (edge-length CV 0.092, valence s.d. 0.54; the plane 0.094, 0.52), which a pattern
depends on — random points relaxed by ODT alone gave 0.16 and 0.73, and mud cracked 2.1% denser
on them (spacing 0.11, seeds 1–6; docs/scale.md, "On a tile") — and, relaxed, no seam of its
own (as many points along a seam as along any other line). Lloyd's steps converge where ODT's
stall (ODT from the same start: CV 0.115 after 30 rounds), and the whole build is a few seconds
at 40,000 triangles (cutting the points from the plane's slow, finer construction took 23 s).

The :class:`~crackle.mesh.meshes.Mesh` it returns is *unwrapped*: every face is whole in the
plane (a face across a seam uses a vertex's image one period away), and ``mesh.period`` says
which vertices are images of one another (equal modulo ``(Px, Py)``). Everything that reads
positions (areas, edge lengths, heuristics) sees true geometry; the core merges the images into
one node and keeps each corner's translation (``_core.Simulation(..., period=...)``).

A periodic triangulation of V points has exactly 2V triangles (Euler characteristic 0), so the
count is exact for even requests and one less for odd ones.
"""

from __future__ import annotations

import math

import numpy as np

from crackle.base.errors import MeshError
from crackle.mesh import meshes

#: the most elongated rectangle accepted (a longer strip holds too few cells across)
MAX_ASPECT = 16.0
#: the largest triangle count accepted (the simulation's own limit is far below it)
MAX_TRIANGLES = 4_000_000
#: relaxation rounds (over-relaxed periodic Lloyd steps, factor _OMEGA) of the start points:
#: edge CV 0.098 after 15 rounds at 1.7, 0.092 after 20 at 1.8, 0.095 after 30 at 1.0 (40k)
_ROUNDS = 20
_OMEGA = 1.8
#: the plane the start points are cut from, as a multiple of the tile's size (its outline rows
#: stay outside the tile)
_GROW = 1.15
#: the construction's version in the mesh cache's key (the spec stays the user's)
_CACHE_KEY = "#lloyd"


def parse_aspect(text: str | float) -> tuple[float, float]:
    """``"W:H"`` (or a number W/H) as positive (W, H); a one-line MeshError otherwise."""
    raw = str(text).strip()
    parts = raw.split(":") if ":" in raw else [raw, "1"]
    try:
        w, h = (float(p) for p in parts)
    except ValueError:
        raise MeshError(f"builtin:tile: aspect must be W:H with positive numbers (e.g. aspect=2:1), got {raw!r}") from None
    if not (math.isfinite(w) and math.isfinite(h)) or w <= 0 or h <= 0:
        raise MeshError(f"builtin:tile: aspect must be W:H with both sides positive (e.g. aspect=2:1), got {raw!r}")
    if max(w / h, h / w) > MAX_ASPECT:
        raise MeshError(f"builtin:tile: aspect {raw} is more elongated than {MAX_ASPECT:g}:1; use a squarer tile "
                        f"and repeat it")
    return w, h


def periods(aspect: str | float = "1:1") -> tuple[float, float]:
    """(Px, Py) of a tile of area 4 with this aspect."""
    w, h = parse_aspect(aspect)
    return 2.0 * math.sqrt(w / h), 2.0 * math.sqrt(h / w)


def _periodic_triangles(P: np.ndarray, px: float, py: float, band: float):
    """Periodic Delaunay of points in the base cell [-px/2, px/2) × [-py/2, py/2): per kept
    triangle its point ids, per corner the shift (in periods) of the copy it came from, and its
    corners' positions."""
    n = len(P)
    tiles, ids, shifts = [P], [np.arange(n)], [np.zeros((n, 2), np.int64)]
    for sx in (-1, 0, 1):
        for sy in (-1, 0, 1):
            if sx == 0 and sy == 0:
                continue
            Q = P + np.array([sx * px, sy * py])
            ok = (np.abs(Q[:, 0]) < 0.5 * px + band) & (np.abs(Q[:, 1]) < 0.5 * py + band)
            tiles.append(Q[ok])
            ids.append(np.nonzero(ok)[0])
            shifts.append(np.tile([sx, sy], (int(ok.sum()), 1)))
    Q = np.concatenate(tiles)
    ids = np.concatenate(ids)
    shifts = np.concatenate(shifts)
    T = meshes._fast_delaunay(Q)
    cen = Q[T].mean(axis=1)
    keep = (cen[:, 0] >= -0.5 * px) & (cen[:, 0] < 0.5 * px) & (cen[:, 1] >= -0.5 * py) & (cen[:, 1] < 0.5 * py)
    T = T[keep]
    return ids[T], shifts[T], Q[T]


def _lloyd(P: np.ndarray, px: float, py: float, band: float, omega: float = 1.0) -> np.ndarray:
    """One periodic Lloyd step, over-relaxed by ``omega``: each point moves ``omega`` times the
    way to the centroid of its Voronoi cell (in its own image), wrapped back into the base cell.
    A triangle's part of a corner's cell is the kite (corner, mid-edge, circumcentre, mid-edge),
    with signed areas where the circumcentre lies outside."""
    I, S, X = _periodic_triangles(P, px, py, band)
    a, b, c = X[:, 0], X[:, 1], X[:, 2]
    d = 2.0 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    ab, ac = b - a, c - a
    b2, c2 = (ab**2).sum(1), (ac**2).sum(1)
    cc = a + np.c_[(ac[:, 1] * b2 - ab[:, 1] * c2) / d, (ab[:, 0] * c2 - ac[:, 0] * b2) / d]

    def part(p, q, r):  # signed area and area × centroid of triangle (p, q, r)
        ar = 0.5 * ((q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0]))
        return ar, ar[:, None] * (p + q + r) / 3.0

    n = len(P)
    per = np.array([px, py])
    area, moment = np.zeros(n), np.zeros((n, 2))
    for k in range(3):
        p, q, r = X[:, k], X[:, (k + 1) % 3], X[:, (k + 2) % 3]
        a1, m1 = part(p, 0.5 * (p + q), cc)
        a2, m2 = part(p, cc, 0.5 * (p + r))
        w = a1 + a2
        m = m1 + m2 - w[:, None] * (S[:, k] * per)  # in the corner's own image
        area += np.bincount(I[:, k], weights=w, minlength=n)
        for j in (0, 1):
            moment[:, j] += np.bincount(I[:, k], weights=m[:, j], minlength=n)
    move = moment / area[:, None] - P
    move = (move + 0.5 * per) % per - 0.5 * per
    return (P + omega * move + 0.5 * per) % per - 0.5 * per


def _start_points(n: int, px: float, py: float, seed: int) -> np.ndarray:
    """``n`` points in the base cell spread as ``builtin:plane``'s fast construction spreads its
    vertices (Poisson disk): the plane's vertices for this rectangle grown by :data:`_GROW` (its
    outline and the rows it aligns lie outside the cell), cut to the cell; the count made exact by
    dropping or adding random points. The cut's two sides do not match across a seam (a gap or a
    crowding there, under a mesh edge): the Lloyd rounds of :func:`build` even it out."""
    g2 = _GROW * _GROW
    plane = meshes.plane(triangles=2 * max(8, int(round(n * g2))), seed=seed, aspect=px / py, fast=True)
    P = plane.vertices[:, :2] * _GROW
    P = P[(P[:, 0] >= -0.5 * px) & (P[:, 0] < 0.5 * px) & (P[:, 1] >= -0.5 * py) & (P[:, 1] < 0.5 * py)]
    rng = np.random.default_rng(seed)
    if len(P) > n:
        P = P[np.sort(rng.choice(len(P), n, replace=False))]
    elif len(P) < n:
        P = np.concatenate([P, rng.uniform([-0.5 * px, -0.5 * py], [0.5 * px, 0.5 * py], size=(n - len(P), 2))])
    return np.ascontiguousarray(P, dtype=np.float64)


def build(triangles: int, aspect: str, seed: int) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """Unwrapped vertices, faces and periods of the tile (module doc)."""
    px, py = periods(aspect)
    n = max(3, int(triangles) // 2)
    P = _start_points(n, px, py, seed)
    h = math.sqrt(4.0 * px * py / (math.sqrt(3.0) * 2 * n))
    band = 4.0 * h
    for _ in range(_ROUNDS):
        P = _lloyd(P, px, py, band, _OMEGA)
    I, S, _ = _periodic_triangles(P, px, py, band)
    # unwrapped: one vertex per (point, shift) the kept triangles use
    key = I * 9 + (S[..., 0] + 1) * 3 + (S[..., 1] + 1)
    uniq, inv = np.unique(key.ravel(), return_inverse=True)
    pid, code = uniq // 9, uniq % 9
    shift = np.c_[code // 3 - 1, code % 3 - 1]
    V2 = P[pid] + shift * np.array([px, py])
    V = np.c_[V2, np.zeros(len(V2))]
    F = inv.reshape(-1, 3).astype(np.int64)
    return V, F, (px, py)


def tile(triangles: int = 19602, aspect: str = "1:1", seed: int = 0) -> meshes.Mesh:
    """A periodic rectangle of area 4 (module doc): ``aspect=W:H`` sets its shape (1:1 is the
    square [-1, 1)² of ``builtin:plane``); opposite edges are identified, so there is no outline.
    ``mesh.period`` holds (Px, Py)."""
    triangles = meshes._check_count("tile", triangles)
    if triangles > MAX_TRIANGLES:
        raise MeshError(f"builtin:tile: triangles must be at most {MAX_TRIANGLES:,}, got {triangles:,}; "
                        f"use a coarser tile (the texture size, not the mesh, sets the map resolution)")
    w, h = parse_aspect(aspect)
    aspect_text = f"{w:g}:{h:g}"
    seed = int(seed)
    spec = f"builtin:tile?triangles={triangles}" + ("" if w == h else f"&aspect={aspect_text}") + \
        ("" if seed == 0 else f"&seed={seed}")
    cached = meshes._cache_load(spec + _CACHE_KEY)
    if cached is None:
        V, F, _ = build(triangles, aspect_text, seed)
        cached = meshes.Mesh(V, F, spec + _CACHE_KEY)
        meshes._cache_store(cached)
    period = periods(aspect_text)
    # texture coordinates over one period (u = 0 at x = −Px/2, v = 0 at y = −Py/2), unwrapped
    # like the positions: a face across a seam reaches just past 0 or 1 (the image wraps there)
    uv = (cached.vertices[cached.faces, :2] + 0.5 * np.asarray(period)) / np.asarray(period)
    mesh = meshes.Mesh(cached.vertices, cached.faces, spec, corner_uv=uv, period=period)
    _check(mesh, triangles)
    return mesh


def _check(mesh: meshes.Mesh, requested: int) -> None:
    """Refuse a tile that is not what it claims: every face counter-clockwise and whole, the
    faces covering the cell's area exactly, the count as requested."""
    V, F = mesh.vertices, mesh.faces
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    px, py = mesh.period
    if (area2 <= 0).any() or abs(0.5 * area2.sum() - px * py) > 1e-6 * px * py:
        raise RuntimeError("builtin:tile: the periodic triangulation does not cover the cell once")
    if abs(len(F) - requested) > 1:
        raise RuntimeError(f"builtin:tile: {len(F)} triangles for {requested} requested")
