"""The Python face of the simulation: ``crackle.Simulation`` and ``crackle.Result``.

    sim = crackle.Simulation("builtin:plane?triangles=2000", {"toughness": 0.1}, seed=1)
    sim.run()
    res = sim.result()          # numpy arrays as attributes: res.vertices, res.edges, ...
    res.save("out")             # the output folder (crackle.outputs.folder)

Errors found by the Rust core arrive unchanged (ValueError / RuntimeError with the core's
message); errors found here are :class:`crackle.CrackleError` (a ValueError).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Mapping
from typing import Any, Callable, Iterator

import numpy as np

from crackle.base.errors import InputError, MeshError
from crackle.base.memo import Memo, digest
from crackle.base.progress import progress_callback
from crackle.config import params as _params
from crackle.mesh import meshes
from crackle.sim import driver as _driver
from crackle.sim import scale as _scale
from crackle.sim.selection import fixed_mask

#: the fixed vertices of a mesh and selection, kept between runs (a slider's previews)
_FIXED = Memo(8)

# imported where used, so that a run imports only what it uses (start-up time, #16): the mesh
# reader (mesh files), the output folder (saving: `crackle run` imports it during the
# simulation), carrying onto a finer mesh, frames

#: the keys of a core result (crackle/_core.pyi, class Result)
RESULT_KEYS = (
    "vertices", "faces", "origin", "face_stress", "crack_sides", "side_sets", "nodes", "normals", "edges",
    "edge_sets", "tips", "outline", "displacement", "area", "scale", "counts", "seconds", "stability_dt",
)


def as_mesh(mesh: Any):
    """A :class:`crackle.mesh.meshes.Mesh` from a Mesh, a (vertices, faces) pair, a ``builtin:``
    spec or a mesh file path."""
    if isinstance(mesh, meshes.Mesh):
        return mesh
    if isinstance(mesh, (str, os.PathLike)):
        text = os.fspath(mesh)
        if text.startswith("builtin:"):
            return meshes.from_spec(text)
        from crackle.mesh.read import load

        return load(text)
    if isinstance(mesh, tuple) and len(mesh) == 2:
        v = np.ascontiguousarray(mesh[0], dtype=np.float64)
        f = np.asarray(mesh[1])
        if v.ndim != 2 or v.shape[1] != 3:
            raise InputError(f"vertices must be an (N, 3) array, got shape {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3:
            raise InputError(f"faces must be an (M, 3) array of triangles, got shape {f.shape}")
        if not np.issubdtype(f.dtype, np.integer):
            raise InputError(f"faces must hold integer vertex indices, got dtype {f.dtype}")
        return meshes.Mesh(vertices=v, faces=np.ascontiguousarray(f, dtype=np.int64), source="")  # no source: params.toml then names no mesh
    raise InputError(
        f"mesh must be a crackle.mesh.meshes.Mesh, a (vertices, faces) pair, a 'builtin:' spec or a file path, "
        f"got {type(mesh).__name__}"
    )


def _threads(threads: Any) -> int:
    """A thread count: 0 (every core) up to 4 × the cores; numpy integers accepted."""
    cores = os.cpu_count() or 1
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or not 0 <= threads <= 4 * cores:
        raise InputError(f"threads must be a whole number from 0 (every core) to {4 * cores} (4 × the {cores} cores), "
                         f"got {threads!r}")
    return int(threads)


class Result(Mapping):
    """A finished (or current) simulation state: the core's arrays as attributes and keys
    (``vertices faces origin face_stress crack_sides nodes normals edges tips outline
    displacement area scale counts seconds stability_dt``) plus what a re-run needs
    (``config``, ``seed``, ``mesh_source``)."""

    def __init__(self, data: Mapping[str, Any], config: Mapping[str, Any] | None = None, seed: int = 0,
                 mesh_source: str = "", seconds: Mapping[str, float] | None = None):
        self._data = dict(data)
        self.config = dict(config) if config is not None else {"params": {}}
        self.seed = int(seed)
        self.mesh_source = mesh_source
        #: timings of the whole run so far: python phases (mesh) + the core's phases + total
        self.timings = dict(seconds if seconds is not None else self._data.get("seconds", {}))
        #: [(iteration, state)] captured by Simulation.run(frames=K), for the animation
        self.frames: list = []

    def __getitem__(self, key: str) -> Any:
        return self._data[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __getattr__(self, name: str) -> Any:
        data = self.__dict__.get("_data")
        if data is not None and name in data:
            return data[name]
        raise AttributeError(f"Result has no attribute {name!r}")

    def __dir__(self):
        return sorted(set(super().__dir__()) | set(self._data))

    def __repr__(self) -> str:
        c = self._data.get("counts", {})
        return (f"<crackle.Result {c.get('triangles_out', '?')} triangles, {c.get('crack_edges', '?')} crack edges, "
                f"{c.get('iterations', '?')} iterations>")

    def save(self, out_dir: str | os.PathLike, curl: bool = False, obj: bool = False):
        """Writes the output folder (cracked.ply/.glb, widened.ply/.glb, cracks.json,
        params.toml, summary.json, crackmap.png; with ``curl`` curled.* and underlayer.*, with
        ``obj`` OBJ files, with ``frames`` the animation); returns {file name: path}."""
        import json

        from crackle.outputs import folder as _folder

        paths = _folder.save(out_dir, self, self.config, self.seed, self.mesh_source, self.timings, curl=curl, obj=obj)
        # the timings now include writing the files (what summary.json says)
        self.timings = json.loads(paths["summary.json"].read_text())["seconds"]
        return paths


class Simulation:
    """A crack simulation on a mesh (wraps ``crackle._core.Simulation``).

    ``mesh``: a :class:`crackle.mesh.meshes.Mesh`, a (vertices, faces) pair, a ``builtin:`` spec or a
    file path. ``params``: None (defaults), a dict of parameter overrides, or a resolved
    configuration such as ``crackle.presets.load("mud")``. ``fixed``: optional per-vertex bools;
    without it, the configuration's ``[[fixed]]`` selections (see :mod:`crackle.sim.selection`).
    """

    def __init__(self, mesh: Any, params: Mapping[str, Any] | None = None, seed: int = 0,
                 fixed: Any = None, threads: int = 0, preview: bool = False, keep_mesh: bool = False):
        t0 = time.perf_counter()
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**64:
            raise InputError(f"seed must be a non-negative integer below 2**64 (0..2**64-1), got {seed!r}")
        threads = _threads(threads)
        self.config = _params.simulation_params(params)
        self.seed = int(seed)
        self.mesh = as_mesh(mesh)
        periodic = getattr(self.mesh, "period", None) is not None
        if periodic:  # builtin:tile: flat, no outline (crackle.sim.periodic)
            from crackle.sim import periodic as _periodic

            self.config = _periodic.check(self.config)
        core = _params.core()
        if not self.mesh.source.startswith("builtin:"):  # the core's checks before any sizing
            core.check_mesh(self.mesh.vertices, self.mesh.faces)
        # the pattern's size and the mesh it is simulated on (crackle.sim.scale, docs/scale.md)
        self.sizing = _scale.sizing(self.mesh, self.config, preview=preview or periodic,  # a tile is never carried
                                    keep_mesh=keep_mesh)
        self.sim_mesh = _scale.simulation_mesh(self.mesh, self.sizing)
        run_config = _scale.scaled_config(self.config, self.sizing)
        t_mesh = time.perf_counter()
        vertices = np.ascontiguousarray(self.sim_mesh.vertices, dtype=np.float64)
        faces = np.ascontiguousarray(self.sim_mesh.faces, dtype=np.int64)
        if fixed is not None:
            fixed = np.ascontiguousarray(fixed, dtype=bool).reshape(-1)
            if len(fixed) != len(self.mesh.vertices):
                raise InputError(f"fixed has {len(fixed)} entries for {len(self.mesh.vertices)} vertices")
            if self.sim_mesh is not self.mesh:  # each simulation vertex takes its nearest mesh vertex's
                from scipy.spatial import cKDTree

                fixed = fixed[cKDTree(self.mesh.vertices).query(vertices)[1]]
        else:
            sel = self.config.get("fixed")
            fixed = _FIXED.get(digest(vertices, faces, sel), lambda: fixed_mask(sel, vertices, faces)) if sel else None
        # heuristics (§4.2, crackle.sim.driver): checked first, the scale goes in with the mesh
        plan = _driver.plan(run_config)
        driver = None if plan.empty else _driver.Driver(plan, self.sim_mesh, run_config)
        sep_scale = None if driver is None else driver.initial_sep_scale()
        try:
            self._sim = core.Simulation(vertices, faces, _params.as_core_params(run_config),
                                        seed=self.seed, fixed=fixed, threads=threads, sep_scale=sep_scale,
                                        **({"period": tuple(self.sim_mesh.period)} if periodic else {}))
        except MeshError as exc:
            if self.sim_mesh is self.mesh:
                raise
            # the user's mesh passed its checks above: the fault is in crackle's own mesh of it
            raise MeshError(f"crackle's simulation mesh of this surface (remeshed to edge {self.sizing.edge:.4g}, "
                            f"{len(faces)} triangles) is invalid: {str(exc).split(';')[0]}. This is crackle's fault, not the mesh's; "
                            f"a slightly different spacing (--set spacing=...) avoids it, and please report it") from None
        #: what steps: the core itself, or the core plus the heuristics between iterations
        self._stepper = self._sim
        if driver is not None:
            driver.apply_initial(self._sim)
            if plan.needs_hook:
                self._stepper = _driver.HookedCore(self._sim, driver, run_config["params"]["iterations"])
        if self.config.get("sets"):  # joint sets after set 0 (§7, crackle.sim.joints)
            from crackle.sim import joints  # only runs with [[sets]] import it

            self._stepper = joints.SetRunner(self._sim, self.sim_mesh, run_config, self._stepper)
        self._t0 = t0
        self._seconds_mesh = t_mesh - t0

    # the core's state
    @property
    def iteration(self) -> int:
        return self._sim.iteration

    @property
    def done(self) -> bool:
        return self._sim.done

    @property
    def warnings(self) -> list[str]:
        """The core's warnings (e.g. relax_rate above the estimated stability limit)."""
        return list(self._sim.warnings)

    @property
    def mesh_source(self) -> str:
        return getattr(self.mesh, "source", "") or ""

    def step(self) -> bool:
        """One iteration; False once the run is over."""
        return self._stepper.step()

    def run(self, progress: bool | Callable[[int, int], None] | None = None,
            frames: int | None = None) -> "Simulation":
        """Steps until done. ``progress``: None shows a rich progress bar when stderr is a
        terminal, True always, False never; a callable gets (iteration, total) per iteration.
        ``frames=K`` captures the crack state every K iterations (and the last) for the
        animation (Fig. 8.6) that ``result().save()`` writes."""
        cb, ctx = progress_callback(progress)
        with ctx:
            if not frames:
                self._stepper.run(cb)
            else:
                if int(frames) < 1:
                    raise InputError(f"frames must be at least 1, got {frames}")
                from crackle.sim.frames import capture

                self._frames = capture(self._stepper, int(frames), cb, total=int(self.config["params"]["iterations"]),
                                       core=self._sim)
        return self

    def finish(self, max_rounds: int = 1000) -> int:
        """Finishing (§6.4): every crack tip continues in its last direction until it ends on
        a crack or the boundary (at most ``max_rounds`` rounds); returns the rounds taken."""
        if not hasattr(self._sim, "finish"):
            raise InputError("this build of the core has no finishing phase (rebuild with `make build`)")
        rounds = int(self._stepper.finish(max_rounds=max_rounds))  # joint sets: before re-opening
        if getattr(self, "_frames", None):
            from crackle.sim.frames import snapshot

            self._frames.append((self._sim.iteration, snapshot(self._sim)))
        return rounds

    def validate(self) -> None:
        self._sim.validate()

    def result(self) -> Result:
        if hasattr(self._stepper, "reopen"):  # joint sets: re-open the merged sets once done
            self._stepper.reopen()
        data = self._sim.result()
        if self.sizing.mode == "carry":  # the finished network onto the user's finer mesh
            t = time.perf_counter()
            data = self._carried(data)
            data.setdefault("seconds", {})["carry"] = time.perf_counter() - t
        data["pattern"] = {**self.sizing.record(), "achieved_spacing": _scale.achieved_spacing(data),
                           "simulation_triangles": int(len(self.sim_mesh.faces))}
        data["counts"] = {**data["counts"], "triangles_in": int(len(self.mesh.faces))}
        core_seconds = dict(data.get("seconds", {}))
        seconds = {"mesh": self._seconds_mesh}
        seconds.update({k: v for k, v in core_seconds.items() if k != "total"})
        seconds["total"] = time.perf_counter() - self._t0
        res = Result(data, self.config, self.seed, self.mesh_source, seconds)
        res.frames = list(getattr(self, "_frames", None) or [])
        return res

    def _carried(self, data: Mapping[str, Any]) -> dict[str, Any]:
        """The simulated result ``data`` carried onto the user's mesh (crackle.sim.carry)."""
        from crackle.sim import carry as _carry

        core = _params.core()
        V, pairs, masks, its = _carry.carry(data, self.mesh.vertices, self.mesh.faces)
        params = dict(_params.as_core_params(self.config))
        params.update(iterations=0.0, initial_shrinkage=0.0, stress_noise=0.0, shrinkage_noise=0.0)  # a cut, no run
        cut = core.Simulation(V, np.ascontiguousarray(self.mesh.faces, dtype=np.int64), params, seed=self.seed)
        if len(pairs):
            from scipy.spatial import cKDTree

            current = np.asarray(cut.vertex_positions()[0])  # the core's own (Morton) vertex order
            to_current = cKDTree(current).query(V)[1]
            cut.carry_cracks(np.ascontiguousarray(to_current[pairs], dtype=np.uint32),
                             np.ascontiguousarray(masks, dtype=np.uint32), np.ascontiguousarray(its, dtype=np.uint32))
        out = _carry.transfer(data, cut.result())
        # widths and falloffs are in simulation edges (crackle.outputs.post.mean_edge): the
        # simulation's scale keeps them the pattern's, not the user mesh's
        out["scale"] = data["scale"]
        counts = dict(out["counts"])
        for key in ("crack_events", "iterations", "noops", "finish_rounds", "relax_tri_steps"):
            if key in data["counts"]:
                counts[key] = data["counts"][key]
        out["counts"] = counts
        out["seconds"] = dict(data.get("seconds", {}))
        out["stability_dt"] = data.get("stability_dt")
        return out


#: a draft preview (``preview(..., draft=True)``, issue #16: re-cracking while a slider moves):
#: the same material in a fraction of the work, by one rule for every preset (constants below;
#: measured against the full preview in docs/performance.md, "Draft previews"):
#:
#: * resolution: DRAFT_RESOLUTION × the preset's edges per spacing, at least DRAFT_MIN_EDGES
#:   (a cell must still span a few edges); ``ratio`` = new / old;
#: * η × ratio: a crack event adds about one mesh edge, so a coarser mesh needs fewer events for
#:   the same crack length (glaze spends its whole η·N_T: without this its draft was twice as
#:   dense);
#: * the schedule compressed k = N_T / DRAFT_ITERATIONS times (k ≥ 1): iterations / k, η × k,
#:   the per-iteration shrinkage c × k, every stage's ``after`` / k — the same cracks and the
#:   same stress in fewer, larger batches, ending in the same state;
#: * relaxation per iteration R·Δt × ratio^DRAFT_RELAX_RES × k (k: the run's whole relaxation
#:   kept; ratio^1.75, between the diffusion length's ratio² and 1, measured),
#:   in as few steps as Δt ≤ max(DRAFT_MAX_RATE, the preset's Δt) allows (0.12: below 0.4 × the
#:   stability limit ≈ 0.32-0.36 of the built-in meshes, where the relaxation guard starts).
#:
#: A parameter or size key the caller states wins over the rule (a stated ``iterations`` also
#: keeps the schedule uncompressed). A preset's ``draft_iterations`` replaces DRAFT_ITERATIONS;
#: 0 keeps its schedule: glaze's open crazing (about 700 free ends on the vase) needs few cracks
#: per iteration — in batches of 13× (or 4×) η a tip keeps winning the queue and runs on to the
#: next crack, and the draft closed every cell (0–5 free ends, with the relaxation per batch
#: scaled by k, k^0.5 or not at all).
DRAFT_RESOLUTION = 0.5
DRAFT_MIN_EDGES = 2.5
DRAFT_ITERATIONS = 30
DRAFT_RELAX_RES = 1.75
DRAFT_MAX_RATE = 0.12


def _draft_relax(p: dict, factor: float, keep: set) -> None:
    """``p``'s relaxation per iteration, R·Δt, times ``factor``: in as few steps as
    DRAFT_MAX_RATE (or the preset's own Δt, if larger) allows; a stated R or Δt is kept."""
    steps, rate = int(p["relax_steps"]), float(p["relax_rate"])
    if steps <= 0 or rate <= 0 or {"relax_steps", "relax_rate"} <= keep:
        return
    amount = steps * rate * factor
    if "relax_rate" in keep:
        p["relax_steps"] = max(1, round(amount / rate))
    elif "relax_steps" in keep:
        p["relax_rate"] = amount / steps
    else:
        n = max(1, math.ceil(amount / max(rate, DRAFT_MAX_RATE) - 1e-9))
        p["relax_steps"], p["relax_rate"] = n, amount / n


def _draft(config: dict, params: Mapping[str, Any], top: Mapping[str, Any]) -> dict:
    """``config`` made a draft (the rule above); ``params`` / ``top``: what the caller stated."""
    keep = set(params)
    eps = float(config["edges_per_spacing"])
    if "edges_per_spacing" not in top:
        config["edges_per_spacing"] = max(eps * DRAFT_RESOLUTION, min(eps, DRAFT_MIN_EDGES))
    ratio = float(config["edges_per_spacing"]) / eps
    k = 1.0
    batches = int(config.get("draft_iterations", DRAFT_ITERATIONS))
    if batches and "iterations" not in keep:
        k = max(1.0, int(config["params"]["iterations"]) / batches)
    relax = ratio ** DRAFT_RELAX_RES * k
    eta_f = k * ratio

    def schedule(p: dict, keep_: set) -> None:
        if "iterations" in p and "iterations" not in keep_:
            p["iterations"] = max(1, math.ceil(int(p["iterations"]) / k))
        if "cracks_per_iteration" in p and "cracks_per_iteration" not in keep_:
            eta = (int(p["cracks_per_iteration"]) + float(p.get("cracks_fraction", 0.0))) * eta_f
            p["cracks_per_iteration"] = max(1, int(math.floor(eta + 1e-9)))
            p["cracks_fraction"] = min(max(eta - p["cracks_per_iteration"], 0.0), 0.999999)
        if "shrinkage_rate" in p and "shrinkage_rate" not in keep_:
            p["shrinkage_rate"] = float(p["shrinkage_rate"]) * k
        _draft_relax(p, relax, keep_)  # (every table has R and Δt: defaults are filled in)

    def over(base: Mapping[str, Any], own: Mapping[str, Any]) -> dict:
        """A stage's or set's own parameters drafted over the preset's: the keys it states (η
        with its fraction, relaxation as a pair)."""
        full = {**base, **own}
        schedule(full, keep)
        keys = set(own)
        if "cracks_per_iteration" in own:
            keys.add("cracks_fraction")
        if keys & {"relax_steps", "relax_rate"}:
            keys |= {"relax_steps", "relax_rate"}
        return {key: full[key] for key in full if key in keys}

    def stages(entries) -> None:
        for st in entries or []:
            if "after" in st:
                st["after"] = max(1, round(int(st["after"]) / k))
            if isinstance(st.get("params"), Mapping):
                st["params"] = over(base, st["params"])

    base = dict(config["params"])
    schedule(config["params"], keep)
    stages(config.get("stages"))
    for s in config.get("sets") or []:
        if isinstance(s.get("params"), Mapping):
            s["params"] = over(base, s["params"])
        stages(s.get("stages"))
    return config


def preview(mesh: Any, preset: str | Mapping[str, Any] = "mud", seed: int = 0, draft: bool = False,
            **params: Any) -> Result:
    """The same material as a final run, simulated on crackle's own mesh of the surface at the
    pattern's resolution and not carried onto ``mesh`` (docs/scale.md): quick to iterate on
    seed, spacing and preset. ``preset``: a name or a configuration; ``params``: parameter
    overrides and the top-level ``spacing`` / ``units``. Finishes as the preset says.
    ``draft``: coarser, in about DRAFT_ITERATIONS larger batches (DRAFT_*, :func:`_draft`): the
    pattern's statistics close to the full preview's in a fraction of the time, for sliders."""
    config = _params.resolve(preset=preset) if isinstance(preset, str) else _params.simulation_params(preset)
    top = {k: params.pop(k) for k in ("units",) + _params.SIZE_KEYS if k in params}
    config = _params.finish(_params.merge(config, {**top, "params": _params.check_params(params, "preview")}))
    if draft and config.get("units") == "spacing":
        config = _draft(config, params, top)
    sim = Simulation(mesh, config, seed=seed, preview=True)
    sim.run(progress=False)
    if config.get("finish"):
        sim.finish()
    return sim.result()
