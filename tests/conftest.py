"""Shared test helpers: whether the Rust extension is built."""

import importlib

import pytest


def has_core() -> bool:
    try:
        importlib.import_module("crackle._core")
        return True
    except ImportError:
        return False


needs_core = pytest.mark.skipif(not has_core(), reason="the Rust extension crackle._core is not built")
