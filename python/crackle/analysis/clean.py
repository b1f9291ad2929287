"""How clean a pattern and its meshes are (issue 12): doubled cracks, the outline band, and
degenerate faces. ``crackle analyze`` reports these under ``clean``.

Definitions (lengths in the network's own units; h = the median crack-edge length):

* **Doubled-crack share**: the share of crack length (raw edges) that has another crack edge
  within ``DOUBLED_EDGES`` (2) h of its midpoint, running within ``DOUBLED_DEG`` (15 deg) of its
  direction, and not connected to it through the network within ``DOUBLED_HOPS`` (4) edges. An
  edge's direction is the chord of its crack over ``DIR_HOPS`` (2) edges to each side (stopping
  at junctions and ends): the mesh-scale zig-zag says nothing about where a crack runs. Two
  lines that a crack photograph shows as one doubled line count; a crack meeting another at a T
  does not (they are connected), nor does a crack and its own continuation.
* **Outline band** (planar networks with an outline): the crack length per area within
  ``BAND_FRACTION`` (4%) of the side (the square root of the area) from the outline, over the
  crack length per area inside it. 1 means a patch looks at its edge as it does inside (a piece
  cut from a larger flat); a held outline's fringe of short cracks reads 2 or more.
* **Crossings as they look**: junctions (degree 3 or more, off the outline) closer together than
  ``CLUSTER_EDGES`` (0.5) h read as one node in a picture; ``crossings.share`` is the share of such
  clusters with four branches or more (a true X, or two T junctions facing each other across a
  crack a fraction of an edge apart), of all clusters. The network's own X fraction counts only
  nodes of degree 4 or more.
* **Degenerate faces** of a mesh: faces with area at most ``DEGENERATE_AREA`` (1e-10) x the
  median face area and edges at most ``DEGENERATE_EDGE`` (1e-6) x the median edge
  (``crackle.base.geometry.degenerate_counts``, the core's ``Mesh::validate`` rule), counted in
  every PLY of an output folder.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from crackle.base.geometry import degenerate_counts

DOUBLED_EDGES = 2.0
DOUBLED_DEG = 15.0
DOUBLED_HOPS = 4
DIR_HOPS = 2
BAND_FRACTION = 0.04
CLUSTER_EDGES = 0.5


def _arrays(net: Any):
    """(pos (N, 3), edges (E, 2) unique, loops [(k, 3)], area or None, planar) of a network: the
    analysis's validated network (``network._Net``) or a cracks.json-like dict."""
    if isinstance(net, Mapping):
        pos = np.asarray(net.get("nodes") or np.zeros((0, 3)), dtype=np.float64).reshape(-1, 3)
        e = np.asarray(net.get("edges") or np.zeros((0, 2)), dtype=np.int64)
        e = e.reshape(-1, e.shape[1] if e.ndim == 2 and e.shape[1] else 2)[:, :2]
        e = np.unique(np.sort(e[e[:, 0] != e[:, 1]], axis=1), axis=0)
        loops = [np.asarray(lp, dtype=np.float64).reshape(-1, 3) for lp in net.get("outline") or []]
        area = net.get("area")
        z = np.vstack([pos] + loops)[:, 2] if len(pos) or loops else np.zeros(1)
        planar = bool(np.ptp(z) <= 1e-9 * max(1.0, float(np.ptp(np.vstack([pos] + loops)))) if len(z) else True)
        return pos, e, loops, (float(area) if area else None), planar
    return net.pos, net.edges, net.loops, net.area, net.planar


def _edge_directions(pos: np.ndarray, edges: np.ndarray, hops: int) -> np.ndarray:
    """Unit direction of each edge: the chord from `hops` nodes behind its tail to `hops` nodes
    past its head along its crack (walking through degree-2 nodes only)."""
    n = len(pos)
    deg = np.bincount(edges.ravel(), minlength=n)
    # for degree-2 nodes, their two neighbours
    nb = -np.ones((n, 2), np.int64)
    fill = np.zeros(n, np.int64)
    for a, b in edges.tolist():
        for u, w in ((a, b), (b, a)):
            if fill[u] < 2:
                nb[u, fill[u]] = w
            fill[u] += 1

    def walk(frm: np.ndarray, at: np.ndarray) -> np.ndarray:
        """`hops` steps from `at` away from `frm` through degree-2 nodes (stops at the others)."""
        cur, prev = at.copy(), frm.copy()
        for _ in range(hops):
            go = deg[cur] == 2
            nxt = np.where(nb[cur, 0] == prev, nb[cur, 1], nb[cur, 0])
            prev = np.where(go, cur, prev)
            cur = np.where(go, nxt, cur)
        return cur

    tail = walk(edges[:, 1], edges[:, 0])
    head = walk(edges[:, 0], edges[:, 1])
    d = pos[head] - pos[tail]
    ln = np.linalg.norm(d, axis=1, keepdims=True)
    return d / np.where(ln > 0, ln, 1.0)


def _within_hops(n: int, edges: np.ndarray, hops: int):
    """Sparse boolean matrix: node pairs joined by a network path of at most `hops` edges."""
    from scipy.sparse import csr_matrix, identity

    A = csr_matrix((np.ones(2 * len(edges)), (np.r_[edges[:, 0], edges[:, 1]], np.r_[edges[:, 1], edges[:, 0]])),
                   shape=(n, n))
    step = (A + identity(n, format="csr")).astype(bool).astype(np.int8)
    R = step
    for _ in range(hops - 1):
        R = (R @ step).astype(bool).astype(np.int8)
    return R.tocsr()


def _point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def doubled_share(net: Any, within: float = DOUBLED_EDGES, angle_deg: float = DOUBLED_DEG,
                  hops: int = DOUBLED_HOPS) -> dict[str, Any]:
    """{share, length, h}: the share of crack length running beside another crack it does not
    meet (module docstring)."""
    from scipy.spatial import cKDTree

    pos, edges, _, _, _ = _arrays(net)
    out = {"share": None, "length": 0.0, "h": None}
    if len(edges) < 2:
        return out
    a, b = pos[edges[:, 0]], pos[edges[:, 1]]
    el = np.linalg.norm(b - a, axis=1)
    h = float(np.median(el))
    out["h"] = h
    if not h > 0:
        return out
    mid = 0.5 * (a + b)
    d = _edge_directions(pos, edges, DIR_HOPS)
    r = within * h
    tree = cKDTree(mid)
    pairs = tree.query_pairs(r + 0.5 * float(el.max()), output_type="ndarray")
    if not len(pairs):
        out["share"] = 0.0
        return out
    i, j = np.r_[pairs[:, 0], pairs[:, 1]], np.r_[pairs[:, 1], pairs[:, 0]]
    near = _point_segment(mid[i], a[j], b[j]) <= r
    parallel = np.abs(np.einsum("ij,ij->i", d[i], d[j])) >= math.cos(math.radians(angle_deg))
    sel = near & parallel
    i, j = i[sel], j[sel]
    if len(i):
        R = _within_hops(len(pos), edges, hops)
        ei, ej = edges[i], edges[j]
        joined = np.zeros(len(i), bool)
        for s in (0, 1):
            for t in (0, 1):
                joined |= np.asarray(R[ei[:, s], ej[:, t]]).ravel() > 0
        i = i[~joined]
    doubled = np.zeros(len(edges), bool)
    doubled[i] = True
    out["length"] = float(el[doubled].sum())
    out["share"] = float(el[doubled].sum() / el.sum()) if el.sum() > 0 else None
    return out


def outline_band(net: Any, fraction: float = BAND_FRACTION) -> dict[str, Any]:
    """{ratio, band_density, inside_density, width}: crack length per area within `fraction` of
    the side from the outline against the inside's (planar networks with an outline)."""
    out = {"ratio": None, "band_density": None, "inside_density": None, "width": None}
    pos, edges, loops, area, planar = _arrays(net)
    loops = [lp for lp in loops if len(lp) >= 3]
    if not planar or not loops or not len(edges):
        return out
    import shapely

    domain = None
    for lp in loops:
        pg = shapely.make_valid(shapely.Polygon(lp[:, :2]))
        domain = pg if domain is None else shapely.symmetric_difference(domain, pg)
    A = float(domain.area)
    if not A > 0:
        return out
    w = fraction * math.sqrt(A)
    inner = domain.buffer(-w)
    band = shapely.difference(domain, inner)
    lines = shapely.multilinestrings(np.stack([pos[edges[:, 0], :2], pos[edges[:, 1], :2]], axis=1))
    total = float(shapely.length(lines))
    in_band = float(shapely.length(shapely.intersection(lines, band)))
    a_band, a_in = float(band.area), float(inner.area)
    if not (a_band > 0 and a_in > 0):
        return out
    bd, idn = in_band / a_band, (total - in_band) / a_in
    out.update(width=w, band_density=bd, inside_density=idn, ratio=(bd / idn if idn > 0 else None))
    return out


def crossings(net: Any, within: float = CLUSTER_EDGES) -> dict[str, Any]:
    """{share, clusters, x}: junction clusters closer than `within` h, and the share of them with
    four branches or more (module docstring)."""
    from scipy.spatial import cKDTree

    pos, edges, loops, _, _ = _arrays(net)
    out = {"share": None, "clusters": 0, "x": 0}
    if not len(edges):
        return out
    n = len(pos)
    deg = np.bincount(edges.ravel(), minlength=n)
    h = float(np.median(np.linalg.norm(pos[edges[:, 0]] - pos[edges[:, 1]], axis=1)))
    J = np.flatnonzero(deg >= 3)
    if loops and len(J):  # junctions with the outline are not crossings
        from shapely import LineString, Point  # noqa: F401
        import shapely

        ring = shapely.MultiLineString([np.vstack([lp[:, :2], lp[:1, :2]]) for lp in loops if len(lp) >= 2])
        on = shapely.dwithin(shapely.points(pos[J, :2]), ring, 1e-3 * h)
        J = J[~on]
    if not len(J):
        out["share"] = 0.0
        return out
    parent = np.arange(len(J))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in cKDTree(pos[J]).query_pairs(within * h):
        parent[find(a)] = find(b)
    roots = np.array([find(i) for i in range(len(J))])
    inside = {(int(a), int(b)) for a, b in edges.tolist()}
    branches = {}
    members = {}
    for i, r in enumerate(roots):
        members.setdefault(r, []).append(int(J[i]))
    x = 0
    for r, m in members.items():
        ms = set(m)
        links = sum(1 for a, b in inside if a in ms and b in ms)
        if int(deg[m].sum()) - 2 * links >= 4:
            x += 1
        branches[r] = None
    out.update(clusters=len(members), x=x, share=x / len(members))
    return out


def network_measures(net: Any) -> dict[str, Any]:
    """The network's clean measures: doubled cracks and the outline band."""
    return {"doubled": doubled_share(net), "outline_band": outline_band(net), "crossings": crossings(net),
            "params": {"doubled_within_h": DOUBLED_EDGES, "doubled_angle_deg": DOUBLED_DEG,
                       "doubled_hops": DOUBLED_HOPS, "direction_hops": DIR_HOPS, "band_fraction": BAND_FRACTION,
                       "cluster_within_h": CLUSTER_EDGES}}


def mesh_measures(vertices: np.ndarray, faces: np.ndarray) -> dict[str, Any]:
    """Degenerate faces and vanishing edges of one mesh (``degenerate_counts``)."""
    return degenerate_counts(vertices, faces)


def folder_meshes(folder: str | Path) -> dict[str, dict[str, Any]]:
    """{file name: degenerate counts} for every PLY of an output folder."""
    from crackle.outputs.ply import read_ply

    out = {}
    for p in sorted(Path(folder).glob("*.ply")):
        try:
            data = read_ply(p)
            v = data["vertex"]
            V = np.column_stack([v["x"], v["y"], v["z"]]).astype(np.float64)
            F = np.asarray(data["face"]["vertex_indices"], dtype=np.int64).reshape(-1, 3)
        except Exception:  # not a mesh crackle wrote: left out
            continue
        out[p.name] = mesh_measures(V, F)
    return out


def measures(geom: Mapping[str, Any] | None, source: Any = None) -> dict[str, Any] | None:
    """What ``crackle analyze`` reports under ``clean``: the network measures of an analysed
    network (``geom`` from ``network.measure``) and, for an output folder, its meshes'."""
    if geom is None or geom.get("net") is None:
        return None
    out = network_measures(geom["net"])
    if isinstance(source, (str, Path)):
        p = Path(source)
        folder = p if p.is_dir() else (p.parent if p.name == "cracks.json" else None)
        if folder is not None:
            meshes = folder_meshes(folder)
            if meshes:
                out["meshes"] = meshes
                out["degenerate_faces"] = int(sum(m["faces"] for m in meshes.values()))
                out["vanishing_edges"] = int(sum(m["edges"] for m in meshes.values()))
    return out
