"""Stress heuristics, one function each (thesis §4.2): every one returns world-space
symmetric stress tensors per face, packed (n_faces, 6) as xx xy xz yy yz zz
(:mod:`crackle.base.geometry`). The core adds them with ``Simulation.add_stress(T)``,
projecting each into its triangle's frame E: σ += Eᵀ T E. So a direction d with amount s,
T = s d dᵀ, becomes s d_p d_pᵀ with d_p = Eᵀ d, which is eq. 4.9 exactly; uniform shrinkage
c(I − n nᵀ) becomes c I₂, eq. 4.8. The tables that choose them are checked in
:mod:`crackle.config.schema` and applied by :mod:`crackle.sim.driver`.

Stress amounts are in the thesis's units (the same as ``initial_shrinkage``; τ compares
against them); positions are in the mesh's input units.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from crackle.base.geometry import outer, pack, tangent_identity, unit_vector
from crackle.mesh.curvature import CURVATURE_PERCENTILE, positive_part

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
        T += float(s) * outer(unit_vector(d, "direction"))[0][None, :]
    return T


def concentric(centroids: np.ndarray, center: Sequence[float], axis: Sequence[float], amount: float,
               power: float = 0.0, reach: float | None = None) -> np.ndarray:
    """Concentric (hoop) stress around an axis, the sawn end of a log (Fig. 4.6): at each face
    the direction t̂ = â × (c − p) / |â × (c − p)| (eq. 4.12's perpendicular of the radial
    direction, taken about the axis â through p), T = s (d/d_max)^power t̂ t̂ᵀ with d the distance
    from the axis and d_max its largest value on the surface (``reach``; power 0: uniform).
    Cracks form perpendicular to the rings, i.e. radially; power > 0 puts the most stress at the
    bark, where drying checks start. Faces on the axis get nothing."""
    a = unit_vector(axis, "axis")
    t = np.cross(a[None, :], np.asarray(centroids, dtype=np.float64) - np.asarray(center, dtype=np.float64)[None, :])
    n = np.linalg.norm(t, axis=1, keepdims=True)
    t = np.where(n > 0, t / np.where(n > 0, n, 1.0), 0.0)
    w = np.ones(len(t))
    if power:
        d = n[:, 0]
        w = (d / max(float(reach if reach is not None else d.max()), 1e-300)) ** float(power)
    return float(amount) * w[:, None] * outer(t)


def impact_weight(d: np.ndarray, radius: float) -> np.ndarray:
    """The impact falloff, eq. 4.10 corrected (docs/thesis-notes.md, "Impact falloff (§4.2.3)"): w = 2 cos(π/2 · d/r) for d < r, else 0.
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


