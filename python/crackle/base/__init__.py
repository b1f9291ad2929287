"""Layer 0: errors, atomic files, geometry helpers, "did you mean" suggestions, progress bars,
work in threads beside the caller.
Imports nothing else of crackle."""
