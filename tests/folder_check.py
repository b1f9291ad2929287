"""Shared by the reliability tests: whether an output folder holds one complete result."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np


def ply_face_count(path: Path) -> int:
    head = path.read_bytes()[:4096]
    for line in head.split(b"end_header")[0].decode("ascii").splitlines():
        w = line.split()
        if w[:2] == ["element", "face"]:
            return int(w[2])
    raise AssertionError(f"{path}: no face element")


def check_result(folder: Path) -> dict:
    """Asserts ``folder`` is one complete, consistent result; returns its summary."""
    from crackle.outputs.ply import read_ply

    folder = Path(folder)
    manifest = json.loads((folder / ".crackle-manifest.json").read_text())
    for rel in manifest["files"]:
        assert (folder / rel).is_file(), f"{folder}: manifest lists {rel}, which is missing"
    summary = json.loads((folder / "summary.json").read_text())
    params = tomllib.loads((folder / "params.toml").read_text())
    cracks = json.loads((folder / "cracks.json").read_text())
    ply = read_ply(folder / "cracked.ply")
    assert summary["seed"] == params["seed"], f"{folder}: summary seed {summary['seed']} != params {params['seed']}"
    assert summary["counts"]["triangles_out"] == len(ply["face"]), f"{folder}: triangles_out != cracked.ply faces"
    assert summary["counts"]["crack_edges"] == len(cracks["edges"]), f"{folder}: crack_edges != cracks.json edges"
    assert np.isfinite(np.asarray(cracks["nodes"], dtype=float)).all()
    return summary


def snapshot(folder: Path) -> dict[str, bytes]:
    folder = Path(folder)
    if not folder.exists():
        return {}
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def leftovers(parent: Path) -> list[str]:
    """crackle's staging folders and temporaries left under ``parent``."""
    return sorted(p.name for p in Path(parent).rglob("*") if ".crackle-new." in p.name or ".crackle-old." in p.name
                  or ".crackle-tmp." in p.name)
