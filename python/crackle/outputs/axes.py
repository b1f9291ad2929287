"""Which way is up: the ``--up x|y|z`` convention of renders, the gallery and exports.

crackle works in the input's own coordinates; only pictures and glTF files care which axis
points up. By convention a mesh *file* (OBJ, PLY, glTF/GLB) is y-up — the Stanford bunny, most
scanned and downloaded assets, and what glTF requires — while crackle's built-in meshes
(``builtin:``) and arrays handed over from Python (Blender's, for one) are z-up.

- :func:`up_of` is that default for a mesh source; an explicit ``--up`` overrides it.
- :func:`to_z_up` is the rotation that stands a mesh upright in z (the renderer's frame), the
  one Blender's importers apply to a y-up file: y → z, −z → y (and x → z for x-up).
- :func:`gltf_rotation` is the root-node quaternion that takes the mesh's up axis to glTF's y.
"""

from __future__ import annotations

from pathlib import PurePath

import numpy as np

from crackle.base.errors import InputError

AXES = ("x", "y", "z")
#: file suffixes whose convention is y up
Y_UP_SUFFIXES = (".obj", ".ply", ".glb", ".gltf")

#: rotations taking each up axis to +z (proper rotations, det +1)
_TO_Z = {
    "z": np.eye(3),
    "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),  # +90° about x: y -> z, -z -> y
    "x": np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]),  # -90° about y: x -> z
}
_H = 0.5 ** 0.5
#: root-node quaternions (x y z w) taking each up axis to glTF's +y; None: already y up
_TO_Y_QUAT = {"y": None, "z": [-_H, 0.0, 0.0, _H], "x": [0.0, 0.0, _H, _H]}


def check(up: str | None) -> str | None:
    """``up`` lower-cased, or an :class:`InputError` naming the choices (None passes)."""
    if up is None:
        return None
    u = str(up).strip().lower()
    if u not in AXES:
        raise InputError(f"--up must be x, y or z, got {up!r}")
    return u


def up_of(source: str | None, up: str | None = None) -> str:
    """The up axis of a mesh: ``up`` if given, else y for OBJ/PLY/glTF files, z for
    ``builtin:`` meshes, arrays (no source) and anything else."""
    explicit = check(up)
    if explicit:
        return explicit
    text = str(source or "")
    if not text or text.startswith("builtin:"):
        return "z"
    return "y" if PurePath(text.partition("?")[0]).suffix.lower() in Y_UP_SUFFIXES else "z"


def to_z_up(up: str) -> np.ndarray:
    """(3, 3) rotation R with R @ up_axis = +z; points rotate as ``points @ R.T``."""
    return _TO_Z[check(up) or "z"].copy()


def gltf_rotation(up: str) -> list[float] | None:
    """The glTF root rotation (quaternion x y z w) taking ``up`` to +y; None for y."""
    q = _TO_Y_QUAT[check(up) or "z"]
    return None if q is None else list(q)
