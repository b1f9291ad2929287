"""Layer 5: the public facade: ``crackle.Simulation`` and ``crackle.Result``, which tie the
simulation (layer 3) to the output writer (layer 4)."""
