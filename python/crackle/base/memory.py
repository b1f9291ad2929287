"""The process's malloc settings: large blocks mapped on their own, so that freeing them gives
the memory back (performance issue #16, peak resident memory).

glibc serves a request of at least ``M_MMAP_THRESHOLD`` (128 KiB) by its own ``mmap``, returned
to the system at ``free``; smaller ones come from the heap, whose freed memory mostly stays
resident. By default glibc *raises* that threshold to the size of each mapped block freed (up
to 32 MiB), so once numpy frees its first multi-megabyte array, arrays of that size come from
the heap, and the per-thread heaps (arenas) of crackle's helper threads and the Rust core keep
what they freed: measured on a mud run at 100k triangles (40 iterations, η 90, the output
folder written), peak 188 MB with the dynamic threshold, 141-151 MB with it fixed at 128 KiB
(after the simulation 115 → 88 MB). Setting the threshold once, fixed, turns the adjustment
off. An explicit ``MALLOC_MMAP_THRESHOLD_`` in the environment wins; elsewhere than glibc
nothing is done."""

from __future__ import annotations

import os

#: the fixed threshold (bytes): glibc's own default, kept from rising
MMAP_THRESHOLD = 128 * 1024
_M_MMAP_THRESHOLD = -3  # glibc's mallopt parameter number (malloc.h)

#: whether :func:`fix_mmap_threshold` set it in this process
applied = False


def fix_mmap_threshold() -> bool:
    """Fixes glibc's mmap threshold at :data:`MMAP_THRESHOLD` (once; True where it is set)."""
    global applied
    if applied or "MALLOC_MMAP_THRESHOLD_" in os.environ:
        return applied
    try:
        import ctypes

        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc (macOS, Windows, musl without mallopt)
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    applied = mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
    return applied
