"""Presets: the shipped TOML files (:mod:`crackle.config.catalog`), one per look.

    crackle.presets.names()        ['mud', ...]
    crackle.presets.load("mud")    the resolved configuration (every parameter present)
"""

from __future__ import annotations

from typing import Any

from crackle.config.catalog import DIR, names, path
from crackle.config.params import read_preset, read_toml, resolve

__all__ = ["DIR", "names", "path", "raw", "read", "load"]


def raw(name: str) -> dict[str, Any]:
    """The preset file's contents, unchecked (listing presets needs no Rust extension)."""
    return read_toml(path(name))


def read(name: str, specs_=None) -> dict[str, Any]:
    """The preset as written (checked, defaults not filled in)."""
    return read_preset(name, specs_)


def load(name: str) -> dict[str, Any]:
    """The preset resolved: every parameter present (defaults where the preset sets none)."""
    return resolve(preset=name)
