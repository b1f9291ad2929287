"""The input surface of a run, with point location: which input face a point lies in, and
where (barycentric coordinates). Data that belong to the input surface (curvature per face,
texture coordinates) are looked up per current face through :class:`InputSurface`: a crack
only ever splits a face into pieces inside it, so each current face lies inside exactly one
input face, found from its centroid by a KD-tree over the input faces' centroids and a
barycentric test among the nearest candidates. The core appends the children of a split face
and never renumbers faces, so a face's input face is looked up once (:class:`FaceCache`).
"""

from __future__ import annotations

import numpy as np

from crackle.base.errors import ParamError
from crackle.base.memo import Memo, digest
from crackle.base.geometry import barycentric, face_normals
from crackle.mesh.curvature import curvature_reference, curvature_tensors, principal_curvatures

def planar_uv(V: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Planar projection for meshes without texture coordinates: the two longest axes of the
    mesh's bounding box (in x, y, z order) mapped to u and v over [0, 1]; on the built-in plane
    that is u = (x + 1)/2, v = (y + 1)/2."""
    V = np.asarray(V, dtype=np.float64)
    lo, hi = V.min(axis=0), V.max(axis=0)
    ext = hi - lo
    keep = np.sort(np.argsort(-ext, kind="stable")[:2])
    P = np.asarray(points, dtype=np.float64)
    return (P[:, keep] - lo[keep]) / np.maximum(ext[keep], 1e-300)


class InputSurface:
    """The input mesh, with point location: which input face a point lies in, and where."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, corner_uv: np.ndarray | None = None):
        from scipy.spatial import cKDTree

        self.V = np.asarray(vertices, dtype=np.float64)
        self.F = np.asarray(faces, dtype=np.int64)
        self.corner_uv = corner_uv
        self.normals, self.areas = face_normals(self.V, self.F, areas=True)
        self.centroids = self.V[self.F].mean(axis=1)
        self._tree = cKDTree(self.centroids)
        self._K = None
        self._vertex_faces = None
        #: the located centroids of a whole mesh by their digest (a run's first look-up: the
        #: same on every run of that mesh, kept while the surface is, crackle.base.memo)
        self.first = Memo(2)

    def locate(self, points: np.ndarray, k: int = 12) -> tuple[np.ndarray, np.ndarray]:
        """(input face, barycentric coordinates) of each point (points on or very near the
        surface, such as centroids of split faces): among the k nearest input faces by
        centroid, the one whose barycentric coordinates are least negative."""
        P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        k = min(k, len(self.F))
        _, cand = self._tree.query(P, k=k)
        cand = cand.reshape(len(P), k)
        T = self.V[self.F[cand]]  # (n, k, 3, 3)
        L = barycentric(P[:, None, :], T)
        a, b = T[:, :, 0], T[:, :, 1]
        v2 = P[:, None, :] - a
        d00 = np.einsum("nki,nki->nk", b - a, b - a)
        # distance off the plane breaks ties between faces that both contain the projection
        n = self.normals[cand]
        off = np.abs(np.einsum("nki,nki->nk", v2, n))
        score = np.minimum(L.min(axis=-1), 0.0) - off / np.sqrt(np.maximum(d00, 1e-300))
        best = np.argmax(score, axis=1)
        rows = np.arange(len(P))
        return cand[rows, best], np.clip(L[rows, best], 0.0, 1.0)

    @property
    def K(self) -> np.ndarray:
        """Curvature tensors per input face, divided by κ_ref (dimensionless)."""
        if self._K is None:
            K = curvature_tensors(self.V, self.F)
            ref = curvature_reference(K)
            self.kappa_ref = ref
            self._K_raw = K
            self._K = K / ref if ref > 1e-9 / max(float(np.ptp(self.V, axis=0).max()), 1e-300) else np.zeros_like(K)
        return self._K

    def principal(self) -> tuple[np.ndarray, np.ndarray]:
        """(κ_max, κ_min) per input face, input units."""
        _ = self.K
        k1, k2, _, _ = principal_curvatures(self._K_raw, self.normals)
        return k1, k2

    def uv_at(self, face: np.ndarray, bary: np.ndarray, projection: str) -> np.ndarray:
        """Texture coordinates at located points."""
        use_uv = projection == "uv" or (projection == "auto" and self.corner_uv is not None)
        if use_uv:
            if self.corner_uv is None:
                raise ParamError("projection = \"uv\" but the mesh has no texture coordinates; "
                                   "use projection = \"planar\" (or \"auto\")")
            return np.einsum("nk,nkj->nj", bary, self.corner_uv[face])
        P = np.einsum("nk,nkj->nj", bary, self.V[self.F[face]])
        return planar_uv(self.V, P)

    def vertex_values(self, per_face: np.ndarray) -> np.ndarray:
        """Area-weighted mean of per-face values at each input vertex."""
        w = np.repeat(self.areas, 3)
        idx = self.F.ravel()
        num = np.bincount(idx, weights=w * np.repeat(per_face, 3), minlength=len(self.V))
        den = np.bincount(idx, weights=w, minlength=len(self.V))
        return num / np.maximum(den, 1e-300)


class FaceCache:
    """Input face (and barycentric centroid) of each current face, looked up once per face:
    the core appends split children and never renumbers, so only new faces need a lookup."""

    def __init__(self, surface: InputSurface):
        self.surface = surface
        self.face = np.zeros(0, dtype=np.int64)
        self.bary = np.zeros((0, 3))

    def update(self, centroids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n0 = len(self.face)
        if len(centroids) < n0:  # renumbered after all: start over
            n0 = 0
            self.face, self.bary = self.face[:0], self.bary[:0]
        if n0 == 0 and len(centroids):
            self.face, self.bary = (np.array(a) for a in self.surface.first.get(
                digest(centroids), lambda: self.surface.locate(centroids)))
        elif len(centroids) > n0:
            f, b = self.surface.locate(centroids[n0:])
            self.face = np.concatenate([self.face, f])
            self.bary = np.concatenate([self.bary, b])
        return self.face, self.bary


