"""Crack-pattern statistics (`crackle analyze`, `crackle compare`).

The thesis judged realism by eye against photographs; these are the numbers physicists and
geologists use for real crack networks, computed by one code path for a simulated pattern
(`cracks.json` or a result dict with its keys) and for a photograph (which
`crackle.analyze_image` first turns into a network of the same form).

Definitions (the parameters used are echoed in the result's `params`):

* Directions at a node are measured in its tangent plane (the node normal), from the node to the
  centroid of the segment's points within arc length `dir_len`, never further than the segment's
  other end: a crack is jagged at the mesh (or pixel) scale, and its first edge says little about
  its direction. `dir_len` defaults to `DIR_SPACING` (0.3) x the network's own spacing (2 area /
  crack length, below), at least `DIR_RES` (2) x its resolution (a mesh's median edge length, a
  picture's crack width): the same length, relative to the pattern, on a mesh and on its
  photograph (docs/junctions.md). On images the directions start at arc `dir_skip` = the crack
  width from the node (the skeleton's junction blob), the node itself is first moved onto its
  branches' meeting point (`crackle.analysis.image._refine_junctions`), a branch's direction is
  the principal axis of its points past the blob (`_Paths.directions`), and a short piece between
  two junctions takes the direction of the branch continuing it (`_continue_links`): the node
  stays uncertain by about a crack width, and these do not depend on where it is.
* Nodes of degree 2 are interior points of segments, not junctions. A node on the outline (within
  `border_tol`) is a **border junction** whatever its degree: a crack ending on the surface's
  boundary makes a junction with the boundary, not a free end; border junctions are reported apart
  (`junctions.border`) and left out of the T/Y/X fractions and the angle histogram (the outline is
  not a crack). Free ends are degree-1 nodes not on the outline.
* T: degree 3 with one angle >= `t_angle` (160 deg); Y: degree 3, all angles < 160; X: degree >= 4.
* Segments run between junctions, free ends and border junctions. Their lengths are measured on
  the polyline simplified (Douglas-Peucker) with the resolution as tolerance (one edge length;
  on images 0.8 crack widths, at least 1.6 px), so zig-zag at the mesh scale and the pixel staircase do not count as crack length
  while real bends do (`segments.length_raw_total` keeps the unsimplified length); tortuosity =
  that length over the chord (closed loops are left out).
* Cells (planar inputs only; the network is in the plane z = const): the faces that the network
  plus the outline cut the domain into (shapely polygonize). Cells touching the outline are
  reported apart under `cells.border`. A corner is a place where a cell's outline turns by more
  than `corner_turn` (20 deg), measured at junctions, border junctions and outline vertices with
  the same `dir_len` rule; so a T-junction is a corner of two of its three cells only, and bends
  inside a segment are not corners. On images the turn is between the principal axes of the
  ring's points from `dir_skip` to `dir_skip + dir_len` on either side (`_ring_corners`), as a
  picture's branch directions are. `corners_mean` leaves out the cells smaller than
  (`dir_len` / 2)^2 (`cells.small`: their whole ring is within `dir_len` of a corner, so their
  turns are not measured). Non-planar inputs get `cells` values of None.
* Orientation: length-weighted <cos 2 theta> of the simplified pieces against `axis` (or, when
  none is given, the principal axis of the pieces' orientation tensor); +1 all along the axis,
  -1 all across, 0 isotropic. Radial alignment is the same against the direction from `center`
  (default: the centre of the outline's bounding box): +1 radial cracks, -1 concentric ones.
* crack_length_per_area = total (simplified) crack length / surface area; spacing_mean =
  2 area / length, which is the side of a square grid and the width across flats of a honeycomb
  with that crack density (the outline is not counted as crack).
"""

import json
import math
from pathlib import Path
from typing import Optional

from collections.abc import Mapping

import numpy as np

from crackle.analysis.image import ImageError, image_network
from crackle.base.errors import AnalyzeError
from crackle.base.geometry import is_flat_in_z, tangent_basis
from crackle.outputs.records import cracks_dict

T_ANGLE_DEG = 160.0
CORNER_TURN_DEG = 20.0
DIR_EDGES = 5.0  # direction length in resolutions where a network has no spacing (no area)
DIR_SPACING = 0.3  # direction length / spacing
DIR_RES = 2.0  # ... at least this many resolutions
LINK_TURN_DEG = 30.0  # the most a continuation may turn from a short piece's chord (_continue_links): a T's through crack is within 20 deg, a Y's branches some 60 deg off
AXIS_MIN = 4  # points past a picture's junction blob that give a branch its own axis (Paths.directions)
BIN_DEG = 10.0
AREA_BINS = np.arange(0.0, 3.01, 0.25)  # cell area / mean area; the last bin also takes larger cells

TYPE_NONE, TYPE_T, TYPE_Y, TYPE_X, TYPE_FREE, TYPE_BORDER = range(6)
TYPE_NAMES = {TYPE_T: "T", TYPE_Y: "Y", TYPE_X: "X", TYPE_FREE: "free end", TYPE_BORDER: "border"}


# ----------------------------------------------------------------------------- input


def parse_vector(v, name: str) -> Optional[np.ndarray]:
    """A 3-vector from None, a sequence or a "x,y,z" string (2 components get z = 0)."""
    if v is None:
        return None
    if isinstance(v, str):
        try:
            v = [float(c) for c in v.replace(" ", "").split(",") if c != ""]
        except ValueError:
            raise AnalyzeError(f"--{name} must be numbers like 1,0,0, got {v!r}") from None
    a = np.asarray(v, dtype=np.float64).ravel()
    if a.size == 2:
        a = np.append(a, 0.0)
    if a.size != 3 or not np.isfinite(a).all():
        raise AnalyzeError(f"{name} must have 2 or 3 finite components, got {v!r}")
    return a


class _Net:
    """A validated network: unique undirected edges, degrees, outline loops (all 3-D float)."""

    def __init__(self, cracks: dict):
        if not isinstance(cracks, dict):
            raise AnalyzeError("a network must be a dict with the cracks.json keys")
        if "nodes" not in cracks or "edges" not in cracks:
            raise AnalyzeError("cracks data needs 'nodes' and 'edges'")
        try:
            nodes = np.asarray(cracks["nodes"], dtype=np.float64)
            edges = np.asarray(cracks["edges"], dtype=np.float64)
        except (TypeError, ValueError):
            raise AnalyzeError("'nodes' and 'edges' must be numeric arrays") from None
        if nodes.size == 0:
            nodes = np.zeros((0, 3))
        if nodes.ndim != 2 or nodes.shape[1] not in (2, 3):
            raise AnalyzeError(f"'nodes' must be a list of [x, y, z], got shape {nodes.shape}")
        if nodes.shape[1] == 2:
            nodes = np.column_stack([nodes, np.zeros(len(nodes))])
        if not np.isfinite(nodes).all():
            raise AnalyzeError("'nodes' holds NaN or infinite coordinates")
        if edges.size == 0:
            edges = np.zeros((0, 2))
        if edges.ndim != 2 or edges.shape[1] < 2:
            raise AnalyzeError(f"'edges' must be a list of [i, j, set, iteration], got shape {edges.shape}")
        ij = edges[:, :2]
        if not np.isfinite(ij).all() or (ij != np.round(ij)).any():
            raise AnalyzeError("'edges' node ids must be integers")
        ij = ij.astype(np.int64)
        n = len(nodes)
        if len(ij) and (ij.min() < 0 or ij.max() >= n):
            raise AnalyzeError(f"'edges' refer to node ids outside 0..{n - 1}")
        a, b = ij.min(axis=1), ij.max(axis=1)
        keep = a != b
        key = np.unique(a[keep] * n + b[keep])
        self.edges = np.column_stack([key // max(n, 1), key % max(n, 1)]).astype(np.int64)
        self.pos = nodes
        self.n = n
        self.deg = np.bincount(self.edges.ravel(), minlength=n)

        normals = cracks.get("normals")
        self.normals = None
        if normals is not None:
            nr = np.asarray(normals, dtype=np.float64)
            if nr.shape == (n, 3) and np.isfinite(nr).all():
                ln = np.linalg.norm(nr, axis=1, keepdims=True)
                self.normals = np.where(ln > 1e-12, nr / np.where(ln > 1e-12, ln, 1.0), 0.0)

        loops = []
        for lp in cracks.get("outline") or []:
            arr = np.asarray(lp, dtype=np.float64)
            if arr.ndim != 2 or arr.shape[1] not in (2, 3) or not np.isfinite(arr).all():
                raise AnalyzeError("'outline' must be a list of loops, each a list of [x, y, z]")
            if arr.shape[1] == 2:
                arr = np.column_stack([arr, np.zeros(len(arr))])
            if len(arr) > 1 and np.allclose(arr[0], arr[-1]):
                arr = arr[:-1]
            if len(arr) >= 2:
                loops.append(arr)
        self.loops = loops
        area = cracks.get("area")
        self.area = float(area) if area is not None and np.isfinite(float(area)) and float(area) > 0 else None

        allp = np.vstack([nodes] + loops) if (n or loops) else np.zeros((1, 3))
        self.diag = float(np.linalg.norm(allp.max(axis=0) - allp.min(axis=0))) or 1.0
        self.planar = is_flat_in_z(allp)
        el = np.linalg.norm(nodes[self.edges[:, 0]] - nodes[self.edges[:, 1]], axis=1)
        self.h = float(np.median(el)) if len(el) else 0.0


def _on_loops(p: np.ndarray, loops: list, tol: float):
    """Which points lie within `tol` of the closed polylines (3-D), and where: (on, segment, t).

    `segment` indexes the loops' sides in order (loop after loop), t in [0, 1] along it. A KD-tree
    of short sub-segments keeps this fast for long outlines and many nodes.
    """
    from scipy.spatial import cKDTree

    on = np.zeros(len(p), bool)
    seg = np.full(len(p), -1, np.int64)
    tt = np.zeros(len(p))
    if not loops or not len(p):
        return on, seg, tt
    A = np.vstack(loops)
    B = np.vstack([np.roll(lp, -1, axis=0) for lp in loops])
    L = np.linalg.norm(B - A, axis=1)
    cap = 4.0 * max(float(np.median(L)), 1e-300)
    k = np.maximum(1, np.ceil(L / cap)).astype(np.int64)  # split long sides so the search radius stays small
    sid = np.repeat(np.arange(len(A)), k)
    kk = np.repeat(k, k)
    t0 = (np.arange(len(sid)) - np.repeat(np.cumsum(k) - k, k)) / kk
    a = A[sid] + (B[sid] - A[sid]) * t0[:, None]
    b = A[sid] + (B[sid] - A[sid]) * (t0 + 1.0 / kk)[:, None]
    r = 0.5 * float(np.linalg.norm(b - a, axis=1).max()) + tol
    tree = cKDTree(0.5 * (a + b))
    dmid, _ = tree.query(p)
    near = np.flatnonzero(dmid <= r)  # a point within tol of a piece is within r of its midpoint
    if not len(near):
        return on, seg, tt
    cand = tree.query_ball_point(p[near], r)
    cnt = np.fromiter((len(c) for c in cand), np.int64, len(near))
    pi = np.repeat(near, cnt)
    si = np.fromiter((j for c in cand for j in c), np.int64, int(cnt.sum()))
    ab = b[si] - a[si]
    t = np.clip(np.einsum("ij,ij->i", p[pi] - a[si], ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0, 1)
    d = np.linalg.norm(p[pi] - (a[si] + t[:, None] * ab), axis=1)
    order = np.lexsort((d, pi))
    first = np.concatenate([[True], pi[order][1:] != pi[order][:-1]])
    best = order[first]
    hit = d[best] <= tol
    q = pi[best][hit]
    on[q] = True
    seg[q] = sid[si[best][hit]]
    tt[q] = t0[si[best][hit]] + t[best][hit] / kk[si[best][hit]]
    return on, seg, tt


def _noded_loops(loops: list, pos: np.ndarray, seg: np.ndarray, t: np.ndarray, tol: float) -> list:
    """The outline loops with the border nodes put into them at their own coordinates.

    Nodes a simulation puts "on" the boundary are off it by rounding; without this the noding in
    polygonize would leave such cells open. A node within tol of a loop vertex replaces it.
    """
    out, o = [], 0
    for lp in loops:
        m = len(lp)
        V = [lp[i].copy() for i in range(m)]
        extra = [[] for _ in range(m)]
        sel = np.flatnonzero((seg >= o) & (seg < o + m))
        for v in sel[np.lexsort((t[sel], seg[sel]))]:
            s = int(seg[v]) - o
            side = float(np.linalg.norm(lp[(s + 1) % m] - lp[s]))
            if t[v] * side <= tol:
                V[s] = pos[v].copy()
            elif (1 - t[v]) * side <= tol:
                V[(s + 1) % m] = pos[v].copy()
            else:
                extra[s].append(pos[v])
        pts = []
        for i in range(m):
            pts.append(V[i])
            pts.extend(extra[i])
        out.append(np.asarray(pts))
        o += m
    return out


def _walk_segments(n: int, edges: np.ndarray, key: np.ndarray):
    """Chains of edges between key nodes (plus closed cycles without any key node), as node-id lists."""
    E = len(edges)
    if E == 0:
        return []
    src = np.concatenate([edges[:, 0], edges[:, 1]])
    dst = np.concatenate([edges[:, 1], edges[:, 0]])
    eid = np.concatenate([np.arange(E), np.arange(E)])
    order = np.argsort(src, kind="stable")
    nb = dst[order].tolist()
    ne = eid[order].tolist()
    ip = np.concatenate([[0], np.cumsum(np.bincount(src, minlength=n))]).tolist()
    keyl = key.tolist()
    used = bytearray(E)
    segs = []
    for v in np.flatnonzero(key).tolist():
        for k in range(ip[v], ip[v + 1]):
            ed = ne[k]
            if used[ed]:
                continue
            used[ed] = 1
            path = [v]
            w = nb[k]
            while True:
                path.append(w)
                if keyl[w]:
                    break
                a = ip[w]
                k2 = a + 1 if ne[a] == ed else a
                ed = ne[k2]
                if used[ed]:
                    break
                used[ed] = 1
                w = nb[k2]
            segs.append(path)
    # what is left are cycles through degree-2 nodes only
    for e0 in range(E):
        if used[e0]:
            continue
        used[e0] = 1
        u, w = int(edges[e0, 0]), int(edges[e0, 1])
        path = [u, w]
        ed = e0
        while w != u:
            a = ip[w]
            k2 = a + 1 if ne[a] == ed else a
            ed = ne[k2]
            if used[ed]:
                break
            used[ed] = 1
            w = nb[k2]
            path.append(w)
        segs.append(path)
    return segs


def _simplify(P: np.ndarray, offs: np.ndarray, eps: float) -> np.ndarray:
    """Douglas-Peucker on every polyline at once (3-D): which points to keep.

    Zig-zag at the mesh or pixel scale (deviation < eps) goes, real bends stay. All open ranges
    are split in one vectorised pass per level.
    """
    M = len(P)
    keep = np.zeros(M, bool)
    keep[offs[:-1]] = True
    keep[offs[1:] - 1] = True
    lo, hi = offs[:-1], offs[1:] - 1
    act = hi - lo >= 2
    lo, hi = lo[act], hi[act]
    while len(lo):
        cnt = hi - lo - 1
        rid = np.repeat(np.arange(len(lo)), cnt)
        idx = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt) + lo[rid] + 1
        a, ab = P[lo[rid]], P[hi[rid]] - P[lo[rid]]
        t = np.clip(np.einsum("ij,ij->i", P[idx] - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0, 1)
        d = np.linalg.norm(P[idx] - a - t[:, None] * ab, axis=1)
        order = np.lexsort((-d, rid))
        first = order[np.concatenate([[True], rid[order][1:] != rid[order][:-1]])]
        split = d[first] > eps
        k = idx[first][split]
        keep[k] = True
        lo2 = np.concatenate([lo[split], k])
        hi2 = np.concatenate([k, hi[split]])
        act = hi2 - lo2 >= 2
        lo, hi = lo2[act], hi2[act]
    return keep


class _Paths:
    """Segments as one concatenated point array, with the per-segment measures used everywhere:
    lengths on the polyline simplified with tolerance `tol` (the resolution), and, once
    :meth:`directions` has been called, each segment's direction at either end."""

    def __init__(self, segs, pos, tol):
        ns = np.array([len(s) for s in segs], dtype=np.int64)
        self.ns = ns
        self.offs = np.concatenate([[0], np.cumsum(ns)])
        self.flat = np.fromiter((v for s in segs for v in s), np.int64, int(ns.sum()))
        S, M = len(ns), len(self.flat)
        self.S = S
        ref = pos.mean(axis=0) if len(pos) else np.zeros(3)
        P = pos[self.flat] - ref
        self.P = P
        sid = np.repeat(np.arange(S), ns)
        self.sid = sid
        self.local = np.arange(M) - self.offs[sid]
        d = np.linalg.norm(P[1:] - P[:-1], axis=1)
        if S > 1:
            d[self.offs[1:-1] - 1] = 0.0
        C = np.concatenate([[0.0], np.cumsum(d)])
        first, last = self.offs[:-1], self.offs[1:] - 1
        self.arc = C - C[first][sid]
        total = C[last] - C[first]
        self.arc_back = total[sid] - self.arc
        self.start = self.flat[first]
        self.end = self.flat[last]
        self.raw_length = total
        # Douglas-Peucker with tolerance `tol`: the pieces carry length and orientation
        keep = _simplify(P, self.offs, tol)
        pi = np.flatnonzero(keep)
        same = sid[pi[1:]] == sid[pi[:-1]]
        i0, i1 = pi[:-1][same], pi[1:][same]
        self.piece_vec = P[i1] - P[i0]
        self.piece_len = np.linalg.norm(self.piece_vec, axis=1)
        self.piece_mid = 0.5 * (P[i0] + P[i1]) + ref
        self.piece_node = self.flat[i0]
        self.length = np.bincount(sid[i0], weights=self.piece_len, minlength=S)
        self.chord = np.linalg.norm(P[last] - P[first], axis=1)
        self.closed = self.start == self.end

    def directions(self, L: float, skip: float = 0.0):
        """Each segment's direction at its start and its end: from the node to the centroid of the
        segment's points at arc `skip` to `skip + L` from it (at least the one point after the
        node, or after the `skip` zone; never past the segment's other end).

        With a `skip` zone (a picture's junction blob) the node itself is uncertain by about that
        much, and 8 px off the line at 30 px turns a branch by 15 deg: where at least `AXIS_MIN`
        points lie in the range, the direction is their principal axis (oriented away from the
        node), which does not depend on where the node is."""
        P, sid, local, ns, S = self.P, self.sid, self.local, self.ns, self.S
        first, last = self.offs[:-1], self.offs[1:] - 1
        a, b = self.arc, self.arc_back
        CP = np.vstack([np.zeros((1, 3)), np.cumsum(P, axis=0)])

        def count(sel):
            return np.bincount(sid, weights=sel.astype(float), minlength=S).astype(np.int64)

        m = np.clip(count((local >= 1) & (a < skip + L)) + 1, 1, ns - 1)
        k = np.minimum(count((local >= 1) & (a < skip)), m - 1) if skip > 0 else np.zeros(S, np.int64)
        self.dir_start = CP[first + 1 + m] - CP[first + 1 + k] - (m - k)[:, None] * P[first]
        m = np.clip(count((local <= ns[sid] - 2) & (b < skip + L)) + 1, 1, ns - 1)
        k = np.minimum(count((local <= ns[sid] - 2) & (b < skip)), m - 1) if skip > 0 else np.zeros(S, np.int64)
        self.dir_end = CP[last - k] - CP[last - m] - (m - k)[:, None] * P[last]
        if skip > 0:
            self.dir_start = self._axes(self.arc, first, skip, L, self.dir_start)
            self.dir_end = self._axes(self.arc_back, last, skip, L, self.dir_end)
        return self

    def _axes(self, arc, node, skip, L, toward):
        """`toward` with each segment's principal axis of its points at arc `skip` to `skip + L`
        from `node` put in where there are at least `AXIS_MIN` of them (same length and side)."""
        P, sid, S = self.P, self.sid, self.S
        sel = (arc >= skip) & (arc <= skip + L)
        s = sid[sel]
        n = np.bincount(s, minlength=S)
        c = np.stack([np.bincount(s, P[sel, k], minlength=S) for k in range(3)], 1) / np.maximum(n, 1)[:, None]
        X = P[sel] - c[s]
        C = np.zeros((S, 3, 3))
        np.add.at(C, s, X[:, :, None] * X[:, None, :])
        u = np.linalg.eigh(C)[1][:, :, -1]
        side = np.sign(np.einsum("ij,ij->i", u, toward))
        ok = (n >= AXIS_MIN) & (side != 0)
        out = toward.copy()
        out[ok] = u[ok] * (side[ok] * np.linalg.norm(toward[ok], axis=1))[:, None]
        return out


def _continue_links(paths, junction: np.ndarray, reach: float, pos=None, offset: float = 0.0) -> None:
    """On a picture, a piece between two junctions shorter than `reach` (the direction window)
    takes, at either end, the direction of the branch that continues it at its other end, where
    one does (within `LINK_TURN_DEG` of its chord; in place).

    Two T's facing across a crack are joined by such a piece, a stretch of the through crack; its
    chord runs between two nodes each uncertain by about a crack width (each pulled towards its
    own stem), 2 px across 10 px turn it by 11 deg and the T's read as Y's. The through crack's
    long stretch beyond the other junction gives its direction instead.

    Where the two junctions are closer than the crack is wide, their nodes can sit side by side
    across the through crack and the chord runs across it (40-60 deg off: two T's a few pixels
    apart in a wide trench). With node positions `pos` and `offset` (the crack width): a branch at
    one junction and a branch at the other that run straight through (within 180 - `T_ANGLE_DEG`
    of opposite) on lines less than `offset` apart are the through crack, and the piece takes their
    directions. A Voronoi diagram's close Y pair has such parallel branches too, but on lines
    0.87 piece lengths apart: resolved (piece longer than the width) it stays a Y pair."""
    link = np.flatnonzero(junction[paths.start] & junction[paths.end] & ~paths.closed & (paths.raw_length < reach))
    if not len(link):
        return
    node = np.concatenate([paths.start, paths.end])
    dirs = np.vstack([paths.dir_start, paths.dir_end])
    unit = dirs / np.maximum(np.linalg.norm(dirs, axis=1), 1e-300)[:, None]
    S = paths.S
    order = np.argsort(node, kind="stable")
    lo = np.searchsorted(node[order], node, "left")
    hi = np.searchsorted(node[order], node, "right")
    cos_min = math.cos(math.radians(LINK_TURN_DEG))
    cos_through = math.cos(math.radians(180.0 - T_ANGLE_DEG))
    new = {}
    for s in link.tolist():
        if pos is not None and offset > 0:
            ea = order[lo[s]:hi[s]]
            ea = ea[(ea % S) != s]
            eb = order[lo[S + s]:hi[S + s]]
            eb = eb[(eb % S) != s]
            if len(ea) and len(eb):
                c = -(unit[ea] @ unit[eb].T)  # 1: a branch at one end runs on as one at the other
                i, j = np.unravel_index(int(np.argmax(c)), c.shape)
                d = pos[node[S + s]] - pos[node[s]]
                side = max(float(np.linalg.norm(np.cross(d, unit[ea[i]]))),
                           float(np.linalg.norm(np.cross(d, unit[eb[j]]))))
                if c[i, j] >= cos_through and side <= offset:
                    new[s] = unit[eb[j]] * np.linalg.norm(dirs[s])
                    new[S + s] = unit[ea[i]] * np.linalg.norm(dirs[S + s])
                    continue
        for here, there in ((s, S + s), (S + s, s)):  # the end at the node, the end at the far node
            # continuing at the far node: its branch (other than this piece) most along this piece's
            # chord, i.e. most opposite to this piece's direction seen from the far node
            ends = order[lo[there]:hi[there]]
            ends = ends[(ends % S) != s]
            if not len(ends):
                continue
            c = -(unit[ends] @ unit[there])
            k = int(np.argmax(c))
            if c[k] >= cos_min:
                new[here] = unit[ends[k]] * np.linalg.norm(dirs[here])
    for e, d in new.items():
        if e < S:
            paths.dir_start[e] = d
        else:
            paths.dir_end[e - S] = d


def _node_normals(net: _Net, nodes: np.ndarray, dirs_by_node=None) -> np.ndarray:
    """Normals at `nodes`: the given ones, +z for planar inputs, else fitted to the branch directions."""
    if net.normals is not None:
        nr = net.normals[nodes].copy()
        bad = np.linalg.norm(nr, axis=1) < 0.5
        if bad.any():
            nr[bad] = [0.0, 0.0, 1.0]
        return nr
    if net.planar or dirs_by_node is None:
        return np.tile([0.0, 0.0, 1.0], (len(nodes), 1))
    out = np.tile([0.0, 0.0, 1.0], (len(nodes), 1))
    for i, v in enumerate(nodes.tolist()):
        D = dirs_by_node.get(v)
        if D is not None and len(D) >= 2:
            out[i] = np.linalg.svd(np.asarray(D))[2][-1]
    return out


def _ring_corners(R: np.ndarray, K: np.ndarray, L: float, turn_deg: float, skip: float = 0.0) -> int:
    """Corners of one CCW ring: key vertices where the outline turns by more than `turn_deg`.

    Directions from a key vertex go to the centroid of the ring points within arc L, stopping at
    the next key vertex (the same rule as junction directions). On a picture (`skip` > 0, the
    crack width) the direction is the principal axis of the ring points at arc `skip` to
    `skip + L` (still stopping at the next key vertex; at least `AXIS_MIN` of them, else the
    centroid), pointing away from the vertex, as a picture's branch directions are: the node sits
    in the junction blob, up to a crack width off the crack it lies on (pulled into the shadowed
    wedge where two cracks meet), and a ring measured from it turns where the crack does not.
    """
    m = len(R)
    ks = np.flatnonzero(K)
    if m < 3 or len(ks) == 0:
        return 0

    def forward(Rr, kidx):
        R2 = np.vstack([Rr, Rr, Rr[:1]])
        d = np.linalg.norm(np.diff(R2, axis=0), axis=1)
        c2 = np.concatenate([[0.0], np.cumsum(d)])
        CS = np.vstack([np.zeros((1, 2)), np.cumsum(R2, axis=0)])
        keys2 = np.sort(np.concatenate([kidx, kidx + m]))
        nk = keys2[np.searchsorted(keys2, kidx, side="right")]
        sa = np.searchsorted(c2, c2[kidx] + L, side="left")
        j = np.minimum(np.minimum(nk, sa), kidx + m)
        cnt = j - kidx
        out = CS[j + 1] - CS[kidx + 1] - cnt[:, None] * Rr[kidx]
        if skip > 0:
            s0 = np.searchsorted(c2, c2[kidx] + skip, side="left")
            s1 = np.minimum(np.searchsorted(c2, c2[kidx] + skip + L, side="right"), np.minimum(nk, kidx + m) + 1)
            for i in np.flatnonzero(s1 - s0 >= AXIS_MIN).tolist():
                q = R2[s0[i]:s1[i]]
                u = np.linalg.svd(q - q.mean(axis=0), full_matrices=False)[2][0]
                toward = q.mean(axis=0) - Rr[kidx[i]]
                side = float(u @ toward)
                if side != 0:
                    out[i] = u * (np.sign(side) * np.linalg.norm(out[i]))
        return out

    f = forward(R, ks)
    rk = np.sort(m - 1 - ks)
    b_r = forward(R[::-1], rk)
    # map reversed-ring results back to ks order
    b = np.empty_like(f)
    b[np.searchsorted(ks, m - 1 - rk)] = b_r
    ang = np.degrees(np.arctan2(f[:, 0] * b[:, 1] - f[:, 1] * b[:, 0], np.einsum("ij,ij->i", f, b))) % 360.0
    return int(np.sum(np.abs(ang - 180.0) > turn_deg))


def _cells(net: _Net, paths, loops: list, key_xy: np.ndarray, L: float, tol: float, turn_deg: float,
           skip: float = 0.0):
    """Cells of a planar network: (areas, corners, border flags, polygons) via shapely polygonize."""
    import shapely
    from scipy.spatial import cKDTree
    from shapely.ops import unary_union

    geoms = []
    if paths is not None:
        for s in range(paths.S):
            if paths.length[s] > 0:
                geoms.append(shapely.LineString(net.pos[paths.flat[paths.offs[s]:paths.offs[s + 1]], :2]))
    loops = [np.vstack([lp[:, :2], lp[:1, :2]]) for lp in loops if len(lp) >= 3]
    geoms += [shapely.LineString(lp) for lp in loops]
    if not geoms:
        return np.zeros(0), np.zeros(0, np.int64), np.zeros(0, bool), []
    merged = unary_union(geoms)
    polys = shapely.get_parts(shapely.polygonize(shapely.get_parts(merged)))
    if len(polys) == 0:
        return np.zeros(0), np.zeros(0, np.int64), np.zeros(0, bool), []
    if loops:
        domain = None
        for lp in loops:
            pg = shapely.make_valid(shapely.Polygon(lp))
            domain = pg if domain is None else shapely.symmetric_difference(domain, pg)
        shapely.prepare(domain)
        polys = polys[shapely.contains(domain, shapely.point_on_surface(polys))]
        outline = shapely.MultiLineString(loops)
        shapely.prepare(outline)
        border = shapely.dwithin(shapely.get_exterior_ring(polys), outline, tol)
    else:
        border = np.zeros(len(polys), bool)
    areas = shapely.area(polys)
    rings = [shapely.get_coordinates(shapely.get_exterior_ring(p))[:-1] for p in polys]
    corners = np.zeros(len(polys), np.int64)
    if len(key_xy) and rings:
        tree = cKDTree(key_xy)
        allc = np.vstack(rings)
        dist, _ = tree.query(allc, distance_upper_bound=tol)
        iskey = np.isfinite(dist)
        o = 0
        for i, R in enumerate(rings):
            K = iskey[o:o + len(R)]
            o += len(R)
            x, y = R[:, 0], R[:, 1]
            if np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) < 0:  # make it CCW
                R, K = R[::-1], K[::-1]
            corners[i] = _ring_corners(R, K, L, turn_deg, skip)
    return areas, corners, np.asarray(border, bool), list(polys)


def _mean(x):
    return float(np.mean(x)) if len(x) else None


def _scales(net: _Net, resolution, border_tol):
    """(res, tol): the resolution (simplification tolerance; default the median edge length) and
    the outline tolerance `border_tol`, defaults filled in."""
    res = float(resolution) if resolution is not None else net.h
    if not res > 0:
        res = 1e-9 * net.diag
    tol = float(border_tol) if border_tol is not None else max(1e-9 * net.diag, 1e-3 * net.h)
    return res, tol


def _loops_area(loops) -> Optional[float]:
    """The area the outline loops enclose (planar, shoelace; holes subtract), None without loops."""
    if not loops:
        return None
    tot = 0.0
    for lp in loops:
        x, y = lp[:, 0], lp[:, 1]
        tot += 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
    return abs(tot) or None


def direction_length(spacing: Optional[float], resolution: float) -> float:
    """The arc length over which branch directions and cell corners are measured:
    `DIR_SPACING` x the network's spacing (2 area / crack length), at least `DIR_RES` x the
    resolution (a mesh's median edge, a picture's crack width); see docs/junctions.md."""
    floor = DIR_RES * float(resolution)
    if not spacing or not math.isfinite(spacing):
        return DIR_EDGES * float(resolution)
    return max(DIR_SPACING * float(spacing), floor)


def _outline_nodes(net: _Net, active: np.ndarray, tol: float):
    """(on_outline, seg_of, t_of) per node: whether an active node lies on an outline loop, and where."""
    on_outline = np.zeros(net.n, bool)
    seg_of = np.full(net.n, -1, np.int64)
    t_of = np.zeros(net.n)
    if net.loops and active.any():
        idx = np.flatnonzero(active)
        on_outline[idx], seg_of[idx], t_of[idx] = _on_loops(net.pos[idx], net.loops, tol)
    return on_outline, seg_of, t_of


def _junction_types(net: _Net, paths, active, on_outline, junction, t_angle):
    """(types, gaps, gap_type): each node's TYPE_*, the angles between neighbouring branches at
    the interior junctions (degrees) and the type of the junction each angle belongs to."""
    types = np.full(net.n, TYPE_NONE, np.int8)
    types[active & (net.deg == 1) & ~on_outline] = TYPE_FREE
    types[active & on_outline] = TYPE_BORDER
    types[junction & (net.deg >= 4)] = TYPE_X
    gaps_all = np.zeros(0)
    gap_type = np.zeros(0, np.int8)
    if paths is not None and junction.any():
        end_node = np.concatenate([paths.start, paths.end])
        end_dir = np.vstack([paths.dir_start, paths.dir_end])
        sel = junction[end_node]
        end_node, end_dir = end_node[sel], end_dir[sel]
        jn = np.unique(end_node)
        dirs_by_node = None
        if net.normals is None and not net.planar:
            dirs_by_node = {}
            for v, d in zip(end_node.tolist(), end_dir):
                dirs_by_node.setdefault(v, []).append(d)
        nrm = _node_normals(net, jn, dirs_by_node)
        e1, e2 = tangent_basis(nrm)
        row = np.searchsorted(jn, end_node)
        phi = np.arctan2(np.einsum("ij,ij->i", end_dir, e2[row]), np.einsum("ij,ij->i", end_dir, e1[row]))
        order = np.lexsort((phi, row))
        row, phi = row[order], phi[order]
        first = np.concatenate([[True], row[1:] != row[:-1]])
        gstart = np.flatnonzero(first)
        gid = np.cumsum(first) - 1
        nxt = np.concatenate([phi[1:], [0.0]])
        last = np.concatenate([row[1:] != row[:-1], [True]])
        nxt[last] = phi[gstart[gid[last]]] + 2 * np.pi
        gaps_all = np.degrees(nxt - phi)
        gmax = np.maximum.reduceat(gaps_all, gstart)
        gdeg = np.diff(np.concatenate([gstart, [len(row)]]))
        v3 = jn[gdeg == 3]
        isT = gmax[gdeg == 3] >= t_angle
        types[v3[isT]] = TYPE_T
        types[v3[~isT]] = TYPE_Y
        gap_type = types[jn[row]]
    return types, gaps_all, gap_type


def _junction_stats(types: np.ndarray, gaps_all: np.ndarray):
    """(junctions, fractions, angles): the stats' junction counts, T/Y/X fractions and angle histogram."""
    counts = {name: int(np.sum(types == t)) for t, name in ((TYPE_T, "T"), (TYPE_Y, "Y"), (TYPE_X, "X"))}
    n_junc = sum(counts.values())
    junctions = dict(counts, free_ends=int(np.sum(types == TYPE_FREE)), border=int(np.sum(types == TYPE_BORDER)),
                     total=n_junc)
    fractions = {k: (counts[k] / n_junc if n_junc else None) for k in ("T", "Y", "X")}
    edges_deg = np.arange(0.0, 360.0 + BIN_DEG / 2, BIN_DEG)
    hist = np.histogram(np.round(gaps_all, 6), bins=edges_deg)[0]  # rounded: 90.0 - 1e-14 is 90
    angles = {"histogram_deg": hist.tolist(), "bin_edges_deg": edges_deg.tolist(), "count": int(len(gaps_all))}
    return junctions, fractions, angles


def _segment_stats(net: _Net, paths):
    """(segments, crack_length): the stats' segment counts, lengths and tortuosity, and the total length."""
    if paths is not None:
        open_ = (~paths.closed) & (paths.chord > 1e-12 * net.diag)
        tort = paths.length[open_] / paths.chord[open_]
        crack_length = float(paths.length.sum())
        segments = {"count": int(paths.S), "length_mean": float(paths.length.mean()),
                    "tortuosity": _mean(tort), "length_total": crack_length,
                    "length_raw_total": float(paths.raw_length.sum()),
                    "closed_loops": int(paths.closed.sum())}
    else:
        crack_length = 0.0
        segments = {"count": 0, "length_mean": None, "tortuosity": None, "length_total": 0.0,
                    "length_raw_total": 0.0, "closed_loops": 0}
    return segments, crack_length


def _cell_stats(net: _Net, paths, junction, on_outline, seg_of, t_of, L, tol, corner_turn, skip=0.0):
    """(cells, geometry (areas, border flags, polygons), domain area or None): the stats' cells."""
    cells = {"count": None, "area_mean": None, "area_cv": None, "corners_mean": None, "total": None,
             "border": {"count": None, "area_mean": None, "corners_mean": None}, "computed": False}
    geom_cells = (np.zeros(0), np.zeros(0, bool), [])
    domain_area = None
    if net.planar:
        loops = _noded_loops(net.loops, net.pos, seg_of, t_of, tol)
        key_xy = np.vstack([net.pos[junction | on_outline, :2]] + [lp[:, :2] for lp in loops])
        areas, corners, border, polys = _cells(net, paths, loops, key_xy, L, tol, corner_turn, skip)
        inner = ~border
        ai = areas[inner]
        # a cell smaller than (L / 2)^2 is all within L of its corners: its turns are not measured
        # (a tiny loop of a skeleton, a sliver between two close cracks); it counts, without corners
        sized = inner & (areas >= (0.5 * L) ** 2)
        cells = {"count": int(inner.sum()), "area_mean": _mean(ai),
                 "area_cv": (float(np.std(ai) / np.mean(ai)) if len(ai) and np.mean(ai) > 0 else None),
                 "corners_mean": _mean(corners[sized]), "small": int((inner & ~sized).sum()),
                 "total": int(len(areas)),
                 "border": {"count": int(border.sum()), "area_mean": _mean(areas[border]),
                            "corners_mean": _mean(corners[border])},
                 "computed": True}
        if len(ai) and np.mean(ai) > 0:
            r = np.minimum(np.round(ai / np.mean(ai), 6), AREA_BINS[-1] - 1e-9)
            cells["area_histogram"] = {"bin_edges_rel": AREA_BINS.tolist(),
                                       "counts": np.histogram(r, bins=AREA_BINS)[0].tolist()}
        if len(areas) and net.loops:
            domain_area = float(areas.sum())
        geom_cells = (areas, border, polys)
    else:
        cells["reason"] = "cells are computed for planar inputs only"
    return cells, geom_cells, domain_area


def _unroll(cracks: dict) -> dict:
    """A periodic network (``"period"``, ``"edge_offsets"``: ``builtin:tile``) as the plane network
    of its 3 × 3 repeat, the repeat's rectangle as the outline (edges leaving it end on it), so
    that every statistic sees each crack with its true length and every junction with all its
    branches; totals are divided by 9 afterwards."""
    px, py = (float(x) for x in cracks["period"])
    nodes = np.asarray(cracks["nodes"], dtype=np.float64).reshape(-1, 3)
    edges = np.asarray(cracks["edges"], dtype=np.int64).reshape(-1, 4)
    k = np.asarray(cracks.get("edge_offsets") or np.zeros((len(edges), 2)), dtype=np.int64).reshape(-1, 2)
    n = len(nodes)
    per = np.array([px, py, 0.0])
    shifts = [(sx, sy) for sx in (-1, 0, 1) for sy in (-1, 0, 1)]
    pos = [nodes + np.array([sx, sy, 0.0]) * per for sx, sy in shifts]
    index = {s: i for i, s in enumerate(shifts)}
    out_edges, extra = [], []
    lo, hi = np.array([-1.5 * px, -1.5 * py]), np.array([1.5 * px, 1.5 * py])
    for (i, j, st, it), (kx, ky) in zip(edges.tolist(), k.tolist()):
        for sx, sy in shifts:
            a = index[(sx, sy)] * n + i
            t = (sx + kx, sy + ky)
            if t in index:
                out_edges.append([a, index[t] * n + j, st, it])
                continue
            # leaves the repeat: end it on the rectangle
            pa = pos[index[(sx, sy)]][i]
            pb = nodes[j] + np.array([t[0], t[1], 0.0]) * per
            d = pb[:2] - pa[:2]
            with np.errstate(divide="ignore", invalid="ignore"):
                f = np.where(d > 0, (hi - pa[:2]) / d, np.where(d < 0, (lo - pa[:2]) / d, np.inf))
            u = float(np.clip(np.min(f), 0.0, 1.0))
            extra.append(pa + u * (pb - pa))
            out_edges.append([a, 9 * n + len(extra) - 1, st, it])
    allpos = np.vstack(pos + ([np.asarray(extra)] if extra else []))
    box = [[-1.5 * px, -1.5 * py, 0.0], [1.5 * px, -1.5 * py, 0.0], [1.5 * px, 1.5 * py, 0.0], [-1.5 * px, 1.5 * py, 0.0]]
    area = cracks.get("area")
    return {"nodes": allpos.tolist(), "edges": out_edges, "outline": [box],
            "area": 9.0 * float(area) if area else 9.0 * px * py, "tips": list(cracks.get("tips") or []) * 9}


def _analyze_network(cracks: dict, axis=None, center=None, dir_len=None, t_angle=T_ANGLE_DEG,
                     corner_turn=CORNER_TURN_DEG, border_tol=None, units="input", dir_skip=0.0, resolution=None):
    """(stats, geometry for plotting) of a network; see the module docstring for the definitions.
    A periodic network is measured on its 3 × 3 repeat (:func:`_unroll`)."""
    if cracks.get("period") is not None and not cracks.get("_unrolled"):
        stats, geom = _analyze_network({**_unroll(cracks), "_unrolled": True}, axis, center, dir_len, t_angle,
                                       corner_turn, border_tol, units, dir_skip, resolution)
        stats["crack_length"] = stats["crack_length"] / 9.0 if stats["crack_length"] else stats["crack_length"]
        stats["area"] = stats["area"] / 9.0 if stats["area"] else stats["area"]
        stats["network"]["periodic"] = [float(x) for x in cracks["period"]]
        stats["params"]["periodic"] = "measured on the 3 x 3 repeat; totals divided by 9"
        return stats, geom
    net = _Net(cracks)
    axis = parse_vector(axis, "axis")
    center = parse_vector(center, "center")
    res, tol = _scales(net, resolution, border_tol)

    active = net.deg > 0
    on_outline, seg_of, t_of = _outline_nodes(net, active, tol)
    key = active & ((net.deg != 2) | on_outline)
    segs = _walk_segments(net.n, net.edges, key)
    paths = _Paths(segs, net.pos, res) if segs else None
    if dir_len is not None:
        L = float(dir_len)
    else:  # relative to the network's own spacing (the area the outline encloses when none is given)
        a0 = net.area if net.area is not None else (_loops_area(net.loops) if net.planar else None)
        length0 = float(paths.length.sum()) if paths is not None else 0.0
        L = direction_length(2.0 * a0 / length0 if a0 and length0 > 0 else None, res)
    if not L > 0:
        L = 1e-9 * net.diag
    if paths is not None:
        paths.directions(L, dir_skip)
        if dir_skip > 0:
            _continue_links(paths, net.deg >= 3, dir_skip + L, net.pos, dir_skip)

    # junctions: branch directions at each interior node of degree >= 3
    junction = active & (net.deg >= 3) & ~on_outline
    types, gaps_all, gap_type = _junction_types(net, paths, active, on_outline, junction, t_angle)
    junctions, fractions, angles = _junction_stats(types, gaps_all)
    segments, crack_length = _segment_stats(net, paths)
    orientation = _orientation(net, paths, axis, center)
    cells, geom_cells, domain_area = _cell_stats(net, paths, junction, on_outline, seg_of, t_of, L, tol,
                                                 corner_turn, dir_skip)

    area = net.area if net.area is not None else domain_area
    lpa = crack_length / area if area else None
    spacing = 2.0 / lpa if lpa else None
    # scale-free versions, so that a pattern (input units) and a photo (pixels) compare directly
    if spacing:
        segments["length_per_spacing"] = segments["length_mean"] / spacing if segments["length_mean"] else None
        if cells["computed"]:
            cells["area_per_spacing2"] = cells["area_mean"] / spacing**2 if cells["area_mean"] else None
    stats = {
        "units": units,
        "junctions": junctions,
        "fractions": fractions,
        "angles": angles,
        "segments": segments,
        "cells": cells,
        "orientation": orientation,
        "crack_length_per_area": lpa,
        "spacing_mean": spacing,
        "crack_length": crack_length,
        "area": area,
        "network": {"nodes": int(active.sum()), "edges": int(len(net.edges)), "planar": net.planar,
                    "tips_listed": int(len(cracks.get("tips") or []))},
        "params": {"dir_len": L, "dir_skip": float(dir_skip), "resolution": res, "t_angle_deg": float(t_angle), "corner_turn_deg": float(corner_turn),
                   "border_tol": tol, "spacing": "2 * area / crack_length",
                   "border_junctions": "nodes on the outline; not free ends, not in T/Y/X fractions"},
    }
    geom = {"net": net, "types": types, "gaps": gaps_all, "gap_type": gap_type, "cells": geom_cells, "units": units}
    return stats, geom


def _orientation(net: _Net, paths, axis, center):
    """Length-weighted <cos 2 theta> of simplified pieces against an axis, and against the radial direction."""
    out = {"order_cos2": None, "axis": None, "axis_source": "given" if axis is not None else "principal",
           "radial_cos2": None, "center": None}
    if paths is None or not len(paths.piece_len) or paths.piece_len.sum() <= 0:
        if axis is not None:
            out["axis"] = axis.tolist()
        return out
    w = paths.piece_len
    ok = w > 0
    d = paths.piece_vec[ok] / w[ok, None]
    w = w[ok]
    nodes = paths.piece_node[ok]
    nrm = _node_normals(net, nodes) if (net.normals is not None or net.planar) else None

    def proj(v):
        if nrm is None:
            return v
        return v - np.einsum("ij,ij->i", v, nrm)[:, None] * nrm

    dt = proj(d)

    def cos2(ref):
        rt = proj(ref)
        nd, nr, n0 = np.linalg.norm(dt, axis=1), np.linalg.norm(rt, axis=1), np.linalg.norm(ref, axis=1)
        good = (nd > 1e-9) & (n0 > 0) & (nr > 1e-6 * n0)  # skip a reference along the normal
        if not good.any():
            return None
        c = np.einsum("ij,ij->i", dt[good], rt[good]) / (nd[good] * nr[good])
        return float(np.sum(w[good] * (2 * c * c - 1)) / np.sum(w[good]))

    if axis is None:
        T = (dt * w[:, None]).T @ dt
        if net.planar:
            T[2, :] = T[:, 2] = 0.0
        axis = np.linalg.eigh(T)[1][:, -1]
        axis = axis * (1 if axis[np.argmax(np.abs(axis))] >= 0 else -1)
    out["axis"] = np.asarray(axis, float).tolist()
    out["order_cos2"] = cos2(np.tile(axis, (len(d), 1)))
    if center is None:
        pts = np.vstack(net.loops) if net.loops else net.pos[net.deg > 0]
        center = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    out["center"] = np.asarray(center, float).tolist()
    out["radial_cos2"] = cos2(paths.piece_mid[ok] - center)
    return out


# ----------------------------------------------------------------------------- interior


def interior_network(cracks: dict, margin: float) -> dict:
    """The part of a planar network more than ``margin`` (input units) inside its outline, as a
    network of its own (``crackle analyze --interior``): edges that cross the inset outline end
    on it, the inset outline is its outline and the inset's area its area. Measured like any
    network, its border junctions and border cells are those within the margin of the original
    outline, so its T/Y/X fractions, angles, cells and spacing are the interior's, free of
    whatever the outline does to the pattern beside it."""
    import shapely

    nodes = _Net(cracks).pos  # validated
    raw = np.asarray(cracks["edges"], dtype=np.int64)
    edges = np.zeros((len(raw), 4), np.int64)
    if raw.size:
        edges[:, :min(4, raw.shape[1])] = raw[:, :4]
    loops = [np.asarray(lp, dtype=np.float64).reshape(-1, 3) for lp in cracks.get("outline") or []]
    loops = [lp for lp in loops if len(lp) >= 3]
    if not loops:
        raise AnalyzeError("--interior needs a network with an outline (this one has none: all of it is interior)")
    if not is_flat_in_z(np.vstack([nodes] + loops)):
        raise AnalyzeError("--interior needs a planar network (the margin is measured in the plane)")
    if not (margin >= 0 and math.isfinite(margin)):
        raise AnalyzeError(f"--interior: the margin must be a non-negative number, got {margin}")
    domain = None
    for lp in loops:
        pg = shapely.make_valid(shapely.Polygon(lp[:, :2]))
        domain = pg if domain is None else shapely.symmetric_difference(domain, pg)
    inset = shapely.buffer(domain, -float(margin)) if margin > 0 else domain
    if inset.is_empty or inset.area <= 0:
        raise AnalyzeError(f"--interior: a margin of {margin:.4g} leaves nothing inside the outline; use a smaller one")
    z = float(np.mean(np.vstack(loops)[:, 2]))
    inside = shapely.contains_xy(inset, nodes[:, 0], nodes[:, 1]) if len(nodes) else np.zeros(0, bool)
    i, j = edges[:, 0], edges[:, 1]
    keep = edges[inside[i] & inside[j]].tolist()
    extra = []
    boundary = shapely.boundary(inset)
    for a, b, st, it in edges[inside[i] != inside[j]].tolist():
        if not inside[a]:
            a, b = b, a
        hit = shapely.get_coordinates(shapely.intersection(shapely.LineString([nodes[a, :2], nodes[b, :2]]), boundary))
        if not len(hit):
            continue
        p = hit[np.argmin(np.linalg.norm(hit - nodes[a, :2], axis=1))]  # the first crossing from inside
        extra.append([p[0], p[1], z])
        keep.append([a, len(nodes) + len(extra) - 1, st, it])
    rings = []
    for part in shapely.get_parts(inset):
        for ring in [shapely.get_exterior_ring(part)] + [shapely.get_interior_ring(part, k)
                                                          for k in range(shapely.get_num_interior_rings(part))]:
            xy = shapely.get_coordinates(ring)[:-1]
            rings.append(np.column_stack([xy, np.full(len(xy), z)]).tolist())
    tips = [t for t in (cracks.get("tips") or []) if isinstance(t, int) and 0 <= t < len(nodes) and inside[t]]
    return {"nodes": np.vstack([nodes] + ([np.asarray(extra)] if extra else [])).tolist(), "edges": keep,
            "outline": rings, "area": float(inset.area), "tips": tips}


def _interior(cracks: dict, interior: float, analyse):
    """(stats, geometry) of the network's interior: ``interior`` spacings (of the whole network)
    inside its outline (:func:`interior_network`), measured by ``analyse``; a periodic network
    has no outline and is all interior."""
    if cracks.get("period") is not None:
        stats, geom = analyse(cracks)
        stats["interior"] = {"margin_spacings": float(interior), "margin": 0.0,
                             "note": "periodic: no outline, all of it is interior"}
        return stats, geom
    whole = analyse(cracks)[0]
    spacing = whole.get("spacing_mean")
    if not spacing:
        raise AnalyzeError("--interior needs the network's spacing (an outline or area, and cracks)")
    margin = float(interior) * spacing
    stats, geom = analyse(interior_network(cracks, margin))
    stats["interior"] = {"margin_spacings": float(interior), "margin": margin, "spacing_whole": spacing,
                         "area_whole": whole.get("area"),
                         "note": "measured on the network clipped to `margin` inside the outline"}
    return stats, geom


# ----------------------------------------------------------------------------- public API


def analyze_network(cracks: dict, axis=None, center=None, dir_len=None, t_angle=T_ANGLE_DEG,
                    corner_turn=CORNER_TURN_DEG, border_tol=None, interior=None) -> dict:
    """Statistics of a crack network given as a dict with the `cracks.json` keys (input units),
    or a simulation result (``crackle.Result`` / the core's result dict). ``interior``: measure
    only the part more than that many spacings inside the outline (:func:`interior_network`)."""
    cracks = _as_cracks(cracks)
    if interior is not None:
        return _interior(cracks, interior, lambda c: _analyze_network(c, axis, center, dir_len, t_angle, corner_turn,
                                                                      border_tol))[0]
    return _analyze_network(cracks, axis, center, dir_len, t_angle, corner_turn, border_tol)[0]


def _as_cracks(data):
    """A simulation result (outline as node ids, arrays) → the cracks.json dict."""
    if isinstance(data, Mapping) and "faces" in data and "origin" in data:
        return cracks_dict(data)
    return data


def _analyze_image(image, axis=None, center=None, invert=None, merge_px=None, threshold=None, dir_len=None,
                   debug=None):
    stages = {} if debug is None else debug
    try:
        cracks, meta = image_network(image, invert=invert, merge_px=merge_px, threshold=threshold, debug=stages)
    except ImageError as exc:
        raise AnalyzeError(str(exc)) from None
    # the resolution of a picture is its crack width (the pixel staircase and the wobble of the
    # skeleton are below it); the skeleton within a crack width of a junction is the junction's
    # blob, bent towards its branches: directions are measured from there on
    w = float(meta["line_width_px"])
    stats, geom = _analyze_network(cracks, axis, center, dir_len=dir_len, border_tol=1e-6, units="px",
                                   dir_skip=max(1.0, w), resolution=max(1.6, 0.8 * w))
    if stats["junctions"]["total"] == 0:
        what = "no crack pixels" if not meta.get("skeleton_px") else "cracks without a single junction"
        raise AnalyzeError(f"found no crack network in the image ({what}; mode {meta.get('mode')}): "
                           "nothing to measure")
    stats["image"] = meta
    geom["image"] = stages.get("grey")
    return stats, geom


def analyze_image(image, axis=None, center=None, invert=None, merge_px=None, threshold=None, dir_len=None) -> dict:
    """Statistics of a photograph or mask (path or array), in pixels: area = image area.

    Dark cracks on a light ground unless `invert`; Otsu threshold unless `threshold` (0-1, or
    0-255 when > 1); `merge_px` joins junction pairs closer than that into one (default: twice the
    measured crack width). See `crackle.analyze_image`.
    """
    return _analyze_image(image, axis, center, invert, merge_px, threshold, dir_len)[0]


def _load(source):
    """('network' | 'image' | 'stats', payload) for a path, a dict or an array."""
    if isinstance(source, np.ndarray):
        return "image", source
    if isinstance(source, dict):
        if "nodes" in source:
            return "network", source
        if "junctions" in source:
            return "stats", source
        raise AnalyzeError("a dict to analyse needs the cracks.json keys ('nodes', 'edges', ...)")
    p = Path(source)
    if not p.exists():
        raise AnalyzeError(f"{p}: no such file or directory")
    if p.is_dir():
        cj = p / "cracks.json"
        if not cj.is_file():
            raise AnalyzeError(f"{p}: no cracks.json in this directory")
        p = cj
    if p.suffix.lower() == ".json":
        try:
            data = json.loads(p.read_text())
        except json.JSONDecodeError as exc:
            raise AnalyzeError(f"{p}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise AnalyzeError(f"{p}: cannot read ({exc})") from None
        if isinstance(data, dict) and "nodes" in data:
            return "network", data
        if isinstance(data, dict) and "junctions" in data:
            return "stats", data
        raise AnalyzeError(f"{p}: neither a cracks.json (no 'nodes'/'edges') nor an analysis (no 'junctions')")
    return "image", p  # any other file is tried as an image; unreadable ones raise a clear error


def measure(source, axis=None, center=None, invert=None, merge_px=None, threshold=None, dir_len=None, debug=None,
            interior=None):
    """(stats, geometry for plotting) of anything `analyze` takes; `debug` (a dict) receives an
    image's extraction stages (see `crackle.analysis.image.save_debug`); `interior` (spacings):
    a network's interior only (:func:`interior_network`)."""
    kind, payload = _load(source)
    if kind == "stats":
        if interior is not None:
            raise AnalyzeError("--interior measures a network; this is a stored analysis")
        return payload, None
    if kind == "image":
        if interior is not None:
            raise AnalyzeError("--interior measures a network (an output folder or cracks.json), not an image")
        stats, geom = _analyze_image(payload, axis, center, invert, merge_px, threshold, dir_len, debug)
    elif interior is not None:
        stats, geom = _interior(payload, interior, lambda c: _analyze_network(c, axis, center, dir_len))
        from crackle.analysis.clean import measures as _clean  # on the whole network, outline included

        stats["clean"] = _clean(_analyze_network(payload, axis, center, dir_len)[1], source)
    else:
        stats, geom = _analyze_network(payload, axis, center, dir_len)
        from crackle.analysis.clean import measures as _clean  # doubled cracks, outline band, degenerate faces

        stats["clean"] = _clean(geom, source)
    stats["source"] = {"kind": kind, "path": None if isinstance(source, (dict, np.ndarray)) else str(source)}
    return stats, geom


def analyze(source, axis=None, center=None, invert=None, merge_px=None, threshold=None, dir_len=None,
            interior=None) -> dict:
    """Statistics of an output directory, a cracks.json, an image, a network dict or an image array.

    A JSON file written by `crackle analyze --json` is returned as it is (so `compare` takes both).
    `interior` (spacings): a network's interior only, that far inside its outline.
    """
    return measure(source, axis, center, invert, merge_px, threshold, dir_len, interior=interior)[0]


# ----------------------------------------------------------------------------- compare

_DIMENSIONED = {"segments.length_mean", "segments.length_total", "segments.length_raw_total", "cells.area_mean",
                "cells.border.area_mean", "crack_length_per_area", "spacing_mean", "crack_length", "area"}


def _flatten(stats: dict, prefix=""):
    """(dotted key, value) for every scalar statistic, in the order they are reported."""
    skip = {"params", "source", "image", "network", "units", "axis", "center", "axis_source", "computed", "reason"}
    for k, v in stats.items():
        if k in skip:
            continue
        key = prefix + k
        if isinstance(v, dict):
            yield from _flatten(v, key + ".")
        elif isinstance(v, bool) or isinstance(v, (list, str)):
            continue
        elif v is None or isinstance(v, (int, float, np.integer, np.floating)):
            yield key, (None if v is None else float(v) if isinstance(v, (float, np.floating)) else int(v))


def _hist_tv(a, b):
    """Total-variation distance of two histograms (0 equal shapes, 1 disjoint)."""
    if a is None or b is None:
        return None
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape or a.sum() <= 0 or b.sum() <= 0:
        return None
    return float(0.5 * np.abs(a / a.sum() - b / b.sum()).sum())


def compare(a: dict, b: dict) -> dict:
    """Two analyses side by side: per metric a, b, b - a and (b - a) / |a|, plus histogram distances.

    Inputs may also be anything `analyze` takes. Length and area metrics carry units: they are
    flagged `dimensioned`, and when the two analyses are in different units (a pattern in input
    units against a photo in pixels) their differences are None; the scale-free
    `segments.length_per_spacing` and `cells.area_per_spacing2` compare instead.
    """
    a = a if isinstance(a, dict) and "junctions" in a else analyze(a)
    b = b if isinstance(b, dict) and "junctions" in b else analyze(b)
    fa, fb = dict(_flatten(a)), dict(_flatten(b))
    mixed = a.get("units") != b.get("units")
    metrics = {}
    for key in list(fa) + [k for k in fb if k not in fa]:
        va, vb = fa.get(key), fb.get(key)
        dim = key in _DIMENSIONED
        diff = vb - va if va is not None and vb is not None and not (dim and mixed) else None
        rel = diff / abs(va) if diff is not None and va else None
        metrics[key] = {"a": va, "b": vb, "diff": diff, "rel": rel, "dimensioned": dim}
    ha = (a.get("cells") or {}).get("area_histogram") or {}
    hb = (b.get("cells") or {}).get("area_histogram") or {}
    return {
        "units": {"a": a.get("units"), "b": b.get("units")},
        "metrics": metrics,
        "histogram_distance": {
            "angles": _hist_tv((a.get("angles") or {}).get("histogram_deg"),
                               (b.get("angles") or {}).get("histogram_deg")),
            "cell_areas": _hist_tv(ha.get("counts"), hb.get("counts")),
        },
    }


# ----------------------------------------------------------------------------- output


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    return x


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, int):
        return str(v)
    return f"{v:.4g}"


def stats_table(stats: dict, title: str):
    from rich.table import Table

    t = Table(title=title)
    t.add_column("statistic")
    t.add_column(f"value ({stats.get('units', '?')} units)", justify="right")
    for key, v in _flatten(stats):
        t.add_row(key, _fmt(v))
    o = stats.get("orientation") or {}
    if o.get("axis") is not None:
        t.add_row("orientation.axis", ", ".join(f"{c:.3g}" for c in o["axis"]) + f" ({o.get('axis_source')})")
    return t


def compare_table(cmp: dict, name_a: str, name_b: str):
    from rich.table import Table

    t = Table(title=f"{name_a}  vs  {name_b}")
    t.add_column("statistic")
    t.add_column("A", justify="right")
    t.add_column("B", justify="right")
    t.add_column("B - A", justify="right")
    t.add_column("rel", justify="right")
    mixed = cmp["units"]["a"] != cmp["units"]["b"]
    for key, m in cmp["metrics"].items():
        label = key + (" *" if mixed and m["dimensioned"] else "")
        rel = "-" if m["rel"] is None else f"{100 * m['rel']:+.1f}%"
        t.add_row(label, _fmt(m["a"]), _fmt(m["b"]), _fmt(m["diff"]), rel)
    for key, v in cmp["histogram_distance"].items():
        t.add_row(f"{key} histogram (TV distance)", "", "", _fmt(v), "")
    if mixed:
        t.caption = f"* in different units (A: {cmp['units']['a']}, B: {cmp['units']['b']})"
    return t


def plot(source, path, axis=None, center=None, invert=None, merge_px=None, threshold=None, dir_len=None) -> Path:
    """PNG: the network coloured by junction type, the junction-angle and the cell-area histograms."""
    stats, geom = measure(source, axis, center, invert, merge_px, threshold, dir_len)
    if geom is None:
        raise AnalyzeError("a plot needs a network or an image, not a stored analysis")
    return plot_figure(stats, geom, path)


def plot_figure(stats, geom, path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    net, types = geom["net"], geom["types"]
    P = net.pos
    if not net.planar and len(P) > 2:  # draw 3-D networks on their best-fit plane
        c = P - P.mean(axis=0)
        Vt = np.linalg.svd(c, full_matrices=False)[2]
        xy = c @ Vt[:2].T
        loops = [(lp - P.mean(axis=0)) @ Vt[:2].T for lp in net.loops]
    else:
        xy = P[:, :2]
        loops = [lp[:, :2] for lp in net.loops]
    colours = {TYPE_T: "tab:red", TYPE_Y: "tab:blue", TYPE_X: "tab:green", TYPE_FREE: "tab:orange",
               TYPE_BORDER: "0.5"}
    grey = geom.get("image")
    if grey is not None:  # image input: draw in the image's own orientation (row 0 at the top), over it
        H = grey.shape[0]
        xy = np.column_stack([xy[:, 0], H - 1 - xy[:, 1]])
        loops = [np.column_stack([lp[:, 0], H - 1 - lp[:, 1]]) for lp in loops]
    fig = Figure(figsize=(16, 5.2), dpi=110)
    FigureCanvasAgg(fig)
    ax0, ax1, ax2 = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1.3, 1, 1]})
    if grey is not None:
        ax0.imshow(grey, cmap="gray", vmin=0, vmax=1, origin="upper", alpha=0.6,
                   extent=(-0.5, grey.shape[1] - 0.5, grey.shape[0] - 0.5, -0.5))
    for lp in loops:
        c = np.vstack([lp, lp[:1]])
        ax0.plot(c[:, 0], c[:, 1], color="0.75", lw=0.8)
    if len(net.edges):
        ax0.add_collection(LineCollection(xy[net.edges], colors="tab:red" if grey is not None else "k",
                                          linewidths=0.8 if grey is not None else 0.6))
    for t, col in colours.items():
        sel = types == t
        if sel.any():
            ax0.scatter(xy[sel, 0], xy[sel, 1], s=14, c=col, label=f"{TYPE_NAMES[t]} ({int(sel.sum())})", zorder=3)
    ax0.set_aspect("equal")
    ax0.autoscale_view()
    if grey is not None:
        ax0.set_ylim(grey.shape[0] - 0.5, -0.5)  # rows down, as the image is shown
        ax0.set_xlabel("column (px)")
        ax0.set_ylabel("row (px)")
    ax0.set_title(f"network ({stats.get('units')} units)")
    if (types > 0).any():
        ax0.legend(loc="upper right", fontsize=7, framealpha=0.8)

    edges = np.arange(0.0, 360.0 + BIN_DEG / 2, BIN_DEG)
    gaps, gt = geom["gaps"], geom["gap_type"]
    data = [np.round(gaps[gt == t], 6) for t in (TYPE_T, TYPE_Y, TYPE_X)]
    ax1.hist(data, bins=edges, stacked=True, color=[colours[t] for t in (TYPE_T, TYPE_Y, TYPE_X)],
             label=["T", "Y", "X"])
    hi = float(gaps.max()) if len(gaps) else 180.0
    ax1.set_xlim(0, max(180.0, BIN_DEG * math.ceil(hi / BIN_DEG)))
    ax1.set_xlabel("angle between neighbouring branches (deg)")
    ax1.set_ylabel("count")
    ax1.set_title("junction angles")
    ax1.legend(fontsize=8)

    areas, border, _ = geom["cells"]
    if len(areas):
        mean = float(np.mean(areas[~border])) if (~border).any() else float(np.mean(areas))
        ax2.hist([areas[~border] / mean, areas[border] / mean], bins=30, stacked=True,
                 color=["tab:purple", "0.7"], label=["interior", "border"])
        ax2.set_xlabel("cell area / mean interior area")
        ax2.legend(fontsize=8)
    else:
        ax2.text(0.5, 0.5, "cells not computed\n(non-planar input)" if not net.planar else "no cells",
                 ha="center", va="center", transform=ax2.transAxes)
    ax2.set_title("cell areas")
    fig.tight_layout()
    path = Path(path)
    try:
        fig.savefig(path, format="png")
    except OSError as exc:
        raise AnalyzeError(f"{path}: cannot write plot ({exc})") from None
    return path


def write_json(data, path):
    try:
        Path(path).write_text(json.dumps(_jsonable(data), indent=2) + "\n")
    except OSError as exc:
        raise AnalyzeError(f"{path}: cannot write JSON ({exc})") from None
