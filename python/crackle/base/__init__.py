"""Layer 0: errors, atomic files, geometry helpers, "did you mean" suggestions, progress bars.
Imports nothing else of crackle."""
