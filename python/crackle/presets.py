"""Presets: TOML files shipped in ``crackle/presets/``, one per look (schema: DESIGN §4).

    crackle.presets.names()        ['mud', ...]
    crackle.presets.load("mud")    the resolved configuration (every parameter present)
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from crackle import CrackleError

DIR = Path(__file__).with_name("presets")


def names() -> list[str]:
    """Names of the shipped presets, sorted."""
    return sorted(p.stem for p in DIR.glob("*.toml"))


def path(name: str) -> Path:
    """The file of preset ``name``; a CrackleError naming the nearest preset when unknown."""
    from crackle.params import suggest

    p = DIR / f"{name}.toml"
    if not name or "/" in name or "\\" in name or not p.is_file():
        raise CrackleError(
            f"unknown preset '{name}'{suggest(name, names())}; available: {', '.join(names()) or 'none'}"
        )
    return p


def raw(name: str) -> dict[str, Any]:
    """The preset file's contents, unchecked (listing presets needs no Rust extension)."""
    from crackle.params import read_toml

    return read_toml(path(name))


def read(name: str, specs_=None) -> dict[str, Any]:
    """The preset as written (checked, defaults not filled in)."""
    from crackle.params import check_config

    data = check_config(raw(name), f"preset '{name}' ({path(name)})", specs_)
    data.setdefault("name", name)
    return data


def load(name: str) -> dict[str, Any]:
    """The preset resolved: every parameter present (defaults where the preset sets none)."""
    from crackle.params import resolve

    return resolve(preset=name)
