"""The output folder of a run (thesis Ch. 8 outputs): what ``crackle run`` and ``Result.save`` write.

Every file's bytes depend only on the result: no timestamps, no varying comments.

| file           | writer                |
|----------------|-----------------------|
| cracked.ply    | :func:`crackle.outputs.ply.write_ply` |
| cracks.json    | :func:`crackle.outputs.records.write_cracks_json` |
| params.toml    | :func:`crackle.outputs.records.write_params_toml` |
| summary.json   | :func:`crackle.outputs.records.summary_dict` |
| crackmap.png   | :func:`crackle.outputs.crackmap.write` |
| cracked.glb widened.* curled.* underlayer.* *.obj | :func:`crackle.outputs.export.write_post` |
| frames/ animation.gif animation.mp4 | :func:`crackle.outputs.animation.write` |
| .crackle-manifest.json | :func:`write_manifest`: every file crackle wrote in the folder |

**One folder, one result.** :func:`save` writes the whole result into a fresh sibling folder
(``.NAME.crackle-new.PID.RANDOM``), hard-links into it the files of the old folder that crackle
did not write (those not in its manifest), then exchanges the two folders atomically
(``renameat2(RENAME_EXCHANGE)``; two renames where the system lacks it) and deletes the old
one. A run that is killed, interrupted or runs out of disk at any moment leaves the old
complete result or the new one, never a mix; files of an earlier run that this run did not
write (``curled.*`` without ``--curl``, old frames) are gone; files crackle did not write are
kept. ``crackle render`` and ``crackle textures`` add their files to the manifest
(:func:`add_to_manifest`).
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from crackle.base.errors import InputError
from crackle.base.geometry import degenerate_counts, face_normals
from crackle.base.files import (atomic_path, atomic_write, fsync_dir, is_temporary,  # noqa: F401
                                remove_stale_temporaries, swap_dirs, temporary_name)
from crackle.base.threads import Beside as _Beside
from crackle.base.version import __version__
from crackle.outputs import crackmap, export, post  # animation: lazily, only a run with frames needs it (it imports render)
from crackle.outputs.ply import read_ply, read_ply_mesh, write_ply  # noqa: F401  (re-exported)
from crackle.outputs.records import (cracks_dict, params_dict, params_toml, summary_dict,  # noqa: F401
                                     write_cracks_json, write_params_toml, write_summary_json)

OUTPUT_FILES = ("cracked.ply", "cracked.glb", "widened.ply", "widened.glb", "cracks.json", "params.toml",
                "summary.json", "crackmap.png", ".crackle-manifest.json")
#: written with --curl
CURL_FILES = ("curled.ply", "curled.glb", "underlayer.ply", "underlayer.glb")



# --------------------------------------------------------------------------- the manifest

MANIFEST = ".crackle-manifest.json"
#: what a folder written before manifests existed counts as crackle's (everything else is the
#: user's): the run's files, the optional layers and OBJs, the animation, render and textures
LEGACY_PATTERNS = ("cracked.*", "widened.*", "curled.*", "underlayer.*", "cracks.json", "params.toml",
                   "summary.json", "crackmap.png", "animation.gif", "animation.mp4", "frames/frame_*.png",
                   "render.png", "textures.json", "crack_mask.png", "crack_height.png", "crack_normal.png")


def _walk(folder: Path) -> list[str]:
    """Every file under ``folder`` (relative POSIX paths), symlinks as files, sorted."""
    out = []
    for root, dirs, files in os.walk(folder):
        r = Path(root)
        for name in files + [d for d in dirs if (r / d).is_symlink()]:
            out.append((r / name).relative_to(folder).as_posix())
    return sorted(out)


def read_manifest(folder: str | os.PathLike) -> set[str] | None:
    """The files crackle wrote in ``folder`` by its manifest; None if it has none (or it is
    unreadable): then :data:`LEGACY_PATTERNS` decide."""
    p = Path(folder) / MANIFEST
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
        files = data["files"]
        if not isinstance(files, list) or not all(isinstance(x, str) for x in files):
            return None
        return set(files)
    except (OSError, ValueError, KeyError, TypeError):
        return None


def crackle_files(folder: str | os.PathLike) -> set[str]:
    """The files of ``folder`` that crackle wrote (its manifest, or the legacy names)."""
    folder = Path(folder)
    listed = read_manifest(folder)
    present = _walk(folder) if folder.is_dir() else []
    if listed is None:
        import fnmatch

        listed = {f for f in present if any(fnmatch.fnmatchcase(f, pat) for pat in LEGACY_PATTERNS)}
    return (listed & set(present)) | {MANIFEST}


def _manifest_bytes(files) -> str:
    return json.dumps({"crackle": __version__, "files": sorted(set(files) - {MANIFEST})}, indent=1) + "\n"


def write_manifest(folder: str | os.PathLike, files) -> Path:
    return atomic_write(Path(folder) / MANIFEST, _manifest_bytes(files))


def add_to_manifest(folder: str | os.PathLike, paths) -> None:
    """Records files that ``crackle render`` / ``textures`` added to a result folder (paths
    outside ``folder`` are ignored)."""
    folder = Path(folder)
    if not folder.is_dir():
        return
    base = folder.resolve()
    new = set()
    for p in paths:
        try:
            rel = Path(p).resolve().relative_to(base).as_posix()
        except (ValueError, OSError):
            continue
        if (folder / rel).exists():
            new.add(rel)
    if not new:
        return
    listed = read_manifest(folder)
    if listed is None:
        listed = crackle_files(folder)
    write_manifest(folder, listed | new)


def _link_or_copy(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    if src.is_symlink():
        os.symlink(os.readlink(src), dst)
        return
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def _keep_user_files(old: Path, new: Path) -> None:
    """Hard-links (or copies) into ``new`` every file of ``old`` that crackle did not write
    (and that is not one of its temporaries), keeping its relative path."""
    ours = crackle_files(old)
    for rel in _walk(old):
        if rel in ours or any(is_temporary(part) for part in rel.split("/")):
            continue
        dst = new / rel
        if dst.exists() or dst.is_symlink():  # a name this run writes itself: the run's wins
            continue
        _link_or_copy(old / rel, dst)


def _staged_error(exc: OSError, stage: Path, out: Path) -> InputError:
    """An OSError of writing into the staging folder, named by the file it was for."""
    name = getattr(exc, "filename", None)
    where = out
    if name:
        try:
            where = out / Path(name).relative_to(stage)
        except ValueError:
            where = Path(name)
    why = exc.strerror or str(exc)
    return InputError(f"cannot write {where}: {why} (the folder {out} keeps its earlier content)")


#: test hook: called with the name of each step of :func:`save` (fault injection)
_fault_hook = None


def _step(name: str) -> None:
    if _fault_hook is not None:
        _fault_hook(name)


# --------------------------------------------------------------------------- the folder


def save(out_dir: str | os.PathLike, result: Mapping[str, Any], config: Mapping[str, Any], seed: int,
         mesh: str, seconds: Mapping[str, float] | None = None, curl: bool = False,
         obj: bool = False, started: float | None = None, extra_summary: Mapping[str, Any] | None = None,
         params_extra: Mapping[str, Any] | None = None) -> dict[str, Path]:
    """Writes the output folder as one result (see the module's doc); returns {file name:
    path}. ``seconds`` are the timings known so far (phases and, if present, ``total`` so
    far); the time spent writing is added as ``output``, and ``total`` runs to the last file
    (from ``started``, a ``time.perf_counter()`` value, when given). ``simulation`` is the
    core's phases together. cracked.ply is the shading split of the result with its crack
    distance and glaze falloff (crackle.post); ``curl`` adds curled.* and underlayer.*,
    ``obj`` an OBJ of each mesh; a result with ``frames`` (Simulation.run(frames=K)) adds
    the animation. ``extra_summary``: more top-level keys of summary.json;
    ``params_extra``: more top-level keys of params.toml."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"output path {out} is not a folder")
    if out.name in ("", ".", ".."):
        out = Path(os.path.abspath(out))
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create output folder {out}: {exc.strerror or exc}") from None
    remove_stale_temporaries(out)
    stage = out.with_name(temporary_name(out.name, "new"))
    try:
        stage.mkdir()
    except OSError as exc:
        raise InputError(f"cannot create output folder {out}: {exc.strerror or exc}") from None
    old = None
    try:
        try:
            paths = _write_all(stage, result, config, seed, mesh, seconds, curl, obj, t0, started,
                               extra_summary, params_extra)
        except OSError as exc:
            raise _staged_error(exc, stage, out) from None
        _step("written")
        if out.is_dir():
            _keep_user_files(out, stage)
        _step("linked")
        old = swap_dirs(stage, out)
        _step("swapped")
    except BaseException:
        shutil.rmtree(stage if old is None else old, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    fsync_dir(out.parent)
    return {name: out / Path(p).relative_to(stage) for name, p in paths.items()}


def mesh_sha256(mesh: str) -> str | None:
    """SHA-256 of a mesh file (None for ``builtin:`` meshes and arrays)."""
    import hashlib

    if not mesh or str(mesh).startswith("builtin:"):
        return None
    p = Path(mesh)
    if not p.is_file():
        return None
    h = hashlib.sha256()
    with open(p, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _params_text(config, seed, mesh, result, params_extra) -> str:
    """params.toml: the records' content plus the input mesh file's SHA-256 (``mesh_sha256``,
    checked by ``crackle run --params``)."""
    import tomli_w

    from crackle.outputs import records as _records

    data = _records.params_dict(config, seed, mesh, result.get("scale"))
    extra = dict(params_extra or {})
    if "mesh_sha256" not in extra:
        digest = mesh_sha256(mesh)
        if digest:
            extra["mesh_sha256"] = digest
    if extra:  # after the top-level strings and numbers, before the tables
        top = {k: v for k, v in data.items() if not isinstance(v, (dict, list))}
        rest = {k: v for k, v in data.items() if isinstance(v, (dict, list))}
        data = {**top, **extra, **rest}
    return _records._PARAMS_HEADER + tomli_w.dumps(data)


def _mesh_check(vertices, faces, face_cross=None) -> dict[str, int]:
    """{degenerate_faces, vanishing_edges} of a mesh (``face_cross``: its faces' cross products,
    where the caller has them)."""
    d = degenerate_counts(vertices, faces, face_cross)
    return {"degenerate_faces": d["faces"], "vanishing_edges": d["edges"]}


def _ply_quality(path: Path) -> dict[str, int]:
    """:func:`_mesh_check` of a PLY file, read back."""
    return _mesh_check(*read_ply_mesh(path))


def mesh_quality(folder: Path, known: Mapping[str, Mapping[str, int]] | None = None) -> dict[str, dict[str, int]]:
    """The writers' check of every PLY in ``folder``: {file: {degenerate_faces, vanishing_edges}}
    (faces with area <= 1e-10 x the median, edges <= 1e-6 x the median edge:
    ``crackle.base.geometry.degenerate_counts``, the core's ``Mesh::validate`` rule). Both are 0
    for every mesh crackle makes from a clean input; a warning names any that is not.
    ``known``: the counts of files already checked (by :func:`_mesh_check` of the arrays they
    were written from: float64 positions and uint32 faces, what reading them back gives)."""
    import warnings

    out = {}
    for p in sorted(Path(folder).glob("*.ply")):
        q = dict((known or {}).get(p.name) or _ply_quality(p))
        out[p.name] = q
        d = {"faces": q["degenerate_faces"], "edges": q["vanishing_edges"]}
        if d["faces"] or d["edges"]:
            warnings.warn(f"{p.name} has {d['faces']} degenerate faces and {d['edges']} vanishing edges "
                          "(area <= 1e-10 x the median, length <= 1e-6 x the median edge)", stacklevel=2)
    return out


def _write_all(stage: Path, result, config, seed, mesh, seconds, curl, obj, t0, started,
               extra_summary, params_extra) -> dict[str, Path]:
    # crackmap.png needs only the result and spends its time in Pillow's resampling and zlib,
    # which release the GIL: it is drawn beside the meshes (waited for before anything can
    # remove the stage)
    beside = _Beside(crackmap.write, stage / "crackmap.png", result)
    try:
        return _write_files(stage, result, config, seed, mesh, seconds, curl, obj, t0, started,
                            extra_summary, params_extra, beside)
    finally:
        beside.wait()


def _write_files(stage: Path, result, config, seed, mesh, seconds, curl, obj, t0, started,
                 extra_summary, params_extra, crackmap_png: _Beside) -> dict[str, Path]:
    paths: dict[str, Path] = {}
    shaded = dict(result) if "crack_distance" in result and "glaze" in result else post.shade_split(result)
    # cracks.json needs no distances: written beside the distances (the core's segment grid,
    # without the GIL), cracked.ply and its check (numpy, which releases the GIL), and done
    # before the widening, whose temporaries make the folder's peak (#16); each job beside is
    # waited for before anything can remove the stage
    cracks_json = _Beside(write_cracks_json, stage / "cracks.json", dict(shaded), name="crackle-json")
    quality: dict[str, _Beside] = {}
    try:
        if "crack_distance" not in shaded or "glaze" not in shaded:  # post.shaded's distances and glaze
            shaded.update(post.shading(shaded, config))
        _step("shaded")
        paths["cracked.ply"] = write_ply(stage / "cracked.ply", shaded)
        _step("cracked.ply")
        # cracked.ply is the only file with the per-face stress and the shading split's face
        # parents (48 + 4 B a face): dropped from the folder's own dict before the meshes still to
        # write, whose temporaries make the folder's peak (#16)
        shaded = {k: v for k, v in shaded.items() if k not in ("face_stress", "face_parent")}
        # each PLY's mesh check, of the arrays it was written from, beside the meshes still to
        # write. The cracked mesh's face cross products are computed once, for its check, its GLB's
        # normals and the widening's untangling (#16); this frame hands them on and keeps none
        V = np.asarray(shaded["vertices"], dtype=np.float64).reshape(-1, 3)
        F = np.asarray(shaded["faces"]).reshape(-1, 3)
        cracked = {"face_cross": face_normals(V, F, unit=False)}
        quality["cracked.ply"] = _Beside(_mesh_check, V, F, cracked["face_cross"])
        del V, F
        paths["params.toml"] = atomic_write(stage / "params.toml",
                                            _params_text(config, seed, mesh, result, params_extra))
        _step("params.toml")
        paths["cracks.json"] = cracks_json.result()
        _step("cracks.json")
        paths.update(export.write_post(stage, shaded, config, z_up=str(mesh).startswith("builtin:"), curl=curl, obj=obj,
                                       on_ply=lambda name, p, *mesh: quality.setdefault(name, _Beside(_mesh_check, *mesh)),
                                       face_cross=cracked.pop("face_cross")))
        _step("post")
    finally:
        cracks_json.wait()
        for job in quality.values():
            job.wait()
    paths["crackmap.png"] = crackmap_png.result()
    _step("crackmap.png")
    if getattr(result, "frames", None):
        from crackle.outputs import animation

        paths.update(animation.write(stage, result.frames, config))
        _step("animation")
    secs = dict(seconds or {})
    secs["output"] = time.perf_counter() - t0
    sim_phases = [k for k in ("setup", "relax", "separation", "crack", "carry") if k in secs]
    if sim_phases:
        secs["simulation"] = sum(float(secs[k]) for k in sim_phases)
    if started is not None:
        secs["total"] = time.perf_counter() - started
    else:
        secs["total"] = secs.get("total", 0.0) + secs["output"]
    summary = summary_dict(shaded, config, seed, mesh, secs)
    if "simulation" in summary["seconds"]:  # before total (which stays last)
        sec = summary["seconds"]
        total = sec.pop("total")
        sec["total"] = total
    requested = (config.get("params") or {}).get("relax_rate")
    if requested is not None and result.get("relax_dt") is not None:
        # Δt: what was asked, what relaxation used (just below the stability limit when the
        # request was above it), and the limit measured on the mesh
        summary["relax_rate"] = {"requested": float(requested), "used": round(float(result["relax_dt"]), 9),
                                 "stability_limit": round(float(result.get("stability_dt") or 0.0), 9)}
    summary["mesh_quality"] = mesh_quality(stage, {name: job.result() for name, job in quality.items()})
    if extra_summary:
        summary.update(extra_summary)
    paths["summary.json"] = atomic_write(stage / "summary.json", json.dumps(summary, indent=2) + "\n")
    _step("summary.json")
    written = _walk(stage)
    paths[MANIFEST] = write_manifest(stage, written)
    return paths
