"""Measures of crack networks for the look tests (directions, junctions, densities), computed
from a result's ``nodes`` and ``edges`` only."""

from collections import defaultdict

import numpy as np

from netstats import chains


def pieces(result, k: int = 4, select=None):
    """Crack polylines (between junctions, ends and outline nodes) cut into runs of k edges:
    (midpoints (n, 3), unit chord directions (n, 3), chord lengths (n,), iteration of the run's
    first edge (n,)). The chord of a few edges is the crack's direction; a single mesh edge zig-
    zags. ``select``: a boolean mask over the edges to keep first."""
    nodes = np.asarray(result["nodes"], dtype=np.float64)
    edges = np.asarray(result["edges"], dtype=np.int64)
    if select is not None:
        edges = edges[select]
    if len(edges) == 0:
        z = np.zeros((0, 3))
        return z, z, np.zeros(0), np.zeros(0, dtype=np.int64)
    it = {(int(a), int(b)): int(t) for a, b, _, t in edges}
    it.update({(b, a): t for (a, b), t in list(it.items())})
    outline = {int(o) for lp in result["outline"] for o in lp}
    mids, dirs, lens, iters = [], [], [], []
    for path in chains(edges, outline):
        for s in range(0, len(path) - 1, k):
            seg = path[s:s + k + 1]
            if len(seg) < 2:
                continue
            a, b = nodes[seg[0]], nodes[seg[-1]]
            d = b - a
            n = np.linalg.norm(d)
            if n == 0:
                continue
            mids.append(0.5 * (a + b))
            dirs.append(d / n)
            lens.append(n)
            iters.append(it[(seg[0], seg[1])])
    return np.array(mids), np.array(dirs), np.array(lens), np.array(iters)


def weighted_abs_cos(dirs, lens, axis):
    """Length-weighted mean |cos| between the pieces and a direction (per piece or one)."""
    axis = np.asarray(axis, dtype=np.float64)
    if axis.ndim == 1:
        axis = np.broadcast_to(axis / np.linalg.norm(axis), dirs.shape)
    c = np.abs(np.einsum("ij,ij->i", dirs, axis))
    return float(np.sum(c * lens) / np.sum(lens))


def radial_cos(mids, dirs, center=(0.0, 0.0, 0.0)):
    """|cos| between each piece and the direction from ``center`` to its midpoint (in the plane)."""
    r = mids - np.asarray(center)[None, :]
    r[:, 2] = 0.0
    r /= np.maximum(np.linalg.norm(r, axis=1, keepdims=True), 1e-300)
    return np.abs(np.einsum("ij,ij->i", dirs, r))


def node_degrees(edges):
    deg = defaultdict(int)
    for a, b in np.asarray(edges)[:, :2]:
        deg[int(a)] += 1
        deg[int(b)] += 1
    return deg


def length_by(result, weight_fn):
    """Sum of crack edge lengths, split by a function of the edge midpoints (returns the array
    of weights per edge times length)."""
    nodes = np.asarray(result["nodes"], dtype=np.float64)
    e = np.asarray(result["edges"], dtype=np.int64)
    a, b = nodes[e[:, 0]], nodes[e[:, 1]]
    return np.linalg.norm(b - a, axis=1), 0.5 * (a + b)
