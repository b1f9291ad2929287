"""crackle: surface crack patterns on triangle meshes (Iben 2007, *Generating Surface Crack Patterns*)."""

__version__ = "0.1.0"
