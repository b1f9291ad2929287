"""Applying a configuration's heuristics to a run (thesis §4.2): the checked ``[[stress]]``
and ``[[stages]]`` tables (:mod:`crackle.config.schema`) become a :class:`Plan`; a
:class:`Driver` adds their tensors (:mod:`crackle.sim.stress`) to the core's stress, initial
ones after construction, per-iteration ones and stages between iterations.

Heuristics are evaluated on the simulation's *current* faces (cracks split faces during a run):
positions come from ``face_frames()`` (centroids, unit normals); data of the input surface come
through :class:`crackle.mesh.surface.InputSurface`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from crackle.base.errors import ParamError
from crackle.base.memo import Memo, digest
from crackle.config.schema import check_entry, check_stage
from crackle.mesh.curvature import curvature_measure
from crackle.mesh.surface import FaceCache, InputSurface
from crackle.sim.images import load_image, sample_image
from crackle.sim.selection import evaluate_points
from crackle.base.geometry import unit_vector
from crackle.sim.stress import (concentric, curvature_stress, direction, image_stress, impact,
                                separation_scale, shrinkage)

#: built-in images (``builtin:letters?...``) by spec, drawn and blurred once per process and
#: shared read-only by every run: a preview re-run for a slider does not redo them (a file's
#: image is read again by each run: the file may have changed)
_BUILTIN_IMAGES: dict[str, np.ndarray] = {}


def _builtin_image(spec: str) -> np.ndarray:
    img = _BUILTIN_IMAGES.get(spec)
    if img is None:
        img = load_image(spec)
        img.setflags(write=False)
        _BUILTIN_IMAGES[spec] = img
    return img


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


_SURFACES = Memo(4)


class Driver:
    """Applies a :class:`Plan` to a core simulation: initial heuristics after construction,
    per-iteration ones and stages between iterations (``after_step``)."""

    def __init__(self, plan_: Plan, mesh, config: Mapping[str, Any]):
        self.plan = plan_
        self.mesh = mesh
        uv = getattr(mesh, "corner_uv", None)
        # one surface per mesh, kept between runs (crackle.base.memo: a slider's previews)
        self.surface = _SURFACES.get(digest(mesh.vertices, mesh.faces, uv), lambda: InputSurface(
            np.array(mesh.vertices), np.array(mesh.faces), None if uv is None else np.array(uv)))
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
            self._images[spec] = _builtin_image(spec) if spec.startswith("builtin:") else load_image(spec)
        return self._images[spec]

    def darkness(self, spec: str | None, face: np.ndarray, bary: np.ndarray, projection: str = "auto") -> np.ndarray:
        spec = spec or self.default_image
        if not spec:
            raise ParamError("'dark' needs an image: add image = \"builtin:letters\" (or a file) to the table")
        periodic = getattr(self.mesh, "period", None) is not None
        if periodic and projection == "planar":
            # a tile's texture coordinates are its planar map over one period (its unwrapped
            # positions' bounding box is not the period, and a face across a seam would mix images)
            projection = "uv"
        uv = self.surface.uv_at(face, bary, projection)
        # a periodic domain (builtin:tile) tiles the image: a tileable image gives a seamless stress
        return 1.0 - sample_image(self.image(spec), uv, wrap=periodic)

    def region(self, expr: str | None, centroids: np.ndarray, face: np.ndarray, bary: np.ndarray,
               image: str | None = None, projection: str = "auto") -> np.ndarray | None:
        """Boolean mask of the faces an expression selects (None: all)."""
        if not expr:
            return None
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
                a = unit_vector(e["axis"], "axis")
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
