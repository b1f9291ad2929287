"""Joint sets (thesis Chapter 7; docs/thesis-notes.md, "Joint sets (§7)"): a run of several sets,
each with its own parameters and heuristics, where a set either passes through the ones
before (cross-cutting, Fig. 7.5: they are merged first, §7.3) or ends on them (interacting,
Fig. 4.7: it runs on the cracked mesh).

Preset format. The top-level ``[params]``, ``[[stress]]``, ``[[stages]]`` and ``[[fixed]]``
describe **set 0**; each ``[[sets]]`` table is one more set, run after the ones before::

    [[sets]]
    name = "east-west"         # optional label
    cross = true               # true: pass through the earlier sets (merge, run on the whole
                               # mesh, re-open at the end); false: end on them
    params = { iterations = 150 }          # over the top-level params
    stress = [{ kind = "direction", direction = [0, 1, 0], amount = 0.6 }]
    stages = []                # this set's stages; `after` counts this set's iterations
    fixed = [{ where = "boundary" }]       # optional: this set's fixed nodes (default: keep)
    finish = false             # finish this set's tips (§6.4) before the next set begins
                               # (or, for the last set, before the re-opening)

Finishing the last set is ``--finish`` (``Simulation.finish()``): it runs before the merged
sets are re-opened, so the last set's tips, too, pass through the earlier sets. (Set 0 is not
finished: its tips stay where the run left them.)

Set numbers are 0 (top level), 1, 2, ... in that order; crack edges carry them (``edges`` and
``crack_sides`` column 2: the lowest set where several sets cracked one edge; ``edge_sets``
and ``side_sets``: the bitmask). ``--set sets.0.params.toughness=0.2`` addresses set 1.

The core does the surgery (``crackle_core::joints``): merging keeps every vertex copy's
displacement per corner, a later set's split of a merged edge interpolates it on each side,
and re-opening gives every copy its earlier sets' displacement plus its own, so widening
(§6.2, Fig. 7.6) opens every set's cracks with distinct sides at the crossings.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from crackle.base.errors import ParamError
from crackle.base.suggest import suggest
from crackle.config import params as _params
from crackle.sim import driver as _driver
from crackle.sim.selection import fixed_mask

#: keys of a [[sets]] table
SET_KEYS = ("name", "cross", "params", "stress", "stages", "fixed", "finish")


def check_sets(config: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The ``[[sets]]`` tables checked, each with its full parameter table (the top-level
    params with the set's over them) and every key present."""
    max_sets = _params.core().MAX_SETS  # the core records sets as bits of a mask
    raw = config.get("sets") or []
    if len(raw) + 1 > max_sets:
        raise ParamError(f"at most {max_sets} joint sets (the top level and {max_sets - 1} [[sets]]), got {len(raw) + 1}")
    out = []
    for i, s in enumerate(raw):
        where = f"sets.{i}"
        if not isinstance(s, Mapping):
            raise ParamError(f"{where} must be a table ([[sets]])")
        for k in s:
            if k not in SET_KEYS:
                raise ParamError(f"unknown key '{k}' in {where}{suggest(k, SET_KEYS)}; valid keys: {', '.join(SET_KEYS)}")
        cross = s.get("cross", True)
        if not isinstance(cross, bool):
            raise ParamError(f"{where}.cross must be true or false, got {cross!r}")
        finish = s.get("finish", False)
        if not isinstance(finish, bool):
            raise ParamError(f"{where}.finish must be true or false, got {finish!r}")
        name = s.get("name", f"set {i + 1}")
        if not isinstance(name, str):
            raise ParamError(f"{where}.name must be a string, got {name!r}")
        p = s.get("params", {})
        if not isinstance(p, Mapping):
            raise ParamError(f"{where}.params must be a table of parameters, got {p!r}")
        full = dict(config["params"])
        full.update(_params.check_params(p, f"{where}.params"))
        entry = {"name": name, "cross": cross, "finish": finish, "params": full}
        for key in ("stress", "stages", "fixed"):
            v = s.get(key, [] if key != "fixed" else None)
            if v is not None and (not isinstance(v, list) or not all(isinstance(x, Mapping) for x in v)):
                raise ParamError(f"{where}.{key} must be a list of tables, got {v!r}")
            entry[key] = [dict(x) for x in v] if v is not None else None
        # the heuristics are checked now, not when the set starts
        plan = _driver.plan({"stress": entry["stress"], "stages": entry["stages"]})
        entry["plan"] = plan
        out.append(entry)
    return out


class _SetView:
    """The core simulation as a set's heuristics see it: ``iteration`` counts from the set's
    start (stages' ``after``), everything else is the core's."""

    def __init__(self, core, start: int):
        self._core = core
        self._start = int(start)

    @property
    def iteration(self) -> int:
        return self._core.iteration - self._start

    def __getattr__(self, name: str):
        return getattr(self._core, name)


class SetRunner:
    """Steps set 0 (``first``: the core or its heuristics hook), then each ``[[sets]]`` table
    in turn: merge (``cross``), ``begin_set`` with the set's params, its fixed nodes and
    heuristics. ``step()`` returns False once all sets are done; between two sets it starts
    the next one (so ``core.done`` is False). The merged sets are re-opened by :meth:`reopen`
    (``Simulation.result()`` calls it), after :meth:`finish` if the last set is finished."""

    def __init__(self, core, mesh, config: Mapping[str, Any], first):
        self.core = core
        self.mesh = mesh
        self.config = config
        self.sets = check_sets(config)
        self.stepper = first
        self.next = 0
        self.merged = False
        self.finished = False
        self.current: Mapping[str, Any] | None = None
        #: what each merge / the re-opening did, for the summary
        self.reports: list[dict[str, Any]] = []

    @property
    def total_iterations(self) -> int:
        return int(self.config["params"]["iterations"]) + sum(int(s["params"]["iterations"]) for s in self.sets)

    @property
    def done(self) -> bool:
        return self.finished

    def step(self) -> bool:
        if self.finished:
            return False
        if self.stepper.step():
            return True
        return self._advance()

    def run(self, callback=None) -> None:
        total = self.total_iterations
        while self.step():
            if callback is not None:
                callback(self.core.iteration, total)
        if callback is not None:
            callback(self.core.iteration, total)

    def _advance(self) -> bool:
        """Starts the next set (True), or re-opens the merged sets after the last (False)."""
        if self.current is not None and self.current["finish"]:
            self.core.finish()
        if self.next < len(self.sets):
            self._begin(self.sets[self.next])
            self.current = self.sets[self.next]
            self.next += 1
            return True
        self.finished = True
        return False

    def finish(self, max_rounds: int = 1000) -> int:
        """Finishes the last set (§6.4) while the earlier sets are still merged, then
        re-opens them; returns the rounds taken."""
        rounds = int(self.core.finish(max_rounds=max_rounds))
        if self.finished:
            self.reopen()
        return rounds

    def reopen(self) -> None:
        """Re-opens the merged sets (§7.4) once all sets are done; a no-op before or after."""
        if self.finished and self.merged:
            rep = dict(self.core.reopen_sets())
            rep["stage"] = "reopen"
            self.reports.append(rep)
            self.merged = False

    def _begin(self, s: Mapping[str, Any]) -> None:
        core = self.core
        if s["cross"]:
            rep = dict(core.merge_sets())
            rep["stage"] = f"merge before {s['name']}"
            self.reports.append(rep)
            self.merged = True
        core.begin_set(_params.as_core_params({"params": s["params"]}))
        if s["fixed"] is not None:
            core.set_fixed(np.ascontiguousarray(self._fixed(s["fixed"]), dtype=bool))
        plan = s["plan"]
        view = _SetView(core, core.iteration)
        self.stepper = core
        # the separation-tensor scale is each set's own
        core.set_sep_scale(np.ones(core.n_vertices))
        if not plan.empty:
            cfg = {"params": s["params"], "stress": s["stress"], "stages": s["stages"]}
            driver = _driver.Driver(plan, self.mesh, cfg)
            if plan.scales:
                driver.set_scale(core, plan.scales)
            driver.apply_initial(view)
            if plan.needs_hook:
                self.stepper = _driver.HookedCore(view, driver, s["params"]["iterations"])

    def _fixed(self, selections: Sequence[Mapping[str, Any]]) -> np.ndarray:
        """A set's fixed mask over the current vertices (after a merge: no cracks, so
        ``boundary`` is the outline; for a set that ends on earlier ones it includes their
        open crack sides)."""
        pos, _ = self.core.vertex_positions()
        faces = np.asarray(self.core.result()["faces"], dtype=np.int64)
        mask = fixed_mask(selections, np.asarray(pos), faces)
        return np.zeros(self.core.n_vertices, dtype=bool) if mask is None else mask


# --------------------------------------------------------------------------- measuring


def junctions(result: Mapping[str, Any], sets: Sequence[int] | None = None,
              by_iteration: int | None = None) -> dict[str, Any]:
    """Junctions between joint sets on a result's crack network (outline nodes excluded).

    A junction is a node where edges of two or more sets meet (each edge counted under its
    lowest set, ``edges`` column 2); a **crossing** is a degree-4 junction where two sets each
    pass through with two edges (Fig. 7.5), the rest are T's and others (Fig. 4.7 makes T's).
    ``by_iteration=k`` labels edges by time instead (set 0 before iteration k, set 1 from it),
    for runs whose two sets are stages of one simulation. Returns counts and ``crossing_fraction``.
    """
    e = np.asarray(result["edges"], dtype=np.int64).reshape(-1, 4)
    label = e[:, 2] if by_iteration is None else (e[:, 3] >= by_iteration).astype(np.int64)
    if sets is not None:
        keep = np.isin(label, np.asarray(sets))
        e, label = e[keep], label[keep]
    outline = set(int(x) for lp in result["outline"] for x in np.asarray(lp).ravel())
    per: dict[int, list[int]] = {}
    for (a, b), s in zip(e[:, :2].tolist(), label.tolist()):
        per.setdefault(a, []).append(s)
        per.setdefault(b, []).append(s)
    crossings = tees = other = 0
    for n, labels in per.items():
        if n in outline:
            continue
        counts: dict[int, int] = {}
        for s in labels:
            counts[s] = counts.get(s, 0) + 1
        if len(counts) < 2:
            continue
        if len(labels) == 4 and all(c == 2 for c in counts.values()):
            crossings += 1
        elif len(labels) == 3:
            tees += 1
        else:
            other += 1
    total = crossings + tees + other
    return {"junctions": total, "crossings": crossings, "tees": tees, "other": other,
            "crossing_fraction": crossings / total if total else 0.0}
