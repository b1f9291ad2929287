"""Carrying a crack network from the simulation mesh onto a finer mesh (docs/scale.md).

A pattern is simulated on a mesh at the resolution the pattern needs (a fixed number of edges
per crack spacing); a finer user mesh then receives the finished network:

1. the network's polylines (runs of degree-2 nodes between junctions, tips and outline nodes)
   are smoothed a little (`smooth_network`) and subdivided at the fine mesh's edge length;
2. each polyline's ends go to distinct fine vertices, junctions stay junctions;
3. each polyline becomes a fine edge path that hugs it and does not touch earlier paths
   (the core's `trace_segments`);
4. the path vertices move onto their polyline where no triangle around them would turn over
   or lose most of its area (`straighten`): the fine mesh gets the crack geometry at its own
   resolution, not a staircase;
5. the path edges are cut with the core's joint-set surgery (`carry_cracks`), each with the
   set and iteration of the simulated edge it follows;
6. face stress and the displacement D (eq. 6.2, for widening) come over from the simulation
   mesh (`transfer`): crack-side vertices from the simulated crack side that runs the same way
   (so each side keeps its own opening), everything else by location.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from crackle.base.geometry import side_orientation
from crackle.mesh.surface import InputSurface

#: Laplacian smoothing sweeps over the carried polylines (junctions, tips and the outline stay)
SMOOTHING = 3


def outline_vertices(faces: np.ndarray, n: int) -> np.ndarray:
    """(n,) bool: vertices on an edge with one face."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1).astype(np.int64)
    key = np.sort(e[:, 0] * n + e[:, 1])  # one integer per edge: a 1-D sort, not a row-wise unique
    single = np.ones(len(key), bool)
    same = key[1:] == key[:-1]
    single[1:] &= ~same
    single[:-1] &= ~same
    mask = np.zeros(n, bool)
    mask[key[single] // n] = True
    mask[key[single] % n] = True
    return mask


def smooth_network(nodes: np.ndarray, edges: np.ndarray, pinned: np.ndarray, iterations: int,
                   lam: float = 0.5) -> np.ndarray:
    """Laplacian smoothing of a network's polylines: nodes of degree 2 that are not pinned move
    ``lam`` of the way toward the mean of their two neighbours, ``iterations`` times."""
    P = np.array(nodes, dtype=np.float64)
    a, b = edges[:, 0], edges[:, 1]
    deg = np.bincount(np.concatenate([a, b]), minlength=len(P))
    free = (deg == 2) & ~pinned
    for _ in range(iterations):
        acc = np.zeros_like(P)
        np.add.at(acc, a, P[b])
        np.add.at(acc, b, P[a])
        P[free] += lam * (acc[free] / 2.0 - P[free])
    return P


def subdivide(nodes: np.ndarray, edges: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Each edge cut into k pieces: (points, (E, k + 1) point ids of each edge from its first
    node to its second); the first len(nodes) points are the nodes."""
    E = len(edges)
    if k <= 1:
        return nodes, edges[:, :2].copy()
    t = np.arange(1, k) / k
    A, B = nodes[edges[:, 0]], nodes[edges[:, 1]]
    mids = (A[:, None, :] * (1 - t)[None, :, None] + B[:, None, :] * t[None, :, None]).reshape(-1, 3)
    ids = len(nodes) + np.arange(E * (k - 1)).reshape(E, k - 1)
    return np.concatenate([nodes, mids]), np.concatenate([edges[:, :1], ids, edges[:, 1:2]], axis=1)


def polylines(n_nodes: int, edges: np.ndarray, stop: np.ndarray) -> list[tuple[list[int], list[int]]]:
    """The network's polylines as (edge ids, node ids), each from a stop node (degree ≠ 2, or
    marked in ``stop``) to the next; a closed loop is cut in two so that no polyline starts
    where it ends."""
    a, b = edges[:, 0].tolist(), edges[:, 1].tolist()
    deg = np.bincount(np.concatenate([edges[:, 0], edges[:, 1]]), minlength=n_nodes)
    stop = np.asarray(stop) | (deg != 2)
    incident: list[list[int]] = [[] for _ in range(n_nodes)]
    for e, (u, w) in enumerate(zip(a, b)):
        incident[u].append(e)
        incident[w].append(e)
    seen = np.zeros(len(edges), bool)
    out = []

    def walk(v: int, e: int):
        es, vs = [], [v]
        while True:
            seen[e] = True
            es.append(e)
            v = b[e] if a[e] == v else a[e]
            vs.append(v)
            nxt = [f for f in incident[v] if not seen[f]]
            if stop[v] or not nxt:
                return es, vs
            e = nxt[0]

    def add(es, vs):  # a polyline that ends where it starts is cut in two
        if vs[0] == vs[-1] and len(es) > 1:
            h = len(es) // 2
            out.extend([(es[:h], vs[: h + 1]), (es[h:], vs[h:])])
        else:
            out.append((es, vs))

    for v in np.flatnonzero(stop).tolist():
        for e in incident[v]:
            if not seen[e]:
                add(*walk(v, e))
    for e in range(len(edges)):  # closed loops of degree-2 nodes
        if not seen[e]:
            add(*walk(a[e], e))
    return out


def closest_on_polyline(P: np.ndarray, line: np.ndarray) -> np.ndarray:
    """(n, 3) the closest points on one polyline (m, 3) to the points P."""
    a, ab = line[:-1], np.diff(line, axis=0)
    l2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    t = np.clip(np.einsum("nij,ij->ni", P[:, None, :] - a[None], ab) / l2, 0.0, 1.0)
    Q = a[None] + t[..., None] * ab[None]
    d = np.linalg.norm(Q - P[:, None, :], axis=2)
    return Q[np.arange(len(P)), d.argmin(axis=1)]


def straighten(V: np.ndarray, F: np.ndarray, vids: np.ndarray, targets: np.ndarray,
               min_ratio: float = 0.3, tries: int = 4) -> np.ndarray:
    """New positions with the vertices ``vids`` moved to ``targets`` wherever no triangle
    around them keeps less than ``min_ratio`` of its signed area (turned over or squashed):
    offending moves are halved up to ``tries`` times, then dropped."""
    V = np.array(V, dtype=np.float64)
    if not len(vids):
        return V
    n0 = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    moving = np.zeros(len(V), bool)
    moving[vids] = True
    Ft = F[moving[F].any(axis=1)]
    n0t = n0[moving[F].any(axis=1)]
    a0 = np.maximum(np.einsum("ij,ij->i", n0t, n0t), 1e-300)
    step = np.asarray(targets, dtype=np.float64) - V[vids]
    for attempt in range(tries + 2):
        W = V.copy()
        W[vids] += step
        n1 = np.cross(W[Ft[:, 1]] - W[Ft[:, 0]], W[Ft[:, 2]] - W[Ft[:, 0]])
        bad = np.einsum("ij,ij->i", n1, n0t) / a0 < min_ratio
        if not bad.any():
            return W
        hit = np.zeros(len(V), bool)
        hit[Ft[bad].ravel()] = True
        step[hit[vids]] *= 0.5 if attempt < tries else 0.0
    W = V.copy()
    W[vids] += step
    return W


def _ends_on_distinct_vertices(ends, nodes, on_outline_node, V, fine_outline):
    """Fine vertex of each polyline end: the nearest free one (outline nodes: on the fine
    outline), so that two junctions closer than a fine edge stay two junctions."""
    from scipy.spatial import cKDTree

    trees = {False: (cKDTree(V), None)}
    ov = np.flatnonzero(fine_outline)
    if len(ov):
        trees[True] = (cKDTree(V[ov]), ov)
    taken: set[int] = set()
    out = {}
    ends = list(ends)
    for outline in (False, True):
        sel = [v for v in ends if (bool(on_outline_node[v]) and True in trees) == outline]
        if not sel:
            continue
        tree, ids = trees[outline]
        _, cand = tree.query(nodes[sel], k=min(8, tree.n))
        cand = np.asarray(cand).reshape(len(sel), -1)
        if ids is not None:
            cand = ids[cand]
        for v, row in zip(sel, cand.tolist()):
            pick = next((c for c in row if c not in taken), row[0])
            taken.add(pick)
            out[v] = pick
    return out


def carry(net: Mapping[str, Any], vertices: np.ndarray, faces: np.ndarray,
          smoothing: int = SMOOTHING) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The network ``net`` (a core result's ``nodes``, ``edges``, ``edge_sets``, ``outline``)
    as fine edges on the mesh (vertices, faces): (moved vertex positions, (k, 2) vertex pairs,
    joint-set masks, iterations)."""
    from crackle.config.params import core

    V = np.ascontiguousarray(vertices, dtype=np.float64)
    F = np.ascontiguousarray(faces, dtype=np.int64)
    nodes = np.asarray(net["nodes"], dtype=np.float64).reshape(-1, 3)
    edges = np.asarray(net["edges"], dtype=np.int64).reshape(-1, 4)
    empty = (V, np.zeros((0, 2), np.int64), np.zeros(0, np.uint32), np.zeros(0, np.uint32))
    if not len(edges):
        return empty
    sets = np.asarray(net.get("edge_sets", np.ones(len(edges))), dtype=np.uint32)
    on_outline_node = np.zeros(len(nodes), bool)
    for loop in net.get("outline", []):
        on_outline_node[np.asarray(loop, dtype=np.int64)] = True
    fine_outline = outline_vertices(F, len(V))
    e2 = edges[:, :2]

    # 1. smoothed polylines, subdivided at the fine edge length (the guides)
    pts = smooth_network(nodes, e2, on_outline_node, smoothing) if smoothing else nodes
    fine_edge = float(np.linalg.norm(V[F[:, 0]] - V[F[:, 1]], axis=1).mean())
    net_edge = float(np.linalg.norm(nodes[e2[:, 0]] - nodes[e2[:, 1]], axis=1).mean())
    k = max(1, int(round(net_edge / fine_edge)))
    gp, pieces = subdivide(pts, e2, k)
    if smoothing and k > 1:
        pinned = np.zeros(len(gp), bool)
        pinned[: len(nodes)] = True
        gp = smooth_network(gp, np.stack([pieces[:, :-1], pieces[:, 1:]], axis=2).reshape(-1, 2), pinned, smoothing)
    lines = polylines(len(nodes), e2, on_outline_node)

    # 2. polyline ends on distinct fine vertices
    ends = sorted({vs[0] for _, vs in lines} | {vs[-1] for _, vs in lines})
    at = _ends_on_distinct_vertices(ends, nodes, on_outline_node, V, fine_outline)

    # 3. one guided edge path per polyline
    guides, segs = [], []
    for es, vs in lines:
        ids = [vs[0]]
        for e, v in zip(es, vs[1:]):
            run = pieces[e] if pieces[e, -1] == v else pieces[e, ::-1]
            ids.extend(run[1:].tolist())
        guides.append(gp[ids])
        segs.append((at[vs[0]], at[vs[-1]]))
    offsets = np.concatenate([[0], np.cumsum([len(g) for g in guides])]).astype(np.int64)
    paths = core().trace_segments(V, F.astype(np.uint32), np.asarray(segs, dtype=np.uint32),
                                  np.ascontiguousarray(np.concatenate(guides)), offsets)

    # 4. path vertices onto their guides, ends onto the nodes; the fine outline stays
    vids, targets = [], []
    for path, guide, (_, vs) in zip(paths, guides, lines):
        if len(path) < 2:
            continue
        path = np.asarray(path, dtype=np.int64)
        if len(path) > 2:
            vids.append(path[1:-1])
            targets.append(closest_on_polyline(V[path[1:-1]], guide))
        vids.append(path[[0, -1]])
        targets.append(nodes[[vs[0], vs[-1]]])
    if vids:
        vids_a, targets_a = np.concatenate(vids), np.concatenate(targets)
        keep = ~fine_outline[vids_a]
        vids_a, first = np.unique(vids_a[keep], return_index=True)
        V = straighten(V, F, vids_a, targets_a[keep][first])

    # 5. each fine edge takes the simulated edge at the same arc-length fraction
    pairs, masks, its = [], [], []
    for path, (es, _) in zip(paths, lines):
        if len(path) < 2:
            continue
        path = np.asarray(path, dtype=np.int64)
        seg = np.linalg.norm(np.diff(V[path], axis=0), axis=1)
        mid = (np.cumsum(seg) - seg / 2) / max(float(seg.sum()), 1e-300)
        src = np.asarray(es)[np.minimum((mid * len(es)).astype(np.int64), len(es) - 1)]
        pairs.append(np.stack([path[:-1], path[1:]], axis=1))
        masks.append(sets[src])
        its.append(edges[src, 3].astype(np.uint32))
    if not pairs:
        return (V,) + empty[1:]
    pairs_a = np.concatenate(pairs)
    _, first = np.unique(np.sort(pairs_a, axis=1), axis=0, return_index=True)
    first.sort()
    return V, pairs_a[first], np.concatenate(masks)[first], np.concatenate(its)[first]


def transfer(source: Mapping[str, Any], target: Mapping[str, Any]) -> dict[str, Any]:
    """``target`` (a cut result) with ``face_stress`` and ``displacement`` taken from the
    simulated result ``source``: crack-side vertices from the nearest simulated crack side that
    runs the same way (its face on the same side), other vertices and faces by location."""
    from scipy.spatial import cKDTree

    out = dict(target)
    PV = np.asarray(source["vertices"], dtype=np.float64)
    PF = np.asarray(source["faces"], dtype=np.int64)
    PD = np.asarray(source["displacement"], dtype=np.float64)
    V = np.asarray(target["vertices"], dtype=np.float64)
    F = np.asarray(target["faces"], dtype=np.int64)
    surface = InputSurface(PV, PF)
    # each vertex located once; a face takes the stress of the face its centroid's nearest
    # corner lies in (stress is constant per simulated face and smooth across its neighbours)
    vface, bary = surface.locate(V, k=6)
    D = np.einsum("nk,nkj->nj", bary, PD[PF[vface]])
    out["face_stress"] = np.asarray(source["face_stress"])[vface[F[:, 0]]]
    ps = side_orientation(PF, np.asarray(source["crack_sides"], dtype=np.int64), len(PV))
    fs = side_orientation(F, np.asarray(target["crack_sides"], dtype=np.int64), len(V))
    if len(ps) and len(fs):
        pa, pdir = PV[ps[:, 0]], PV[ps[:, 1]] - PV[ps[:, 0]]
        tree = cKDTree(pa + 0.5 * pdir)
        fdir = V[fs[:, 1]] - V[fs[:, 0]]
        acc, cnt = np.zeros_like(V), np.zeros(len(V))
        for end in (0, 1):
            q = V[fs[:, end]]
            _, cand = tree.query(q, k=min(8, len(ps)))
            cand = cand.reshape(len(q), -1)
            ab = pdir[cand]
            t = np.clip(np.einsum("nkj,nkj->nk", q[:, None] - pa[cand], ab)
                        / np.maximum(np.einsum("nkj,nkj->nk", ab, ab), 1e-300), 0.0, 1.0)
            dist = np.linalg.norm(pa[cand] + t[..., None] * ab - q[:, None], axis=2)
            dist[np.einsum("nkj,nj->nk", ab, fdir) <= 0] = np.inf  # the other side of the crack
            best = dist.argmin(axis=1)
            r = np.arange(len(q))
            ok = np.isfinite(dist[r, best])
            c, tt = cand[r, best], t[r, best][:, None]
            d = (1 - tt) * PD[ps[c, 0]] + tt * PD[ps[c, 1]]
            np.add.at(acc, fs[ok, end], d[ok])
            np.add.at(cnt, fs[ok, end], 1.0)
        hit = cnt > 0
        D[hit] = acc[hit] / cnt[hit, None]
    out["displacement"] = D
    return out
