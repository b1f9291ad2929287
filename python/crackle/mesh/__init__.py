"""Layer 1: the Mesh type, built-in meshes, reading mesh files, repair and remeshing, and
the input surface (curvature, point location)."""
