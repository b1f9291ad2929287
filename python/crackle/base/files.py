"""Atomic files: every output is written to a temporary file beside it, then renamed, so a
reader never sees a half-written file and a killed run leaves no partial output."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ""):
    """Yields a temporary path beside ``path`` (``.NAME.PID.tmp`` + ``suffix``, for writers that
    choose a format by extension); on success it replaces ``path``, on any error it is removed,
    so a reader never sees a half-written file."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp{suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write(path: str | os.PathLike, data: bytes | str) -> Path:
    """Writes ``data`` to ``path`` atomically (see :func:`atomic_path`)."""
    if isinstance(data, str):
        data = data.encode("utf-8")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
    return Path(path)


def remove_stale_temporaries(folder: Path) -> None:
    """Removes temporary files (``.NAME.PID.tmp*``) that a killed writer left in ``folder`` (and
    its ``frames/``): those whose process no longer runs."""
    for d in (folder, folder / "frames"):
        if not d.is_dir():
            continue
        for p in d.glob(".*.tmp*"):
            parts = p.name.split(".")
            try:
                pid = int(parts[parts.index("tmp") - 1])
            except (ValueError, IndexError):
                continue
            if pid == os.getpid():
                continue
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                p.unlink(missing_ok=True)
            except OSError:
                pass
