"""Layer 3: the simulation machinery around the core: stress heuristics, the driver and its
stages, joint sets, selections, frame recording."""
