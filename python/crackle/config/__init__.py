"""Layer 2: a run's configuration: parameters (specs from the core), presets, schema checks."""
