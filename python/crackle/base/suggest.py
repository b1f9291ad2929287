"""The one "did you mean" helper of crackle: parameters, presets, built-in meshes, CLI
choices, joint sets, heuristic tables and analysis options all use it."""

from __future__ import annotations

import difflib
from typing import Iterable

#: how close (difflib ratio) a candidate must be to be suggested
CUTOFF = 0.6


def suggest(key: str, candidates: Iterable[str]) -> str:
    """' (did you mean 'x'?)' for the nearest candidate, or '' when nothing is close."""
    near = difflib.get_close_matches(key, list(candidates), n=1, cutoff=CUTOFF)
    return f" (did you mean '{near[0]}'?)" if near else ""
