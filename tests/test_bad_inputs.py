"""The bad-input corpus (tests/data/bad/cases.toml) through the command line: every case
exits 2 with one line ``crackle: error: ...`` naming the problem, no traceback, no hang, and
no output folder left behind (a result folder it reads stays as it was)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from conftest import needs_core
from folder_check import check_result, leftovers, snapshot

BAD = Path(__file__).parent / "data" / "bad"
CASES = tomllib.loads((BAD / "cases.toml").read_text(encoding="utf-8"))
TIMEOUT = 120


def _crackle(args, cwd, timeout=TIMEOUT):
    env = dict(os.environ, PYTHONUNBUFFERED="1", COLUMNS="200")
    return subprocess.run([sys.executable, "-m", "crackle", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    root = tmp_path_factory.mktemp("bad")
    work = root / "a" / "b" / "c"  # name=../../../x would land in root: checked below
    shutil.copytree(BAD, work)
    res = work / "RESULT"
    r = _crackle(["run", CASES["P"], "--set", "iterations=5", "--out", "RESULT"], work)
    assert r.returncode == 0, r.stderr
    trunc = work / "TRUNCATED"
    shutil.copytree(res, trunc)
    ply = trunc / "cracked.ply"
    ply.write_bytes(ply.read_bytes()[: ply.stat().st_size // 2])
    return root, work


def _run_case(case, work: Path):
    out = f"out-{case['name']}"
    args = [CASES["P"] if a == "P" else out if a == "OUT" else a for a in case["args"]]
    reads = [a for a in ("RESULT", "TRUNCATED") if a in args]
    before = {a: snapshot(work / a) for a in reads}
    try:
        r = _crackle(args, work)
    except subprocess.TimeoutExpired:
        return f"{case['name']}: no answer within {TIMEOUT} s (hang)"
    problems = []
    status = case.get("status", 2)
    if "Traceback" in r.stderr:
        problems.append("traceback:\n" + r.stderr[-2000:])
    if status != "any" and r.returncode != status:
        problems.append(f"exit {r.returncode}, expected {status}; stderr: {r.stderr.strip()[-500:]}")
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("crackle: error:")]
    others = [ln for ln in lines if not ln.startswith(("crackle: error:", "crackle: warning:", "crackle: note:"))]
    if r.returncode == 2:
        if len(errors) != 1 or others:
            problems.append(f"stderr is not one error line: {lines}")
        elif case["expect"] not in errors[0]:
            problems.append(f"message {errors[0]!r} lacks {case['expect']!r}")
        if (work / out).exists():
            problems.append(f"left an output folder {out}")
    elif r.returncode == 0:
        if case["expect"] and case["expect"] not in r.stderr:
            problems.append(f"stderr lacks {case['expect']!r}: {r.stderr.strip()}")
        if "OUT" in case["args"]:
            try:
                check_result(work / out)
            except AssertionError as exc:
                problems.append(f"inconsistent result: {exc}")
    for a in reads:
        if snapshot(work / a) != before[a]:
            problems.append(f"changed the folder it read ({a})")
    return f"{case['name']}: " + "; ".join(problems) if problems else None


@needs_core
def test_corpus_is_large_enough():
    assert len(CASES["case"]) >= 50
    assert len({c["name"] for c in CASES["case"]}) == len(CASES["case"])


@needs_core
def test_bad_input_corpus(corpus):
    root, work = corpus
    with ThreadPoolExecutor(max_workers=min(8, os.cpu_count() or 2)) as pool:
        failures = [f for f in pool.map(lambda c: _run_case(c, work), CASES["case"]) if f]
    # nothing escaped the working folder, no staging folder or temporary was left behind
    assert not list(root.rglob("escaped")), "a name with .. wrote outside crackle-out/"
    assert not Path("/tmp/crackle-escaped-abs").exists()
    assert not leftovers(root)
    assert not failures, "\n".join(failures)
