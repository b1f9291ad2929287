"""One output folder = one result; stable, interruptible, bounded runs.

- fault injection: a writer killed (SIGKILL) at 50+ random moments, and failing at every step
  of the save, always leaves the old complete result or the new one;
- a full disk (a small tmpfs, where mounting is allowed) leaves the old result and names the file;
- stale files of an earlier run are gone, the user's own files are kept, lookalike temporaries
  are not deleted;
- Ctrl-C and SIGTERM stop a run within a second;
- a relax_rate above the stability limit runs with Δt just below it (recorded in summary.json),
  and the stress stays bounded;
- seeds, numpy integers, thread counts.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import needs_core
from folder_check import check_result, leftovers, snapshot

pytestmark = needs_core

P = "builtin:plane?triangles=200"


@pytest.fixture(scope="module")
def two_results():
    import crackle

    out = []
    for seed in (1, 2):
        sim = crackle.Simulation(P, {"iterations": 30, "initial_shrinkage": 0.6}, seed=seed)
        sim.run(progress=False, frames=2)
        out.append(sim.result())
    return out


def _save(res, folder, **kw):
    from crackle.outputs import folder as _folder

    return _folder.save(folder, res, res.config, res.seed, res.mesh_source, res.timings, **kw)


def _user_files(folder: Path):
    (folder / "notes.txt").write_text("mine\n")
    (folder / ".mydata.999999.tmp").write_text("looks like a temporary\n")
    (folder / "frames").mkdir(exist_ok=True)
    (folder / "frames" / ".thing.999998.tmp.png").write_text("also mine\n")
    (folder / "mine").mkdir(exist_ok=True)
    (folder / "mine" / "x.dat").write_text("deep\n")


USER = ("notes.txt", ".mydata.999999.tmp", "frames/.thing.999998.tmp.png", "mine/x.dat")


def _check_folder(folder: Path, seeds) -> dict:
    s = check_result(folder)
    assert s["seed"] in seeds
    manifest = set(json.loads((folder / ".crackle-manifest.json").read_text())["files"])
    present = {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}
    assert present == manifest | set(USER) | {".crackle-manifest.json"}, present ^ (manifest | set(USER))
    return s


def test_stale_files_go_user_files_stay(two_results, tmp_path):
    a, b = two_results
    out = tmp_path / "o"
    _save(a, out, curl=True, obj=True)
    assert (out / "curled.ply").exists() and (out / "animation.gif").exists()
    _user_files(out)
    frames, b.frames = b.frames, []
    try:
        _save(b, out)
    finally:
        b.frames = frames
    _check_folder(out, {2})
    for stale in ("curled.ply", "underlayer.glb", "cracked.obj", "animation.gif", "frames/frame_0000.png"):
        assert not (out / stale).exists(), stale
    for f in USER:
        assert (out / f).exists(), f
    assert not leftovers(tmp_path)


def test_a_failure_at_every_step_leaves_the_old_result(two_results, tmp_path, monkeypatch):
    from crackle.outputs import folder as _folder

    a, b = two_results
    out = tmp_path / "o"
    _save(a, out, curl=True)
    _user_files(out)
    before = snapshot(out)
    steps = []
    monkeypatch.setattr(_folder, "_fault_hook", steps.append)
    _save(b, out)
    _check_folder(out, {2})
    _save(a, out, curl=True)
    before = snapshot(out)
    assert {"cracked.ply", "summary.json", "linked"} <= set(steps)
    for step in dict.fromkeys(steps):
        for exc in (KeyboardInterrupt, OSError(28, "No space left on device")):
            hit = []

            def hook(name, step=step, exc=exc):
                if name == step:
                    hit.append(name)
                    raise exc
            monkeypatch.setattr(_folder, "_fault_hook", hook)
            try:
                _save(b, out)
            except (KeyboardInterrupt, OSError, ValueError):
                pass
            if not hit:  # a step only the other result has (its animation)
                monkeypatch.setattr(_folder, "_fault_hook", None)
                _save(a, out, curl=True)
                continue
            if step == "swapped":  # the new result is in place; the old one is being deleted
                _check_folder(out, {2})
                monkeypatch.setattr(_folder, "_fault_hook", None)
                _save(a, out, curl=True)
            else:
                assert snapshot(out) == before, step
    monkeypatch.setattr(_folder, "_fault_hook", None)
    _save(b, out)  # and the next save clears whatever the failures left beside the folder
    _check_folder(out, {2})
    assert not leftovers(tmp_path)


def test_sigkill_at_random_moments_never_mixes_results(two_results, tmp_path):
    """≥ 50 writers killed at random moments (forked, so each starts at once): the folder
    always holds one complete result (seed 1 or 2), the user's files, and nothing stale."""
    a, b = two_results
    out = tmp_path / "o"
    _save(a, out)
    _user_files(out)
    t = time.perf_counter()
    _save(b, out)
    one_save = time.perf_counter() - t
    rng = random.Random(7)
    kills = 0
    seen = set()
    deadline = time.perf_counter() + 120  # a loaded machine needs longer per kill; it stops at 60 kills
    while kills < 60 and time.perf_counter() < deadline:
        pid = os.fork()
        if pid == 0:  # the writer: alternate the two results until killed
            try:
                while True:
                    _save(a, out)
                    _save(b, out)
            finally:
                os._exit(0)
        time.sleep(rng.uniform(0, 2.5 * one_save))
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        kills += 1
        seen.add(_check_folder(out, {1, 2})["seed"])
    assert kills >= 50, f"only {kills} kills in the time allowed"
    assert seen == {1, 2}  # the kills fell on both sides of the swap
    _save(a, out)
    _check_folder(out, {1})
    assert not leftovers(tmp_path)


def test_sigkill_of_the_command_line(tmp_path):
    """The real command killed during its run: the earlier result stays whole."""
    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "crackle", "run", P, "--set", "iterations=3", "--seed", "1",
                        "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    rng = random.Random(3)
    for _ in range(4):
        p = subprocess.Popen([sys.executable, "-m", "crackle", "run", P, "--set", "iterations=3", "--seed", "2",
                              "--curl", "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(rng.uniform(0.5, 4.0))
        p.kill()
        p.wait()
        check_result(out)
    assert not [n for n in leftovers(tmp_path) if "crackle-tmp" in n]


def _disk(tmp_path, size):
    mnt = tmp_path / "small"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mnt)], capture_output=True)
    if r.returncode != 0:
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    return mnt


def test_full_disk_keeps_the_old_result_and_names_the_file(two_results, tmp_path):
    from crackle.base.errors import CrackleError

    a, b = two_results
    probe = tmp_path / "probe"
    _save(a, probe)
    used = sum(p.stat().st_size for p in probe.rglob("*") if p.is_file())
    mnt = _disk(tmp_path, used + used // 2 + 64 * 1024)
    try:
        out = mnt / "o"
        _save(a, out)
        before = snapshot(out)
        with pytest.raises(CrackleError, match=r"cannot write .*o/.*No space left"):
            _save(b, out, curl=True, obj=True)
        assert snapshot(out) == before
        assert not leftovers(mnt)
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)


def _stops_within(sig, tmp_path, limit=1.0):
    out = tmp_path / "o"
    p = subprocess.Popen([sys.executable, "-m", "crackle", "run", P, "--set", "relax_steps=100000",
                          "--set", "iterations=1000", "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(6.0)  # well into the relaxation (each iteration takes seconds)
    assert p.poll() is None, p.communicate()
    t = time.perf_counter()
    p.send_signal(sig)
    _, err = p.communicate(timeout=30)
    took = time.perf_counter() - t
    assert p.returncode == 130, err
    assert "crackle: error: interrupted" in err and "Traceback" not in err
    assert not out.exists()
    assert took < limit, f"took {took:.2f} s to stop"


def test_ctrl_c_stops_a_long_relaxation_within_a_second(tmp_path):
    _stops_within(signal.SIGINT, tmp_path)


def test_sigterm_stops_a_long_relaxation_within_a_second(tmp_path):
    _stops_within(signal.SIGTERM, tmp_path)


def test_relax_rate_above_the_limit_is_clamped_and_recorded(tmp_path):
    import crackle

    sim = crackle.Simulation(P, {"relax_rate": 5.0, "iterations": 30}, seed=1)
    assert any("using Δt" in w for w in sim.warnings)
    sim.run(progress=False)
    res = sim.result()
    assert res["relax_dt"] < res["stability_dt"] < 5.0
    stress = np.abs(np.asarray(res["face_stress"]))
    assert np.isfinite(stress).all() and stress.max() < 1e3  # applied: 0.1 + 30 x shrinkage
    paths = res.save(tmp_path / "o")
    s = json.loads(paths["summary.json"].read_text())
    assert s["relax_rate"]["requested"] == 5.0 and s["relax_rate"]["used"] < s["relax_rate"]["stability_limit"]


def test_mud_on_the_teapot_stays_bounded(tmp_path):
    teapot = Path("/work/shared/data/teapot-1k.obj")
    if not teapot.exists():
        pytest.skip("no teapot")
    import crackle
    from crackle.config import presets

    sim = crackle.Simulation(str(teapot), presets.load("mud"), seed=0)
    sim.run(progress=False)
    res = sim.result()
    assert np.abs(np.asarray(res["face_stress"])).max() < 1e3
    res.save(tmp_path / "o")
    from crackle.outputs.ply import read_ply

    c = read_ply(tmp_path / "o" / "cracked.ply")["vertex"]
    w = read_ply(tmp_path / "o" / "widened.ply")["vertex"]
    ext = lambda v: np.ptp(np.c_[v["x"], v["y"], v["z"]], axis=0).max()  # noqa: E731
    assert ext(w) <= 1.2 * ext(c)


def test_glaze_on_the_teapot_lowers_dt_when_cracking_lowers_the_stability_limit(tmp_path):
    """Glaze's Δt 0.05 is stable on the teapot's simulation mesh (limit ≈ 0.09) but cracking
    adds small triangles and the limit falls below it (≈ 0.04 at iteration 393): the run used
    to stop with "relaxation diverged". The diverged call is undone and relaxed again under the
    limit measured on the cracked mesh, with a warning; the stress stays bounded."""
    teapot = Path("/work/shared/data/teapot-1k.obj")
    if not teapot.exists():
        pytest.skip("no teapot")
    import crackle
    from crackle.config import presets

    sim = crackle.Simulation(str(teapot), presets.load("glaze"), seed=0)
    sim.run(progress=False)
    lowered = [w for w in sim.warnings if "diverged" in w and "stability limit" in w]
    assert lowered, sim.warnings
    res = sim.result()
    s = np.abs(np.asarray(res["face_stress"]))
    assert np.isfinite(s).all() and s.max() < 1e3
    assert res["counts"]["iterations"] == presets.load("glaze")["params"]["iterations"]


def test_seeds_threads_and_numpy_integers():
    import crackle
    from crackle.base.errors import CrackleError

    for bad in (2**64, -1):
        with pytest.raises(CrackleError, match=r"0\.\.2\*\*64-1"):
            crackle.Simulation(P, {"iterations": 1}, seed=bad)
    crackle.Simulation(P, {"iterations": 1}, seed=2**64 - 1)
    sim = crackle.Simulation(P, {"iterations": np.int64(2), "relax_steps": np.int32(3)}, seed=np.uint64(5),
                             threads=np.int64(1))
    sim.run(progress=False)
    for bad in (-1, 4 * (os.cpu_count() or 1) + 1, 20000):
        with pytest.raises(CrackleError, match="threads must be"):
            crackle.Simulation(P, {"iterations": 1}, threads=bad)


def test_render_and_textures_update_the_manifest(two_results, tmp_path):
    from crackle.outputs import folder as _folder

    a, _ = two_results
    out = tmp_path / "o"
    _save(a, out)
    (out / "render.png").write_bytes(b"png")
    _folder.add_to_manifest(out, [out / "render.png", tmp_path / "elsewhere.png"])
    assert "render.png" in _folder.read_manifest(out)
    _save(a, out)
    assert not (out / "render.png").exists()  # a render of the old result is stale


def test_a_bad_simulation_mesh_is_blamed_on_crackle_not_on_the_users_mesh(monkeypatch):
    """When the user's mesh passed its checks and crackle's own remeshed surface fails the
    core's (a degenerate face remeshing left), the message says so instead of telling the user
    to repair or remesh their mesh."""
    import numpy as np

    import crackle
    from crackle.base.errors import MeshError
    from crackle.mesh import meshes
    from crackle.sim import scale

    good = scale.simulation_mesh

    def broken(mesh, sz):
        m = good(mesh, sz)
        F = np.array(m.faces)
        F[0, 2] = F[0, 1]  # a face that uses a vertex twice
        return meshes.Mesh(np.array(m.vertices), F, m.source)

    monkeypatch.setattr(scale, "simulation_mesh", broken)
    with pytest.raises(MeshError) as e:
        crackle.Simulation("builtin:plane?triangles=8000", crackle.presets.load("mud"))
    msg = str(e.value)
    assert "crackle's simulation mesh" in msg and "crackle's fault" in msg and "--remesh" not in msg, msg
