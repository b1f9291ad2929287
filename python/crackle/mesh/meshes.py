"""Procedural built-in meshes: plane, disk, sphere, cylinder, torus, vase, teacup, grid48.

Every remeshed built-in follows the same recipe, because the crack simulation is only as
isotropic as the mesh it runs on (thesis §4.3: a regular triangulation prints its own directions into the cracks):

1. seeded random points on the parametric surface, triangulated (Delaunay in the parameter
   domain, periodic where the surface wraps around), with the boundary sampled uniformly at the
   target edge length;
2. ``gpytoolbox.remesh_botsch`` to the target edge length (it keeps boundary vertices, so the
   outline stays exactly on the parametric boundary);
3. the exact requested triangle count (up to the parity the topology allows): centroid splits
   of the largest triangles;
4. a quality pass: Delaunay edge flips alternated with ODT smoothing (each interior vertex moves
   tangentially to the area-weighted mean of its triangles' circumcentres), then valence flips;
   every vertex is projected back onto the exact surface. Triangles still below 30° lose their
   shortest edge (remesh_botsch leaves a few vertex clusters that smoothing cannot undo), and
   the pass repeats;
5. a check of topology and quality before the mesh is returned.

Random points, not a jittered grid: a jittered grid keeps its lattice directions and printed a
±45° bias into crack patterns. ``grid48`` is the deliberate exception, the regular 4-8 mesh the
thesis uses as its comparison case.

Requests above ``_FAST_ABOVE`` (80,000) triangles take a faster route instead of steps 1-2 (remesh_botsch
needs minutes there): a Poisson-disk sampling of the surface (three or so vectorised rounds of
dart throwing at 0.84 of the jamming radius, each a greedy independent set of the candidates'
conflict graph), the boundary at the target spacing, one Delaunay triangulation (gpytoolbox's
CDT in the plane, the conformal or periodic parameter domain, or two stereographic halves of
the sphere), then a few Delaunay-flip + ODT passes (flips on a half-edge structure updated in
place, each round only around the last one's flips) and the collapse repair of step 4, local
to the bad triangles. The exact count comes from the sampling (the point count fixes the face
count). 1M triangles take about 17 s of CPU. Sizes up to the threshold keep their meshes bit
for bit.

Built meshes are cached under ``~/.cache/crackle/meshes/`` keyed by their spec; set
``CRACKLE_MESH_CACHE`` to another folder, or to ``0`` to disable the cache. A cached mesh is the
same bytes as a fresh build.
"""

from __future__ import annotations

import hashlib
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from crackle.base.errors import MeshError
from crackle.base.files import atomic_path
from crackle.base.suggest import suggest

__all__ = [
    "Mesh",
    "plane",
    "disk",
    "sphere",
    "cylinder",
    "torus",
    "vase",
    "teacup",
    "grid48",
    "quality",
    "from_spec",
    "names",
    "BUILTINS",
]

# Bump when the construction changes, so that stale cache entries are never read.
_ALGORITHM_VERSION = 1
# Smallest triangle count accepted for remeshed built-ins: below it the surfaces cannot be
# meshed with well-shaped triangles, and nothing in crackle needs them.
_MIN_TRIANGLES = 200
# The quality floor enforced on every remeshed built-in: the relaxation step (§4.1) and the
# separation eigenvalues (eqs. 3.3-3.5) degrade on skinny triangles.
_MIN_ANGLE_FLOOR = 25.0
# Valence flips may not create angles below this (they trade shape for valence otherwise).
_VALENCE_FLIP_MIN_ANGLE = 30.0
# Triangles still below this after smoothing lose their shortest edge (see _collapse_bad).
_COLLAPSE_BELOW = 30.0


@dataclass(eq=False)
class Mesh:
    """A triangle mesh plus the spec string that rebuilds it exactly.

    ``source`` is what ``params.toml`` records, so ``from_spec(mesh.source)`` reproduces the
    mesh bit for bit.
    """

    vertices: np.ndarray  # (n, 3) float64
    faces: np.ndarray  # (m, 3) int64, counter-clockwise seen from the outside / +z
    source: str
    #: optional texture coordinates per face corner, (m, 3, 2): they survive the merging of
    #: vertices that UV seams had split (image-defined stress, §4.2.5, reads them)
    corner_uv: np.ndarray | None = None
    #: what loading changed (repairs, remeshing), one line each, for the user to read
    notes: tuple[str, ...] = ()
    #: a periodic domain (``builtin:tile``): the periods (Px, Py); the mesh is unwrapped (every
    #: face whole) and vertices equal modulo the periods are images of one point
    period: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float64)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int64)
        if self.corner_uv is not None:
            self.corner_uv = np.ascontiguousarray(self.corner_uv, dtype=np.float64).reshape(len(self.faces), 3, 2)
        self.notes = tuple(self.notes)


# --------------------------------------------------------------------------------------------
# Mesh measures
# --------------------------------------------------------------------------------------------


def _corner_angles(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(m, 3) interior angles in radians; angle k sits at corner F[:, k]."""
    P = V[F]
    ang = np.empty(F.shape, dtype=np.float64)
    for k in range(3):
        u = P[:, (k + 1) % 3] - P[:, k]
        w = P[:, (k + 2) % 3] - P[:, k]
        c = np.einsum("ij,ij->i", u, w)
        s = np.linalg.norm(np.cross(u, w), axis=1)
        ang[:, k] = np.arctan2(s, c)
    return ang


def _edges(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges (e, 2) and, per edge, how many faces use it."""
    he = np.concatenate([F[:, [1, 2]], F[:, [2, 0]], F[:, [0, 1]]])
    n = int(F.max()) + 1 if F.size else 1
    key = np.minimum(he[:, 0], he[:, 1]) * n + np.maximum(he[:, 0], he[:, 1])
    ukey, counts = np.unique(key, return_counts=True)
    return np.stack([ukey // n, ukey % n], axis=1), counts


def _boundary_loops(F: np.ndarray) -> list[list[int]]:
    """Boundary loops as vertex lists (boundary half-edges are those without a twin)."""
    he = np.concatenate([F[:, [1, 2]], F[:, [2, 0]], F[:, [0, 1]]])
    n = int(F.max()) + 1 if F.size else 0
    key = he[:, 0] * n + he[:, 1]
    rkey = he[:, 1] * n + he[:, 0]
    bnd = he[~_contains(np.sort(key), rkey)]  # no twin (as np.isin(key, rkey), by one sort)
    return _trace_loops(bnd)


def _trace_loops(bnd: np.ndarray) -> list[list[int]]:
    """The loops of boundary half-edges ``bnd`` (k, 2), as vertex lists."""
    nxt = {int(a): int(b) for a, b in bnd}
    loops: list[list[int]] = []
    seen: set[int] = set()
    for start in nxt:
        if start in seen:
            continue
        loop = [start]
        seen.add(start)
        v = nxt[start]
        while v != start and v not in seen:
            loop.append(v)
            seen.add(v)
            v = nxt.get(v, start)
        loops.append(loop)
    return loops


def quality(vertices: np.ndarray, faces: np.ndarray) -> dict:
    """Shape and topology measures of a triangle mesh, the numbers the built-ins are checked on.

    ``angle_histogram`` bins each triangle's *minimum* angle in 10° bins (keys are the lower bin
    edges 0, 10, ..., 50; the last bin includes 60°). ``valence_histogram`` counts interior
    vertices only, since boundary valences are lower by construction.
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    min_ang = np.degrees(_corner_angles(V, F).min(axis=1))
    hist, _ = np.histogram(min_ang, bins=np.arange(0.0, 61.0, 10.0))
    E, counts = _edges(F)
    loops = _boundary_loops(F)
    on_boundary = np.zeros(len(V), dtype=bool)
    for loop in loops:
        on_boundary[loop] = True
    valence = np.bincount(E.ravel(), minlength=len(V))
    used = np.zeros(len(V), dtype=bool)
    used[F.ravel()] = True
    interior = used & ~on_boundary
    vals, vcounts = np.unique(valence[interior], return_counts=True)
    lengths = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    return {
        "triangles": int(len(F)),
        "vertices": int(used.sum()),
        "min_angle_deg": float(min_ang.min()) if len(F) else float("nan"),
        "share_below_25": float(np.mean(min_ang < 25.0)) if len(F) else 0.0,
        "share_below_10": float(np.mean(min_ang < 10.0)) if len(F) else 0.0,
        "angle_histogram": {int(lo): int(c) for lo, c in zip(range(0, 60, 10), hist)},
        "valence_histogram": {int(v): int(c) for v, c in zip(vals, vcounts)},
        "boundary_loops": len(loops),
        "euler_characteristic": int(used.sum() - len(E) + len(F)),
        "mean_edge": float(lengths.mean()) if len(E) else float("nan"),
    }


# --------------------------------------------------------------------------------------------
# Surfaces: exact projection and normals
# --------------------------------------------------------------------------------------------


class _Surface:
    """A parametric surface the quality pass keeps vertices on."""

    def project(self, P: np.ndarray) -> np.ndarray:  # closest point on the surface
        raise NotImplementedError

    def normal(self, P: np.ndarray) -> np.ndarray:  # unit outward (or +z) normal at P
        raise NotImplementedError


class _PlaneZ(_Surface):
    def project(self, P):
        Q = P.copy()
        Q[:, 2] = 0.0
        return Q

    def normal(self, P):
        N = np.zeros_like(P)
        N[:, 2] = 1.0
        return N


class _Sphere(_Surface):
    def project(self, P):
        return P / np.linalg.norm(P, axis=1, keepdims=True)

    def normal(self, P):
        return P / np.linalg.norm(P, axis=1, keepdims=True)


class _Cylinder(_Surface):
    def __init__(self, radius: float):
        self.radius = radius

    def project(self, P):
        Q = P.copy()
        rho = np.linalg.norm(P[:, :2], axis=1, keepdims=True)
        Q[:, :2] = P[:, :2] * (self.radius / rho)
        return Q

    def normal(self, P):
        N = np.zeros_like(P)
        N[:, :2] = P[:, :2] / np.linalg.norm(P[:, :2], axis=1, keepdims=True)
        return N


class _Torus(_Surface):
    def __init__(self, R: float, r: float):
        self.R, self.r = R, r

    def _tube_centre(self, P):
        C = np.zeros_like(P)
        rho = np.linalg.norm(P[:, :2], axis=1, keepdims=True)
        C[:, :2] = P[:, :2] * (self.R / rho)
        return C

    def project(self, P):
        C = self._tube_centre(P)
        d = P - C
        return C + d * (self.r / np.linalg.norm(d, axis=1, keepdims=True))

    def normal(self, P):
        d = P - self._tube_centre(P)
        return d / np.linalg.norm(d, axis=1, keepdims=True)


class _Revolution(_Surface):
    """A surface of revolution about the z axis, given by a smooth profile (r(s), z(s)) sampled
    densely by arc length s from a pole on the axis (r(0) = 0) to the one rim (the boundary).

    ``outward`` is +1 when the outward normal is the profile tangent turned clockwise in the
    (r, z) half-plane (a vase traced from the bottom centre up the outside), -1 for the other
    side (a cup traced from the inside floor over the lip and down the outside).
    """

    def __init__(self, r: np.ndarray, z: np.ndarray, outward: int):
        from scipy.spatial import cKDTree

        self.r, self.z = r, z
        d = np.hypot(np.diff(r), np.diff(z))
        self.s = np.concatenate([[0.0], np.cumsum(d)])
        tr = np.gradient(r, self.s)
        tz = np.gradient(z, self.s)
        t = np.hypot(tr, tz)
        self.nr, self.nz = outward * tz / t, -outward * tr / t
        self._tree = cKDTree(np.c_[r, z])

    def _closest(self, P):
        """(index of the profile segment start, its parameter in [0, 1]) closest to each point."""
        rho = np.hypot(P[:, 0], P[:, 1])
        q = np.c_[rho, P[:, 2]]
        _, i = self._tree.query(q)
        best_i = np.zeros(len(P), dtype=np.int64)
        best_t = np.zeros(len(P))
        best_d = np.full(len(P), np.inf)
        n = len(self.r)
        for j in (i - 1, i):
            j = np.clip(j, 0, n - 2)
            a = np.c_[self.r[j], self.z[j]]
            b = np.c_[self.r[j + 1], self.z[j + 1]]
            ab = b - a
            t = np.clip(np.einsum("ij,ij->i", q - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
            d = np.linalg.norm(a + t[:, None] * ab - q, axis=1)
            better = d < best_d
            best_i[better], best_t[better], best_d[better] = j[better], t[better], d[better]
        return best_i, best_t

    def _at(self, P, i, t, fr, fz):
        phi = np.arctan2(P[:, 1], P[:, 0])
        rr = (1 - t) * fr[i] + t * fr[i + 1]
        zz = (1 - t) * fz[i] + t * fz[i + 1]
        return np.c_[rr * np.cos(phi), rr * np.sin(phi), zz]

    def project(self, P):
        i, t = self._closest(P)
        return self._at(P, i, t, self.r, self.z)

    def normal(self, P):
        i, t = self._closest(P)
        N = self._at(P, i, t, self.nr, self.nz)
        return N / np.linalg.norm(N, axis=1, keepdims=True)


def _smooth_profile(points: np.ndarray, radius: float, samples: int = 6000) -> tuple[np.ndarray, np.ndarray]:
    """A polyline profile (r, z) from the pole to the rim, resampled densely by arc length and
    smoothed with a Gaussian of width ``radius`` (so its corners become fillets of about that
    radius). Mirrored across the axis at the pole (the surface stays smooth there) and at the rim
    (the rim keeps its position)."""
    from scipy.ndimage import gaussian_filter1d

    P = np.asarray(points, dtype=np.float64)
    d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    s = np.linspace(0.0, d[-1], samples)
    r = np.interp(s, d, P[:, 0])
    z = np.interp(s, d, P[:, 1])
    sigma = radius / (s[1] - s[0])
    pad = int(4 * sigma) + 2
    # the pole: mirror r -> -r (odd), z even; the rim: point reflection (keeps the end point)
    rp = np.concatenate([-r[pad:0:-1], r, 2 * r[-1] - r[-2:-pad - 2:-1]])
    zp = np.concatenate([z[pad:0:-1], z, 2 * z[-1] - z[-2:-pad - 2:-1]])
    rs = gaussian_filter1d(rp, sigma, mode="nearest")[pad:pad + samples]
    zs = gaussian_filter1d(zp, sigma, mode="nearest")[pad:pad + samples]
    rs[0] = 0.0
    # resample by the smoothed curve's own arc length
    d2 = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(rs), np.diff(zs)))])
    s2 = np.linspace(0.0, d2[-1], samples)
    return np.interp(s2, d2, rs), np.interp(s2, d2, zs)


def _revolution_build(r: np.ndarray, z: np.ndarray, outward: int, triangles: int, seed: int, name: str = ""):
    """A remeshed surface of revolution (one boundary loop, the rim; topologically a disk).

    Base triangulation: random points, area-uniform on the surface, mapped to the plane by the
    conformal (log-polar) map of the surface of revolution, rho(s) = s exp(int_0^s (1/r - 1/s')
    ds'), theta kept; so Delaunay triangles in that plane are well shaped on the surface too,
    and the pole is an ordinary interior point. Then :func:`_build` as for the other built-ins.
    """
    surface = _Revolution(r, z, outward)
    s = surface.s
    seg = np.diff(s)
    area = float(np.sum(np.pi * (r[1:] + r[:-1]) * seg))
    h = _target_edge(area, triangles)
    # conformal radial coordinate
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.where(s > 0, 1.0 / np.maximum(r, 1e-300) - 1.0 / np.maximum(s, 1e-300), 0.0)
    g[0] = 0.0
    g = np.clip(g, -1e6, 1e6)
    G = np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * seg)])
    rho = s * np.exp(G)
    L = s[-1]
    R_end = r[-1]
    nb = _uniform_count(2 * math.pi * R_end, h, 8)
    rng = np.random.default_rng(seed)
    # a disk has F = 2V - B - 2 faces (V - E + F = 1, 3F + B = 2E): F has the parity of B
    target = triangles - ((triangles - nb) % 2)
    n0 = max(int(0.15 * (target + nb + 2) / 2), _points_for_edge(area, 0.5 * _min_radius(r, z, s)))
    # area-uniform samples of s (density proportional to r), away from the rim
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (r[1:] + r[:-1]) * seg)])
    cdf /= cdf[-1]
    if _fast(triangles):
        return _fast_revolution(surface, r, z, rho, cdf, nb, target, seed, name)
    smax = L - 0.5 * h
    u = rng.uniform(0.0, np.interp(smax, s, cdf), n0)
    si = np.interp(u, cdf, s)
    th = rng.uniform(0.0, 2 * math.pi, n0)
    tb = 2 * math.pi * np.arange(nb) / nb
    S = np.concatenate([np.full(nb, L), si])
    TH = np.concatenate([tb, th])
    RHO = np.interp(S, s, rho)
    P2 = np.c_[RHO * np.cos(TH), RHO * np.sin(TH)]
    F0 = _delaunay_ccw(P2)
    RR = np.interp(S, s, r)
    ZZ = np.interp(S, s, z)
    V0 = np.c_[RR * np.cos(TH), RR * np.sin(TH), ZZ]
    # boundary points exactly on the rim circle
    V0[:nb] = np.c_[R_end * np.cos(tb), R_end * np.sin(tb), np.full(nb, z[-1])]
    return _build(V0, F0, surface, h, target)


def _min_radius(r, z, s):
    """Radius of curvature of the profile (its smallest value sets how dense the base mesh must
    start so that chordal triangles do not fold)."""
    dr, dz = np.gradient(r, s), np.gradient(z, s)
    ddr, ddz = np.gradient(dr, s), np.gradient(dz, s)
    k = np.abs(dr * ddz - dz * ddr) / np.maximum((dr**2 + dz**2) ** 1.5, 1e-300)
    return 1.0 / max(float(np.max(k[5:-5])), 1e-6)


# --------------------------------------------------------------------------------------------
# Base triangulations from random points
# --------------------------------------------------------------------------------------------


def _delaunay_ccw(P2: np.ndarray) -> np.ndarray:
    """Delaunay triangles of 2D points, counter-clockwise, degenerate slivers removed."""
    from scipy.spatial import Delaunay

    T = Delaunay(P2).simplices.astype(np.int64)
    a, b, c = P2[T[:, 0]], P2[T[:, 1]], P2[T[:, 2]]
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    T[area2 < 0] = T[area2 < 0][:, [0, 2, 1]]
    scale = np.ptp(P2, axis=0).max() ** 2
    return T[np.abs(area2) > 1e-12 * scale]


def _periodic_delaunay(P2: np.ndarray, period_x: float, period_y: float | None) -> np.ndarray:
    """Delaunay triangulation of points in a domain periodic in x (and in y if given).

    Triangulate the points together with their shifted copies and keep, from each class of
    translated triangles, the one whose centroid lies in the base cell; indices wrap back to the
    originals. Delaunay triangulations of generic points are unique, so the middle copy is a
    valid periodic triangulation.
    """
    n = len(P2)
    shifts_x = (-1, 0, 1)
    shifts_y = (-1, 0, 1) if period_y is not None else (0,)
    tiles, ids = [], []
    for sx in shifts_x:
        for sy in shifts_y:
            tiles.append(P2 + np.array([sx * period_x, sy * (period_y or 0.0)]))
            ids.append(np.arange(n))
    Q = np.concatenate(tiles)
    ids = np.concatenate(ids)
    T = _delaunay_ccw(Q)
    cen = Q[T].mean(axis=1)
    keep = (cen[:, 0] >= 0.0) & (cen[:, 0] < period_x)
    if period_y is not None:
        keep &= (cen[:, 1] >= 0.0) & (cen[:, 1] < period_y)
    return ids[T[keep]]


def gpytoolbox():
    """The gpytoolbox module, imported without its DeprecationWarnings (its own imports use
    deprecated scipy/numpy paths)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import gpytoolbox as gpy
    return gpy


def _target_edge(area: float, triangles: int) -> float:
    """Edge length of equilateral triangles that tile ``area`` with ``triangles`` of them."""
    return math.sqrt(4.0 * area / (math.sqrt(3.0) * triangles))


# --------------------------------------------------------------------------------------------
# Mesh surgery used by the quality pass (vectorised, boundary-preserving)
# --------------------------------------------------------------------------------------------


def _interior_edge_pairs(F: np.ndarray):
    """For each interior edge: faces (f, g) and local corners (k, l) opposite it, plus the key
    base n and the sorted directed-edge keys (a * n + b), for edge look-ups.

    The edge is F[f, k+1] -> F[f, k+2] in f and the reverse in g.
    """
    m = len(F)
    n = int(F.max()) + 1
    face = np.tile(np.arange(m), 3)
    corner = np.repeat(np.arange(3), m)
    a = F[face, (corner + 1) % 3]
    b = F[face, (corner + 2) % 3]
    key = a * n + b
    order = np.argsort(key)
    skey = key[order]
    rkey = b * n + a
    pos = np.searchsorted(skey, rkey)
    pos = np.minimum(pos, len(skey) - 1)
    has_twin = skey[pos] == rkey
    # each interior edge once: the half-edge with a < b
    sel = has_twin & (a < b)
    twin = order[pos[sel]]
    return face[sel], corner[sel], face[twin], corner[twin], n, skey


def _contains(sorted_keys: np.ndarray, keys: np.ndarray) -> np.ndarray:
    pos = np.minimum(np.searchsorted(sorted_keys, keys), len(sorted_keys) - 1)
    return sorted_keys[pos] == keys


def _flip_round(V, F, normal_of: Callable, boundary: np.ndarray, mode: str):
    """One round of simultaneous edge flips; returns (F, number flipped).

    ``mode="delaunay"``: flip edges whose opposite angles sum to more than π (Lawson's flips
    maximise the minimum angle over triangulations of the same points).
    ``mode="valence"``: flip edges whose flip brings the four vertices' valences closer to 6
    (4 on the boundary) in the squared sense, if both new triangles keep all angles above
    ``_VALENCE_FLIP_MIN_ANGLE``. Valence 8 nodes carry the largest separation eigenvalues under
    uniform tension (the separation tensor of eqs. 3.3-3.5 sums over a node's faces), so fewer of them means fewer spurious early cracks.

    The flipped edges form an independent set (no two share a face; in valence mode no two
    share a vertex, so the valence bookkeeping is exact). A flip that would duplicate an
    existing edge or fold a triangle against the surface normal is skipped.
    """
    f, k, g, l, n, skey = _interior_edge_pairs(F)
    c = F[f, k]
    d = F[g, l]
    a = F[f, (k + 1) % 3]
    b = F[f, (k + 2) % 3]
    if mode == "delaunay":

        def angle_at(p, q, r):
            u = V[q] - V[p]
            w = V[r] - V[p]
            return np.arctan2(np.linalg.norm(np.cross(u, w), axis=1), np.einsum("ij,ij->i", u, w))

        gain = angle_at(c, a, b) + angle_at(d, b, a) - math.pi
        cand = np.nonzero(gain > 1e-9)[0]
    else:
        # valence = incident faces, plus one on the boundary
        val = np.bincount(F.ravel(), minlength=len(V)) + boundary
        opt = np.where(boundary, 4, 6)

        def dev(x, dx):
            return (val[x] + dx - opt[x]) ** 2

        gain = (dev(a, 0) + dev(b, 0) + dev(c, 0) + dev(d, 0)) - (
            dev(a, -1) + dev(b, -1) + dev(c, 1) + dev(d, 1)
        )
        cand = np.nonzero(gain > 0)[0]
    if len(cand) == 0:
        return F, 0
    ca, cb, cc_, cd = a[cand], b[cand], c[cand], d[cand]
    T1 = np.stack([cc_, ca, cd], axis=1)
    T2 = np.stack([cd, cb, cc_], axis=1)
    # the new triangles (c, a, d) and (d, b, c) must face the same way as the surface
    n1 = np.cross(V[ca] - V[cc_], V[cd] - V[cc_])
    n2 = np.cross(V[cb] - V[cd], V[cc_] - V[cd])
    ref = normal_of((V[cc_] + V[cd] + V[ca] + V[cb]) / 4.0)
    ok = (np.einsum("ij,ij->i", n1, ref) > 0) & (np.einsum("ij,ij->i", n2, ref) > 0)
    # the new edge must not exist already (possible around valence-3 vertices)
    ok &= ~(_contains(skey, cc_ * n + cd) | _contains(skey, cd * n + cc_))
    pri = gain[cand].astype(np.float64)
    if mode == "valence":
        new_min = np.minimum(_corner_angles(V, T1).min(axis=1), _corner_angles(V, T2).min(axis=1))
        ok &= new_min > math.radians(_VALENCE_FLIP_MIN_ANGLE)
        pri = pri + 1e-3 * new_min  # among equal gains prefer the better-shaped result
    cand, pri = cand[ok], pri[ok]
    if len(cand) == 0:
        return F, 0
    # independent set: an edge flips if it has the highest priority at both its faces
    pri = pri + 1e-12 * np.arange(len(cand)) / len(cand)
    best = np.full(len(F), -np.inf)
    np.maximum.at(best, f[cand], pri)
    np.maximum.at(best, g[cand], pri)
    cand = cand[(best[f[cand]] == pri) & (best[g[cand]] == pri)]
    quad = np.stack([a[cand], b[cand], c[cand], d[cand]], axis=1)
    if mode == "valence":
        # vertex-disjoint: drop every flip that shares a vertex with another one
        counts = np.bincount(quad.ravel(), minlength=len(V))
        cand = cand[(counts[quad] == 1).all(axis=1)]
    else:
        # two flips creating the same edge: keep the first
        key = np.minimum(c[cand], d[cand]) * n + np.maximum(c[cand], d[cand])
        _, first = np.unique(key, return_index=True)
        cand = cand[np.sort(first)]
    F = F.copy()
    F[f[cand]] = np.stack([c[cand], a[cand], d[cand]], axis=1)
    F[g[cand]] = np.stack([d[cand], b[cand], c[cand]], axis=1)
    return F, len(cand)


def delaunay_flips(V, F, normal_of: Callable, max_rounds: int = 100):
    """Flip until every interior edge is locally Delaunay (or ``max_rounds``)."""
    none = np.zeros(len(V), dtype=bool)
    for _ in range(max_rounds):
        F, flipped = _flip_round(V, F, normal_of, none, "delaunay")
        if flipped == 0:
            break
    return F


def _circumcentres(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Circumcentres (in each triangle's plane) and areas."""
    A, B, C = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    ab = B - A
    ac = C - A
    n = np.cross(ab, ac)
    nn = np.einsum("ij,ij->i", n, n)
    num = (
        np.cross(n, ab) * np.einsum("ij,ij->i", ac, ac)[:, None]
        + np.cross(ac, n) * np.einsum("ij,ij->i", ab, ab)[:, None]
    )
    cc = A + num / (2.0 * nn[:, None])
    return cc, 0.5 * np.sqrt(nn)


def _odt_step(V, F, surface: _Surface, movable: np.ndarray, step: float = 1.0):
    """One ODT smoothing step: interior vertices move tangentially toward the area-weighted mean
    of their triangles' circumcentres (Chen & Xu's optimal Delaunay triangulation update), then
    back onto the surface. Vertices whose move would fold a triangle stay where they were.
    """
    cc, area = _circumcentres(V, F)
    idx = F.T.ravel()
    wsum = np.bincount(idx, weights=np.tile(area, 3), minlength=len(V))
    weighted = np.tile(cc * area[:, None], (3, 1))
    acc = np.stack([np.bincount(idx, weights=weighted[:, d], minlength=len(V)) for d in range(3)], axis=1)
    target = acc / np.maximum(wsum, 1e-300)[:, None]
    disp = np.where(movable[:, None], target - V, 0.0)
    N = surface.normal(V)
    disp -= np.einsum("ij,ij->i", disp, N)[:, None] * N
    Vn = V.copy()
    Vn[movable] = surface.project(V[movable] + step * disp[movable])

    def signed_area(X):
        fn = np.cross(X[F[:, 1]] - X[F[:, 0]], X[F[:, 2]] - X[F[:, 0]])
        return np.einsum("ij,ij->i", fn, surface.normal(X[F].mean(axis=1)))

    # guard against folds: revert the vertices of any triangle that turned over or shrank a lot
    before = signed_area(V)
    reverted = np.zeros(len(V), dtype=bool)
    for _ in range(10):
        after = signed_area(Vn)
        bad = (after <= 0.0) | (after < 0.2 * before)
        idx = np.unique(F[bad].ravel())
        idx = idx[~reverted[idx]]
        if len(idx) == 0:
            break
        Vn[idx] = V[idx]
        reverted[idx] = True
    return Vn


def _split_largest(V, F, surface: _Surface, count: int):
    """Insert a vertex at the centroid of each of the ``count`` largest triangles (+2 faces each).

    This is how the exact requested triangle count is reached; the quality pass that follows
    flips and smooths the new vertices into place.
    """
    if count <= 0:
        return V, F
    P = V[F]
    area = 0.5 * np.linalg.norm(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), axis=1)
    pick = np.argsort(-area, kind="stable")[:count]
    newv = surface.project(P[pick].mean(axis=1))
    ids = np.arange(len(V), len(V) + len(pick))
    a, b, c = F[pick, 0], F[pick, 1], F[pick, 2]
    F = F.copy()
    F[pick] = np.stack([a, b, ids], axis=1)
    extra = np.concatenate([np.stack([b, c, ids], axis=1), np.stack([c, a, ids], axis=1)])
    return np.vstack([V, newv]), np.vstack([F, extra])


def _compact(V, F, *masks):
    """Drop unused vertices; ``masks`` (per-vertex arrays) are compacted alongside."""
    mask = np.zeros(len(V), dtype=bool)
    mask[F.ravel()] = True
    used = np.nonzero(mask)[0]  # = np.unique(F.ravel()), without the sort
    remap = np.full(len(V), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return (V[used], remap[F], *(m[used] for m in masks))


def _collapse_bad(V, F, fixed, surface: _Surface, min_angle_deg: float, mark: bool = False, fast: bool = False):
    """Collapse the shortest collapsible edge of every triangle whose minimum angle is below
    ``min_angle_deg``; returns (V, F, fixed, number of collapses).

    Smoothing and flips cannot repair a vertex cluster or a vertex pressed onto the boundary
    (remesh_botsch leaves a few); removing a vertex can. Each collapse removes two faces, which
    the caller restores by splits elsewhere. A collapse is done only if it keeps the mesh a
    manifold of the same topology (link condition), never moves a fixed (boundary) vertex and
    folds no triangle. Sequential and in Python: it touches a handful of triangles.
    """
    if fast:  # the angles of the faces that may be bad only (the law of cosines picks them)
        P0, P1, P2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
        l0, l1, l2 = (_dot(e, e) for e in (P2 - P1, P0 - P2, P1 - P0))
        c2 = math.cos(math.radians(min_angle_deg)) ** 2 * 0.999
        may = np.zeros(len(F), dtype=bool)
        for lo, la, lb in ((l0, l1, l2), (l1, l2, l0), (l2, l0, l1)):
            num = la + lb - lo
            may |= (num > 0) & (num * num > 4.0 * c2 * la * lb)
        may = np.nonzero(may)[0]
        ang = np.full(len(F), np.inf)
        ang[may] = _corner_angles(V, F[may]).min(axis=1)
    else:
        ang = _corner_angles(V, F).min(axis=1)
    bad = np.nonzero(ang < math.radians(min_angle_deg))[0]
    if len(bad) == 0:
        return (V, F, fixed, 0, np.zeros(len(V), dtype=bool)) if mark else (V, F, fixed, 0)
    bad = bad[np.argsort(ang[bad], kind="stable")]
    touched = np.zeros(len(V), dtype=bool)
    V = V.copy()
    # every vertex a collapse touches is a vertex of a bad triangle (the kept one of a collapse
    # is), so the faces around those are all the bookkeeping needs
    near = np.zeros(len(V), dtype=bool)
    near[F[bad].ravel()] = True
    local = np.nonzero(near[F].any(axis=1))[0]
    Fl = dict(zip(local.tolist(), F[local].tolist()))
    alive = np.ones(len(F), dtype=bool)
    vf: dict[int, list[int]] = {}
    for f, tri in Fl.items():
        for v in tri:
            vf.setdefault(v, []).append(f)

    def faces_of(v):
        return {f for f in vf[v] if alive[f]}

    def ring(fs, v):
        return {u for f in fs for u in Fl[f] if u != v}

    done = 0
    for t in bad:
        if not alive[t]:
            continue
        tri = Fl[t]
        pairs = sorted(
            ((tri[i], tri[(i + 1) % 3]) for i in range(3)),
            key=lambda e: float(np.linalg.norm(V[e[0]] - V[e[1]])),
        )
        for p, q in pairs:
            if fixed[p] and fixed[q]:
                continue
            keep, rem = (q, p) if fixed[q] else (p, q)
            fk, fr = faces_of(keep), faces_of(rem)
            shared = fk & fr
            if len(shared) != 2:
                continue
            opposite = {u for f in shared for u in Fl[f]} - {keep, rem}
            if ring(fk, keep) & ring(fr, rem) != opposite:
                continue
            if fixed[keep]:
                pos = V[keep]
            else:
                pos = surface.project(((V[keep] + V[rem]) / 2.0)[None])[0]
            moved = [f for f in (fk | fr) - shared]
            newtris = np.array([[keep if u == rem else u for u in Fl[f]] for f in moved])
            old = V[keep].copy()
            V[keep] = pos
            P = V[newtris]
            fn = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
            ok = np.all(np.einsum("ij,ij->i", fn, surface.normal(P.mean(axis=1))) > 0)
            if ok:
                new_min = _corner_angles(V, newtris).min()
                ok = new_min > ang[t]
            if not ok:
                V[keep] = old
                continue
            touched[keep] = True
            for f in shared:
                alive[f] = False
            for f, nt in zip(moved, newtris.tolist()):
                Fl[f] = nt
                if f in fr:
                    vf[keep].append(f)
            done += 1
            break
    F = F.copy()
    F[local] = np.asarray([Fl[f] for f in local.tolist()], dtype=np.int64).reshape(-1, 3)
    F = F[alive]
    if mark:
        V, F, fixed, touched = _compact(V, F, fixed, touched)
        return V, F, fixed, done, touched
    V, F, fixed = _compact(V, F, fixed)
    return V, F, fixed, done


def _smooth(V, F, surface, fixed, iterations, valence_rounds):
    """Delaunay flips + ODT to convergence, then valence flips + ODT, then a last Delaunay pass
    (which, after the ODT steps, undoes almost none of the valence flips)."""
    movable = ~fixed
    for _ in range(iterations):
        F = delaunay_flips(V, F, surface.normal)
        V = _odt_step(V, F, surface, movable)
    for _ in range(valence_rounds):
        F, flipped = _flip_round(V, F, surface.normal, fixed, "valence")
        if flipped == 0:
            break
        for _ in range(2):
            V = _odt_step(V, F, surface, movable)
    return V, delaunay_flips(V, F, surface.normal)


def _build(
    V0: np.ndarray,
    F0: np.ndarray,
    surface: _Surface,
    h: float,
    target: int,
    smooth_iterations: int = 20,
) -> tuple[np.ndarray, np.ndarray]:
    """Base triangulation -> remesh_botsch -> exact count -> flips + ODT -> (V, F).

    ``target`` must have the parity the topology allows (faces = 2V - B - 2χ is fixed by V and
    the boundary); boundary vertices of the base mesh are kept bit-exactly and never move.
    """
    gpy = gpytoolbox()

    boundary = np.zeros(len(V0), dtype=bool)
    for loop in _boundary_loops(F0):
        boundary[loop] = True
    bpos = V0[boundary]

    hh = h * math.sqrt(1.03)  # aim a little low: splits make up the rest exactly
    for _ in range(6):
        V, F = gpy.remesh_botsch(V0, F0.astype(np.int32), i=10, h=hh, project=True)
        V = np.asarray(V, dtype=np.float64)
        F = np.asarray(F, dtype=np.int64)
        if len(F) <= target:
            break
        hh *= math.sqrt(len(F) / target) * 1.01
    V, F = _compact(V, F)
    # remesh_botsch keeps boundary vertices (it neither moves nor splits them); make them
    # bit-exact copies of the input ones, which lie exactly on the parametric outline
    fixed = np.zeros(len(V), dtype=bool)
    for loop in _boundary_loops(F):
        fixed[loop] = True
    if fixed.any():
        from scipy.spatial import cKDTree

        dist, idx = cKDTree(bpos).query(V[fixed])
        if dist.max() > 1e-9 * max(1.0, h):
            raise RuntimeError("remesh_botsch moved a boundary vertex")
        V[fixed] = bpos[idx]
    V[~fixed] = surface.project(V[~fixed])
    # the orientation must follow the surface normal (remesh_botsch preserves it; make sure)
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    if np.einsum("ij,ij->i", fn, surface.normal(V[F].mean(axis=1))).sum() < 0:
        F = F[:, [0, 2, 1]]

    iterations, valence_rounds = smooth_iterations, 12
    rounds = 8
    for r in range(rounds):
        deficit = target - len(F)
        if deficit > 0:
            n0 = len(V)
            V, F = _split_largest(V, F, surface, deficit // 2)
            fixed = np.concatenate([fixed, np.zeros(len(V) - n0, dtype=bool)])
        V, F = _smooth(V, F, surface, fixed, iterations, valence_rounds)
        if r == rounds - 1:
            break  # keep the count exact rather than collapse once more
        V, F, fixed, collapsed = _collapse_bad(V, F, fixed, surface, _COLLAPSE_BELOW)
        if collapsed == 0:
            break
        iterations, valence_rounds = max(6, smooth_iterations // 4), 4
    return V, F


# --------------------------------------------------------------------------------------------
# Checks
# --------------------------------------------------------------------------------------------


def _check_measures(V: np.ndarray, F: np.ndarray, he: np.ndarray, n: int) -> dict:
    """The entries of :func:`quality` that :func:`_check` reads (vertices, euler_characteristic,
    boundary_loops, min_angle_deg), the same values at half the cost (every load of a built-in
    runs it, cached ones too), for a mesh whose directed edges ``he`` are all distinct: each
    undirected edge is then used once (a boundary edge) or twice (both ways)."""
    ukey = np.minimum(he[:, 0], he[:, 1]) * n + np.maximum(he[:, 0], he[:, 1])
    u = np.sort(ukey)
    first = np.r_[True, u[1:] != u[:-1]]
    single = u[first & np.r_[first[1:], True]]  # the undirected edges used once
    bnd = he[_contains(single, ukey)] if len(single) else he[:0]
    used = np.zeros(len(V), dtype=bool)
    used[F.ravel()] = True
    min_ang = np.degrees(_corner_angles(V, F).min(axis=1))
    return {"vertices": int(used.sum()), "euler_characteristic": int(used.sum() - int(first.sum()) + len(F)),
            "boundary_loops": len(_trace_loops(bnd)),
            "min_angle_deg": float(min_ang.min()) if len(F) else float("nan")}


def _check(mesh: Mesh, name: str, euler: int, loops: int, requested: int | None = None) -> Mesh:
    """Refuse a built-in that is not what it claims to be (topology, orientation, size); warn
    when its minimum angle is below the floor the simulation is calibrated on."""
    V, F = mesh.vertices, mesh.faces
    he = np.concatenate([F[:, [1, 2]], F[:, [2, 0]], F[:, [0, 1]]])
    n = int(F.max()) + 1
    key = np.sort(he[:, 0] * n + he[:, 1])
    if (key[1:] == key[:-1]).any():
        raise RuntimeError(f"builtin:{name}: a directed edge occurs twice (non-manifold or mis-oriented)")
    q = _check_measures(V, F, he, n)
    if q["euler_characteristic"] != euler or q["boundary_loops"] != loops:
        raise RuntimeError(
            f"builtin:{name}: expected Euler characteristic {euler} with {loops} boundary loops, "
            f"got {q['euler_characteristic']} and {q['boundary_loops']}"
        )
    if q["vertices"] != len(V):
        raise RuntimeError(f"builtin:{name}: unreferenced vertices")
    if requested is not None and abs(len(F) - requested) > 0.03 * requested:
        raise RuntimeError(f"builtin:{name}: {len(F)} triangles for {requested} requested")
    if q["min_angle_deg"] < _MIN_ANGLE_FLOOR:
        warnings.warn(
            f"builtin:{name}: minimum angle {q['min_angle_deg']:.1f}° is below {_MIN_ANGLE_FLOOR}°",
            RuntimeWarning,
            stacklevel=3,
        )
    return mesh


# --------------------------------------------------------------------------------------------
# Cache
# --------------------------------------------------------------------------------------------


def _cache_dir() -> Path | None:
    """``$CRACKLE_MESH_CACHE`` (``0``/``off`` disables), else ``~/.cache/crackle/meshes``."""
    env = os.environ.get("CRACKLE_MESH_CACHE")
    if env is not None and env.strip().lower() in ("", "0", "off", "no", "false"):
        return None
    if env:
        return Path(env).expanduser()
    return Path.home() / ".cache" / "crackle" / "meshes"


def _cache_path(spec: str, fast: bool = False) -> Path | None:
    d = _cache_dir()
    if d is None:
        return None
    # the fast construction has its own version, so that bumping it leaves the others' entries
    version = f"v{_ALGORITHM_VERSION}f{_FAST_VERSION}" if fast else f"v{_ALGORITHM_VERSION}"
    digest = hashlib.sha256(f"{version}:{spec}".encode()).hexdigest()[:24]
    return d / f"{digest}.npz"


def _cache_load(spec: str, fast: bool = False) -> Mesh | None:
    path = _cache_path(spec, fast)
    if path is None or not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["source"]) != spec:
                return None
            V = z["vertices"]
            F = z["faces"]
        if V.dtype != np.float64 or F.dtype != np.int64 or V.ndim != 2 or F.ndim != 2:
            return None
        if V.shape[1] != 3 or F.shape[1] != 3 or F.min() < 0 or F.max() >= len(V):
            return None
        return Mesh(V, F, spec)
    except Exception:  # a corrupt or foreign file is just a cache miss
        return None


def _cache_store(mesh: Mesh, fast: bool = False) -> None:
    path = _cache_path(mesh.source, fast)
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path, suffix=".npz") as tmp, open(tmp, "wb") as fh:
            np.savez(fh, vertices=mesh.vertices, faces=mesh.faces, source=np.array(mesh.source))
    except OSError:  # unwritable cache: build every time, never fail
        pass


def _spec(name: str, **options) -> str:
    return f"builtin:{name}?" + "&".join(f"{k}={_fmt(v)}" for k, v in options.items())


def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        raise TypeError("boolean options are not supported")
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return repr(float(v))


def _cached(spec: str, build: Callable[[], tuple[np.ndarray, np.ndarray]], fast: bool = False) -> Mesh:
    """``fast``: the mesh comes from the fast construction (its cache entries are versioned
    apart from the others)."""
    hit = _cache_load(spec, fast)
    if hit is not None:
        return hit
    V, F = build()
    mesh = Mesh(V, F, spec)
    _cache_store(mesh, fast)
    return mesh


def _fast(triangles: int) -> bool:
    """Whether a request of this size uses the fast construction (see _FAST_ABOVE)."""
    return int(triangles) > _FAST_ABOVE


def _check_count(name: str, triangles: int) -> int:
    triangles = int(triangles)
    if triangles < _MIN_TRIANGLES:
        raise MeshError(f"builtin:{name}: triangles must be at least {_MIN_TRIANGLES}, got {triangles}")
    return triangles


def _points_for_edge(area: float, edge: float) -> int:
    """Vertices of a triangulation of ``area`` with edges about ``edge`` long. Curved bases
    start at least this dense (edge below half the radius of curvature) so that their chordal
    triangles do not fold, whatever the target size."""
    return int(area / (0.5 * math.sqrt(3.0) * edge**2)) + 1


def _uniform_count(length: float, h: float, minimum: int = 3) -> int:
    return max(minimum, int(round(length / h)))


# --------------------------------------------------------------------------------------------
# The fast construction for large meshes (above _FAST_ABOVE triangles)
# --------------------------------------------------------------------------------------------

# Requests above this many triangles use the Poisson-disk construction below instead of
# remesh_botsch (which takes minutes from ~100k triangles and ~11 minutes at 1M). Every size in
# use below it (the defaults, the presets' 72,202, the bench's 79,202) keeps its exact mesh.
_FAST_ABOVE = 80_000
# Cache key version of the fast construction (bump when it changes).
_FAST_VERSION = 2
# Random sequential adsorption (a maximal Poisson-disk sampling in random order) jams at a disk
# packing fraction of 0.547: n points of exclusion radius r cover n * pi r^2 / 4 = 0.547 * area.
_RSA_PACKING = 0.547
# Smoothing passes (Delaunay flips + one ODT step each) of the fast construction: enough to
# lift the minimum angle above 30°, few enough that the mesh stays unstructured.
_FAST_SMOOTH = 4
# Exclusion radius of the fast sampling relative to the jamming radius: a few rounds of darts
# reach the requested count at this radius (at the jamming radius they take tens of rounds).
_PD_SCALE = 0.84


def _greedy_mis(n: int, pairs: np.ndarray, rng) -> np.ndarray:
    """Indices of the greedy maximal independent set of a conflict graph, in a random priority
    order (Luby's rounds with fixed priorities give exactly the sequential greedy result, i.e.
    random sequential adsorption among the candidates), vectorised."""
    pri = rng.permutation(n)
    alive = np.ones(n, dtype=bool)
    chosen = np.zeros(n, dtype=bool)
    i = np.concatenate([pairs[:, 0], pairs[:, 1]]).astype(np.int64)
    j = np.concatenate([pairs[:, 1], pairs[:, 0]]).astype(np.int64)
    while True:
        live = alive[i] & alive[j]
        i, j = i[live], j[live]
        beaten = np.zeros(n, dtype=bool)
        beaten[i[pri[j] < pri[i]]] = True
        win = alive & ~beaten
        if not win.any():
            break
        chosen |= win
        alive &= ~win
        alive[j[win[i]]] = False
        if not alive.any():
            break
    return np.nonzero(chosen)[0]


def _poisson_disk(sample: Callable, r: float, fixed_X: np.ndarray, count: int, rng, rounds: int = 6):
    """Poisson-disk points (no two closer than ``_PD_SCALE * r`` in the embedding, none that
    close to ``fixed_X``), exactly ``count`` of them, by rounds of dart throwing: each round
    throws ``2 * count`` uniform candidates, drops those too close to the points so far and keeps
    a greedy maximal independent set of the rest (random sequential adsorption). ``r`` is the
    radius at which a maximal sampling would have ``count`` points; at ``_PD_SCALE * r`` a few
    rounds reach the count, the last round is cut to a random subset. Should the rounds not
    reach it, further ones at a radius shrinking by 4% fill the largest gaps.

    ``sample(k)`` returns (U, X): k candidates uniform by area, as parameters U and embedding
    coordinates X. Returns (U, X) of the chosen points.
    """
    from scipy.spatial import cKDTree

    dim_u = None
    Us: list[np.ndarray] = []
    Xs: list[np.ndarray] = []
    have = 0
    block = fixed_X
    rad = _PD_SCALE * r
    for k in range(rounds + 40):
        if have >= count:
            break
        if k >= rounds:
            rad *= 0.96
        U, X = sample(max(2 * count, 1000) if k < rounds else max(4 * (count - have), 1000))
        dim_u = U.shape[1]
        if len(block):
            d, _ = cKDTree(block).query(X, distance_upper_bound=rad, workers=-1)
            keep = ~(d < rad)
            U, X = U[keep], X[keep]
        if len(X) == 0:
            continue
        pairs = cKDTree(X).query_pairs(rad, output_type="ndarray")
        sel = _greedy_mis(len(X), pairs, rng)
        if have + len(sel) > count:
            sel = np.sort(rng.choice(sel, count - have, replace=False))
        Us.append(U[sel])
        Xs.append(X[sel])
        have += len(sel)
        block = np.vstack([block, X[sel]]) if len(block) else X[sel]
    U = np.concatenate(Us) if Us else np.zeros((0, dim_u or 2))
    X = np.concatenate(Xs) if Xs else np.zeros((0, fixed_X.shape[1]))
    return U, X


def _pd_radius(area: float, points: int) -> float:
    """Exclusion radius at which a maximal Poisson-disk sampling of ``area`` has ``points``."""
    return math.sqrt(4.0 * _RSA_PACKING * area / (math.pi * max(points, 1)))


def _fast_finish(V, F, surface: _Surface, fixed: np.ndarray, target: int, name: str):
    """Orientation, exact count check, then flips + ODT passes (boundary fixed)."""
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    if np.einsum("ij,ij->i", fn, surface.normal(V[F].mean(axis=1))).sum() < 0:
        F = F[:, [0, 2, 1]]
    if len(F) != target:
        raise RuntimeError(f"builtin:{name}: fast construction made {len(F)} triangles, expected {target}")
    movable = ~fixed
    normal = surface.normal
    twin = _twins(F)
    for _ in range(_FAST_SMOOTH):
        F, twin = _fast_flips(V, F, twin, normal, 3)
        V = _odt_fast(V, F, surface, movable)
    F, twin = _fast_flips(V, F, twin, normal)
    # the few triangles still below 30° (where the sampling left a gap or a cluster): collapse
    # their shortest edge, restore the count by centroid splits, smooth again
    for _ in range(3):
        V, F, fixed, collapsed, touched = _collapse_bad(V, F, fixed, surface, _COLLAPSE_BELOW, mark=True, fast=True)
        if collapsed == 0:
            break
        n0 = len(V)
        V, F = _split_largest(V, F, surface, (target - len(F)) // 2)
        fixed = np.concatenate([fixed, np.zeros(len(V) - n0, dtype=bool)])
        touched = np.concatenate([touched, np.ones(len(V) - n0, dtype=bool)])
        twin = _twins(F)
        # flips and ODT only around the changes (three rings of the kept and the new vertices)
        region = touched
        for _ in range(3):
            fm = region[F].any(axis=1)
            region = np.zeros(len(V), dtype=bool)
            region[F[fm].ravel()] = True
        move = region & ~fixed
        faces = np.nonzero(move[F].any(axis=1))[0]
        m = len(F)

        def local_edges():
            h = (np.arange(3)[:, None] * m + faces[None, :]).ravel()
            tw = twin[h]
            return np.unique(np.minimum(h, tw)[tw >= 0])

        for _ in range(2):
            F, twin = _fast_flips(V, F, twin, normal, active=local_edges())
            V = _odt_fast(V, F, surface, move, faces)
        F, twin = _fast_flips(V, F, twin, normal, active=local_edges())
    return V, F


def _fast_delaunay(P2: np.ndarray) -> np.ndarray:
    """:func:`_delaunay_ccw` for the fast construction: gpytoolbox's CDT (an incremental
    Delaunay, about five times faster than Qhull here, the same triangles for points in general
    position), Qhull where it is missing or fails."""
    try:
        gpy = gpytoolbox()
        V2, T = gpy.triangulate_polygon(P2, None, 0.0, 0.0)
        if V2.shape != P2.shape or not np.array_equal(V2, P2) or len(T) == 0:
            raise ValueError("CDT changed the points")
    except Exception:
        return _delaunay_ccw(P2)
    T = np.asarray(T, dtype=np.int64)
    a, b, c = P2[T[:, 0]], P2[T[:, 1]], P2[T[:, 2]]
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    T[area2 < 0] = T[area2 < 0][:, [0, 2, 1]]
    scale = np.ptp(P2, axis=0).max() ** 2
    return T[np.abs(area2) > 1e-12 * scale]


def _periodic_band_delaunay(P2: np.ndarray, period_x: float, period_y: float | None, band_x: float,
                            band_y: float = 0.0) -> np.ndarray:
    """:func:`_periodic_delaunay` with copies only of the points within a band of the seams
    (wide enough to hold every triangle that crosses a seam), not of the whole domain."""
    n = len(P2)
    tiles = [P2]
    ids = [np.arange(n)]
    sx_list = (-1, 0, 1)
    sy_list = (-1, 0, 1) if period_y is not None else (0,)
    for sx in sx_list:
        for sy in sy_list:
            if sx == 0 and sy == 0:
                continue
            Q = P2 + np.array([sx * period_x, sy * (period_y or 0.0)])
            ok = np.ones(n, dtype=bool)
            if sx:
                ok &= (Q[:, 0] > -band_x) & (Q[:, 0] < period_x + band_x)
            if sy:
                ok &= (Q[:, 1] > -band_y) & (Q[:, 1] < period_y + band_y)
            tiles.append(Q[ok])
            ids.append(np.nonzero(ok)[0])
    Q = np.concatenate(tiles)
    ids = np.concatenate(ids)
    T = _fast_delaunay(Q)
    cen = Q[T].mean(axis=1)
    keep = (cen[:, 0] >= 0.0) & (cen[:, 0] < period_x)
    if period_y is not None:
        keep &= (cen[:, 1] >= 0.0) & (cen[:, 1] < period_y)
    return ids[T[keep]]


def _fast_planar(outline: np.ndarray, area: float, target: int, seed: int, inside: Callable, name: str, box=None):
    rng = np.random.default_rng(seed)
    B = len(outline)
    n_in = (target + B + 2) // 2 - B  # faces = 2V - B - 2
    r = _pd_radius(area, int(0.97 * n_in))

    def sample(k):
        P = rng.uniform(-1.0, 1.0, size=(k, 2))
        if box is not None:
            P = P * np.asarray(box)
        P = P[inside(P)]
        return P, P

    inner, _ = _poisson_disk(sample, r, outline, n_in, rng)
    P2 = np.vstack([outline, inner])
    F = _fast_delaunay(P2)
    V = np.c_[P2, np.zeros(len(P2))]
    fixed = np.zeros(len(V), dtype=bool)
    fixed[:B] = True
    return _fast_finish(V, F, _PlaneZ(), fixed, target, name)


def _cross(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays (np.cross without its generality)."""
    u0, u1, u2 = u[:, 0], u[:, 1], u[:, 2]
    w0, w1, w2 = w[:, 0], w[:, 1], w[:, 2]
    return np.stack([u1 * w2 - u2 * w1, u2 * w0 - u0 * w2, u0 * w1 - u1 * w0], axis=1)


def _dot(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", u, w)


def _corner_cots(V: np.ndarray, F: np.ndarray, corner: np.ndarray | None = None) -> np.ndarray:
    """Cotangents of the corner angles, (m, 3); with ``corner`` only that corner of each face."""
    P0, P1, P2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    e0, e1, e2 = P2 - P1, P0 - P2, P1 - P0  # edge opposite corner k
    inv = 1.0 / np.sqrt(_dot(n := _cross(e2, -e1), n))
    if corner is None:
        return np.stack([-_dot(e2, e1), -_dot(e0, e2), -_dot(e1, e0)], axis=1) * inv[:, None]
    E = np.stack([e0, e1, e2])  # (3, m, 3)
    i = np.arange(len(F))
    u, w = E[(corner + 2) % 3, i], E[(corner + 1) % 3, i]
    return -_dot(u, w) * inv


def _twins(F: np.ndarray) -> np.ndarray:
    """Twin of every half-edge h = k * m + f (the edge opposite corner k of face f, from
    F[f, k+1] to F[f, k+2]) as a half-edge index, -1 on the boundary: one sort of the
    undirected edge keys."""
    m = len(F)
    n = int(F.max()) + 1
    A = F[:, [1, 2, 0]].T.ravel()
    B = F[:, [2, 0, 1]].T.ravel()
    ukey = np.minimum(A, B) * n + np.maximum(A, B)
    order = np.argsort(ukey, kind="stable")
    sk = ukey[order]
    i = np.nonzero(sk[1:] == sk[:-1])[0]
    twin = np.full(3 * m, -1, dtype=np.int64)
    twin[order[i]] = order[i + 1]
    twin[order[i + 1]] = order[i]
    return twin


def _fast_flips(V, F, twin, normal_of: Callable, max_rounds: int = 30, active: np.ndarray | None = None):
    """Lawson's Delaunay flips for the fast construction, in rounds of simultaneous flips (an
    independent set by faces, no fold against the surface normal, no flip at a valence-3
    vertex, no two flips making the same edge), on a half-edge structure (``twin``, see
    :func:`_twins`) that is updated in place of a new sort: the first round checks every
    interior edge (or the half-edges ``active``), each later one only the edges of the faces
    the round before flipped. Returns (F, twin)."""
    m = len(F)
    F = F.copy()
    twin = twin.copy()
    val = np.bincount(F.ravel(), minlength=len(V))
    ident = np.arange(3 * m)
    for rnd in range(max_rounds):
        if rnd == 0 and active is None:
            # every interior edge, from the cotangents of all corners (one pass over the faces)
            h = np.nonzero(twin > ident)[0]
            cot = _corner_cots(V, F).T.ravel()
            gain = -(cot[h] + cot[twin[h]])
        else:
            h = active
            if len(h) == 0:
                break
            hf, hk = h % m, h // m
            t = twin[h]
            tf, tk = t % m, t // m
            gain = -(_corner_cots(V, F[hf], hk) + _corner_cots(V, F[tf], tk))
        # locally Delaunay unless cot(angle at c) + cot(angle at d) < 0
        s = np.nonzero(gain > 1e-9)[0]
        if len(s) == 0:
            break
        h, gain = h[s], gain[s]
        t = twin[h]
        f, k = h % m, h // m
        g, l = t % m, t // m
        c = F[f, k]
        a = F[f, (k + 1) % 3]
        b = F[f, (k + 2) % 3]
        d = F[g, l]
        Va, Vb, Vc, Vd = V[a], V[b], V[c], V[d]
        n1 = _cross(Va - Vc, Vd - Vc)
        n2 = _cross(Vb - Vd, Vc - Vd)
        ref = normal_of((Va + Vb + Vc + Vd) / 4.0)
        ok = (np.einsum("ij,ij->i", n1, ref) > 0) & (np.einsum("ij,ij->i", n2, ref) > 0)
        ok &= (val[a] > 3) & (val[b] > 3)
        s = np.nonzero(ok)[0]
        if len(s) == 0:
            break
        pri = gain[s] + 1e-12 * np.arange(len(s)) / len(s)
        best = np.full(m, -np.inf)
        np.maximum.at(best, f[s], pri)
        np.maximum.at(best, g[s], pri)
        s = s[(best[f[s]] == pri) & (best[g[s]] == pri)]
        key = np.minimum(c[s], d[s]) * len(V) + np.maximum(c[s], d[s])
        _, first = np.unique(key, return_index=True)
        first = np.sort(first)
        lost = h[s[np.setdiff1d(np.arange(len(s)), first)]]  # same new edge: try again next round
        s = s[first]
        f, k, g, l, a, b, c, d = (x[s] for x in (f, k, g, l, a, b, c, d))
        # new faces f = (c, a, d), g = (d, b, c); the four outer edges keep their twins
        old = np.concatenate([((l + 1) % 3) * m + g, ((k + 2) % 3) * m + f, ((k + 1) % 3) * m + f, ((l + 2) % 3) * m + g])
        new = np.concatenate([f, 2 * m + f, g, 2 * m + g])
        ext = twin[old]
        ident[old] = new
        ext_new = np.where(ext >= 0, ident[np.maximum(ext, 0)], -1)
        ident[old] = old
        twin[new] = ext_new
        inner = ext >= 0
        twin[ext_new[inner]] = new[inner]
        twin[m + f] = m + g
        twin[m + g] = m + f
        F[f] = np.stack([c, a, d], axis=1)
        F[g] = np.stack([d, b, c], axis=1)
        np.subtract.at(val, a, 1)
        np.subtract.at(val, b, 1)
        np.add.at(val, c, 1)
        np.add.at(val, d, 1)
        # next round: the outer edges of the flipped faces
        tw = twin[new]
        active = np.unique(np.concatenate([np.minimum(new, tw)[tw >= 0], lost]))
    return F, twin


def _odt_fast(V, F, surface: _Surface, movable: np.ndarray, faces: np.ndarray | None = None):
    """:func:`_odt_step` for the fast construction: the same move, with the fold check done
    once over the faces and then only over the faces of the vertices it reverted. ``faces``:
    only these faces (which must hold every face of the movable vertices) take part."""
    if faces is not None:
        F = F[faces]
    P0, P1, P2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    ab, ac = P1 - P0, P2 - P0
    n = _cross(ab, ac)
    nn = _dot(n, n)
    cc = P0 + (_cross(n, ab) * _dot(ac, ac)[:, None] + _cross(ac, n) * _dot(ab, ab)[:, None]) / (2.0 * nn[:, None])
    area = 0.5 * np.sqrt(nn)
    # reference normal of each face for the fold check: the sum of its vertices' normals
    # before the move (the exact normal at the centroid costs a projection for curved surfaces)
    Nv = surface.normal(V)
    Nf = Nv[F[:, 0]] + Nv[F[:, 1]] + Nv[F[:, 2]]
    before = _dot(n, Nf)
    idx = F.T.ravel()
    w = np.tile(area, 3)
    wsum = np.bincount(idx, weights=w, minlength=len(V))
    mv = np.nonzero(movable)[0]
    target = np.stack([np.bincount(idx, weights=np.tile(cc[:, d] * area, 3), minlength=len(V))[mv] for d in range(3)], axis=1)
    target /= np.maximum(wsum[mv], 1e-300)[:, None]
    disp = target - V[mv]
    N = Nv[mv]
    disp -= _dot(disp, N)[:, None] * N
    Vn = V.copy()
    Vn[mv] = surface.project(V[mv] + disp)

    def signed_area(X, faces, ref):
        Q0, Q1, Q2 = X[faces[:, 0]], X[faces[:, 1]], X[faces[:, 2]]
        return _dot(_cross(Q1 - Q0, Q2 - Q0), ref)

    after = signed_area(Vn, F, Nf)
    bad = np.nonzero((after <= 0.0) | (after < 0.2 * before))[0]
    reverted = np.zeros(len(V), dtype=bool)
    for _ in range(10):
        vi = np.unique(F[bad].ravel())
        vi = vi[~reverted[vi]]
        if len(vi) == 0:
            break
        Vn[vi] = V[vi]
        reverted[vi] = True
        near = np.nonzero(reverted[F].any(axis=1))[0]
        a = signed_area(Vn, F[near], Nf[near])
        bad = near[(a <= 0.0) | (a < 0.2 * before[near])]
    return Vn


def _sphere_delaunay(X: np.ndarray) -> np.ndarray:
    """Delaunay triangles of points on the unit sphere (= their convex hull, as Qhull's
    ConvexHull gives them, but faster): the points below z = 0.25 projected stereographically
    from the north pole and those above z = -0.25 from the south pole, each set triangulated
    in the plane (CDT; stereographic projection keeps circles circles, so planar Delaunay
    triangles are spherical ones); a triangle is kept from the half holding its centroid when
    its circumcircle's cap stays inside that set's region (then no point outside the set can
    lie in it). Qhull where anything does not add up."""
    from scipy.spatial import ConvexHull

    n = len(X)
    try:
        gpy = gpytoolbox()
        parts = []
        for sign in (1.0, -1.0):  # pole (0, 0, sign); the region sign * z < 0.25
            ids = np.nonzero(sign * X[:, 2] < 0.25)[0]
            Y = X[ids]
            den = 1.0 - sign * Y[:, 2]
            P2 = np.c_[Y[:, 0] / den, sign * Y[:, 1] / den]
            V2, T = gpy.triangulate_polygon(P2, None, 0.0, 0.0)
            if V2.shape != P2.shape or not np.array_equal(V2, P2):
                raise ValueError("CDT changed the points")
            T = ids[np.asarray(T, dtype=np.int64)]
            A, B, C = X[T[:, 0]], X[T[:, 1]], X[T[:, 2]]
            nrm = _cross(B - A, C - A)
            nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
            d = _dot(nrm, A)
            nrm[d < 0] *= -1.0  # toward the cap (the side away from the centre)
            d = np.abs(d)
            phi = np.arccos(np.clip(sign * nrm[:, 2], -1.0, 1.0))  # cap centre from the pole
            theta = np.arccos(np.clip(d, -1.0, 1.0))  # cap radius
            # the cap's point nearest the pole is at angle phi - theta from it
            inside = (phi - theta) > math.acos(0.25) + 1e-9
            own = sign * (A[:, 2] + B[:, 2] + C[:, 2]) <= 0.0 if sign > 0 else sign * (A[:, 2] + B[:, 2] + C[:, 2]) < 0.0
            parts.append(T[inside & own])
        F = np.vstack(parts)
        if len(F) != 2 * n - 4:
            raise ValueError("wrong count")
        return F
    except Exception:
        return ConvexHull(X).simplices.astype(np.int64)


def _fast_sphere(target: int, seed: int):
    rng = np.random.default_rng(seed)
    n = (target + 4) // 2  # closed genus 0: faces = 2V - 4
    r = _pd_radius(4 * math.pi, int(0.97 * n))

    def sample(k):
        X = rng.normal(size=(k, 3))
        X /= np.linalg.norm(X, axis=1, keepdims=True)
        return X, X

    _, X = _poisson_disk(sample, r, np.zeros((0, 3)), n, rng)
    F = _sphere_delaunay(X)
    fn = np.cross(X[F[:, 1]] - X[F[:, 0]], X[F[:, 2]] - X[F[:, 0]])
    flip = np.einsum("ij,ij->i", fn, X[F].mean(axis=1)) < 0
    F[flip] = F[flip][:, [0, 2, 1]]
    return _fast_finish(X, F, _Sphere(), np.zeros(len(X), dtype=bool), target, "sphere")


def _fast_cylinder(target: int, seed: int, height: float, radius: float, nb: int):
    rng = np.random.default_rng(seed)
    circ = 2 * math.pi * radius
    area = circ * height
    n_in = (target + 2 * nb) // 2 - 2 * nb  # annulus: faces = 2V - B
    r = _pd_radius(area, int(0.97 * n_in))
    s = circ * np.arange(nb) / nb
    rims = np.concatenate([np.c_[s, np.full(nb, -height / 2)], np.c_[s, np.full(nb, height / 2)]])

    def lift(P2):
        th = P2[:, 0] / radius
        return np.c_[radius * np.cos(th), radius * np.sin(th), P2[:, 1]]

    def sample(k):
        P2 = np.c_[rng.uniform(0, circ, k), rng.uniform(-height / 2, height / 2, k)]
        return P2, lift(P2)

    U, X = _poisson_disk(sample, r, lift(rims), n_in, rng)
    P2 = np.vstack([rims, U])
    F = _periodic_band_delaunay(P2, circ, None, 8 * r)
    fixed = np.zeros(len(P2), dtype=bool)
    fixed[: 2 * nb] = True
    return _fast_finish(lift(P2), F, _Cylinder(radius), fixed, target, "cylinder")


def _fast_torus(target: int, seed: int, R: float, r: float):
    """Sampled on the surface; triangulated in conformal coordinates (u, w), dw = r dv / (R +
    r cos v), where the metric is (R + r cos v)^2 (du^2 + dw^2), so Delaunay there is nearly
    Delaunay on the torus (the flips finish it)."""
    rng = np.random.default_rng(seed)
    n = target // 2  # closed genus 1: faces = 2V
    area = 4 * math.pi**2 * R * r
    rad = _pd_radius(area, int(0.97 * n))
    vt = np.linspace(0.0, 2 * math.pi, 20001)
    gw = r / (R + r * np.cos(vt))
    wt = np.concatenate([[0.0], np.cumsum(0.5 * (gw[1:] + gw[:-1]) * np.diff(vt))])

    def sample(k):
        u = rng.uniform(0, 2 * math.pi, k)
        v = rng.uniform(0, 2 * math.pi, 2 * k)
        v = v[rng.uniform(0, R + r, 2 * k) < R + r * np.cos(v)]
        u = u[: len(v)]
        v = v[: len(u)]
        rho = R + r * np.cos(v)
        return np.c_[u, np.interp(v, vt, wt)], np.c_[rho * np.cos(u), rho * np.sin(u), r * np.sin(v)]

    U, X = _poisson_disk(sample, rad, np.zeros((0, 3)), n, rng)
    band = 8 * rad / (R - r)
    F = _periodic_band_delaunay(U, 2 * math.pi, float(wt[-1]), band, band)
    return _fast_finish(X, F, _Torus(R, r), np.zeros(len(X), dtype=bool), target, "torus")


def _fast_revolution(surface, r, z, rho, cdf, nb: int, target: int, seed: int, name: str):
    """Sampled on the surface, triangulated in the conformal plane of _revolution_build."""
    rng = np.random.default_rng(seed)
    s = surface.s
    area = float(np.sum(np.pi * (r[1:] + r[:-1]) * np.diff(s)))
    n_in = (target + nb + 2) // 2 - nb
    rad = _pd_radius(area, int(0.97 * n_in))
    tb = 2 * math.pi * np.arange(nb) / nb
    rim_X = np.c_[r[-1] * np.cos(tb), r[-1] * np.sin(tb), np.full(nb, z[-1])]
    rim_U = np.c_[rho[-1] * np.cos(tb), rho[-1] * np.sin(tb)]

    def sample(k):
        S = np.interp(rng.uniform(0.0, 1.0, k), cdf, s)
        TH = rng.uniform(0.0, 2 * math.pi, k)
        RR, ZZ, RHO = np.interp(S, s, r), np.interp(S, s, z), np.interp(S, s, rho)
        keep = S < s[-1]
        U = np.c_[RHO * np.cos(TH), RHO * np.sin(TH)]
        X = np.c_[RR * np.cos(TH), RR * np.sin(TH), ZZ]
        return U[keep], X[keep]

    U, X = _poisson_disk(sample, rad, rim_X, n_in, rng)
    F = _fast_delaunay(np.vstack([rim_U, U]))
    fixed = np.zeros(nb + len(U), dtype=bool)
    fixed[:nb] = True
    return _fast_finish(np.vstack([rim_X, X]), F, surface, fixed, target, name)


# --------------------------------------------------------------------------------------------
# The built-ins
# --------------------------------------------------------------------------------------------


def plane(triangles: int = 19602, seed: int = 0, aspect: str = "1:1", fast: bool | None = None) -> Mesh:
    """Square [-1, 1]² in z = 0, normal +z, unstructured isotropic triangles.

    19,602 triangles by default, the size of the thesis's planes (99 × 99 × 2). The outline is
    exactly straight (boundary points lie on x = ±1 or y = ±1) and keeps its corners.
    The count is exact when ``triangles`` is even (planar meshes with an even boundary can only
    have an even number of faces), otherwise one less. ``aspect`` "W:H" (or one number, W/H)
    makes it a rectangle of that width to height, the same area 4 and the same triangles
    (``builtin:plane?aspect=3:2``: [-√1.5, √1.5] × [-1/√1.5, 1/√1.5]). ``fast``: the fast
    construction (Poisson disk, see _FAST_ABOVE) at any size, or never; by default above
    _FAST_ABOVE triangles.
    """
    triangles = _check_count("plane", triangles)
    fast = _fast(triangles) if fast is None else bool(fast)
    seed = int(seed)
    r = _aspect(aspect)
    ax, ay = math.sqrt(r), 1.0 / math.sqrt(r)
    opts = {} if r == 1.0 else {"aspect": r}
    spec = _spec("plane", triangles=triangles, seed=seed, **opts)

    def build():
        h = _target_edge(4.0, triangles)
        nx, ny = _uniform_count(2.0 * ax, h), _uniform_count(2.0 * ay, h)
        tx = np.linspace(-ax, ax, nx + 1)[:-1]
        ty = np.linspace(-ay, ay, ny + 1)[:-1]
        ox, oy = np.ones_like(tx), np.ones_like(ty)
        # counter-clockwise, starting at each corner, so the four corners are vertices
        outline = np.concatenate([np.c_[tx, -ay * ox], np.c_[ax * oy, ty], np.c_[-tx, ay * ox], np.c_[-ax * oy, -ty]])
        box = None if r == 1.0 else (ax, ay)
        if fast:
            target = triangles - ((triangles - len(outline)) % 2)
            return _fast_planar(outline, 4.0, target, seed,
                                lambda P: (np.abs(P[:, 0]) < ax) & (np.abs(P[:, 1]) < ay), "plane", box)
        return _planar_build(outline, h, triangles, seed,
                             lambda P: (np.abs(P[:, 0]) < ax - 0.5 * h) & (np.abs(P[:, 1]) < ay - 0.5 * h), box)

    return _check(_cached(spec, build, fast), "plane", 1, 1, triangles)


_MAX_ASPECT = 20.0


def _aspect(text) -> float:
    """Width / height from "W:H" or one number; a MeshError unless it is between 1/20 and 20."""
    raw = str(text).strip()
    w, colon, h = raw.partition(":")
    try:
        r = float(w) / float(h) if colon else float(raw)
    except (ValueError, ZeroDivisionError):
        raise MeshError(f"option 'aspect' of builtin:plane must be W:H with positive numbers (e.g. 3:2), got {raw!r}") from None
    if colon and not (float(w) > 0 and float(h) > 0):
        raise MeshError(f"option 'aspect' of builtin:plane needs positive W and H, got {raw!r}")
    if not (math.isfinite(r) and 1.0 / _MAX_ASPECT <= r <= _MAX_ASPECT):
        raise MeshError(f"option 'aspect' of builtin:plane must be between 1:{_MAX_ASPECT:g} and {_MAX_ASPECT:g}:1, got {raw!r}")
    return r


def _planar_build(outline, h, triangles, seed, inside, box=None):
    """Planar domain in [-1, 1]² (or [-bx, bx] × [-by, by]): uniform outline + seeded random
    interior points -> _build."""
    rng = np.random.default_rng(seed)
    B = len(outline)
    target = triangles - ((triangles - B) % 2)  # faces = 2V - B - 2 has the parity of B
    n_interior = max(1, int(0.15 * (target + B + 2) / 2))  # sparse start: remeshing fills in
    pts = []
    while sum(len(p) for p in pts) < n_interior:
        P = rng.uniform(-1.0, 1.0, size=(2 * n_interior, 2))
        if box is not None:
            P = P * np.asarray(box)
        pts.append(P[inside(P)])
    inner = np.concatenate(pts)[:n_interior]
    P2 = np.vstack([outline, inner])
    F0 = _delaunay_ccw(P2)
    V0 = np.c_[P2, np.zeros(len(P2))]
    return _build(V0, F0, _PlaneZ(), h, target)


def disk(triangles: int = 12000, seed: int = 0) -> Mesh:
    """Unit disk in z = 0, centred at the origin, normal +z; boundary points on the unit circle."""
    triangles = _check_count("disk", triangles)
    seed = int(seed)
    spec = _spec("disk", triangles=triangles, seed=seed)

    def build():
        h = _target_edge(math.pi, triangles)
        nb = _uniform_count(2 * math.pi, h, 8)
        if (nb - triangles) % 2:
            nb += 1  # a boundary with the request's parity makes the exact count reachable
        th = 2 * math.pi * np.arange(nb) / nb
        outline = np.c_[np.cos(th), np.sin(th)]
        if _fast(triangles):
            return _fast_planar(outline, math.pi, triangles, seed, lambda P: np.hypot(P[:, 0], P[:, 1]) < 1.0, "disk")
        return _planar_build(outline, h, triangles, seed, lambda P: np.hypot(P[:, 0], P[:, 1]) < 1 - 0.5 * h)

    return _check(_cached(spec, build, _fast(triangles)), "disk", 1, 1, triangles)


def sphere(triangles: int = 12000, seed: int = 0) -> Mesh:
    """Unit sphere centred at the origin, closed, outward normals; vertices exactly on it."""
    from scipy.spatial import ConvexHull

    triangles = _check_count("sphere", triangles)
    seed = int(seed)
    spec = _spec("sphere", triangles=triangles, seed=seed)

    def build():
        target = triangles - triangles % 2  # closed genus 0: faces = 2V - 4
        if _fast(triangles):
            return _fast_sphere(target, seed)
        h = _target_edge(4 * math.pi, target)
        rng = np.random.default_rng(seed)
        n0 = max(50, int(0.15 * (target + 4) / 2))
        P = rng.normal(size=(n0, 3))
        P /= np.linalg.norm(P, axis=1, keepdims=True)
        F0 = ConvexHull(P).simplices.astype(np.int64)
        fn = np.cross(P[F0[:, 1]] - P[F0[:, 0]], P[F0[:, 2]] - P[F0[:, 0]])
        flip = np.einsum("ij,ij->i", fn, P[F0].mean(axis=1)) < 0
        F0[flip] = F0[flip][:, [0, 2, 1]]
        return _build(P, F0, _Sphere(), h, target)

    return _check(_cached(spec, build, _fast(triangles)), "sphere", 2, 0, triangles)


def cylinder(triangles: int = 12000, seed: int = 0, height: float = 2.0, radius: float = 0.5) -> Mesh:
    """Open cylinder around the z axis, z in [-height/2, height/2], outward normals.

    Two boundary loops (the rims), each with its points exactly on its circle.
    """
    triangles = _check_count("cylinder", triangles)
    seed = int(seed)
    height = float(height)
    radius = float(radius)
    if not (height > 0 and radius > 0):
        raise MeshError("builtin:cylinder: height and radius must be positive")
    spec = _spec("cylinder", triangles=triangles, seed=seed, height=height, radius=radius)

    def build():
        target = triangles - triangles % 2  # annulus: faces = 2V - B, B even
        area = 2 * math.pi * radius * height
        h = _target_edge(area, target)
        circ = 2 * math.pi * radius
        nb = _uniform_count(circ, h, 6)
        if _fast(triangles):
            return _fast_cylinder(target, seed, height, radius, nb)
        rng = np.random.default_rng(seed)
        s = circ * np.arange(nb) / nb
        rims = np.concatenate([np.c_[s, np.full(nb, -height / 2)], np.c_[s, np.full(nb, height / 2)]])
        n0 = max(int(0.15 * target / 2), _points_for_edge(area, 0.5 * radius))
        inner = np.c_[rng.uniform(0, circ, n0), rng.uniform(-height / 2 + 0.5 * h, height / 2 - 0.5 * h, n0)]
        P2 = np.vstack([rims, inner])
        F0 = _periodic_delaunay(P2, circ, None)
        th = P2[:, 0] / radius
        V0 = np.c_[radius * np.cos(th), radius * np.sin(th), P2[:, 1]]
        return _build(V0, F0, _Cylinder(radius), h, target)

    return _check(_cached(spec, build, _fast(triangles)), "cylinder", 0, 2, triangles)


def torus(triangles: int = 16000, seed: int = 0, R: float = 1.0, r: float = 0.4) -> Mesh:
    """Torus around the z axis (tube centre radius R, tube radius r), closed, outward normals."""
    triangles = _check_count("torus", triangles)
    seed = int(seed)
    R = float(R)
    r = float(r)
    if not (0 < r < R):
        raise MeshError("builtin:torus: need 0 < r < R")
    spec = _spec("torus", triangles=triangles, seed=seed, R=R, r=r)

    def build():
        target = triangles - triangles % 2  # closed genus 1: faces = 2V
        area = 4 * math.pi**2 * R * r
        h = _target_edge(area, target)
        if _fast(triangles):
            return _fast_torus(target, seed, R, r)
        rng = np.random.default_rng(seed)
        n0 = max(int(0.15 * target / 2), _points_for_edge(area, 0.5 * r))
        # area-uniform samples: density along the tube angle v is proportional to R + r cos v
        u = rng.uniform(0, 2 * math.pi, n0)
        v = np.empty(0)
        while len(v) < n0:
            cand = rng.uniform(0, 2 * math.pi, 2 * n0)
            keep = rng.uniform(0, R + r, 2 * n0) < R + r * np.cos(cand)
            v = np.concatenate([v, cand[keep]])
        v = v[:n0]
        P2 = np.c_[u * R, v * r]
        F0 = _periodic_delaunay(P2, 2 * math.pi * R, 2 * math.pi * r)
        rho = R + r * np.cos(v)
        V0 = np.c_[rho * np.cos(u), rho * np.sin(u), r * np.sin(v)]
        return _build(V0, F0, _Torus(R, r), h, target)

    return _check(_cached(spec, build, _fast(triangles)), "torus", 0, 0, triangles)


def vase(triangles: int = 16000, seed: int = 0) -> Mesh:
    """A vase, a surface of revolution about the z axis like the one of the thesis's parameter
    study (Figs. 8.14-8.26): closed rounded bottom at z = 0, a body bulging to radius 0.72, a
    neck of radius 0.28 at z = 1.6 and a flared lip at z = 2, open there (the one boundary
    loop, exactly on the circle of radius 0.42). Outside surface only, outward normals."""
    triangles = _check_count("vase", triangles)
    seed = int(seed)
    spec = _spec("vase", triangles=triangles, seed=seed)

    def build():
        from scipy.interpolate import PchipInterpolator

        zk = [0.0, 0.25, 0.6, 1.0, 1.35, 1.6, 1.85, 2.0]
        rk = [0.45, 0.63, 0.72, 0.6, 0.38, 0.28, 0.32, 0.42]
        zw = np.linspace(0.0, 2.0, 400)
        rw = PchipInterpolator(zk, rk)(zw)
        pts = np.vstack([np.c_[np.linspace(0.0, 0.45, 50)[:-1], np.zeros(49)], np.c_[rw, zw]])
        r, z = _smooth_profile(pts, 0.06)
        return _revolution_build(r, z, +1, triangles, seed, "vase")

    return _check(_cached(spec, build, _fast(triangles)), "vase", 1, 1, triangles)


def teacup(triangles: int = 24000, seed: int = 0) -> Mesh:
    """An open teacup (no handle), a surface of revolution about the z axis: the glazed surface
    of a thin-walled cup (wall 0.08), traced from the centre of the inside floor (z = 0.14) up
    the inside wall, over the rounded lip (rim radius 0.8 at z = 1.15) and down the outside to
    the foot ring, radius 0.4 at z = 0, where the glaze ends: that circle is the one boundary
    loop, meant to be held fixed (Fig. 4.2: the glaze meets the base of the cup). Normals
    point out of the ceramic (into the cup on the inside)."""
    triangles = _check_count("teacup", triangles)
    seed = int(seed)
    spec = _spec("teacup", triangles=triangles, seed=seed)

    def build():
        t, top, floor = 0.08, 1.15, 0.14
        # inside: floor, then a bowl-shaped wall up to the rim (radius 0.8 + t/2)
        zi = np.linspace(floor, top, 200)
        ri_wall = 0.42 + 0.34 * np.sin(0.5 * np.pi * (zi - floor) / (top - floor)) ** 0.7
        inner = np.vstack([np.c_[np.linspace(0.0, 0.42, 60)[:-1], np.full(59, floor)], np.c_[ri_wall, zi]])
        # the lip: a half circle from the inside rim to the outside rim
        a = np.linspace(np.pi, 0.0, 40)[1:-1]
        cx = ri_wall[-1] + t / 2
        lip = np.c_[cx + (t / 2) * np.cos(a), top + (t / 2) * np.sin(a)]
        # outside: down the wall (offset by the thickness) to the foot ring at z = 0
        zo = np.linspace(top, 0.12, 200)
        ro = 0.42 + t + 0.34 * np.sin(0.5 * np.pi * np.clip(zo - floor, 0, None) / (top - floor)) ** 0.7
        foot = np.c_[np.linspace(ro[-1], 0.42, 10)[1:], np.linspace(0.12, 0.03, 10)[1:]]
        outer = np.vstack([np.c_[ro, zo], foot, [[0.4, 0.0]]])
        r, z = _smooth_profile(np.vstack([inner, lip, outer]), 0.025)
        return _revolution_build(r, z, -1, triangles, seed, "teacup")

    return _check(_cached(spec, build, _fast(triangles)), "teacup", 1, 1, triangles)


def grid48(n: int = 99) -> Mesh:
    """The regular 4-8 mesh of thesis §4.3: [-1, 1]² in z = 0 cut into n × n squares, each
    split by a diagonal that alternates like a checkerboard, so interior vertices have valence
    4 or 8. 2n² triangles. Not remeshed: it is the regular comparison case.
    """
    n = int(n)
    if n < 1:
        raise MeshError("builtin:grid48: n must be at least 1")
    spec = _spec("grid48", n=n)
    t = np.linspace(-1.0, 1.0, n + 1)
    X, Y = np.meshgrid(t, t, indexing="xy")
    V = np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]
    j, i = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")  # j: row (y), i: column (x)
    v00 = (j * (n + 1) + i).ravel()
    v10 = v00 + 1
    v01 = v00 + (n + 1)
    v11 = v01 + 1
    even = ((i + j) % 2 == 0).ravel()
    # even squares: diagonal v00-v11; odd squares: diagonal v10-v01 (all counter-clockwise)
    A = np.where(even[:, None], np.c_[v00, v10, v11], np.c_[v00, v10, v01])
    B = np.where(even[:, None], np.c_[v00, v11, v01], np.c_[v10, v11, v01])
    F = np.vstack([A, B]).astype(np.int64)
    return Mesh(V, F, spec)


# --------------------------------------------------------------------------------------------
# Specs
# --------------------------------------------------------------------------------------------

BUILTINS: dict[str, Callable[..., Mesh]] = {
    "plane": plane,
    "disk": disk,
    "sphere": sphere,
    "cylinder": cylinder,
    "torus": torus,
    "vase": vase,
    "teacup": teacup,
    "grid48": grid48,
}


def names() -> list[str]:
    """Names accepted after ``builtin:``."""
    return sorted(BUILTINS)


def _options(fn: Callable) -> dict[str, object]:
    import inspect

    return {
        p.name: p.default
        for p in inspect.signature(fn).parameters.values()
        if p.default is not inspect.Parameter.empty
    }


def from_spec(spec: str) -> Mesh:
    """Build a mesh from ``builtin:NAME`` or ``builtin:NAME?key=value&key=value``.

    Values are ints or floats; options are the keyword arguments of the named function. Errors
    name the valid choices and the nearest one, since specs are typed by hand on the CLI.
    """
    if not isinstance(spec, str) or not spec.startswith("builtin:"):
        raise MeshError(f"not a built-in mesh spec: {spec!r} (expected 'builtin:NAME[?key=value&...]')")
    body = spec[len("builtin:") :]
    name, _, query = body.partition("?")
    name = name.strip()
    if name not in BUILTINS:
        raise MeshError(
            f"unknown built-in mesh {name!r}; valid names: {', '.join(names())}." + suggest(name, names())
        )
    fn = BUILTINS[name]
    valid = _options(fn)
    kwargs: dict[str, object] = {}
    for item in filter(None, query.split("&")):
        key, eq, value = item.partition("=")
        key = key.strip()
        if key not in valid:
            raise MeshError(
                f"unknown option {key!r} for builtin:{name}; valid options: {', '.join(valid)}."
                + suggest(key, list(valid))
            )
        if not eq or not value.strip():
            raise MeshError(f"option {key!r} of builtin:{name} needs a value ({key}=...)")
        kwargs[key] = value.strip() if isinstance(valid[key], str) else _parse_number(value.strip(), key, name, valid[key])
    return fn(**kwargs)


def _parse_number(text: str, key: str, name: str, default: object) -> int | float:
    try:
        value: int | float = int(text)
    except ValueError:
        try:
            value = float(text)
        except ValueError:
            raise MeshError(f"option {key!r} of builtin:{name} must be a number, got {text!r}") from None
    if isinstance(default, int) and not isinstance(value, int):
        if not float(value).is_integer():
            raise MeshError(f"option {key!r} of builtin:{name} must be an integer, got {text!r}")
        value = int(value)
    return value


def boundary_vertices(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Vertices on an edge used by exactly one face."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    mask = np.zeros(n_vertices, dtype=bool)
    mask[uniq[counts == 1].ravel()] = True
    return mask
