"""Recording a run for the animation (thesis Fig. 8.6): the crack state every K iterations.
Drawing the frames is :mod:`crackle.outputs.animation`."""

from __future__ import annotations

from typing import Any, Callable

#: the keys of a core result a frame needs
FRAME_KEYS = ("vertices", "faces", "origin", "crack_sides", "displacement", "nodes", "normals", "edges",
              "outline", "scale")

#: and, on a periodic domain (builtin:tile), what unwraps it: without them a frame widens the
#: faces across a seam a whole period wide
PERIODIC_KEYS = ("period", "edge_offsets")


def snapshot(core_sim) -> dict[str, Any]:
    """The state a frame needs, copied from a ``crackle._core.Simulation``."""
    r = core_sim.result()
    return {k: r[k] for k in FRAME_KEYS + PERIODIC_KEYS if k in r and (k in FRAME_KEYS or r[k] is not None)}


def capture(stepper, every: int, callback: Callable[[int, int], None] | None = None,
            total: int | None = None, core=None) -> list[tuple[int, dict[str, Any]]]:
    """Steps ``stepper`` (a core simulation, or anything whose ``step()`` steps one and returns
    False once the run is over: heuristics hooks, joint-set runners) to the end, keeping
    [(iteration, state of ``core``)] at the start, after every ``every`` steps, and at the end."""
    core = stepper if core is None else core
    total = int(getattr(stepper, "total_iterations", total or 0) or 0)
    frames = [(core.iteration, snapshot(core))]
    steps = 0
    while stepper.step():
        steps += 1
        if callback is not None:
            callback(core.iteration, total or core.iteration)
        if steps % every == 0:
            frames.append((core.iteration, snapshot(core)))
    if hasattr(stepper, "reopen"):  # joint sets: the last frame shows them all re-opened
        stepper.reopen()
        frames.append((core.iteration, snapshot(core)))
    elif steps % every != 0 or steps == 0:
        frames.append((core.iteration, snapshot(core)))
    return frames
