"""The bottom layer: errors, atomic files, geometry helpers, suggestions, progress.
Imports nothing else of crackle."""
