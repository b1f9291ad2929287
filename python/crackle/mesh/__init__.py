"""Layer 1: the Mesh type, built-in meshes, reading mesh files, repair and remeshing, and
the input surface (curvature, point location)."""

from crackle.mesh import meshes as _meshes
from crackle.mesh import tile as _tile

# builtin:tile lives in its own module (it imports meshes); registered here so that
# meshes.from_spec knows it without an import circle.
_meshes.BUILTINS.setdefault("tile", _tile.tile)
