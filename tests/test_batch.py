"""crackle batch on dask.distributed: a scheduler and two workers started from the command line
(127.0.0.1 only), the same sweep on the local default, failures reported; bad input exits 2."""

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from crackle.cli import batch as B

from conftest import needs_core

pytestmark = needs_core

MESH = "builtin:plane?triangles=1200"
SETS = ["spacing=0.5"]


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def cluster(tmp_path):
    dask = str(Path(sys.executable).with_name("dask"))
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--dashboard-address", ":0"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              env=env, cwd=tmp_path)]
    for _ in range(2):
        procs.append(subprocess.Popen([dask, "worker", addr, "--host", "127.0.0.1", "--nthreads", "1",
                                       "--dashboard-address", ":0"], stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL, env=env, cwd=tmp_path))
    try:
        from distributed import Client

        deadline = time.time() + 60
        while True:
            try:
                with Client(addr, timeout="5s") as c:
                    if len(c.scheduler_info()["workers"]) >= 2:
                        break
            except OSError:
                pass
            if time.time() > deadline:
                pytest.fail("the dask scheduler and workers did not start")
            time.sleep(0.5)
        yield addr
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()


def test_parse():
    assert B.parse_seeds("0-3,7") == [0, 1, 2, 3, 7]
    assert B.parse_sets(["spacing=0.4,0.5"]) == {"spacing": ["0.4", "0.5"]}
    with pytest.raises(B.InputError):
        B.parse_seeds("3-1")
    with pytest.raises(B.ParamError):
        B.parse_sets(["nokey"])


def test_batch_on_a_scheduler_and_two_workers(tmp_path, cluster):
    r = B.batch(MESH, "mud", "0-3", SETS, tmp_path / "sched", scheduler=cluster, progress=False)
    assert (r["ok"], r["failed"], r["workers"]) == (4, 0, 2)
    for run in r["runs"]:
        assert (tmp_path / "sched" / run["name"] / "cracks.json").is_file()
    assert json.loads((tmp_path / "sched" / "batch.json").read_text())["ok"] == 4
    assert (tmp_path / "sched" / "contact-sheet.png").is_file()


def test_batch_local_default_and_a_failed_task(tmp_path):
    # the second value is not a number the core accepts: that task fails, the others finish
    r = B.batch(MESH, "mud", "0-1", ["spacing=0.5,-1"], tmp_path / "loc", workers=2, progress=False)
    assert len(r["runs"]) == 4
    bad = [x for x in r["runs"] if not x.get("ok")]
    assert r["ok"] == 2 and all("spacing=-1" in x["sets"] and x["error"] for x in bad)


def test_unreachable_scheduler(tmp_path):
    with pytest.raises(B.InputError, match="cannot reach"):
        B.batch(MESH, "mud", "0", SETS, tmp_path / "x", scheduler=f"tcp://127.0.0.1:{_free_port()}", progress=False)
    assert not (tmp_path / "x").exists()
