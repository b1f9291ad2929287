"""Geometry helpers with one home each: face and vertex normals, tangent frames, the
planarity test, packed symmetric tensors and barycentric point location."""

from __future__ import annotations

import numpy as np

from crackle.base.errors import ParamError

# --------------------------------------------------------------------------- normals


#: rows per block of the per-face helpers (:func:`face_normals`, :func:`degenerate_counts`), which
#: compute large meshes block by block so that their temporaries stay small (issue #16)
_BLOCK = 1 << 16


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of (..., 3) arrays, bit for bit (the same products and differences, the same
    dtype), without its axis machinery (1.5x faster at 40k rows)."""
    a = np.asarray(a)
    b = np.asarray(b)
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def row_norms(a: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(a, axis=1)`` of an (n, 3) float64 array, bit for bit (its reduction adds
    the squares left to right: (x² + y²) + z²), from the columns: 2x faster, without the
    (n, 3) square's temporary. Other shapes go to numpy (tests/test_outputs.py checks it)."""
    a = np.asarray(a)
    if a.ndim != 2 or a.shape[1] != 3 or a.dtype != np.float64:
        return np.linalg.norm(a, axis=1)
    x, y, z = a[:, 0], a[:, 1], a[:, 2]
    s = x * x
    s += y * y
    s += z * z
    return np.sqrt(s, out=s)


def face_normals(V: np.ndarray, F: np.ndarray, unit: bool = True, areas: bool = False):
    """Normals of the faces by their winding: unit vectors (``unit``) or the raw cross products
    (length twice the area). With ``areas`` returns (normals, areas)."""
    if len(F) <= _BLOCK:
        n = _cross_of_faces(V, F)
    else:  # in blocks of faces, each row as on the whole: the corner and edge temporaries stay small (#16)
        first = _cross_of_faces(V, F[:_BLOCK])
        n = np.empty((len(F),) + first.shape[1:], dtype=first.dtype)
        n[:_BLOCK] = first
        for i in range(_BLOCK, len(F), _BLOCK):
            n[i:i + _BLOCK] = _cross_of_faces(V, F[i:i + _BLOCK])
    if not (unit or areas):
        return n
    a = np.linalg.norm(n, axis=1)
    if unit:
        n = n / np.maximum(a, 1e-300)[:, None]
    return (n, 0.5 * a) if areas else n


def _cross_of_faces(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(V[F1] - V[F0]) x (V[F2] - V[F0]) per face."""
    p0 = V[F[:, 0]]
    return cross_rows(V[F[:, 1]] - p0, V[F[:, 2]] - p0)


def face_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area of each face."""
    return 0.5 * row_norms(face_normals(V, F, unit=False))


def vertex_normals(V: np.ndarray, F: np.ndarray, face_cross: np.ndarray | None = None) -> np.ndarray:
    """Area-weighted unit vertex normals (zero for vertices no face uses). ``face_cross``: the
    faces' ``face_normals(V, F, unit=False)`` where the caller has them (the same bits)."""
    fn = face_normals(V, F, unit=False) if face_cross is None else face_cross
    n = np.zeros_like(V)
    if len(F):
        # np.bincount adds in input order, as np.add.at over the corners 0, 1, 2 did: the same
        # sums, bit for bit, several times faster; one bincount per component (each bin's terms
        # in the same order as one over (vertex, component) bins: the same bits) keeps the
        # temporaries at a third (issue #16)
        idx = np.asarray(F, dtype=np.intp).T.ravel()
        for c in range(3):
            n[:, c] = np.bincount(idx, weights=np.tile(fn[:, c], 3), minlength=len(V))[:len(V)]
    return n / np.maximum(row_norms(n), 1e-300)[:, None]


def unit_rows(a: np.ndarray) -> np.ndarray:
    """Each row (last axis) scaled to unit length (zero rows stay zero)."""
    return a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-300)


def unit_vector(v, what: str) -> np.ndarray:
    """A [x, y, z] vector of a configuration scaled to unit length; a ParamError naming ``what``
    when it is zero or not finite."""
    v = np.asarray(v, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(v))
    if not np.isfinite(n) or n == 0.0:
        raise ParamError(f"{what} must be a non-zero [x, y, z] vector, got {v.tolist()}")
    return v / n


# --------------------------------------------------------------------------- frames


def tangent_basis(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (u, v) per unit normal n spanning the plane orthogonal to it, with
    (u, v, n) right-handed; u is n × x (or n × y where n is close to x)."""
    n = np.asarray(normals, dtype=np.float64)
    ref = np.where(np.abs(n[:, [0]]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    u = np.cross(n, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u, np.cross(n, u)


#: a point set is planar when its thickness across its best-fit plane is at most this share of
#: its largest extent (the one tolerance of crackle's planarity test)
PLANAR_TOLERANCE = 1e-7

_Z_FRAME = np.eye(3)


def plane_frame(points: np.ndarray) -> tuple[bool, np.ndarray, np.ndarray]:
    """(planar?, axes, centre) for (N, 3) points: ``axes`` rows u, v, n. Points in a plane
    z = const get the axes x, y, z and centre 0 (so 2-D coordinates are x and y); otherwise
    the principal axes (largest first, signs fixed so that each axis's largest component is
    positive) about the centroid. Planar: the thickness along n is at most
    :data:`PLANAR_TOLERANCE` times the largest bounding-box extent."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        return True, _Z_FRAME.copy(), np.zeros(3)
    extent = float(np.ptp(p, axis=0).max()) or 1.0
    if np.ptp(p[:, 2]) <= PLANAR_TOLERANCE * extent:
        return True, _Z_FRAME.copy(), np.zeros(3)
    centre = p.mean(axis=0)
    c = p - centre
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    for i in range(3):  # deterministic signs: largest component of each axis positive
        if vt[i, np.argmax(np.abs(vt[i]))] < 0:
            vt[i] = -vt[i]
    axes = np.array([vt[0], vt[1], np.cross(vt[0], vt[1])])
    planar = bool(np.ptp(c @ axes[2]) <= PLANAR_TOLERANCE * extent)
    return planar, axes, centre


def is_planar(points: np.ndarray) -> bool:
    """Whether the points lie in one plane (:func:`plane_frame`)."""
    return plane_frame(points)[0]


def is_flat_in_z(points: np.ndarray) -> bool:
    """Whether the points lie in a plane z = const (the planarity test of :func:`plane_frame`
    with the axes x, y, z)."""
    return bool(np.array_equal(plane_frame(points)[1], _Z_FRAME)) and is_planar(points)


# --------------------------------------------------------------------------- point location


def barycentric(P: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (..., 3) of points P (..., 3) in the planes of triangles
    T (..., 3 corners, 3), broadcasting; degenerate triangles give large values, not NaN."""
    a, b, c = T[..., 0, :], T[..., 1, :], T[..., 2, :]
    v0, v1, v2 = b - a, c - a, P - a
    d00 = np.einsum("...i,...i", v0, v0)
    d01 = np.einsum("...i,...i", v0, v1)
    d11 = np.einsum("...i,...i", v1, v1)
    d20 = np.einsum("...i,...i", v2, v0)
    d21 = np.einsum("...i,...i", v2, v1)
    den = np.maximum(d00 * d11 - d01 * d01, 1e-300)
    l1 = (d11 * d20 - d01 * d21) / den
    l2 = (d00 * d21 - d01 * d20) / den
    return np.stack([1.0 - l1 - l2, l1, l2], axis=-1)



# ------------------------------------------------------------------------- Symmetric tensors packed as (n, 6): xx xy xz yy yz zz


_IJ = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def pack(M: np.ndarray) -> np.ndarray:
    """(n, 3, 3) symmetric matrices -> (n, 6)."""
    M = np.asarray(M, dtype=np.float64)
    return np.stack([0.5 * (M[:, i, j] + M[:, j, i]) for i, j in _IJ], axis=1)


def unpack(T: np.ndarray) -> np.ndarray:
    """(n, 6) -> (n, 3, 3)."""
    T = np.asarray(T, dtype=np.float64).reshape(-1, 6)
    M = np.empty((len(T), 3, 3))
    for k, (i, j) in enumerate(_IJ):
        M[:, i, j] = T[:, k]
        M[:, j, i] = T[:, k]
    return M


def outer(v: np.ndarray) -> np.ndarray:
    """v vᵀ per row, packed."""
    v = np.asarray(v, dtype=np.float64).reshape(-1, 3)
    return np.stack([v[:, i] * v[:, j] for i, j in _IJ], axis=1)


def tangent_identity(normals: np.ndarray) -> np.ndarray:
    """I − n nᵀ per face, packed: the identity of each triangle's plane."""
    eye = np.array([1.0, 0.0, 0.0, 1.0, 0.0, 1.0])
    return eye[None, :] - outer(normals)


def project(T: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """P T P with P = I − n nᵀ: what a world tensor is once the core has projected it into each
    face's plane and written it back in world space (E σ Eᵀ)."""
    P = unpack(tangent_identity(normals))
    return pack(P @ unpack(T) @ P)


def in_sorted(sorted_keys: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """``np.isin(keys, sorted_keys)`` for a sorted ``sorted_keys``, by one binary search (np.isin
    sorts both and, on numpy 2, imports numpy.ma on its first call)."""
    if len(sorted_keys) == 0:
        return np.zeros(np.shape(keys), dtype=bool)
    return sorted_keys[np.minimum(np.searchsorted(sorted_keys, keys), len(sorted_keys) - 1)] == keys


def side_orientation(f: np.ndarray, sides: np.ndarray, nv: int) -> np.ndarray:
    """(S, 2) each crack side as the directed edge its face runs along."""
    s = sides[:, :2]
    a, b = f.reshape(-1), f[:, [1, 2, 0]].reshape(-1)  # the half-edges a -> b
    on = np.zeros(nv, dtype=bool)
    on[s.ravel()] = True
    both = on[a] & on[b]  # a side's half-edge joins two side vertices: only those are sorted (#16)
    hkey = np.sort(a[both] * nv + b[both])
    fwd = in_sorted(hkey, s[:, 0] * nv + s[:, 1])
    return np.where(fwd[:, None], s, s[:, ::-1])


def network_segments(result) -> np.ndarray:
    """(k, 2, 3) end points of a crack network's edges (``nodes``, ``edges``), each with its true
    length: on a periodic result (``period``, ``edge_offsets``; ``builtin:tile``) an edge's second
    end is its node translated by the edge's offset, so it may lie one edge outside the cell."""
    nodes = np.asarray(result["nodes"], dtype=np.float64).reshape(-1, 3)
    e = np.asarray(result["edges"], dtype=np.int64).reshape(-1, 4)
    if not len(e):
        return np.zeros((0, 2, 3))
    a, b = nodes[e[:, 0]], nodes[e[:, 1]].copy()
    period = result.get("period") if hasattr(result, "get") else None
    if period is not None:
        k = np.asarray(result.get("edge_offsets", []), dtype=np.float64).reshape(-1, 2)
        if len(k) == len(e):
            b[:, :2] += k * np.asarray(period, dtype=np.float64)[None, :2]
    return np.stack([a, b], axis=1)


#: a face is degenerate at area <= DEGENERATE_AREA x the median face area, an edge at length <=
#: DEGENERATE_EDGE x the median edge (the core's Mesh::validate rule; renderers, remeshers and
#: FEM tools fail on them)
DEGENERATE_AREA = 1e-10
DEGENERATE_EDGE = 1e-6


def median(a: np.ndarray) -> float:
    """``float(np.median(a))`` of a float array, bit for bit (NaN if any element is), without
    np.median's NaN check, which imports numpy.ma on its first call (8 ms of a run's start)."""
    a = np.asarray(a, dtype=np.float64).ravel()
    n = len(a)
    if n == 0 or np.isnan(a).any():
        return float("nan")
    k = n // 2
    if n % 2:
        return float(np.partition(a, k)[k])
    part = np.partition(a, [k - 1, k])
    return float((part[k - 1] + part[k]) / 2.0)


def degenerate_counts(V: np.ndarray, F: np.ndarray, face_cross: np.ndarray | None = None) -> dict:
    """{faces, edges, median_area, median_edge}: the degenerate faces and vanishing edges of a
    triangle mesh (edges by vertex ids, each once). ``face_cross``: the faces'
    ``face_normals(V, F, unit=False)`` where the caller has them (the same areas, bit for bit)."""
    V = np.asarray(V, dtype=np.float64).reshape(-1, 3)
    F = np.asarray(F)
    F = (F if F.dtype.kind in "iu" else F.astype(np.int64)).reshape(-1, 3)  # uint32 faces stay (no int64 copy)
    if not len(F):
        return {"faces": 0, "edges": 0, "median_area": 0.0, "median_edge": 0.0}
    # in blocks of faces and edges, so that the temporaries stay small (the output folder
    # checks every PLY it writes beside the other writers; issue #16): each row's value is
    # computed as on the whole array, bit for bit
    if face_cross is None:
        a = np.concatenate([face_areas(V, F[i:i + _BLOCK]) for i in range(0, len(F), _BLOCK)])
    else:  # face_areas' product and norm, row by row
        a = np.concatenate([0.5 * row_norms(face_cross[i:i + _BLOCK]) for i in range(0, len(F), _BLOCK)])
    # unique edges by one int64 key, min * nv + max (the same sorted rows as np.unique(axis=0),
    # 10-20x faster; the keys straight from min/max, not from sorting each pair)
    nv = max(len(V), int(F.max()) + 1)
    key = np.empty(F.shape, dtype=np.int64)  # edge j of a face: corners j and j + 1, column by column
    for j in range(3):
        p, q = F[:, j], F[:, (j + 1) % 3]
        key[:, j] = np.minimum(p, q).astype(np.int64) * nv + np.maximum(p, q)
    key = key.ravel()
    key.sort()
    key = key[np.r_[True, key[1:] != key[:-1]]]  # np.unique's result, 5x faster than its hashing
    ln = np.empty(len(key))
    for i in range(0, len(key), _BLOCK):
        k = key[i:i + _BLOCK]
        ln[i:i + _BLOCK] = row_norms(V[k // nv] - V[k % nv])
    del key
    ma, me = median(a), median(ln)
    return {"faces": int(np.sum(a <= DEGENERATE_AREA * ma)), "edges": int(np.sum(ln <= DEGENERATE_EDGE * me)),
            "median_area": ma, "median_edge": me}
