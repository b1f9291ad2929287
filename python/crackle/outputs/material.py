"""``--material``: the texture set as a small material for Blender, Unity and Unreal.

Writes, next to the maps:

| file | content |
|---|---|
| ``crack_basecolor.png`` | RGB: the base tint, darkened in the cracks |
| ``crack_roughness.png`` | RGB, glTF metallic-roughness layout: G = roughness (rising in the cracks), B = metallic (0), R = 1 |
| ``material.json``       | name, tint, roughness on the surface and in the cracks, the maps by role, the normal convention |
| ``material.gltf``       | a glTF 2.0 file with that one PBR material (and a 1 × 1 quad to show it on) |

The glTF's normal map is ``crack_normal.png`` (glTF wants OpenGL, +v green; bake with
``--normal-convention gl``, the default). :func:`read` loads ``material.json`` back.
"""

from __future__ import annotations

import base64
import json
import os
import struct
from pathlib import Path
from typing import Any

import numpy as np

from crackle.base.errors import CrackleError
from crackle.base.files import atomic_write

#: a dry-clay tint (linear RGB) and how the cracks change it
TINT = (0.62, 0.52, 0.42)
CRACK_DARKEN = 0.55
ROUGHNESS = (0.55, 0.95)  # surface, crack


def _quad() -> tuple[str, int]:
    """A 1 × 1 quad (positions, normals, uvs, indices) as a base64 buffer."""
    pos = [(-0.5, -0.5, 0), (0.5, -0.5, 0), (0.5, 0.5, 0), (-0.5, 0.5, 0)]
    nrm = [(0, 0, 1)] * 4
    uv = [(0, 1), (1, 1), (1, 0), (0, 0)]
    idx = [0, 1, 2, 0, 2, 3]
    data = b"".join(struct.pack("<3f", *p) for p in pos) + b"".join(struct.pack("<3f", *n) for n in nrm)
    data += b"".join(struct.pack("<2f", *t) for t in uv) + struct.pack("<6H", *idx)
    return "data:application/octet-stream;base64," + base64.b64encode(data).decode(), len(data)


def write(out: str | os.PathLike, mask: np.ndarray, encode, bits: int = 8, name: str = "crackle") -> dict[str, Path]:
    """The material files for the maps in ``out`` (module doc); ``mask`` is crack_mask.png's array
    (floats in [0, 1], or quantised to uint8/uint16), ``encode(array, bits)`` the PNG encoder of
    the maps (crackle.outputs.textures.png_bytes)."""
    out = Path(out)
    m = np.asarray(mask)
    m = m / np.float32(np.iinfo(m.dtype).max) if m.dtype.kind in "ui" else m.astype(np.float32, copy=False)
    m = np.clip(m, 0.0, 1.0)[..., None]  # quantised maps (uint8/uint16) as their fraction of full scale
    tint = np.asarray(TINT, dtype=np.float32)
    base = tint * (1.0 - CRACK_DARKEN * m)
    rough = ROUGHNESS[0] + (ROUGHNESS[1] - ROUGHNESS[0]) * m[..., 0]
    mr = np.stack([np.ones_like(rough), rough, np.zeros_like(rough)], axis=-1)
    paths = {"crack_basecolor.png": atomic_write(out / "crack_basecolor.png", encode(base, bits)),
             "crack_roughness.png": atomic_write(out / "crack_roughness.png", encode(mr, bits))}
    maps = {"base_color": "crack_basecolor.png", "metallic_roughness": "crack_roughness.png",
            "normal": "crack_normal.png", "height": "crack_height.png", "mask": "crack_mask.png"}
    for extra in ("crack_distance.png", "crack_cells.png"):
        if (out / extra).is_file():
            maps[extra[len("crack_"):-len(".png")]] = extra
    meta = {"name": name, "base_color_tint": list(TINT), "crack_darken": CRACK_DARKEN,
            "roughness": {"surface": ROUGHNESS[0], "crack": ROUGHNESS[1]}, "metallic": 0.0,
            "normal_convention": "see textures.json (glTF expects gl)", "maps": maps}
    paths["material.json"] = atomic_write(out / "material.json", json.dumps(meta, indent=2) + "\n")
    uri, nbytes = _quad()
    images = ["crack_basecolor.png", "crack_roughness.png", "crack_normal.png"]
    gltf = {
        "asset": {"version": "2.0", "generator": "crackle"},
        "images": [{"uri": u} for u in images],
        "samplers": [{"wrapS": 10497, "wrapT": 10497, "magFilter": 9729, "minFilter": 9987}],  # REPEAT: tiles
        "textures": [{"source": i, "sampler": 0} for i in range(len(images))],
        "materials": [{"name": name, "pbrMetallicRoughness": {
            "baseColorFactor": [1.0, 1.0, 1.0, 1.0], "baseColorTexture": {"index": 0},
            "metallicFactor": 1.0, "roughnessFactor": 1.0, "metallicRoughnessTexture": {"index": 1}},
            "normalTexture": {"index": 2, "scale": 1.0}}],
        "buffers": [{"uri": uri, "byteLength": nbytes}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48, "target": 34962},
                        {"buffer": 0, "byteOffset": 48, "byteLength": 48, "target": 34962},
                        {"buffer": 0, "byteOffset": 96, "byteLength": 32, "target": 34962},
                        {"buffer": 0, "byteOffset": 128, "byteLength": 12, "target": 34963}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                       "min": [-0.5, -0.5, 0.0], "max": [0.5, 0.5, 0.0]},
                      {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"},
                      {"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC2"},
                      {"bufferView": 3, "componentType": 5123, "count": 6, "type": "SCALAR"}],
        "meshes": [{"name": name, "primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2},
                                                  "indices": 3, "material": 0}]}],
        "nodes": [{"mesh": 0, "name": name}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    }
    paths["material.gltf"] = atomic_write(out / "material.gltf", json.dumps(gltf, indent=2) + "\n")
    return paths


def read(folder: str | os.PathLike) -> dict[str, Any]:
    """``material.json`` of ``folder``, its maps checked to exist (a one-line error otherwise)."""
    folder = Path(folder)
    path = folder / "material.json"
    if not path.is_file():
        raise CrackleError(f"{folder} has no material.json (bake with crackle textures DIR --material)")
    meta = json.loads(path.read_text())
    missing = [f for f in meta.get("maps", {}).values() if not (folder / f).is_file()]
    if missing:
        raise CrackleError(f"material.json names maps that are missing: {', '.join(missing)}")
    return meta
