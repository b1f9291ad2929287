"""Results kept between calls on the same data, for a slider re-cracking one mesh (issue #16:
a draft preview repeats the same set-up on every call — the mesh's measures, its fixed
vertices, where its faces lie on the surface). Keys are digests of the arrays' bytes, so a
changed mesh is a new key, never a stale hit; a kept value is shared, so it must not be changed
by whoever gets it (its arrays are handed out read-only). A value holding more than
``max_bytes`` of arrays is returned but not kept (a long-lived process — Blender, a Dask worker —
would otherwise hold a few large meshes for good)."""

from __future__ import annotations

import dataclasses
import hashlib
import threading
from collections import OrderedDict
from typing import Any, Callable

import numpy as np


def digest(*parts: Any) -> bytes:
    """A digest of arrays (dtype, shape and bytes) and of other values (their repr)."""
    h = hashlib.blake2b(digest_size=16)
    for p in parts:
        if isinstance(p, np.ndarray):
            a = np.ascontiguousarray(p)
            h.update(f"{a.dtype.str}{a.shape}".encode())
            h.update(a.view(np.uint8).reshape(-1) if a.size else b"")
        else:
            h.update(repr(p).encode())
        h.update(b"\0")
    return h.digest()


#: the most array bytes a kept value may hold (a 100k-face mesh holds ~4 MB)
MAX_KEPT_BYTES = 64 << 20


class Memo:
    """The last ``size`` results of ``make()`` by key (least recently used dropped first), each
    of at most ``max_bytes`` of arrays."""

    def __init__(self, size: int = 4, max_bytes: int = MAX_KEPT_BYTES):
        self.size = size
        self.max_bytes = max_bytes
        self._kept: OrderedDict[Any, Any] = OrderedDict()
        self._lock = threading.Lock()  # runs in threads of one process (a Dask worker's) share it

    def get(self, key: Any, make: Callable[[], Any]) -> Any:
        with self._lock:
            if key in self._kept:
                self._kept.move_to_end(key)
                return self._kept[key]
        value = make()  # outside the lock: two threads may both make it, one is kept
        if _arrays_nbytes(value) > self.max_bytes:
            return value
        _read_only(value)
        with self._lock:
            value = self._kept.setdefault(key, value)
            self._kept.move_to_end(key)
            while len(self._kept) > self.size:
                self._kept.popitem(last=False)
        return value

    def clear(self) -> None:
        with self._lock:
            self._kept.clear()


def _arrays(value: Any, depth: int = 2):
    """The arrays a value holds: itself, in a tuple, or as a dataclass's or object's attributes
    (two levels down)."""
    if isinstance(value, np.ndarray):
        yield value
    elif depth > 0:
        if isinstance(value, tuple):
            parts = value
        elif dataclasses.is_dataclass(value) and not isinstance(value, type):
            parts = tuple(getattr(value, f.name) for f in dataclasses.fields(value))
        else:
            parts = tuple(getattr(value, "__dict__", {}).values())
        for v in parts:
            yield from _arrays(v, depth - 1)


def _arrays_nbytes(value: Any) -> int:
    return sum(a.nbytes for a in _arrays(value))


def _read_only(value: Any) -> Any:
    """``value`` with the arrays it holds (:func:`_arrays`) made read-only."""
    for a in _arrays(value):
        a.setflags(write=False)
    return value
