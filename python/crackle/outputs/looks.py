"""Looks: the colours and materials of a result in files (GLB vertex colours) and renders.

Three looks, chosen from the preset's name (``glaze``/``ceramic``/``crackle`` → glaze,
``glass`` → glass, anything else → mud), or named explicitly (``crackle render --look``):

- ``mud``: earthy brown surface, darker crack walls, a darker moist under-layer; rendered from
  the widened (or curled) mesh, so the cracks are gaps with walls; on the widened mesh a dark
  hairline draws the stretches of crack the widening leaves (nearly) unopened
  (:func:`crackle.outputs.render._hairlines`).
- ``glaze``: ivory ceramic whose cracks are dark and fuzzy: colour = mix(surface, crack, g) with
  g the glaze falloff of eq. 6.1 at each vertex's crack distance; rendered from ``cracked.ply``.
- ``glass``: clear glass whose cracks scatter white: the glaze falloff mixes a thin dielectric
  with a white diffuse; rendered from the widened mesh (gaps and walls catch the light).
"""

from __future__ import annotations

from crackle.base.errors import ParamError

from typing import Any, Mapping

import numpy as np

LOOKS: dict[str, dict[str, Any]] = {
    "mud": {"surface": (0.44, 0.32, 0.21), "crack": (0.18, 0.12, 0.07), "wall": (0.30, 0.20, 0.12),
            "under": (0.26, 0.18, 0.11), "roughness": 0.95, "mesh": "widened"},
    "glaze": {"surface": (0.92, 0.90, 0.84), "crack": (0.10, 0.08, 0.07), "wall": (0.10, 0.08, 0.07),
              "under": (0.5, 0.5, 0.5), "roughness": 0.25, "mesh": "cracked"},
    "glass": {"surface": (0.80, 0.90, 0.93), "crack": (0.97, 0.98, 1.00), "wall": (0.95, 0.97, 1.00),
              "under": (0.5, 0.5, 0.5), "roughness": 0.05, "mesh": "widened", "alpha": 0.35},
}


def look_for(config: Mapping[str, Any] | None) -> str:
    """The look of a configuration (module doc)."""
    words = " ".join(str((config or {}).get(k, "")) for k in ("look", "preset", "name")).lower()
    if str((config or {}).get("look", "")) in LOOKS:
        return str(config["look"])
    if "glass" in words:
        return "glass"
    if "glaze" in words or "ceramic" in words or "crackle" in words or "craz" in words:
        return "glaze"
    return "mud"


def get(name: str) -> dict[str, Any]:
    if name not in LOOKS:
        raise ParamError(f"unknown look {name!r} (use {', '.join(LOOKS)})")
    return LOOKS[name]


def surface_colors(look: str, glaze: np.ndarray | None, n: int) -> np.ndarray:
    """(n, 3) float colours: mix(surface, crack, g) per vertex (g = 0 without glaze values)."""
    lk = get(look)
    g = np.zeros(n) if glaze is None else np.clip(np.asarray(glaze, dtype=np.float64).reshape(-1)[:n], 0, 1)
    s, c = np.asarray(lk["surface"]), np.asarray(lk["crack"])
    return s[None, :] * (1.0 - g[:, None]) + c[None, :] * g[:, None]
