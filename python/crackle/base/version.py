"""The package version (written into params.toml and the exports)."""

__version__ = "0.1.0"
