"""Stress heuristics (thesis §4.2; DESIGN §3 "Heuristics"): the ``[[stress]]`` and
``[[stages]]`` tables of a preset.

Every heuristic is a function that returns **world-space symmetric stress tensors per face**,
an (n_faces, 6) array in the order xx xy xz yy yz zz. The core adds them with
``Simulation.add_stress(T)``, projecting each into its triangle's frame E: σ += Eᵀ T E. So a
direction d with amount s, T = s d dᵀ, becomes s d_p d_pᵀ with d_p = Eᵀ d, which is eq. 4.9
exactly; uniform shrinkage c(I − n nᵀ) becomes c I₂, eq. 4.8.

Heuristics are evaluated on the simulation's *current* faces (cracks split faces during a run):
positions come from ``face_frames()`` (centroids, unit normals). Data that belong to the input
surface (curvature per face, texture coordinates) are looked up per current face through
:class:`InputSurface`: a crack only ever splits a face into pieces inside it, so each current
face lies inside exactly one input face, found from its centroid by a KD-tree over the input
faces' centroids and a barycentric test among the nearest candidates. The core appends the
children of a split face and never renumbers faces, so a face's input face is looked up once
(:class:`FaceCache`).

Units: positions (centres, radii, ``where`` expressions) are in the mesh's input units.
Curvature is made dimensionless by the mesh's own scale: ``K / κ_ref`` with κ_ref the 95th
percentile of ‖K‖ over the input faces, so a curvature ``amount`` is the stress added where the
surface is most curved, whatever the model's size or resolution. Stress amounts are in the
thesis's units (the same as ``initial_shrinkage``; τ compares against them).

Table keys (DESIGN §4 schema), with defaults:

=============  =================================================================================
kind           ``shrinkage`` | ``direction`` | ``concentric`` | ``impact`` | ``curvature`` |
               ``image`` | ``scale``
when           ``initial`` (once, before the first iteration) | ``every_iteration`` (after every
               iteration, like the core's ``shrinkage_rate``); ``scale`` is initial only
amount         1.0: the stress (or scale) amount; ``direction`` also takes a list, one per direction
where          a region: an expression over the face centroid ``x y z`` (input units), ``dark``
               (the image's darkness there, 0 white .. 1 black), ``kmax kmin`` (principal
               curvatures, input units); faces outside get nothing. Default: everywhere
direction      [x, y, z], or ``directions`` = [[x, y, z], ...] (several at once, eq. 4.9 each)
center, axis   ``concentric``: hoop stress around the line through ``center`` (default origin)
               along ``axis`` (default [0, 0, 1]); ``impact``: the impact point ``center``
power          ``concentric``: the stress grows as (distance from the axis / its largest)^power,
               0.0 (uniform)
radius         ``impact``: the radius r where the falloff reaches zero (required)
hoop           ``impact``: the concentric factor of eq. 4.12, 1.25
positive       ``curvature``: add only the positive part K⁺ (expanding material, Fig. 4.15)
image          ``image``: ``builtin:letters`` (made by the package; ``builtin:letters?text=ABC``,
               ``&blur=PIXELS`` blurs it: a margin around the letters) or an image file; grey
               level at the face's texture coordinates, black = most
projection     ``image``: ``auto`` (the mesh's UVs if it has them, else planar), ``uv``, ``planar``
               (the two longest bounding-box axes of the mesh, mapped to [0, 1])
measure        ``scale``: ``frobenius`` | ``sum_squares`` | ``mean_positive`` | ``convex`` |
               ``max_positive`` | ``image``
base           ``scale``: added to the scale everywhere, 0.0 (s = base + amount · m / m_ref)
=============  =================================================================================

Stages (``[[stages]]``): ``after`` = k (applied once k iterations have run), then in order
``reset_stress = true`` (σ = 0 everywhere, and the per-iteration heuristics so far stop),
``reduce = {where = "...", factor = f}`` (σ *= f in the region; f < 1 reduces), ``stress = [...]``
(more ``[[stress]]`` tables: ``initial`` ones are added at the stage, ``every_iteration`` ones
from then on; a ``scale`` table replaces the separation-tensor scale), ``params = {...}``
(parameters that change from this stage on, e.g. α or τ; the state is kept).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from crackle import CrackleError

KINDS = ("shrinkage", "direction", "concentric", "impact", "curvature", "image", "scale")
WHEN = ("initial", "every_iteration")
MEASURES = ("frobenius", "sum_squares", "mean_positive", "convex", "max_positive", "image")
PROJECTIONS = ("auto", "uv", "planar")
_COMMON = ("kind", "when", "where", "amount", "image")
_KEYS = {
    "shrinkage": (),
    "direction": ("direction", "directions"),
    "concentric": ("center", "axis", "power"),
    "impact": ("center", "radius", "hoop"),
    "curvature": ("positive",),
    "image": ("projection",),
    "scale": ("measure", "base", "projection"),
}
STAGE_KEYS = ("after", "reset_stress", "reduce", "stress", "params")
#: the percentile of ‖K‖ (over input faces) that curvature is measured against
CURVATURE_PERCENTILE = 95.0

# --------------------------------------------------------------------------------------------
# Symmetric tensors packed as (n, 6): xx xy xz yy yz zz
# --------------------------------------------------------------------------------------------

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


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(v))
    if not np.isfinite(n) or n == 0.0:
        raise CrackleError(f"{what} must be a non-zero [x, y, z] vector, got {v.tolist()}")
    return v / n


# --------------------------------------------------------------------------------------------
# The heuristics, one function each
# --------------------------------------------------------------------------------------------


def shrinkage(normals: np.ndarray, amount: float) -> np.ndarray:
    """Uniform shrinkage of the surface area, eq. 4.8: σ' = σ + c I.

    In world space T = c (I − n nᵀ), which the core's projection turns into c I₂ in every
    triangle's frame."""
    return float(amount) * tangent_identity(normals)


def direction(n_faces: int, directions: Sequence[Sequence[float]], amounts: Sequence[float]) -> np.ndarray:
    """Stress in a particular direction, eq. 4.9: σ' = σ + d_p d_pᵀ, d_p = Eᵀ d (the direction in
    the triangle's frame), here with an amount s: T = s d̂ d̂ᵀ. Several directions add, eq. 4.9
    applied once each (§4.2.2). Cracks form perpendicular to d."""
    T = np.zeros((n_faces, 6))
    for d, s in zip(directions, amounts):
        T += float(s) * outer(_unit(d, "direction"))[0][None, :]
    return T


def concentric(centroids: np.ndarray, center: Sequence[float], axis: Sequence[float], amount: float,
               power: float = 0.0, reach: float | None = None) -> np.ndarray:
    """Concentric (hoop) stress around an axis, the sawn end of a log (Fig. 4.6): at each face
    the direction t̂ = â × (c − p) / |â × (c − p)| (eq. 4.12's perpendicular of the radial
    direction, taken about the axis â through p), T = s (d/d_max)^power t̂ t̂ᵀ with d the distance
    from the axis and d_max its largest value on the surface (``reach``; power 0: uniform).
    Cracks form perpendicular to the rings, i.e. radially; power > 0 puts the most stress at the
    bark, where drying checks start. Faces on the axis get nothing."""
    a = _unit(axis, "axis")
    t = np.cross(a[None, :], np.asarray(centroids, dtype=np.float64) - np.asarray(center, dtype=np.float64)[None, :])
    n = np.linalg.norm(t, axis=1, keepdims=True)
    t = np.where(n > 0, t / np.where(n > 0, n, 1.0), 0.0)
    w = np.ones(len(t))
    if power:
        d = n[:, 0]
        w = (d / max(float(reach if reach is not None else d.max()), 1e-300)) ** float(power)
    return float(amount) * w[:, None] * outer(t)


def impact_weight(d: np.ndarray, radius: float) -> np.ndarray:
    """The impact falloff, eq. 4.10 corrected (DESIGN §3): w = 2 cos(π/2 · d/r) for d < r, else 0.
    The printed 2 cos(d/r) does not reach zero at r, which §4.2.3 says the falloff should."""
    d = np.asarray(d, dtype=np.float64)
    return np.where(d < radius, 2.0 * np.cos(0.5 * np.pi * d / radius), 0.0)


def impact(centroids: np.ndarray, normals: np.ndarray, center: Sequence[float], radius: float,
           amount: float = 1.0, hoop: float = 1.25) -> np.ndarray:
    """Impact on flat glass, eqs. 4.10–4.12: v_rad = w (c − p)/|c − p| (4.11) and the concentric
    v_circ = 1.25 v_rad⊥ (4.12; ⊥ in the triangle's plane: n × v_rad), both added by eq. 4.9:
    T = s (v_rad v_radᵀ + v_circ v_circᵀ), so the weight enters squared. The hoop part is the
    larger, so radial cracks form first; concentric ones follow once they have relieved it
    (Fig. 4.8)."""
    c = np.asarray(centroids, dtype=np.float64)
    rel = c - np.asarray(center, dtype=np.float64)[None, :]
    d = np.linalg.norm(rel, axis=1)
    w = impact_weight(d, float(radius))
    rhat = np.where(d[:, None] > 0, rel / np.where(d > 0, d, 1.0)[:, None], 0.0)
    v_rad = w[:, None] * rhat
    v_circ = float(hoop) * np.cross(np.asarray(normals, dtype=np.float64), v_rad)
    return float(amount) * (outer(v_rad) + outer(v_circ))


def curvature_stress(K: np.ndarray, normals: np.ndarray, amount: float, positive: bool = False) -> np.ndarray:
    """Curvature as stress (§4.2.4, Figs. 4.10–4.11): T = k K, K the face's curvature tensor
    (principal curvatures along their principal directions, made dimensionless by κ_ref); cracks
    then form perpendicular to the direction of largest curvature. ``positive``: only K⁺, the
    positive part (expanding material, Fig. 4.15: convex directions are stretched, concave
    ones are not)."""
    K = np.asarray(K, dtype=np.float64).reshape(-1, 3, 3)
    if positive:
        K = positive_part(K, normals)
    return float(amount) * pack(K)


def image_stress(darkness: np.ndarray, normals: np.ndarray, amount: float) -> np.ndarray:
    """An image as stress (§4.2.5, Fig. 4.16): the grey level at the face's texture coordinates
    as a weight w in [0, 1] (black 1, white 0) times uniform shrinkage: T = c_I w (I − n nᵀ)."""
    return float(amount) * np.asarray(darkness, dtype=np.float64)[:, None] * tangent_identity(normals)


def separation_scale(measure: np.ndarray, amount: float, base: float = 0.0) -> np.ndarray:
    """A separation-tensor scale (§4.2.4, Figs. 4.12–4.15): s = base + amount · m / m_ref, m a
    curvature measure (or image darkness) and m_ref its 95th percentile (1 for darkness); the
    core multiplies each node's separation tensor by s before the test v⁺ > τ, so cracks
    concentrate where s is large and none start where s = 0."""
    m = np.asarray(measure, dtype=np.float64)
    ref = float(np.percentile(m, CURVATURE_PERCENTILE)) if len(m) else 0.0
    if not ref > 0:
        ref = 1.0
    return np.maximum(0.0, float(base) + float(amount) * m / ref)


# --------------------------------------------------------------------------------------------
# Curvature: the normal-cycle operator per triangle
# --------------------------------------------------------------------------------------------


def face_normals(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(unit normals by the faces' winding, areas)."""
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    a = np.linalg.norm(n, axis=1)
    return n / np.maximum(a, 1e-300)[:, None], 0.5 * a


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
    N, A = face_normals(V, F)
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


def _tangent_basis(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.asarray(normals, dtype=np.float64)
    ref = np.where(np.abs(n[:, [0]]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    u = np.cross(n, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u, np.cross(n, u)


def principal_curvatures(K: np.ndarray, normals: np.ndarray):
    """(κ_max, κ_min, e_max, e_min) per face from tensors K in the faces' planes."""
    u, v = _tangent_basis(normals)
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
    """Scalar curvature measures per face (DESIGN §3): ``frobenius`` ‖K‖ = √(κ₁² + κ₂²);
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
    raise CrackleError(f"unknown curvature measure {measure!r}; use one of {', '.join(MEASURES)}")


def curvature_reference(K: np.ndarray) -> float:
    """κ_ref: the 95th percentile of ‖K‖ over faces (0 on a flat surface)."""
    fro = np.sqrt(np.einsum("nij,nij->n", K, K))
    return float(np.percentile(fro, CURVATURE_PERCENTILE)) if len(fro) else 0.0


# --------------------------------------------------------------------------------------------
# Images
# --------------------------------------------------------------------------------------------


def letters_image(text: str = "ABC", width: int = 1024, height: int = 1024) -> np.ndarray:
    """The package's sample image for image-defined stress (Fig. 4.16): black capital letters on
    white, as a grey-level array in [0, 1] (rows top-down). Made with Pillow's bundled font."""
    from PIL import Image, ImageDraw, ImageFont

    img = Image.new("L", (width, height), 255)
    draw = ImageDraw.Draw(img)
    size = height // 2
    for _ in range(20):
        font = ImageFont.load_default(size=size)
        box = draw.textbbox((0, 0), text, font=font)
        if box[2] - box[0] <= 0.9 * width:
            break
        size = int(size * 0.9)
    stroke = max(1, size // 12)  # bold strokes: the letters are regions to crack, not hairlines
    box = draw.textbbox((0, 0), text, font=font, stroke_width=stroke)
    w, h = box[2] - box[0], box[3] - box[1]
    draw.text(((width - w) / 2 - box[0], (height - h) / 2 - box[1]), text, fill=0, font=font,
              stroke_width=stroke, stroke_fill=0)
    return np.asarray(img, dtype=np.float64) / 255.0


def load_image(spec: str) -> np.ndarray:
    """A grey-level image in [0, 1] (rows top-down) from ``builtin:letters[?text=...]`` or a file."""
    if not isinstance(spec, str) or not spec:
        raise CrackleError(f"image must be 'builtin:letters' or an image file, got {spec!r}")
    if spec.startswith("builtin:"):
        name, _, query = spec[len("builtin:"):].partition("?")
        if name != "letters":
            raise CrackleError(f"unknown built-in image {name!r}; the one built-in image is 'builtin:letters'")
        opts = dict(item.partition("=")[::2] for item in query.split("&") if item)
        bad = set(opts) - {"text", "blur"}
        if bad:
            raise CrackleError(f"builtin:letters takes text=... and blur=PIXELS, got {', '.join(sorted(bad))}")
        img = letters_image(opts.get("text", "ABC") or "ABC")
        if opts.get("blur"):
            from scipy.ndimage import gaussian_filter

            try:
                blur = float(opts["blur"])
            except ValueError:
                raise CrackleError(f"builtin:letters: blur must be a number of pixels, got {opts['blur']!r}") from None
            img = gaussian_filter(img, blur, mode="nearest")
        return img
    from PIL import Image, UnidentifiedImageError

    path = os.path.expanduser(spec)
    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("L"), dtype=np.float64) / 255.0
    except FileNotFoundError:
        raise CrackleError(f"image file not found: {spec}") from None
    except (UnidentifiedImageError, OSError) as exc:
        raise CrackleError(f"cannot read image {spec}: {exc}") from None


def sample_image(img: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear grey level at texture coordinates (u right, v up, [0, 1]², clamped)."""
    H, W = img.shape
    x = np.clip(np.asarray(uv)[:, 0], 0, 1) * (W - 1)
    y = (1.0 - np.clip(np.asarray(uv)[:, 1], 0, 1)) * (H - 1)
    x0 = np.clip(np.floor(x).astype(np.int64), 0, W - 2 if W > 1 else 0)
    y0 = np.clip(np.floor(y).astype(np.int64), 0, H - 2 if H > 1 else 0)
    x1 = np.minimum(x0 + 1, W - 1)
    y1 = np.minimum(y0 + 1, H - 1)
    fx, fy = x - x0, y - y0
    top = img[y0, x0] * (1 - fx) + img[y0, x1] * fx
    bot = img[y1, x0] * (1 - fx) + img[y1, x1] * fx
    return top * (1 - fy) + bot * fy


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


# --------------------------------------------------------------------------------------------
# Looking up the input surface from current faces
# --------------------------------------------------------------------------------------------


class InputSurface:
    """The input mesh, with point location: which input face a point lies in, and where."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, corner_uv: np.ndarray | None = None):
        from scipy.spatial import cKDTree

        self.V = np.asarray(vertices, dtype=np.float64)
        self.F = np.asarray(faces, dtype=np.int64)
        self.corner_uv = corner_uv
        self.normals, self.areas = face_normals(self.V, self.F)
        self.centroids = self.V[self.F].mean(axis=1)
        self._tree = cKDTree(self.centroids)
        self._K = None
        self._vertex_faces = None

    def locate(self, points: np.ndarray, k: int = 12) -> tuple[np.ndarray, np.ndarray]:
        """(input face, barycentric coordinates) of each point (points on or very near the
        surface, such as centroids of split faces): among the k nearest input faces by
        centroid, the one whose barycentric coordinates are least negative."""
        P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        k = min(k, len(self.F))
        _, cand = self._tree.query(P, k=k)
        cand = cand.reshape(len(P), k)
        T = self.V[self.F[cand]]  # (n, k, 3, 3)
        a, b, c = T[:, :, 0], T[:, :, 1], T[:, :, 2]
        v0, v1, v2 = b - a, c - a, P[:, None, :] - a
        d00 = np.einsum("nki,nki->nk", v0, v0)
        d01 = np.einsum("nki,nki->nk", v0, v1)
        d11 = np.einsum("nki,nki->nk", v1, v1)
        d20 = np.einsum("nki,nki->nk", v2, v0)
        d21 = np.einsum("nki,nki->nk", v2, v1)
        den = np.maximum(d00 * d11 - d01 * d01, 1e-300)
        l1 = (d11 * d20 - d01 * d21) / den
        l2 = (d00 * d21 - d01 * d20) / den
        l0 = 1.0 - l1 - l2
        L = np.stack([l0, l1, l2], axis=-1)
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
                raise CrackleError("projection = \"uv\" but the mesh has no texture coordinates; "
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
        if len(centroids) > n0:
            f, b = self.surface.locate(centroids[n0:])
            self.face = np.concatenate([self.face, f])
            self.bary = np.concatenate([self.bary, b])
        return self.face, self.bary


# --------------------------------------------------------------------------------------------
# Tables: checking, and turning them into tensors
# --------------------------------------------------------------------------------------------


def _suggest(key: str, valid: Sequence[str]) -> str:
    from crackle.params import suggest

    return suggest(key, valid)


def _number(v: Any, what: str, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise CrackleError(f"{what} must be a number, got {v!r}")
    if positive and not v > 0:
        raise CrackleError(f"{what} must be positive, got {v!r}")
    return float(v)


def _vector(v: Any, what: str) -> list[float]:
    if (not isinstance(v, (list, tuple)) or len(v) != 3
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)):
        raise CrackleError(f"{what} must be a vector [x, y, z], got {v!r}")
    return [float(x) for x in v]


def check_entry(entry: Mapping[str, Any], where: str) -> dict[str, Any]:
    """A ``[[stress]]`` table checked, with its defaults filled in."""
    if not isinstance(entry, Mapping):
        raise CrackleError(f"{where} must be a table, got {entry!r}")
    kind = entry.get("kind")
    if kind not in KINDS:
        hint = _suggest(str(kind), KINDS) if isinstance(kind, str) else ""
        raise CrackleError(f"{where}.kind must be one of {', '.join(KINDS)}, got {kind!r}{hint}")
    valid = _COMMON + _KEYS[kind]
    for key in entry:
        if key not in valid:
            raise CrackleError(f"unknown key '{key}' in {where} (kind = \"{kind}\"){_suggest(key, valid)}; "
                               f"valid keys: {', '.join(valid)}")
    e: dict[str, Any] = {"kind": kind}
    e["when"] = entry.get("when", "initial")
    if e["when"] not in WHEN:
        raise CrackleError(f"{where}.when must be \"initial\" or \"every_iteration\", got {e['when']!r}")
    if kind == "scale" and e["when"] != "initial":
        raise CrackleError(f"{where}: a scale applies once (when = \"initial\"); change it in a [[stages]] table")
    if "where" in entry and not isinstance(entry["where"], str):
        raise CrackleError(f"{where}.where must be an expression string such as \"x > 0\"")
    e["where"] = entry.get("where")
    if "image" in entry and not isinstance(entry["image"], str):
        raise CrackleError(f"{where}.image must be 'builtin:letters' or an image file name")
    e["image"] = entry.get("image")
    amount = entry.get("amount", 1.0)
    if kind == "direction":
        dirs = entry.get("directions")
        if dirs is not None and "direction" in entry:
            raise CrackleError(f"{where}: give either direction or directions, not both")
        if dirs is None:
            if "direction" not in entry:
                raise CrackleError(f"{where}: kind = \"direction\" needs direction = [x, y, z] "
                                   "(or directions = [[x, y, z], ...])")
            dirs = [entry["direction"]]
        if not isinstance(dirs, list) or not dirs:
            raise CrackleError(f"{where}.directions must be a list of [x, y, z] vectors")
        e["directions"] = [_vector(d, f"{where}.directions.{i}") for i, d in enumerate(dirs)]
        for i, d in enumerate(e["directions"]):
            _unit(d, f"{where}.directions.{i}")
        amounts = amount if isinstance(amount, list) else [amount] * len(dirs)
        if len(amounts) != len(dirs):
            raise CrackleError(f"{where}.amount: {len(amounts)} amounts for {len(dirs)} directions")
        e["amount"] = [_number(a, f"{where}.amount") for a in amounts]
    else:
        e["amount"] = _number(amount, f"{where}.amount")
    if kind in ("concentric", "impact"):
        e["center"] = _vector(entry.get("center", [0.0, 0.0, 0.0]), f"{where}.center")
    if kind == "concentric":
        e["axis"] = _vector(entry.get("axis", [0.0, 0.0, 1.0]), f"{where}.axis")
        _unit(e["axis"], f"{where}.axis")
        e["power"] = _number(entry.get("power", 0.0), f"{where}.power")
        if e["power"] < 0:
            raise CrackleError(f"{where}.power must be ≥ 0, got {e['power']}")
    if kind == "impact":
        if "radius" not in entry:
            raise CrackleError(f"{where}: kind = \"impact\" needs radius = r (where the falloff reaches zero)")
        e["radius"] = _number(entry["radius"], f"{where}.radius", positive=True)
        e["hoop"] = _number(entry.get("hoop", 1.25), f"{where}.hoop")
    if kind == "curvature":
        pos = entry.get("positive", False)
        if not isinstance(pos, bool):
            raise CrackleError(f"{where}.positive must be true or false")
        e["positive"] = pos
    if kind in ("image", "scale"):
        proj = entry.get("projection", "auto")
        if proj not in PROJECTIONS:
            raise CrackleError(f"{where}.projection must be one of {', '.join(PROJECTIONS)}, got {proj!r}")
        e["projection"] = proj
    if kind == "image" and not e["image"]:
        e["image"] = "builtin:letters"
    if kind == "scale":
        m = entry.get("measure")
        if m not in MEASURES:
            raise CrackleError(f"{where}.measure must be one of {', '.join(MEASURES)}, got {m!r}"
                               + (_suggest(m, MEASURES) if isinstance(m, str) else ""))
        e["measure"] = m
        e["base"] = _number(entry.get("base", 0.0), f"{where}.base")
    return e


def check_stage(stage: Mapping[str, Any], where: str) -> dict[str, Any]:
    if not isinstance(stage, Mapping):
        raise CrackleError(f"{where} must be a table")
    for key in stage:
        if key not in STAGE_KEYS:
            raise CrackleError(f"unknown key '{key}' in {where}{_suggest(key, STAGE_KEYS)}; "
                               f"valid keys: {', '.join(STAGE_KEYS)}")
    after = stage.get("after")
    if isinstance(after, bool) or not isinstance(after, int) or after < 0:
        raise CrackleError(f"{where}.after must be a whole number of iterations ≥ 0, got {after!r}")
    reset = stage.get("reset_stress", False)
    if not isinstance(reset, bool):
        raise CrackleError(f"{where}.reset_stress must be true or false")
    out: dict[str, Any] = {"after": after, "reset_stress": reset, "reduce": None, "stress": [], "params": {}}
    if "params" in stage:
        ps = stage["params"]
        if not isinstance(ps, Mapping):
            raise CrackleError(f"{where}.params must be a table of parameters")
        from crackle import params as _params

        names = [sp["name"] for sp in _params.core().param_specs()]
        for k, v in ps.items():
            if k not in names:
                raise CrackleError(f"unknown parameter '{k}' in {where}.params{_suggest(k, names)}")
            out["params"][k] = _number(v, f"{where}.params.{k}")
    if "reduce" in stage:
        red = stage["reduce"]
        if not isinstance(red, Mapping) or set(red) - {"where", "factor", "image"} or "factor" not in red:
            raise CrackleError(f"{where}.reduce must be a table {{where = \"...\", factor = f}} (where optional)")
        if "where" in red and not isinstance(red["where"], str):
            raise CrackleError(f"{where}.reduce.where must be an expression string")
        out["reduce"] = {"where": red.get("where"), "image": red.get("image"),
                         "factor": _number(red["factor"], f"{where}.reduce.factor")}
    stress = stage.get("stress", [])
    if not isinstance(stress, list):
        raise CrackleError(f"{where}.stress must be a list of stress tables")
    out["stress"] = [check_entry(s, f"{where}.stress.{i}") for i, s in enumerate(stress)]
    return out


@dataclass
class Plan:
    """The heuristics of a configuration, checked, and what applying them needs."""

    initial: list = field(default_factory=list)
    every: list = field(default_factory=list)
    scales: list = field(default_factory=list)
    stages: list = field(default_factory=list)

    @property
    def needs_hook(self) -> bool:
        """Whether the run needs Python between iterations (per-iteration heuristics, stages)."""
        return bool(self.every or self.stages)

    @property
    def empty(self) -> bool:
        return not (self.initial or self.every or self.scales or self.stages)


def plan(config: Mapping[str, Any]) -> Plan:
    """Checks a configuration's ``stress`` and ``stages`` tables."""
    p = Plan()
    for i, entry in enumerate(config.get("stress") or []):
        e = check_entry(entry, f"stress.{i}")
        if e["kind"] == "scale":
            p.scales.append(e)
        elif e["when"] == "initial":
            p.initial.append(e)
        else:
            p.every.append(e)
    stages = [check_stage(s, f"stages.{i}") for i, s in enumerate(config.get("stages") or [])]
    p.stages = sorted(stages, key=lambda s: s["after"])
    return p


def _first_image(config_entries: Sequence[Mapping[str, Any]]) -> str | None:
    for e in config_entries:
        if e.get("kind") == "image" and e.get("image"):
            return e["image"]
        if e.get("image"):
            return e["image"]
    return None


class Driver:
    """Applies a :class:`Plan` to a core simulation: initial heuristics after construction,
    per-iteration ones and stages between iterations (``after_step``)."""

    def __init__(self, plan_: Plan, mesh, config: Mapping[str, Any]):
        self.plan = plan_
        self.mesh = mesh
        self.surface = InputSurface(mesh.vertices, mesh.faces, getattr(mesh, "corner_uv", None))
        self.cache = FaceCache(self.surface)
        self._images: dict[str, np.ndarray] = {}
        entries = list(plan_.initial) + list(plan_.every) + list(plan_.scales)
        for st in plan_.stages:
            entries += st["stress"]
        self.default_image = _first_image(entries)
        self.active_every = list(plan_.every)
        self.pending = list(plan_.stages)

    # --- per-face inputs ---------------------------------------------------------------

    def image(self, spec: str) -> np.ndarray:
        if spec not in self._images:
            self._images[spec] = load_image(spec)
        return self._images[spec]

    def darkness(self, spec: str | None, face: np.ndarray, bary: np.ndarray, projection: str = "auto") -> np.ndarray:
        spec = spec or self.default_image
        if not spec:
            raise CrackleError("'dark' needs an image: add image = \"builtin:letters\" (or a file) to the table")
        uv = self.surface.uv_at(face, bary, projection)
        return 1.0 - sample_image(self.image(spec), uv)

    def region(self, expr: str | None, centroids: np.ndarray, face: np.ndarray, bary: np.ndarray,
               image: str | None = None, projection: str = "auto") -> np.ndarray | None:
        """Boolean mask of the faces an expression selects (None: all)."""
        if not expr:
            return None
        from crackle.selection import evaluate_points

        names: dict[str, Any] = {}
        if "dark" in expr:
            names["dark"] = self.darkness(image, face, bary, projection)
        if "kmax" in expr or "kmin" in expr:
            k1, k2 = self.surface.principal()
            names["kmax"], names["kmin"] = k1[face], k2[face]
        return evaluate_points(expr, centroids, names)

    # --- tensors -----------------------------------------------------------------------

    def tensors(self, e: Mapping[str, Any], centroids: np.ndarray, normals: np.ndarray,
                face: np.ndarray, bary: np.ndarray) -> np.ndarray:
        kind = e["kind"]
        if kind == "shrinkage":
            T = shrinkage(normals, e["amount"])
        elif kind == "direction":
            T = direction(len(centroids), e["directions"], e["amount"])
        elif kind == "concentric":
            reach = None
            if e["power"]:  # d_max over the input surface, so it does not change as faces split
                a = _unit(e["axis"], "axis")
                rel = self.surface.V - np.asarray(e["center"])[None, :]
                reach = float(np.linalg.norm(np.cross(a[None, :], rel), axis=1).max())
            T = concentric(centroids, e["center"], e["axis"], e["amount"], e["power"], reach)
        elif kind == "impact":
            T = impact(centroids, normals, e["center"], e["radius"], e["amount"], e["hoop"])
        elif kind == "curvature":
            T = curvature_stress(self.surface.K[face], normals, e["amount"], e["positive"])
        elif kind == "image":
            T = image_stress(self.darkness(e["image"], face, bary, e["projection"]), normals, e["amount"])
        else:  # pragma: no cover - scale is not a tensor
            raise AssertionError(kind)
        mask = self.region(e["where"], centroids, face, bary, e.get("image"), e.get("projection", "auto"))
        if mask is not None:
            T = T * mask[:, None]
        return T

    def add(self, core, entries: Sequence[Mapping[str, Any]]) -> None:
        if not entries:
            return
        c, n = core.face_frames()
        c, n = np.asarray(c), np.asarray(n)
        face, bary = self.cache.update(c)
        T = np.zeros((len(c), 6))
        for e in entries:
            T += self.tensors(e, c, n, face, bary)
        core.add_stress(np.ascontiguousarray(T))

    # --- separation-tensor scale -------------------------------------------------------

    def face_scale(self, entries: Sequence[Mapping[str, Any]]) -> np.ndarray | None:
        """Per input face: the product of the scale tables' s (None when there are none)."""
        if not entries:
            return None
        s = np.ones(len(self.surface.F))
        allf = np.arange(len(self.surface.F))
        third = np.full((len(allf), 3), 1.0 / 3.0)
        for e in entries:
            if e["measure"] == "image":
                m = self.darkness(e["image"], allf, third, e["projection"])
                si = np.maximum(0.0, e["base"] + e["amount"] * m)
            else:
                m = curvature_measure(self.surface.K, self.surface.normals, e["measure"])
                si = separation_scale(m, e["amount"], e["base"])
            mask = self.region(e["where"], self.surface.centroids, allf, third, e.get("image"))
            if mask is not None:
                si = np.where(mask, si, 1.0)
            s *= si
        return s

    def initial_sep_scale(self) -> np.ndarray | None:
        """Per input vertex (the constructor's ``sep_scale=``), or None."""
        s = self.face_scale(self.plan.scales)
        return None if s is None else self.surface.vertex_values(s)

    def set_scale(self, core, entries) -> None:
        s = self.face_scale(entries)
        if s is None:
            return
        per_vertex = self.surface.vertex_values(s)
        pos, _ = core.vertex_positions()
        f, b = self.surface.locate(np.asarray(pos))
        vals = np.einsum("nk,nk->n", b, per_vertex[self.surface.F[f]])
        core.set_sep_scale(np.ascontiguousarray(vals))

    # --- the run -----------------------------------------------------------------------

    def apply_initial(self, core) -> None:
        self.add(core, self.plan.initial)
        self._due(core)
        core.hold_open = bool(self.pending)

    def after_step(self, core) -> None:
        """Between iterations: the per-iteration heuristics, then any stage now due. While a
        stage is pending the core is held open (it would otherwise stop after 10 quiet
        iterations)."""
        self.add(core, self.active_every)
        self._due(core)
        core.hold_open = bool(self.pending)

    def _due(self, core) -> None:
        while self.pending and self.pending[0]["after"] <= core.iteration:
            st = self.pending.pop(0)
            if st["params"]:
                core.set_params(dict(st["params"]))
            if st["reset_stress"]:
                core.scale_stress(np.zeros(core.n_faces))
                self.active_every = []
            if st["reduce"] is not None:
                r = st["reduce"]
                c, _ = core.face_frames()
                c = np.asarray(c)
                face, bary = self.cache.update(c)
                mask = self.region(r["where"], c, face, bary, r.get("image"))
                k = np.full(len(c), r["factor"]) if mask is None else np.where(mask, r["factor"], 1.0)
                core.scale_stress(np.ascontiguousarray(k))
            adds = [e for e in st["stress"] if e["kind"] != "scale" and e["when"] == "initial"]
            self.add(core, adds)
            self.active_every += [e for e in st["stress"] if e["kind"] != "scale" and e["when"] == "every_iteration"]
            self.set_scale(core, [e for e in st["stress"] if e["kind"] == "scale"])


class HookedCore:
    """The core simulation with a :class:`Driver`'s between-iteration work after every step;
    everything else is the core's own (attributes are passed through). ``run`` steps from
    Python, so it is used only when the plan needs it (``Plan.needs_hook``)."""

    def __init__(self, core, driver: Driver, total: int):
        self._core = core
        self._driver = driver
        self._total = int(total)

    def step(self) -> bool:
        before = self._core.iteration
        alive = self._core.step()
        if self._core.iteration > before:  # an iteration ran (the last one too, like shrinkage_rate)
            self._driver.after_step(self._core)
        return alive

    def run(self, callback=None) -> None:
        while self.step():
            if callback is not None:
                callback(self._core.iteration, self._total)
        if callback is not None:
            callback(self._core.iteration, self._total)

    def __getattr__(self, name: str):
        return getattr(self._core, name)
