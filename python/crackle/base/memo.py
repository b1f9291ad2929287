"""Results kept between calls on the same data, for a slider re-cracking one mesh (issue #16:
a draft preview repeats the same set-up on every call — the mesh's measures, its fixed
vertices, where its faces lie on the surface). Keys are digests of the arrays' bytes, so a
changed mesh is a new key, never a stale hit; a kept value is shared, so it must not be changed
by whoever gets it (arrays are handed out read-only)."""

from __future__ import annotations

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


class Memo:
    """The last ``size`` results of ``make()`` by key (least recently used dropped first)."""

    def __init__(self, size: int = 4):
        self.size = size
        self._kept: OrderedDict[Any, Any] = OrderedDict()
        self._lock = threading.Lock()  # runs in threads of one process (a Dask worker's) share it

    def get(self, key: Any, make: Callable[[], Any]) -> Any:
        with self._lock:
            if key in self._kept:
                self._kept.move_to_end(key)
                return self._kept[key]
        value = _read_only(make())  # outside the lock: two threads may both make it, one is kept
        with self._lock:
            value = self._kept.setdefault(key, value)
            self._kept.move_to_end(key)
            while len(self._kept) > self.size:
                self._kept.popitem(last=False)
        return value

    def clear(self) -> None:
        with self._lock:
            self._kept.clear()


def _read_only(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        value.setflags(write=False)
    elif isinstance(value, tuple):
        for v in value:
            _read_only(v)
    return value
