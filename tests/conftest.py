"""Shared test helpers: whether the Rust extension is built.

The one way for a test to need the core: mark it ``@needs_core`` (a whole module:
``pytestmark = needs_core``) and import ``crackle._core`` inside the test or a fixture, never at
module level, so that the module still collects, and skips, where the core is not built."""

import importlib

import pytest


def has_core() -> bool:
    try:
        importlib.import_module("crackle._core")
        return True
    except ImportError:
        return False


needs_core = pytest.mark.skipif(not has_core(), reason="the Rust extension crackle._core is not built")
