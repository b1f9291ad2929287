"""The shipped preset files: TOML files in ``crackle/config/presets/``, one per look (the
schema is :mod:`crackle.config.params`). Finding them needs no Rust extension."""

from __future__ import annotations

from pathlib import Path

from crackle.base.errors import ParamError
from crackle.base.suggest import suggest

DIR = Path(__file__).with_name("presets")


def names() -> list[str]:
    """Names of the shipped presets, sorted."""
    return sorted(p.stem for p in DIR.glob("*.toml"))


def path(name: str) -> Path:
    """The file of preset ``name``; a ParamError naming the nearest preset when unknown."""
    p = DIR / f"{name}.toml"
    if not name or "/" in name or "\\" in name or not p.is_file():
        raise ParamError(
            f"unknown preset '{name}'{suggest(name, names())}; available: {', '.join(names()) or 'none'}"
        )
    return p
