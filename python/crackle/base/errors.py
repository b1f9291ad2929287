"""crackle's one error family. Every error a user can cause is a `CrackleError` (a
`ValueError`) whose message names the problem and what to do; the Rust core raises the same
classes through the bindings."""


class CrackleError(ValueError):
    """Base of every error crackle reports for bad input."""


class MeshError(CrackleError):
    """A mesh that cannot be read, repaired or simulated."""


class ParamError(CrackleError):
    """An unknown parameter, a value out of range, a bad preset or parameter file."""


class InputError(CrackleError):
    """A bad file or argument other than a mesh or a parameter (images, result folders, arrays)."""


class AnalyzeError(InputError):
    """Input that `crackle analyze` cannot measure."""


class SimulationError(CrackleError, RuntimeError):
    """A run that cannot go on (a numerical failure, a broken mesh invariant)."""
