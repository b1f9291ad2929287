"""Memory structure (performance issue #16): facts, not measurements that could flake."""

import os
import platform

import pytest

import crackle  # noqa: F401  (importing it fixes the threshold)
from crackle.base import memory


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only")
@pytest.mark.skipif("MALLOC_MMAP_THRESHOLD_" in os.environ, reason="an explicit setting wins")
def test_import_fixes_the_mmap_threshold():
    assert memory.applied
    assert memory.fix_mmap_threshold() is True  # once: a second call keeps it
