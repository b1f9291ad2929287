"""Type stub for the Rust extension `crackle._core` (crates/crackle-py).

This is the contract between the Rust core and the Python package. All arrays are numpy.
Errors raised by the core are `crackle.base.errors` classes: `MeshError`, `ParamError`,
`InputError` (all `CrackleError`, a `ValueError`) for bad input and `SimulationError` (also a
`RuntimeError`) for a run that went numerically wrong; the message names the problem.
"""

from typing import Callable, Optional, TypedDict

import numpy as np
import numpy.typing as npt

__version__: str

class ParamSpec(TypedDict):
    name: str  # e.g. "toughness"
    symbol: str  # e.g. "τ"
    default: float  # integer-valued params carry an integral float
    kind: str  # "float" | "int"
    equation: str  # e.g. "5.2" ("" where none)
    doc: str  # one line

def param_specs() -> list[ParamSpec]:
    """Every simulation parameter (Table 8.1 and crackle's extras), in a stable order."""

def triad_bandwidth(n: int = 1 << 24, reps: int = 5, threads: int = 0) -> float:
    """STREAM-like triad a = b + s·c over n doubles, best of reps: GB/s (24 bytes/element)."""

def segment_distances(points: npt.NDArray[np.float64], a: npt.NDArray[np.float64], b: npt.NDArray[np.float64],
                      cap: float) -> npt.NDArray[np.float64]:
    """Distance from each (n, 3) point to the nearest segment a[i]-b[i], at most cap (exact)."""
    ...


def trace_segments(vertices: npt.NDArray[np.float64], faces: npt.NDArray[np.uint32],
                   segments: npt.NDArray[np.uint32], guide_points: Optional[npt.NDArray[np.float64]] = None,
                   guide_offsets: Optional[npt.NDArray[np.int64]] = None) -> list[npt.NDArray[np.uint32]]:
    """For each segment (a, b) of vertex ids, the vertex path a → b along mesh edges that stays
    closest to its guide polyline (guide_points[guide_offsets[k]:guide_offsets[k+1]]; none: the
    straight segment); later paths do not touch earlier ones except at their ends, outline
    edges are never used (crackle_core::mesh::trace). Empty where b cannot be reached."""

#: bytes the relaxation kernel must move per triangle-step (the bench's byte model)
RELAX_BYTES_PER_TRI_STEP: float
#: the mean edge length of the mesh in simulation units (the core scales every mesh to it)
MEAN_EDGE: float
#: the most joint sets one run can hold (the top level and MAX_SETS - 1 [[sets]])
MAX_SETS: int

class MeshReport(TypedDict):
    vertices_in: int
    faces_in: int
    merged_vertices: int  # exact duplicates merged
    unreferenced_removed: int  # vertices no face uses, dropped
    vertices: int
    faces: int
    boundary_loops: int
    min_angle_deg: float
    mean_edge: float

def check_mesh(vertices: npt.NDArray[np.float64], faces: npt.NDArray[np.int64]) -> MeshReport:
    """Validate a triangle soup as the core would; raises ValueError naming the first
    offending element (non-manifold edge/vertex, zero-area triangle, NaN/inf, bad index)."""

class Result(TypedDict):
    # the cracked surface, in INPUT units
    vertices: npt.NDArray[np.float64]  # (V, 3)
    faces: npt.NDArray[np.uint32]  # (F, 3), counter-clockwise as input
    origin: npt.NDArray[np.uint32]  # (V,) node id of each vertex copy
    face_stress: npt.NDArray[np.float64]  # (F, 6) world-space sxx sxy sxz syy syz szz
    crack_sides: npt.NDArray[np.uint32]  # (S, 4) vertex1 vertex2 set iteration: one row per side
    #                                      (set: the lowest joint set that cracked the edge)
    side_sets: npt.NDArray[np.uint32]  # (S,) bitmask of the joint sets that cracked each side's edge
    # the crack network, one node per origin, in INPUT units
    nodes: npt.NDArray[np.float64]  # (N, 3)
    normals: npt.NDArray[np.float64]  # (N, 3) unit normals per node
    edges: npt.NDArray[np.uint32]  # (E, 4) node_i node_j set iteration (between the sets of a
    #                                multi-set run this includes earlier sets' merged edges)
    edge_sets: npt.NDArray[np.uint32]  # (E,) bitmask of the joint sets that cracked each edge (§7)
    tips: npt.NDArray[np.uint32]  # node ids of crack tips inside the surface
    outline: list[npt.NDArray[np.uint32]]  # the surface's own boundary loops, as node ids
    displacement: npt.NDArray[np.float64]  # (V, 3) accumulated relaxation displacement D (6.2)
    area: float  # surface area, input units
    scale: float  # simulation units per input unit
    counts: dict[str, int]  # triangles_in, triangles_out, vertices_out, crack_edges, crack_events,
    #                         noops, iterations, joint_sets, tips, relax_tri_steps
    seconds: dict[str, float]  # setup, relax, separation, crack, total (the core's phases)
    stability_dt: float  # estimated stability limit 2/lambda_max of the relaxation (sim units)

class Simulation:
    def __init__(
        self,
        vertices: npt.NDArray[np.float64],
        faces: npt.NDArray[np.int64],
        params: dict[str, float],
        seed: int = 0,
        fixed: Optional[npt.NDArray[np.bool_]] = None,
        threads: int = 0,
        sep_scale: Optional[npt.NDArray[np.float64]] = None,
        period: Optional[tuple[float, float]] = None,
    ) -> None:
        """Validates the mesh and params (ValueError otherwise), scales the mesh so its mean
        edge is 0.75 (simulation units), initialises the stress field. threads=0: all cores.
        fixed: per-vertex fixed nodes (§4.1); sep_scale: per-vertex separation-tensor scale
        s_n ≥ 0 (§4.2.4; 1 by default). period (Px, Py): a periodic domain (flat torus, base
        cell centred on the origin) given as an unwrapped soup (every face whole; vertices
        equal modulo the periods are one node, like duplicates). Its result() is
        unwrapped (one vertex per vertex and translation), has an empty outline, "period" and
        "edge_offsets" (per edge, the translation in periods of its second node)."""
    @property
    def iteration(self) -> int: ...
    @property
    def done(self) -> bool: ...
    @property
    def warnings(self) -> list[str]: ...  # e.g. relax_rate above the stability limit
    def step(self) -> bool:
        """One iteration (crack up to eta nodes, relax R steps, per-iteration updates).
        Returns False once the run is over (N_T reached or early stop)."""
    def run(self, callback: Optional[Callable[[int, int], None]] = None) -> None:
        """Steps until done; callback(iteration, total_iterations) after each iteration."""
    hold_open: bool  # while True the run does not stop early (a stage is still to come)
    def set_params(self, params: dict[str, float]) -> None:
        """Overrides parameters between iterations, keeping the state (stages, Fig. 4.16)."""
    @property
    def n_faces(self) -> int: ...
    @property
    def n_vertices(self) -> int: ...
    def add_stress(self, tensors: npt.NDArray[np.float64]) -> None:
        """σ_f += Eᵀ T_f E for world-space symmetric tensors T, shape (n_faces, 6) in the order
        xx xy xz yy yz zz: how every heuristic (§4.2) enters. Faces are the *current* ones
        (cracks split faces; query face_frames() first)."""
    def scale_stress(self, factors: npt.NDArray[np.float64]) -> None:
        """σ_f *= k_f per current face (stages: 0 reinitialises, < 1 reduces)."""
    def set_fixed(self, mask: npt.NDArray[np.bool_]) -> None: ...  # per current vertex
    def set_sep_scale(self, scale: npt.NDArray[np.float64]) -> None: ...  # per current vertex
    def face_frames(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """(centroids, unit normals) of the current faces, input units."""
    def vertex_positions(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.uint32]]:
        """(positions in input units, origin) of the current vertices."""
    def finish(self, max_rounds: int = 1000) -> int:
        """Finishing (§6.4): every crack tip, and every intersection whose two crack edges meet
        below finish_angle (θ_f), continues (τ bypassed, relaxation on) in its last direction, or
        towards a crack or the outline within relief_radius ahead, until it ends on a crack or
        the boundary; returns the rounds taken."""
    # joint sets (thesis §7; crackle.joints drives them)
    @property
    def set(self) -> int: ...  # the joint set now running (0 for single-set runs)
    def merge_sets(self) -> dict[str, int]:
        """Merges every open crack (§7.3): crack edges become interior edges annotated with
        their set, vertex copies of one origin are joined, each corner keeps its copy's
        displacement. Returns {"edges": merged edges, "vertices_joined": copies removed}."""
    def begin_set(self, params: Optional[dict[str, float]] = None) -> None:
        """Starts the next joint set (§7.1 step 4) with these parameters (over the defaults):
        stress and residuals zero, the set's initial shrinkage applied; the set runs its own
        `iterations`. Heuristics are added after it (add_stress)."""
    def reopen_sets(self) -> dict[str, float]:
        """Re-opens the merged sets' edges (§7.4) and adds the saved per-corner displacement to
        each vertex copy. Returns {"edges", "shared", "copies", "corner_spread"}."""
    def carry_cracks(self, pairs: npt.NDArray[np.uint32], masks: npt.NDArray[np.uint32],
                     iterations: npt.NDArray[np.uint32]) -> int:
        """Cuts the edges `pairs` (k, 2) of current vertex ids as cracks, each with its joint-set
        bitmask and iteration (a network carried from a proxy run); outline edges are skipped.
        Returns the number of edges cut."""
    def result(self) -> Result: ...
    def validate(self) -> None:
        """Full topology check of the current mesh; raises RuntimeError naming the problem."""
