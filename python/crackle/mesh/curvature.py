"""Curvature of a triangle mesh per face: the normal-cycle tensors, principal curvatures and
scalar measures that the curvature heuristics (thesis §4.2.4) and the separation-tensor scale
use.

Curvature is made dimensionless by the mesh's own scale: ``K / κ_ref`` with κ_ref the 95th
percentile of ‖K‖ over the input faces, so a curvature ``amount`` is the stress added where the
surface is most curved, whatever the model's size or resolution.
"""

from __future__ import annotations

import numpy as np

from crackle.base.errors import ParamError
from crackle.base.geometry import face_normals, outer, tangent_basis, unpack

#: the scalar curvature measures (``measure`` of a ``scale`` table, image darkness aside)
CURVATURE_MEASURES = ("frobenius", "sum_squares", "mean_positive", "convex", "max_positive")
#: the percentile of ‖K‖ (over input faces) that curvature is measured against
CURVATURE_PERCENTILE = 95.0


def curvature_tensors(V: np.ndarray, F: np.ndarray, rings: int = 1) -> np.ndarray:
    """Per-triangle curvature tensors K (n_faces, 3, 3), world space, input units, by the
    normal-cycle operator of Cohen-Steiner & Morvan (2003) as Alliez et al. (2003) use it:

        H(B) = 1/|B| Σ_e β(e) |e ∩ B| ê êᵀ

    over the edges e of a region B around the triangle, β(e) the signed dihedral angle at e
    (positive where the surface is convex with respect to the faces' normals, i.e. outward
    normals make a sphere positive), ê the unit edge direction. B is the triangle's ring of
    faces (every face sharing a vertex with it; ``rings`` > 1 grows it); an edge with both its
    faces in B counts fully, one with one face in B half, and |B| is the area of B.

    H has the principal curvatures as eigenvalues but with swapped eigenvectors (an edge along
    the direction of *least* curvature carries the bending of the largest), so the result is
    H projected into the face's plane, P H P, with its eigenvectors swapped back:
    K = tr(PHP) P − PHP. K's eigenvalues in the plane are κ_max, κ_min along their principal
    directions, and K n = 0. Boundary edges carry no dihedral angle.
    """
    import scipy.sparse as sp

    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    nf, nv = len(F), len(V)
    N, A = face_normals(V, F, areas=True)
    he = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    hf = np.tile(np.arange(nf), 3)
    key = np.minimum(he[:, 0], he[:, 1]) * nv + np.maximum(he[:, 0], he[:, 1])
    order = np.argsort(key, kind="stable")
    ks = key[order]
    starts = np.r_[0, np.nonzero(np.diff(ks))[0] + 1]
    counts = np.diff(np.r_[starts, len(ks)])
    ne = len(starts)
    eid = np.empty(len(key), dtype=np.int64)
    eid[order] = np.repeat(np.arange(ne), counts)
    # edge-face incidence (every adjacent face), and the dihedral angle of manifold edges
    Mef = sp.csr_matrix((np.ones(len(eid)), (eid, hf)), shape=(ne, nf))
    contrib = np.zeros((ne, 6))
    two = counts == 2
    i1 = order[starts[two]]
    i2 = order[starts[two] + 1]
    f1, f2 = hf[i1], hf[i2]
    a, b = he[i1, 0], he[i1, 1]  # oriented as in f1
    evec = V[b] - V[a]
    elen = np.linalg.norm(evec, axis=1)
    ehat = evec / np.maximum(elen, 1e-300)[:, None]
    n1, n2 = N[f1], N[f2]
    cosb = np.clip(np.einsum("ij,ij->i", n1, n2), -1.0, 1.0)
    sinb = np.einsum("ij,ij->i", np.cross(n1, n2), ehat)
    beta = np.arctan2(sinb, cosb)  # > 0 where convex
    contrib[np.nonzero(two)[0]] = (beta * elen)[:, None] * outer(ehat)
    # faces around each face: sharing a vertex
    Mfv = sp.csr_matrix((np.ones(3 * nf), (np.repeat(np.arange(nf), 3), F.ravel())), shape=(nf, nv))
    Nb = (Mfv @ Mfv.T).astype(bool).astype(np.float64)
    R = Nb
    for _ in range(max(1, int(rings)) - 1):
        R = (R @ Nb).astype(bool).astype(np.float64)
    W = 0.5 * (R @ Mef.T)  # weight of each edge in each face's region
    H = unpack(np.asarray(W @ contrib) / np.asarray(R @ A)[:, None])
    P = np.eye(3)[None] - N[:, :, None] * N[:, None, :]
    PHP = P @ H @ P
    tr = np.trace(PHP, axis1=1, axis2=2)
    K = tr[:, None, None] * P - PHP
    return 0.5 * (K + np.transpose(K, (0, 2, 1)))



def principal_curvatures(K: np.ndarray, normals: np.ndarray):
    """(κ_max, κ_min, e_max, e_min) per face from tensors K in the faces' planes."""
    u, v = tangent_basis(normals)
    a = np.einsum("ni,nij,nj->n", u, K, u)
    b = np.einsum("ni,nij,nj->n", u, K, v)
    c = np.einsum("ni,nij,nj->n", v, K, v)
    m = 0.5 * (a + c)
    r = np.hypot(0.5 * (a - c), b)
    phi = 0.5 * np.arctan2(2 * b, a - c)
    e1 = np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v
    e2 = np.cross(normals, e1)
    return m + r, m - r, e1, e2


def positive_part(K: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """K⁺ = Σ max(0, κ_i) e_i e_iᵀ."""
    k1, k2, e1, e2 = principal_curvatures(K, normals)
    return (np.maximum(k1, 0)[:, None, None] * e1[:, :, None] * e1[:, None, :]
            + np.maximum(k2, 0)[:, None, None] * e2[:, :, None] * e2[:, None, :])


def curvature_measure(K: np.ndarray, normals: np.ndarray, measure: str) -> np.ndarray:
    """Scalar curvature measures per face (docs/thesis-notes.md, "Curvature (§4.2.4)"): ``frobenius`` ‖K‖ = √(κ₁² + κ₂²);
    ``sum_squares`` κ₁² + κ₂²; ``mean_positive`` max(0, H), H = (κ₁ + κ₂)/2; ``convex``
    max(0, κ_min), zero wherever the surface is not convex; ``max_positive`` max(0, κ_max), the
    thesis's printed "largest positive principal curvature"."""
    k1, k2, _, _ = principal_curvatures(K, normals)
    if measure == "frobenius":
        return np.sqrt(k1**2 + k2**2)
    if measure == "sum_squares":
        return k1**2 + k2**2
    if measure == "mean_positive":
        return np.maximum(0.0, 0.5 * (k1 + k2))
    if measure == "convex":
        return np.maximum(0.0, k2)
    if measure == "max_positive":
        return np.maximum(0.0, k1)
    raise ParamError(f"unknown curvature measure {measure!r}; use one of {', '.join(CURVATURE_MEASURES + ('image',))}")


def curvature_reference(K: np.ndarray) -> float:
    """κ_ref: the 95th percentile of ‖K‖ over faces (0 on a flat surface)."""
    fro = np.sqrt(np.einsum("nij,nij->n", K, K))
    return float(np.percentile(fro, CURVATURE_PERCENTILE)) if len(fro) else 0.0


