"""crackle: surface crack patterns on triangle meshes (Iben 2007, *Generating Surface Crack Patterns*).

    import crackle
    sim = crackle.Simulation("builtin:plane?triangles=2000", crackle.presets.load("mud"), seed=1)
    sim.run(); sim.result().save("out")
"""

import os as _os

# numpy's OpenBLAS threads spin after each call and steal the cores the Rust core's threads
# need (measured: ~6% of a mud run's samples in blas_thread_server); crackle's numpy work is
# light. Effective only if numpy is not imported yet; an explicit setting wins.
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__version__ = "0.1.0"


from crackle.base.errors import CrackleError  # noqa: E402  (one error family, core errors included)


__all__ = ["CrackleError", "Simulation", "Result", "load", "presets", "meshes", "params", "__version__"]


def __getattr__(name):  # lazy: `import crackle` works before the Rust extension is built
    import importlib

    if name in ("Simulation", "Result"):
        from crackle import simulation

        return getattr(simulation, name)
    if name == "load":
        from crackle.io import load

        return load
    if name in ("presets", "meshes", "params", "io", "crackmap", "simulation", "cli", "analyze", "_core",
                "heuristics", "joints", "post", "render", "textures", "animation", "export", "bench",
                "gallery", "selection", "repair", "looks"):
        return importlib.import_module(f"crackle.{name}")
    raise AttributeError(f"module 'crackle' has no attribute {name!r}")
