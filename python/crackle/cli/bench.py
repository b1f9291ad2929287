"""The benchmark suite behind ``crackle bench`` (performance issue).

Each scene is a look on a fixed mesh with fixed parameters written here, run in its own
process (so that its peak memory is its own). A scene reports, beside its time, the work it
did — crack events, T-junction fraction, cells per area — so that no goal is met by doing
less. The machine's memory bandwidth is measured in the same run (a STREAM-like triad) and
relaxation's effective bandwidth is given as a ratio of it:

    effective bandwidth = RELAX_BYTES_PER_TRI_STEP × triangle-steps ÷ relaxation seconds

with the byte model of ``crackle_core::bench::RELAX_BYTES_PER_TRI_STEP`` (what the kernel
must read and write per triangle and step). Crack events per second = events ÷ total
simulation seconds.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: goals of the performance issue, on these 2-core machines
GOALS = {
    "mud-19602": {"total": 0.5},
    "mud-100k": {"total": 5.0},
    # #16: ≤ 40 s and ≤ 1 GB peak at 1M, mesh generation included (the first round's goals: 90 s, 2 GB)
    "mud-1m": {"total_with_mesh": 40.0, "peak_bytes": 1e9},
    "glaze-bunny-56k": {"crack_events_per_s": 5000.0},
    # #13: a 40k mud tile plus its 2048² texture set
    "mud-tile-40k": {"total": 5.0},
}
#: #16: the cost of a crack event flat from 20k to 1M triangles (seconds per event at the
#: largest mud scene run ÷ at mud-19602, separation and cracking phases)
PER_EVENT_FLAT_GOAL = 1.5
BANDWIDTH_GOAL = 0.5  # relaxation at ≥ 50% of the measured bandwidth (meshes beyond cache)
#: the second performance issue (#16): whole processes, previews, threads
PROCESS_GOALS = {"run-mud": 0.5, "mud-thesis-19602": 2.5}
PREVIEW_GOAL = 0.1  # wall seconds for a draft crackle.preview of any preset, mesh in memory (quiet machine)
#: relaxation triangle-steps/s per GB/s of triad on main before #16 (measured with the same
#: bench on these machines: 49/45/27 M/s at 20k/100k/1M against 28 GB/s), and its goals
RELAX_PER_GBS_BEFORE = {"mud-100k": 1.6e6, "mud-1m": 0.96e6}
RELAX_PER_GBS_GOAL = {"mud-100k": 2.0, "mud-1m": 2.5}  # × the figure before

#: whole `crackle run` processes timed from outside (wall clock and CPU), exactly as a user types them
PROCESS_SCENES = {
    "run-mud": ["run", "--preset", "mud"],
    # the thesis's §8.2 sweep parameters filling the plane like Fig. 5.4 (the numpy
    # implementation of the same method: 50 s)
    "mud-thesis-19602": ["run", "builtin:plane", "--preset", "mud", "--set", "units=thesis", "--set", "toughness=0.05",
                         "--set", "iterations=1200", "--set", "cracks_per_iteration=3", "--set", "relax_steps=7",
                         "--set", "relax_rate=0.005", "--set", "initial_shrinkage=0.5", "--set", "shrinkage_rate=0.01",
                         "--set", "shrinkage_noise=0.1", "--set", "stress_noise=0", "--set", "propagation=0.85",
                         "--set", "finish=false"],
}

_MUD_TRIANGLES = 19602
_MUD_ETA = 18  # the mud preset's η on its 19,602-triangle plane


def _data(name: str) -> Path:
    """A file of the project's shared test data (../shared/data beside the repository)."""
    return Path(__file__).resolve().parents[3].parent / "shared" / "data" / name


@dataclass
class Scene:
    name: str
    mesh: str
    preset: str
    params: dict[str, Any]
    quick: bool = True
    #: world-space stress per face added at the start: ("direction", [x, y, z], amount)
    direction: tuple | None = None
    notes: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    #: "thesis": the engine on this mesh with these counts; "spacing": the preset as a material
    #: (sized by its spacing, finished as the preset says: the scale suite, docs/scale.md)
    units: str = "thesis"
    spacing: float | None = None
    group: str = "performance"


def _mud(name: str, triangles: int, quick: bool) -> Scene:
    # η scales with the triangle count: in simulation units (mean edge crackle._core.MEAN_EDGE) a finer plane is
    # a larger plane, and cells keep their size in edges, so the events needed grow with it.
    eta = max(1, round(_MUD_ETA * triangles / _MUD_TRIANGLES))
    return Scene(name, f"builtin:plane?triangles={triangles}", "mud", {"cracks_per_iteration": eta}, quick,
                 notes=f"mud preset, η = {eta}")


def scenes() -> list[Scene]:
    glaze_mesh = str(_data("bunny-56k.obj"))  # a missing file fails the scene (run_scene), no stand-in
    return [
        _mud("mud-19602", 19602, True),
        _mud("mud-100k", 100000, True),
        Scene("glaze-bunny-56k", glaze_mesh, "mud",
              {"toughness": 0.1, "initial_shrinkage": 0.3, "shrinkage_rate": 0.004, "residual_boost": 0.25,
               "propagation": 0.6, "iterations": 200, "cracks_per_iteration": 30, "relax_steps": 3,
               "relax_rate": 0.05, "stress_noise": 0.03},
              True, notes="crackle glaze: shrinkage, tension every iteration, boost 0.25 (§5.1), free boundary",
              extra={"free": True}),
        Scene("wood-grain-79202", "builtin:plane?triangles=79202", "mud",
              {"toughness": 0.1, "initial_shrinkage": 0.0, "iterations": 200, "cracks_per_iteration": 15,
               "relax_steps": 3, "relax_rate": 0.05, "propagation": 0.85, "stress_noise": 0.03},
              True, direction=((1.0, 0.0, 0.0), 0.6), notes="stress across the grain (x), cracks along y (Fig. 4.5), η 15"),
        _mud("mud-1m", 1_000_000, False),
        Scene("mud-tile-40k", "builtin:tile?triangles=40000", "mud", {}, True, units="spacing",
              notes="mud on the periodic tile (default spacing) plus a seamless 2048² texture set",
              extra={"textures": 2048}),
    ] + scale_scenes()


def scale_scenes() -> list[Scene]:
    """The scale suite (`crackle bench --scale`): the same material at every tessellation."""
    out = []
    for n, label in ((5000, "5k"), (20000, "20k"), (80000, "80k"), (320000, "320k"), (1_000_000, "1m")):
        out.append(Scene(f"scale-mud-{label}", f"builtin:plane?triangles={n}", "mud", {}, False,
                         units="spacing", group="scale", notes="mud preset, default spacing"))
    for sp in (0.08, 0.16):
        out.append(Scene(f"scale-mud-80k-spacing-{sp}", "builtin:plane?triangles=80000", "mud", {}, False,
                         units="spacing", spacing=sp, group="scale", notes=f"mud preset, spacing {sp}"))
    for name in ("bunny-4k", "bunny-56k"):
        path = _data(f"{name}.obj")
        out.append(Scene(f"scale-glaze-{name}", str(path), "glaze", {}, False, units="spacing", group="scale",
                         notes="glaze preset, default spacing"))
    return out


def run_scene(scene: Scene) -> dict[str, Any]:
    """Runs one scene in this process and returns its figures."""
    import numpy as np

    from crackle.api.simulation import Simulation
    from crackle.config import presets
    from crackle.mesh import meshes
    from crackle.mesh.read import load

    base_rss = _peak_rss()
    t0 = time.perf_counter()
    if not scene.mesh.startswith("builtin:") and not Path(scene.mesh).exists():
        raise FileNotFoundError(f"scene {scene.name} needs {scene.mesh}, which is missing")
    mesh = meshes.from_spec(scene.mesh) if scene.mesh.startswith("builtin:") else load(scene.mesh)
    t_mesh = time.perf_counter() - t0
    cfg = presets.load(scene.preset)
    cfg["params"].update(scene.params)
    cfg["units"] = scene.units
    if scene.spacing is not None:
        cfg["spacing"] = scene.spacing
    if scene.extra.get("free"):
        cfg["fixed"] = []
    t1 = time.perf_counter()
    sim = Simulation(mesh, cfg, seed=1)
    if scene.direction is not None:
        (d, amount) = scene.direction
        d = np.asarray(d, float)
        t = np.zeros((sim._sim.n_faces, 6))
        t[:, [0, 1, 2, 3, 4, 5]] = amount * np.array([d[0] * d[0], d[0] * d[1], d[0] * d[2], d[1] * d[1], d[1] * d[2], d[2] * d[2]])
        sim._sim.add_stress(t)
    sim.run(progress=False)
    if scene.units == "spacing" and cfg.get("finish"):
        sim.finish()
    res = sim.result()  # (the carry onto a finer mesh is part of simulating the final)
    del sim, mesh  # the core's state is not needed to write the folder (as `crackle run`)
    t_sim = time.perf_counter() - t1
    peak_sim = _peak_rss()
    t2 = time.perf_counter()
    t_tex = None
    with tempfile.TemporaryDirectory() as tmp:
        res.save(tmp)
        if scene.extra.get("textures"):  # the texture set is part of the scene (mud-tile-40k)
            from crackle.outputs import textures as _textures

            t3 = time.perf_counter()
            _textures.bake(tmp, size=int(scene.extra["textures"]))
            t_tex = time.perf_counter() - t3
    t_out = time.perf_counter() - t2
    peak = _peak_rss()
    core = res["seconds"]
    counts = res["counts"]
    sim_seconds = core["setup"] + core["relax"] + core["separation"] + core["crack"] + core.get("carry", 0.0)
    tri_steps = counts["relax_tri_steps"]
    work = _work(res)
    return {
        "name": scene.name,
        "mesh": scene.mesh,
        "notes": scene.notes,
        "triangles_in": counts["triangles_in"],
        "triangles_out": counts["triangles_out"],
        "seconds": {
            "mesh": t_mesh,
            "setup": core["setup"] + (t_sim - sim_seconds if t_sim > sim_seconds else 0.0),
            "relaxation": core["relax"],
            "separation": core["separation"],
            "cracking": core["crack"],
            "output": t_out,
            **({"textures": t_tex} if t_tex is not None else {}),
            "total": t_sim + t_out,
        },
        "relax_tri_steps": tri_steps,
        "relax_tri_steps_per_s": tri_steps / core["relax"] if core["relax"] > 0 else None,
        "crack_events": counts["crack_events"],
        "crack_events_per_s": counts["crack_events"] / sim_seconds if sim_seconds > 0 else None,
        "peak_bytes": peak,
        "peak_bytes_simulation": peak_sim,
        "peak_bytes_per_triangle": (peak - base_rss) / counts["triangles_in"],
        "simulation_seconds": sim_seconds,
        "pattern": res.get("pattern"),
        **work,
    }


def _peak_rss() -> int:
    """This process's peak resident memory in bytes (VmHWM: unlike ru_maxrss it is not
    inherited from the parent across exec)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _work(res) -> dict[str, Any]:
    """What the run did: T-junction fraction and cells per area (crackle analyze)."""
    try:
        from crackle.analysis.network import analyze_network

        s = analyze_network(res)
        cells = (s.get("cells") or {}).get("count")
        j = s["junctions"]
        ends = j["free_ends"] + j["border"]
        return {"t_fraction": s["fractions"]["T"],
                "cells_per_area": (cells / res["area"]) if cells is not None else None,
                "corners_per_cell": (s.get("cells") or {}).get("corners_mean"),
                "spacing": s["spacing_mean"],
                # free ends, border ends included, of the crack nodes of degree ≠ 2
                "free_end_share": ends / max(1, ends + j["T"] + j["Y"] + j["X"])}
    except Exception as exc:  # the statistics are context, not the benchmark
        return {"t_fraction": None, "cells_per_area": None, "work_error": str(exc)}


def bandwidth_gbs() -> float:
    from crackle import _core

    return _core.triad_bandwidth(1 << 24, 5, 0)  # 3 × 128 MiB: far beyond any cache


def run_suite(quick: bool = False, names: list[str] | None = None, echo=print, group: str = "performance") -> dict[str, Any]:
    from crackle import _core

    bw = bandwidth_gbs()
    echo(f"memory bandwidth (triad, all cores): {bw:.2f} GB/s")
    out = {"bandwidth_gbs": bw, "relax_bytes_per_tri_step": _core.RELAX_BYTES_PER_TRI_STEP, "scenes": []}
    for sc in scenes():
        if names:
            if sc.name not in names:
                continue
        elif sc.group != group or (quick and not sc.quick):
            continue
        echo(f"running {sc.name} ({sc.notes}) ...")
        with tempfile.NamedTemporaryFile("r", suffix=".json", delete=False) as tf:
            path = tf.name
        try:
            proc = subprocess.run([sys.executable, "-m", "crackle.cli.bench", "_scene", sc.name, path],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                raise RuntimeError(f"scene {sc.name} failed:\n{proc.stderr[-2000:]}")
            r = json.loads(Path(path).read_text())
        finally:
            os.unlink(path)
        if r["relax_tri_steps_per_s"]:
            r["relax_bandwidth_ratio"] = r["relax_tri_steps_per_s"] * _core.RELAX_BYTES_PER_TRI_STEP / (bw * 1e9)
            # the byte model changes with the kernel; triangle-steps per GB/s of triad does not
            r["relax_tri_steps_per_s_per_gbs"] = r["relax_tri_steps_per_s"] / bw
        else:
            r["relax_bandwidth_ratio"] = None
            r["relax_tri_steps_per_s_per_gbs"] = None
        r["goals"] = _goal_check(sc.name, r)
        out["scenes"].append(r)
        if sc.group == "scale":
            out["scale_goals"] = scale_goals(out["scenes"])
        echo(f"  {sc.name}: {r['seconds']['total']:.2f} s, {r['crack_events']} events")
    flat = per_event_flatness(out["scenes"])
    if flat:
        out["per_event"] = flat
        echo(f"  per-event cost {flat['largest']} / mud-19602: {flat['ratio']:.2f}× "
             f"({'met' if flat['met'] else 'MISSED'} ≤ {PER_EVENT_FLAT_GOAL})")
    if group == "performance" and not names:
        out["processes"] = {}
        for name, args in PROCESS_SCENES.items():
            echo(f"running the process {name}: crackle {' '.join(args)} ...")
            out["processes"][name] = run_process(name, args)
            echo(f"  {name}: {out['processes'][name]['wall_s']:.2f} s wall, {out['processes'][name]['cpu_s']:.2f} s CPU")
        echo("timing previews (crackle.preview, mesh in memory) ...")
        out["previews"] = pv = _in_subprocess("_previews")
        echo(f"  previews (full / draft): worst {pv['worst']:.2f} / {pv['worst_draft']:.2f} s "
             f"({'met' if pv['met'] else 'MISSED'} ≤ {pv['goal']} s): "
             + ", ".join(f"{k} {v['seconds']:.2f}/{v['draft_seconds']:.2f}" for k, v in pv["presets"].items()))
        echo("relaxation on 1 and 2 threads at 100k ...")
        out["threads"] = th = _in_subprocess("_threads")
        echo(f"  threads: {th['speedup_1_to_2']:.2f}x from 1 to 2 threads, bitwise identical: {th['bitwise_identical']}")
        out["load_average"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    return out


def run_process(name: str, args: list[str]) -> dict[str, Any]:
    """One whole `crackle ...` process: wall clock, its CPU time (user + system), its own
    timings (summary.json) and the goal."""
    import resource

    with tempfile.TemporaryDirectory() as tmp:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "crackle", *args, "--out", str(Path(tmp) / "out")],
                              capture_output=True, text=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if proc.returncode != 0:
            raise RuntimeError(f"process {name} failed:\n{proc.stderr[-2000:]}")
        summary = json.loads((Path(tmp) / "out" / "summary.json").read_text())
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    goal = PROCESS_GOALS.get(name)
    return {"command": "crackle " + " ".join(args), "wall_s": wall, "cpu_s": cpu, "seconds": summary.get("seconds"),
            "counts": summary.get("counts"),
            "goal": None if goal is None else {"goal": goal, "value": wall, "met": wall <= goal}}


def _in_subprocess(what: str) -> Any:
    with tempfile.NamedTemporaryFile("r", suffix=".json", delete=False) as tf:
        path = tf.name
    try:
        proc = subprocess.run([sys.executable, "-m", "crackle.cli.bench", what, path], capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"{what} failed:\n{proc.stderr[-2000:]}")
        return json.loads(Path(path).read_text())
    finally:
        os.unlink(path)


def previews() -> dict[str, Any]:
    """Seconds of ``crackle.preview(mesh, preset)`` and of its draft (``draft=True``) per preset,
    its mesh already in memory (best of two seeds: a slider re-cracks the same mesh, so one
    draft first warms the caches); wall clock, and the process's CPU seconds beside it (both
    threads: a shared machine's wall clock says little); the draft's wall clock against
    PREVIEW_GOAL."""
    from crackle.api.simulation import as_mesh, preview
    from crackle.config import presets

    out: dict[str, Any] = {}
    for name in sorted(p.stem for p in (Path(presets.__file__).parent / "presets").glob("*.toml")):
        cfg = presets.load(name)
        mesh = as_mesh(cfg["mesh"])
        preview(mesh, name, seed=0, draft=True)
        row: dict[str, Any] = {}
        for key, draft in (("seconds", False), ("draft_seconds", True)):
            best, cpu = float("inf"), float("inf")
            for seed in (1, 2):
                t0, c0 = time.perf_counter(), time.process_time()
                preview(mesh, name, seed=seed, draft=draft)
                best = min(best, time.perf_counter() - t0)
                cpu = min(cpu, time.process_time() - c0)
            row[key] = best
            row[key.replace("seconds", "cpu_seconds")] = cpu
        row["met"] = row["draft_seconds"] <= PREVIEW_GOAL
        out[name] = row
    worst = max(v["draft_seconds"] for v in out.values())
    return {"goal": PREVIEW_GOAL, "worst_draft": worst, "worst": max(v["seconds"] for v in out.values()),
            "worst_draft_cpu": max(v["draft_cpu_seconds"] for v in out.values()),
            "met": worst <= PREVIEW_GOAL, "presets": out}


def threads_report(triangles: int = 100000, iterations: int = 30) -> dict[str, Any]:
    """Relaxation on 1 and 2 threads: triangle-steps per second and the speed-up, with the
    results compared bit for bit (mud on the 100k plane, η scaled as mud-100k, a few iterations)."""
    import numpy as np

    from crackle.api.simulation import Simulation, as_mesh
    from crackle.config import presets

    mesh = as_mesh(f"builtin:plane?triangles={triangles}")
    rates, results = {}, {}
    for threads in (1, 2, 1, 2):
        cfg = presets.load("mud")
        cfg["units"] = "thesis"
        cfg["params"].update({"iterations": iterations,
                              "cracks_per_iteration": max(1, round(_MUD_ETA * triangles / _MUD_TRIANGLES))})
        sim = Simulation(mesh, cfg, seed=1, threads=threads)
        sim.run(progress=False)
        res = sim.result()
        r = res["counts"]["relax_tri_steps"] / res["seconds"]["relax"]
        rates[threads] = max(rates.get(threads, 0.0), r)
        results[threads] = res
    a, b = results[1], results[2]
    same = all(np.array_equal(np.asarray(a[k]), np.asarray(b[k])) for k in ("vertices", "faces", "face_stress"))
    return {"triangles": triangles, "iterations": iterations, "relax_tri_steps_per_s": rates,
            "speedup_1_to_2": rates[2] / rates[1], "bitwise_identical": bool(same)}


def per_event_flatness(rows: list[dict]) -> dict[str, Any] | None:
    """Seconds per crack event (separation + cracking) at the largest mud scene run against
    mud-19602 (#16: flat from 20k to 1M triangles); None without both."""
    by = {r["name"]: r for r in rows}
    big = [n for n in ("mud-1m", "mud-100k") if n in by]
    if "mud-19602" not in by or not big:
        return None

    def cost(r):
        return (r["seconds"]["separation"] + r["seconds"]["cracking"]) / max(1, r["crack_events"])

    ratio = cost(by[big[0]]) / cost(by["mud-19602"])
    return {"largest": big[0], "seconds_per_event": {n: cost(by[n]) for n in ("mud-19602", big[0])},
            "ratio": ratio, "goal": PER_EVENT_FLAT_GOAL, "met": ratio <= PER_EVENT_FLAT_GOAL}


def _goal_check(name: str, r: dict) -> dict[str, Any]:
    got = {"total": r["seconds"]["total"], "total_with_mesh": r["seconds"]["mesh"] + r["seconds"]["total"],
           "peak_bytes": r["peak_bytes"], "crack_events_per_s": r["crack_events_per_s"]}
    checks = {}
    for key, goal in GOALS.get(name, {}).items():
        v = got[key]
        ok = v <= goal if key != "crack_events_per_s" else v >= goal
        checks[key] = {"goal": goal, "value": v, "met": bool(ok)}
    if name in RELAX_PER_GBS_BEFORE and r.get("relax_tri_steps_per_s_per_gbs"):
        x = r["relax_tri_steps_per_s_per_gbs"] / RELAX_PER_GBS_BEFORE[name]
        checks["relax_per_gbs_vs_before"] = {"goal": RELAX_PER_GBS_GOAL[name], "value": x,
                                             "met": x >= RELAX_PER_GBS_GOAL[name]}
    if r["triangles_in"] >= 50000 and r.get("relax_bandwidth_ratio") is not None:
        checks["relax_bandwidth_ratio"] = {"goal": BANDWIDTH_GOAL, "value": r["relax_bandwidth_ratio"],
                                           "met": r["relax_bandwidth_ratio"] >= BANDWIDTH_GOAL}
    return checks


def scale_goals(rows: list[dict]) -> dict[str, Any]:
    """The scale issue's targets over the scale scenes run so far (docs/scale.md)."""
    by = {r["name"]: r for r in rows}
    goals: dict[str, Any] = {}

    def check(key, value, ok):
        goals[key] = {"value": value, "met": bool(ok)}

    muds = [by[f"scale-mud-{k}"] for k in ("5k", "20k", "80k", "320k") if f"scale-mud-{k}" in by]
    if len(muds) >= 2:
        sp = [r["spacing"] for r in muds]
        req = [r["pattern"]["spacing"]["requested"] if isinstance(r["pattern"].get("spacing"), dict)
               else r["pattern"]["spacing"] for r in muds]
        check("mud spacing max/min ≤ 1.3", max(sp) / min(sp), max(sp) / min(sp) <= 1.3)
        err = max(abs(a / b - 1) for a, b in zip(sp, req))
        check("mud spacing within 15% of requested", err, err <= 0.15)
        cells = [r["cells_per_area"] for r in muds if r["cells_per_area"]]
        if cells:
            check("mud cells/area max/min ≤ 1.35", max(cells) / min(cells), max(cells) / min(cells) <= 1.35)
        check("mud T ≥ 0.8", min(r["t_fraction"] for r in muds), min(r["t_fraction"] for r in muds) >= 0.8)
        cc = [r["corners_per_cell"] for r in muds]
        check("mud corners 3.6-4.8", cc, all(3.6 <= c <= 4.8 for c in cc))
        fe = max(r["free_end_share"] for r in muds)
        check("mud free ends ≤ 35%", fe, fe <= 0.35)
    if "scale-mud-20k" in by and "scale-mud-320k" in by:
        ratio = by["scale-mud-320k"]["simulation_seconds"] / by["scale-mud-20k"]["simulation_seconds"]
        check("320k / 20k simulation seconds ≤ 24", ratio, ratio <= 24)
    if "scale-mud-1m" in by:
        r = by["scale-mud-1m"]
        total = r["seconds"]["mesh"] + r["seconds"]["total"]
        check("1M mud ≤ 60 s with mesh generation", total, total <= 60)
        check("1M mud ≤ 2 GB", r["peak_bytes"], r["peak_bytes"] <= 2e9)
    for sp in (0.08, 0.16):
        r = by.get(f"scale-mud-80k-spacing-{sp}")
        if r:
            check(f"spacing {sp} within 15%", r["spacing"], abs(r["spacing"] / sp - 1) <= 0.15)
    g = [by[k] for k in ("scale-glaze-bunny-4k", "scale-glaze-bunny-56k") if k in by]
    if len(g) == 2:  # the two files are the same object at different scales: compare to √area
        rel = [r["spacing"] / r["pattern"]["area"] ** 0.5 for r in g]
        check("glaze bunny 4k/56k spacing within 1.3×", max(rel) / min(rel), max(rel) / min(rel) <= 1.3)
    return goals


def table(report: dict[str, Any]):
    """A rich table of a suite report: one row per figure, one column per scene."""
    from rich.table import Table

    t = Table(title=f"crackle bench — triad bandwidth {report['bandwidth_gbs']:.2f} GB/s")
    t.add_column("figure")
    for r in report["scenes"]:
        t.add_column(r["name"], justify="right")

    def f(x, d=2):
        return "-" if x is None else f"{x:.{d}f}"

    rows = [("triangles in → out", lambda r: f"{r['triangles_in']} → {r['triangles_out']}")]
    for k in ("setup", "relaxation", "separation", "cracking", "output", "total"):
        rows.append((f"seconds: {k}", lambda r, k=k: f(r["seconds"][k])))
    rows += [
        ("relax Mtri-steps/s", lambda r: f(r["relax_tri_steps_per_s"] / 1e6 if r["relax_tri_steps_per_s"] else None, 1)),
        ("relax bandwidth / triad", lambda r: f(r["relax_bandwidth_ratio"])),
        ("relax Mtri-steps/s per GB/s", lambda r: f(r["relax_tri_steps_per_s_per_gbs"] / 1e6
                                                   if r.get("relax_tri_steps_per_s_per_gbs") else None)),
        ("crack events", lambda r: str(r["crack_events"])),
        ("crack events/s", lambda r: f(r["crack_events_per_s"], 0)),
        ("peak MB", lambda r: f(r["peak_bytes"] / 1e6, 0)),
        ("peak MB before output", lambda r: f(r.get("peak_bytes_simulation", 0) / 1e6, 0)),
        ("peak bytes/triangle", lambda r: f(r["peak_bytes_per_triangle"], 0)),
        ("T-junction fraction", lambda r: f(r["t_fraction"])),
        ("cells per area", lambda r: f(r["cells_per_area"], 1)),
        ("goals", lambda r: ", ".join(f"{k} {'met' if g['met'] else 'MISSED'}" for k, g in r["goals"].items()) or "-"),
    ]
    for label, get in rows:
        t.add_row(label, *[get(r) for r in report["scenes"]])
    return t


def _main(argv: list[str]) -> int:
    if len(argv) == 2 and argv[0] in ("_previews", "_threads"):
        Path(argv[1]).write_text(json.dumps(previews() if argv[0] == "_previews" else threads_report()))
        return 0
    if len(argv) == 3 and argv[0] == "_scene":
        sc = next(s for s in scenes() if s.name == argv[1])
        Path(argv[2]).write_text(json.dumps(run_scene(sc)))
        return 0
    print("usage: crackle bench [--quick] [--json FILE]", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
