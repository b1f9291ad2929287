"""crackle: surface crack patterns on triangle meshes (Iben 2007, *Generating Surface Crack Patterns*).

    import crackle
    sim = crackle.Simulation("builtin:plane?triangles=2000", crackle.presets.load("mud"), seed=1)
    sim.run(); sim.result().save("out")

The package is layered; a folder imports only from the folders below it:

    base/ (0)  mesh/ (1)  config/ (2)  sim/ (3)  outputs/ (4)  analysis/, api/ (5)  cli/ (6)

The short names below (``crackle.presets``, ``crackle.post`` ...) are lazy aliases of the modules'
homes in those folders.
"""

import os as _os

# numpy's OpenBLAS threads spin after each call and steal the cores the Rust core's threads
# need (measured: ~6% of a mud run's samples in blas_thread_server); crackle's numpy work is
# light. Effective only if numpy is not imported yet; an explicit setting wins.
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from crackle.base.errors import CrackleError  # noqa: E402  (one error family, core errors included)
from crackle.base.memory import fix_mmap_threshold as _fix_mmap_threshold  # noqa: E402
from crackle.base.version import __version__  # noqa: E402

# freed large arrays go back to the system instead of staying resident (crackle.base.memory)
_fix_mmap_threshold()

#: short name -> the module's home
MODULES = {
    "presets": "crackle.config.presets",
    "params": "crackle.config.params",
    "meshes": "crackle.mesh.meshes",
    "repair": "crackle.mesh.repair",
    "io": "crackle.outputs.folder",
    "crackmap": "crackle.outputs.crackmap",
    "post": "crackle.outputs.post",
    "render": "crackle.outputs.render",
    "textures": "crackle.outputs.textures",
    "animation": "crackle.outputs.animation",
    "export": "crackle.outputs.export",
    "looks": "crackle.outputs.looks",
    "heuristics": "crackle.sim.stress",
    "joints": "crackle.sim.joints",
    "selection": "crackle.sim.selection",
    "simulation": "crackle.api.simulation",
    "analyze": "crackle.analysis.network",
    "analyze_image": "crackle.analysis.image",
    "cli": "crackle.cli.main",
    "bench": "crackle.cli.bench",
    "gallery": "crackle.cli.gallery",
    "_core": "crackle._core",
}

__all__ = ["CrackleError", "Simulation", "Result", "preview", "load", "presets", "meshes", "params", "__version__"]


def __getattr__(name):  # lazy: `import crackle` works before the Rust extension is built
    import importlib

    if name in ("Simulation", "Result", "preview"):
        return getattr(importlib.import_module("crackle.api.simulation"), name)
    if name == "load":
        return importlib.import_module("crackle.mesh.read").load
    if name in MODULES:
        return importlib.import_module(MODULES[name])
    raise AttributeError(f"module 'crackle' has no attribute {name!r}")
