"""The output folder of a run (thesis Ch. 8 outputs): what ``crackle run`` and ``Result.save`` write.

Every file is written atomically (a temporary file in the same folder, then ``os.replace``)
and its bytes depend only on the result: no timestamps, no varying comments.

| file           | writer                |
|----------------|-----------------------|
| cracked.ply    | :func:`crackle.outputs.ply.write_ply` |
| cracks.json    | :func:`crackle.outputs.records.write_cracks_json` |
| params.toml    | :func:`crackle.outputs.records.write_params_toml` |
| summary.json   | :func:`crackle.outputs.records.write_summary_json` |
| crackmap.png   | :func:`crackle.outputs.crackmap.write` |
| cracked.glb widened.* curled.* underlayer.* *.obj | :func:`crackle.outputs.export.write_post` |
| frames/ animation.gif animation.mp4 | :func:`crackle.outputs.animation.write` |
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from crackle.base.errors import InputError
from crackle.base.files import atomic_path, atomic_write, remove_stale_temporaries  # noqa: F401
from crackle.base.version import __version__
from crackle.outputs import animation, crackmap, export, post
from crackle.outputs.ply import read_ply, write_ply  # noqa: F401  (re-exported)
from crackle.outputs.records import (cracks_dict, params_dict, params_toml, summary_dict,  # noqa: F401
                                     write_cracks_json, write_params_toml, write_summary_json)

OUTPUT_FILES = ("cracked.ply", "cracked.glb", "widened.ply", "widened.glb", "cracks.json", "params.toml",
                "summary.json", "crackmap.png")
#: written with --curl
CURL_FILES = ("curled.ply", "curled.glb", "underlayer.ply", "underlayer.glb")



# --------------------------------------------------------------------------- the folder


def save(out_dir: str | os.PathLike, result: Mapping[str, Any], config: Mapping[str, Any], seed: int,
         mesh: str, seconds: Mapping[str, float] | None = None, curl: bool = False,
         obj: bool = False) -> dict[str, Path]:
    """Writes the output folder; returns {file name: path}. ``seconds`` are the timings known
    so far (phases and, if present, ``total`` so far); the time spent writing is added as
    ``output`` and to ``total``. cracked.ply is the shading split of the result with its crack
    distance and glaze falloff (crackle.post); ``curl`` adds curled.* and underlayer.*, ``obj``
    an OBJ of each mesh; a result with ``frames`` (Simulation.run(frames=K)) adds the animation."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create output folder {out}: {exc.strerror or exc}") from None
    if not out.is_dir():
        raise InputError(f"output path {out} is not a folder")
    remove_stale_temporaries(out)
    shaded = post.shaded(result, config)
    paths = {
        "cracked.ply": write_ply(out / "cracked.ply", shaded),
        "cracks.json": write_cracks_json(out / "cracks.json", shaded),
        "params.toml": write_params_toml(out / "params.toml", config, seed, mesh, result.get("scale")),
        "crackmap.png": crackmap.write(out / "crackmap.png", result),
    }
    paths.update(export.write_post(out, shaded, config, z_up=str(mesh).startswith("builtin:"), curl=curl, obj=obj))
    if getattr(result, "frames", None):
        paths.update(animation.write(out, result.frames, config))
    result = shaded  # summary counts describe the files
    secs = dict(seconds or {})
    spent = time.perf_counter() - t0
    secs["output"] = spent
    secs["total"] = secs.get("total", 0.0) + spent
    paths["summary.json"] = write_summary_json(out / "summary.json", result, config, seed, mesh, secs)
    return paths

