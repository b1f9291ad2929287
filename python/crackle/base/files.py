"""Atomic files and folders.

Every output file is written to a temporary file beside it, then renamed, so a reader never
sees a half-written file. Temporaries are named ``.NAME.crackle-tmp.PID.RANDOM[SUFFIX]``: a
name no user file has by accident, so that cleaning up after a killed writer
(:func:`remove_stale_temporaries`) never touches anything crackle did not write.

A whole output folder is replaced at once by :func:`swap_dirs` (Linux ``renameat2`` with
``RENAME_EXCHANGE``: both names exist at every moment; elsewhere two plain renames).
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import shutil
from pathlib import Path

#: the marker in the name of every temporary file or folder crackle creates
TMP_MARK = ".crackle-tmp."
_TMP_RE = re.compile(r"^\..+\.crackle-(?:tmp|new|old)\.(\d+)\.[0-9a-f]{8}(?:\..*)?$")


def temporary_name(name: str, kind: str = "tmp", suffix: str = "") -> str:
    """``.NAME.crackle-KIND.PID.RANDOM`` + ``suffix`` (kind: tmp, new, old)."""
    return f".{name}.crackle-{kind}.{os.getpid()}.{os.urandom(4).hex()}{suffix}"  # secrets.token_hex(4), without importing secrets


def is_temporary(name: str) -> bool:
    """Whether ``name`` is one of crackle's own temporaries (see :func:`temporary_name`)."""
    return _TMP_RE.match(name) is not None


def _temporary_pid(name: str) -> int | None:
    m = _TMP_RE.match(name)
    return int(m.group(1)) if m else None


def _named_oserror(exc: OSError, path: Path) -> OSError:
    """``exc`` with ``path`` as its file name when it has none (a full disk names no file)."""
    if getattr(exc, "filename", None) or exc.errno is None:
        return exc
    return OSError(exc.errno, exc.strerror or os.strerror(exc.errno), str(path))


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ""):
    """Yields a temporary path beside ``path`` (``.NAME.crackle-tmp.PID.RANDOM`` + ``suffix``,
    for writers that choose a format by extension); on success it replaces ``path``, on any
    error it is removed, so a reader never sees a half-written file. An OSError without a
    file name (a full disk) gets ``path``'s."""
    path = Path(path)
    tmp = path.with_name(temporary_name(path.name, "tmp", suffix))
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise _named_oserror(exc, path) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write(path: str | os.PathLike, data) -> Path:
    """Writes ``data`` to ``path`` atomically (see :func:`atomic_path`): bytes, a str (UTF-8),
    or a list or tuple of bytes-like pieces written one after the other (a file's header and
    its arrays' buffers, without joining them into one more copy; issue #16)."""
    if isinstance(data, str):
        data = data.encode("utf-8")
    pieces = data if isinstance(data, (list, tuple)) else (data,)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            for piece in pieces:
                f.write(piece)
    return Path(path)


def raw_bytes(arr) -> memoryview:
    """The bytes of a numpy array in C order (what ``tobytes`` returns), as a view where the
    array is contiguous already, else of a contiguous copy: a piece for :func:`atomic_write`."""
    import numpy as np

    a = np.ascontiguousarray(arr)
    return memoryview(a.reshape(-1).view(np.uint8)) if a.size else memoryview(b"")


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def remove_stale_temporaries(folder: Path) -> None:
    """Removes crackle's own temporaries (:func:`is_temporary`) that a killed writer left in
    ``folder`` and its ``frames/``, and the staging folders of a killed run beside ``folder``
    (``.NAME.crackle-new.*`` / ``-old.*``): those whose process no longer runs. Nothing
    else is touched."""
    folder = Path(folder)
    for d in (folder, folder / "frames"):
        if not d.is_dir():
            continue
        for p in d.iterdir():
            pid = _temporary_pid(p.name)
            if pid is not None and TMP_MARK in p.name and not _alive(pid) and not p.is_dir():
                p.unlink(missing_ok=True)
    parent = folder.parent if str(folder.parent) else Path(".")
    if parent.is_dir():
        for kind in ("new", "old"):
            for p in parent.glob(f".{glob_escape(folder.name)}.crackle-{kind}.*"):
                pid = _temporary_pid(p.name)
                if pid is not None and not _alive(pid) and p.is_dir() and not p.is_symlink():
                    shutil.rmtree(p, ignore_errors=True)


def glob_escape(name: str) -> str:
    import glob

    return glob.escape(name)


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100
_renameat2 = None


def _exchange(a: Path, b: Path) -> bool:
    """Atomically exchanges two paths (renameat2 RENAME_EXCHANGE); False where unsupported."""
    global _renameat2
    if _renameat2 is None:
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            fn = libc.renameat2
            fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
            fn.restype = ctypes.c_int
            _renameat2 = fn
        except (OSError, AttributeError):
            _renameat2 = False
    if not _renameat2:
        return False
    import ctypes

    rc = _renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def swap_dirs(new: Path, target: Path) -> Path | None:
    """Puts folder ``new`` at ``target``. If ``target`` exists the two are exchanged
    atomically where the system allows (returns the path that now holds the old folder, for
    the caller to delete); otherwise ``target`` is renamed aside first (a short moment
    without it). Returns None when there was no old folder."""
    new, target = Path(new), Path(target)
    if not target.exists():
        os.rename(new, target)
        return None
    if _exchange(new, target):
        return new
    aside = target.with_name(temporary_name(target.name, "old"))
    os.rename(target, aside)
    os.rename(new, target)
    return aside


def fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
