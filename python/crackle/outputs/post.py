"""Post-processing of a result (thesis Chapter 6: crack distance, glaze, widening, curling).

Everything here works on the result arrays (``crackle._core.Result`` shaped mappings, input
units) and returns new arrays; nothing reaches back into the simulation.

- :func:`shade_split` + :func:`crack_distance` + :func:`glaze` — ceramic shading (§6.1, Fig. 6.1,
  eq. 6.1). :func:`shaded` chains them: the mesh ``cracked.ply`` holds.
- :func:`widen` — gaps from the accumulated relaxation displacement D (eq. 6.2) and side walls
  down to the original crack line offset inward along the normal (Fig. 6.5).
- :func:`curl` — curling of the crack rims (eqs. 6.3–6.5) and the under-layer (Fig. 6.7).

Choices where the thesis leaves room (also in the README):

- *Splitting* (§6.1): every non-crack edge whose two ends are both crack vertices is split at its
  midpoint (1→2, 1→3 or 1→4 per triangle); a triangle whose three edges are all crack edges gets
  a centre vertex. Afterwards a triangle holds at most one crack edge, or a single crack vertex,
  as Fig. 6.1 assumes. New vertices get new node ids (``origin`` ≥ the old node count), and the
  node arrays (``nodes``, ``normals``) grow with them; ``crack_sides``, ``edges``, ``tips`` and
  ``outline`` are unchanged (crack edges are never split).
- *Crack distance* is stored per vertex: the distance to the nearest crack segment (zero on crack
  vertices). On a triangle with a crack edge or a crack vertex this is the thesis's h, a or b of
  Fig. 6.1 whenever no other crack is nearer; on other triangles the thesis uses each corner's
  altitude, which makes the wide Gaussian of eq. 6.1 a uniform tint, while the true distance
  makes it a halo. Distances are capped at the surface's bounding-box diagonal.
- *Widening scale* (eq. 6.2): the core's D is γ·ΣF in input units, whose size depends on the run
  (iterations, relaxation steps). The offset is ``D · crack_width · WIDTH_FRACTION · ē / mean|D/γ|``
  (mean over crack vertices, ē the input's mean edge length), so at γ = 1 and
  ``crack_width = 1`` a crack vertex moves on average ``WIDTH_FRACTION`` mean edges away from its
  crack (a gap of about twice that), and the gap grows linearly with γ (none at γ = 0).
- *Side walls* run from each displaced crack side down to the original crack line offset inward
  by ``crack_depth · ē`` along the node normal; both sides of a crack share the bottom vertex of
  each node, so the two walls close the gap in a V. At crack tips (one vertex copy) the wall
  tapers to the surface.
- *Curling* (eqs. 6.3–6.5) starts from the widening offset f_n of each crack vertex; the ring
  average of eqs. 6.4/6.5 is over the vertex and its one-ring (the vertex's own displacement is
  "averaged with" its ring, §6.3), one Jacobi sweep per iteration i = 0..m−1 with
  w = γ_c − i·γ_c/m; eq. 6.5 as docs/thesis-notes.md, "Curling (eq. 6.5)" reads it, d_n = w·c_avg + (1 − w)·l_c·n̂_n.
  The curled layer gets a rim of depth ``crack_depth · ē`` below each curled crack side; the
  under-layer is the widened mesh before curling, moved ``UNDERLAYER_GAP · ē`` inward so that the
  two layers do not coincide where the curled one lies flat.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from crackle.base.geometry import in_sorted, side_orientation, face_normals, unit_rows, vertex_normals  # noqa: F401  (vertex_normals re-exported)
from crackle.config import params as _params

#: at γ = 1 and crack_width = 1, the mean widening offset of a crack vertex, in mean edge lengths
WIDTH_FRACTION = 0.35
#: the under-layer sits this many mean edge lengths inward of the widened surface
UNDERLAYER_GAP = 0.1

def _param(params: Mapping[str, Any] | None, key: str) -> float:
    """Parameter ``key`` of a configuration (or of its ``params`` table), else the core's default."""
    if params is not None and "params" in params and isinstance(params["params"], Mapping):
        params = params["params"]
    if params is not None and key in params:
        return float(params[key])
    return float(_params.defaults()[key])


def mean_edge(result: Mapping[str, Any]) -> float:
    """The input mesh's mean edge length in input units (the core scales the mesh so that its
    mean edge is ``crackle._core.MEAN_EDGE``; ``scale`` is that factor)."""
    scale = float(result.get("scale", 0.0) or 0.0)
    if scale > 0:
        return _params.core().MEAN_EDGE / scale
    v = np.asarray(result["vertices"], dtype=np.float64)
    f = np.asarray(result["faces"], dtype=np.int64)
    e = v[f[:, [1, 2, 0]]] - v[f]
    return float(np.linalg.norm(e, axis=2).mean()) if len(f) else 1.0


def node_gaps(vertices: np.ndarray, top: np.ndarray, origin: np.ndarray, copies: np.ndarray,
              period=None) -> tuple[np.ndarray, np.ndarray]:
    """(nodes, gap): for the crack nodes (``origin`` values) of the vertex copies ``copies``, in
    ascending order, how far the crack has opened there — the widest spread of its copies'
    widened positions ``top`` (eq. 6.2), each copy brought to its node's first image on a tile
    (``period``, (Px, Py) or a vector: images across a seam are a period apart in ``vertices``)."""
    cv = np.unique(copies)
    o = origin[cv]
    order = np.argsort(o, kind="stable")
    cv, o = cv[order], o[order]
    nodes, start = np.unique(o, return_index=True)
    tw = top[cv]
    if period is not None:
        ref = vertices[cv[np.repeat(start, np.diff(np.r_[start, len(cv)]))]]
        per = np.zeros(3)
        per[:len(period)] = np.asarray(period, dtype=np.float64)  # (Px, Py) or a 3-vector
        tw = tw - np.round((vertices[cv] - ref) / np.where(per > 0, per, 1.0)) * per
    gap = np.linalg.norm(np.maximum.reduceat(tw, start, axis=0) - np.minimum.reduceat(tw, start, axis=0), axis=1)
    return nodes, gap


def crack_vertex_mask(result: Mapping[str, Any]) -> np.ndarray:
    """(V,) bool: the vertex copies on a crack side."""
    mask = np.zeros(len(result["vertices"]), dtype=bool)
    sides = np.asarray(result["crack_sides"], dtype=np.int64).reshape(-1, 4)
    mask[sides[:, :2].ravel()] = True
    return mask


def shade_split(result: Mapping[str, Any]) -> dict[str, Any]:
    """The result with triangles split so that each holds at most one crack edge or a single
    crack vertex (§6.1; see the module doc). Returns a new dict (unchanged arrays shared)."""
    out = dict(result)
    v = np.asarray(result["vertices"], dtype=np.float64).reshape(-1, 3)
    f = np.asarray(result["faces"], dtype=np.int64).reshape(-1, 3)
    nv = len(v)
    if len(f) == 0:
        return out
    is_crack = crack_vertex_mask(result)
    sides = np.asarray(result["crack_sides"], dtype=np.int64).reshape(-1, 4)
    crack_keys = np.sort(np.minimum(sides[:, 0], sides[:, 1]) * nv + np.maximum(sides[:, 0], sides[:, 1]))
    a, b = f, f[:, [1, 2, 0]]  # edge j of a face runs from corner j to corner j+1
    both = is_crack[a] & is_crack[b]  # only these can be crack edges (a side's ends are crack vertices)
    a, b = a[both], b[both]
    key = np.minimum(a, b) * nv + np.maximum(a, b)  # of those edges only, in the order of f's (#16)
    on = in_sorted(crack_keys, key)
    on_crack = np.zeros(f.shape, dtype=bool)
    on_crack[both] = on
    split = both & ~on_crack
    centre = on_crack.all(axis=1)
    if not split.any() and not centre.any():
        return out
    # one new vertex per split edge (shared by the faces on both sides), one per centred face
    ukeys, inv = np.unique(key[~on], return_inverse=True)  # key[~on]: the split edges' keys in f's order
    mids = np.full(f.shape, -1, dtype=np.int64)
    mids[split] = nv + inv
    ends = np.stack([ukeys // nv, ukeys % nv], axis=1)
    cfaces = np.flatnonzero(centre)
    cids = nv + len(ukeys) + np.arange(len(cfaces))

    # each face's children where it was, in the order of its pattern below: face i's start at
    # the sum of the counts before it (what a stable sort by parent of the patterns' blocks gave)
    k = split.sum(axis=1)
    count = np.array([1, 2, 3, 4])[k]
    count[centre] = 3
    start = np.cumsum(count) - count
    faces = np.empty((int(count.sum()), 3), dtype=np.uint32)
    parent = np.repeat(np.arange(len(f)), count)
    kept = np.flatnonzero((k == 0) & ~centre)
    faces[start[kept]] = f[kept]

    def place(rows: np.ndarray, *children: np.ndarray) -> None:
        at = start[rows]
        for j, child in enumerate(children):
            faces[at + j] = child

    def rotated(rows: np.ndarray, r: np.ndarray):
        idx = (r[:, None] + np.arange(3)[None, :]) % 3
        return np.take_along_axis(f[rows], idx, 1), np.take_along_axis(mids[rows], idx, 1)

    rows = np.flatnonzero(k == 1)  # edge 0 split: (c0 m0 c2) (m0 c1 c2)
    if len(rows):
        c, m = rotated(rows, np.argmax(split[rows], axis=1))
        place(rows, np.c_[c[:, 0], m[:, 0], c[:, 2]], np.c_[m[:, 0], c[:, 1], c[:, 2]])
    rows = np.flatnonzero(k == 2)  # edges 0, 1 split: (m0 c1 m1) (c0 m0 m1) (c0 m1 c2)
    if len(rows):
        c, m = rotated(rows, (np.argmin(split[rows], axis=1) + 1) % 3)
        place(rows, np.c_[m[:, 0], c[:, 1], m[:, 1]], np.c_[c[:, 0], m[:, 0], m[:, 1]], np.c_[c[:, 0], m[:, 1], c[:, 2]])
    rows = np.flatnonzero(k == 3)
    if len(rows):
        c, m = f[rows], mids[rows]
        place(rows, np.c_[c[:, 0], m[:, 0], m[:, 2]], np.c_[m[:, 0], c[:, 1], m[:, 1]],
              np.c_[m[:, 2], m[:, 1], c[:, 2]], np.c_[m[:, 0], m[:, 1], m[:, 2]])
    if len(cfaces):
        c = f[cfaces]
        place(cfaces, np.c_[c[:, 0], c[:, 1], cids], np.c_[c[:, 1], c[:, 2], cids], np.c_[c[:, 2], c[:, 0], cids])

    # new vertices: positions, nodes, normals, displacement interpolated
    def interp(arr: np.ndarray) -> np.ndarray:
        arr = np.asarray(arr, dtype=np.float64).reshape(len(arr), -1)
        return np.concatenate([arr, arr[ends].mean(axis=1), arr[f[cfaces]].mean(axis=1)])

    origin = np.asarray(result["origin"], dtype=np.int64)
    nodes = np.asarray(result["nodes"], dtype=np.float64).reshape(-1, 3)
    normals = np.asarray(result["normals"], dtype=np.float64).reshape(-1, 3)
    vertices = interp(v)
    n_new = len(vertices) - nv
    new_origin = len(nodes) + np.arange(n_new)
    node_normals = unit_rows(np.concatenate([normals[origin[ends]].sum(axis=1), normals[origin[f[cfaces]]].sum(axis=1)]))
    out.update(
        vertices=vertices,
        faces=faces,
        origin=np.concatenate([origin, new_origin]).astype(np.uint32),
        face_stress=np.asarray(result["face_stress"], dtype=np.float64).reshape(-1, 6)[parent],
        nodes=np.concatenate([nodes, _wrapped(vertices[nv:], result.get("period"))]),
        normals=np.concatenate([normals, node_normals]),
        displacement=interp(result["displacement"]),
        face_parent=parent.astype(np.uint32),
    )
    counts = dict(result.get("counts", {}))
    if counts:
        counts["triangles_out"] = len(faces)
        counts["vertices_out"] = len(vertices)
        counts["shading_splits"] = int(n_new)
        out["counts"] = counts
    return out


def crack_distance(result: Mapping[str, Any], points: np.ndarray | None = None, k: int = 8) -> np.ndarray:
    """Distance from each vertex (or each of ``points``) to the nearest crack segment, in input
    units; 0 on crack vertices, capped at the bounding-box diagonal (module doc). Exact (the
    core's segment grid, ``_core.segment_distances``; ``k`` is kept for callers and unused)."""
    from crackle import _core

    v = np.asarray(result["vertices"], dtype=np.float64).reshape(-1, 3)
    p = v if points is None else np.asarray(points, dtype=np.float64).reshape(-1, 3)
    cap = float(np.linalg.norm(np.ptp(v, axis=0))) if len(v) else 1.0
    sides = np.asarray(result["crack_sides"], dtype=np.int64).reshape(-1, 4)
    if len(sides) == 0 or len(p) == 0:
        return np.full(len(p), cap)
    a = np.ascontiguousarray(v[sides[:, 0]])
    b = np.ascontiguousarray(v[sides[:, 1]])
    d = np.asarray(_core.segment_distances(np.ascontiguousarray(p), a, b, cap))
    if points is None:
        d[crack_vertex_mask(result)] = 0.0
    return d


def glaze_falloff(x: np.ndarray) -> np.ndarray:
    """Eq. 6.1: g = 0.79·e^(−x²/0.03) + 0.3·e^(−x²/0.5), clamped to [0, 1] (x = d/m)."""
    x = np.asarray(x, dtype=np.float64)
    return np.clip(0.79 * np.exp(-x * x / 0.03) + 0.3 * np.exp(-x * x / 0.5), 0.0, 1.0)


def glaze(distance: np.ndarray, result: Mapping[str, Any], params: Mapping[str, Any] | None = None) -> np.ndarray:
    """Eq. 6.1 at crack distances (input units), m = glaze_width · mean edge."""
    m = _param(params, "glaze_width") * mean_edge(result)
    return glaze_falloff(np.asarray(distance, dtype=np.float64) / max(m, 1e-300))


def shaded(result: Mapping[str, Any], params: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """:func:`shade_split` plus per-vertex ``crack_distance`` and ``glaze`` (§6.1): what
    ``cracked.ply`` holds."""
    if "crack_distance" in result and "glaze" in result:
        return dict(result)
    out = shade_split(result)
    out.update(shading(out, params))
    return out


def shading(split: Mapping[str, Any], params: Mapping[str, Any] | None = None) -> dict[str, np.ndarray]:
    """{crack_distance, glaze} per vertex of a :func:`shade_split` result (what :func:`shaded`
    adds to it)."""
    d = crack_distance(split)
    return {"crack_distance": d, "glaze": glaze(d, split, params)}


# --------------------------------------------------------------------------- §6.2 widening


def widening_scale(result: Mapping[str, Any], params: Mapping[str, Any] | None = None) -> float:
    """The factor s of the widening offset s·D (module doc): crack_width · WIDTH_FRACTION · ē ·
    |γ| / mean |D| over crack vertices (0 without cracks or at γ = 0)."""
    d = np.asarray(result["displacement"], dtype=np.float64).reshape(-1, 3)
    gamma = _param(params, "displacement_gain")
    mask = crack_vertex_mask(result)
    if gamma == 0 or not mask.any():
        return 0.0
    mag = float(np.linalg.norm(d[mask], axis=1).mean())  # = γ · mean|D/γ|
    if not np.isfinite(mag) or mag <= 0:
        return 0.0
    return _param(params, "crack_width") * WIDTH_FRACTION * mean_edge(result) * abs(gamma) / mag


def _wrapped(p: np.ndarray, period) -> np.ndarray:
    """Points wrapped into a tile's base cell [-Px/2, Px/2) x [-Py/2, Py/2) (unchanged without a period)."""
    if period is None:
        return p
    q = np.array(p, dtype=np.float64)
    per = np.asarray(period, dtype=np.float64)[:2]
    q[:, :2] -= per * np.floor(q[:, :2] / per + 0.5)
    return q


def widening_offset(result: Mapping[str, Any], params: Mapping[str, Any] | None = None,
                    scale: float | None = None, faces: np.ndarray | None = None,
                    face_cross: np.ndarray | None = None) -> np.ndarray:
    """(V, 3) offset s·D of each vertex copy (eq. 6.2; s from :func:`widening_scale` unless
    given), with inverted triangles untangled (:func:`untangle`). ``faces``: the result's faces
    as (F, 3) int64 where the caller has them already (no second copy; issue #16);
    ``face_cross``: their ``face_normals(vertices, faces, unit=False)``, likewise."""
    d = np.asarray(result["displacement"], dtype=np.float64).reshape(-1, 3)
    s = widening_scale(result, params) if scale is None else float(scale)
    if s == 0:
        return np.zeros_like(d)
    v = np.asarray(result["vertices"], dtype=np.float64).reshape(-1, 3)
    f = np.asarray(result["faces"], dtype=np.int64).reshape(-1, 3) if faces is None else faces
    return untangle(v, f, s * d, face_cross=face_cross)


def untangle(v: np.ndarray, f: np.ndarray, offset: np.ndarray, rounds: int = 50,
             face_cross: np.ndarray | None = None) -> np.ndarray:
    """Offsets with no inverted triangle: the vertices of each triangle that ``v + offset`` turns
    over get the mean offset of their inverted triangles (a triangle moved rigidly cannot invert;
    a triangle never spans a crack, so this never closes a gap); repeated until none is left,
    then the offsets of any still inverted are zeroed. Slivers made by crack splits are what
    invert (measured on mud: 14 of 25,593 triangles at the defaults)."""
    off = np.array(offset, dtype=np.float64)
    f = np.asarray(f, dtype=np.int64)
    v = np.asarray(v, dtype=np.float64)
    n0 = face_normals(v, f, unit=False) if face_cross is None else face_cross  # the caller's: the same bits

    def inverted(cand: np.ndarray) -> np.ndarray:
        # only faces with a moved corner can change their state, and every inverted face is one
        # of them (all its corners move): checking those gives the same set as checking all
        if len(cand) == len(f):  # every face (cand is arange): f and n0 themselves, not copies (#16)
            return cand[np.einsum("ij,ij->i", n0, face_normals(v + off, f, unit=False)) <= 0]
        fc = f[cand]
        n1 = np.cross((v[fc[:, 1]] + off[fc[:, 1]]) - (v[fc[:, 0]] + off[fc[:, 0]]),
                      (v[fc[:, 2]] + off[fc[:, 2]]) - (v[fc[:, 0]] + off[fc[:, 0]]))
        return cand[np.einsum("ij,ij->i", n0[cand], n1) <= 0]

    def touching(moved: np.ndarray) -> np.ndarray:  # faces with a moved corner (= moved[f].any(axis=1))
        return np.flatnonzero(moved[f[:, 0]] | moved[f[:, 1]] | moved[f[:, 2]])

    cand = np.arange(len(f))
    for _ in range(rounds):
        bad = inverted(cand)
        if len(bad) == 0:
            return off
        acc = np.zeros_like(off)
        cnt = np.zeros(len(off))
        mean = off[f[bad]].mean(axis=1)
        for k in range(3):
            np.add.at(acc, f[bad, k], mean)
            np.add.at(cnt, f[bad, k], 1.0)
        hit = cnt > 0
        off[hit] = acc[hit] / cnt[hit, None]
        cand = touching(hit)
    bad = inverted(cand)
    while True:  # last resort: hold the corners of what is still inverted (all held: none is)
        corners = np.unique(f[bad])
        if not off[corners].any():  # nothing left to hold (only degenerate input triangles)
            return off
        off[corners] = 0.0
        moved = np.zeros(len(off), dtype=bool)
        moved[corners] = True
        bad = inverted(touching(moved))


def _walls(f: np.ndarray, sides: np.ndarray, nv: int, bottom: np.ndarray) -> np.ndarray:
    """Wall triangles for each crack side (a→b along its face): (b, a, a_bot), (b, a_bot, b_bot);
    ``bottom`` maps a vertex copy to its bottom vertex. Degenerate triangles are dropped."""
    if len(sides) == 0:
        return np.zeros((0, 3), dtype=np.int64)
    ab = side_orientation(f, sides, nv)
    a, b = ab[:, 0], ab[:, 1]
    t = np.concatenate([np.c_[b, a, bottom[a]], np.c_[b, bottom[a], bottom[b]]])
    keep = (t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2])
    return t[keep]


def widen(result: Mapping[str, Any], params: Mapping[str, Any] | None = None,
          offset: np.ndarray | None = None, face_cross: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Widened surface with side walls (§6.2, Fig. 6.5). Returns vertices (top copies first, in
    the result's order, then one bottom vertex per crack node), faces (surface faces first,
    then walls), face ``part`` (0 surface, 1 wall), per-vertex ``origin`` and ``offset``, and
    ``crack_distance``/``glaze`` where ``result`` has them (0 and 1 on the bottoms).
    ``face_cross``: the result's ``face_normals(vertices, faces, unit=False)`` where the caller
    has them (:func:`untangle`)."""
    v = np.asarray(result["vertices"], dtype=np.float64).reshape(-1, 3)
    f = np.asarray(result["faces"], dtype=np.int64).reshape(-1, 3)
    origin = np.asarray(result["origin"], dtype=np.int64)
    nodes = np.asarray(result["nodes"], dtype=np.float64).reshape(-1, 3)
    normals = np.asarray(result["normals"], dtype=np.float64).reshape(-1, 3)
    sides = np.asarray(result["crack_sides"], dtype=np.int64).reshape(-1, 4)
    nv = len(v)
    offset = (widening_offset(result, params, faces=f, face_cross=face_cross) if offset is None
              else np.asarray(offset, dtype=np.float64))
    top = v + offset
    mask = crack_vertex_mask(result)
    depth = _param(params, "crack_depth") * mean_edge(result)
    # one bottom vertex per crack node with two or more copies; tips taper to their own copy
    cverts = np.flatnonzero(mask)
    corig = origin[cverts]
    period = result.get("period") if hasattr(result, "get") else None
    if period is not None:  # a tile: the images of a node across a seam each get their own bottom
        per = np.r_[np.asarray(period, dtype=np.float64)[:2], 1.0]
        k = np.round((v[cverts] - nodes[corig]) / per)[:, :2].astype(np.int64)
        corig = corig * 9 + (k[:, 0] + 1) * 3 + (k[:, 1] + 1)
    uorig, where, copies = np.unique(corig, return_inverse=True, return_counts=True)
    where = where.reshape(-1)  # corig = uorig[where]
    bottom = np.arange(nv)  # identity: a tip's bottom is itself
    deep = copies >= 2
    bid = np.full(len(uorig), -1)
    bid[deep] = nv + np.arange(deep.sum())
    sel = deep[where]
    bottom[cverts[sel]] = bid[where[sel]]
    bot_orig = uorig[deep]
    if period is not None:
        code = bot_orig % 9
        bot_orig = bot_orig // 9
        shift = np.c_[code // 3 - 1, code % 3 - 1, np.zeros(len(code))] * per
        bot_pos = nodes[bot_orig] + shift - depth * normals[bot_orig]
    else:
        bot_pos = nodes[bot_orig] - depth * normals[bot_orig]
    walls = _walls(f, sides, nv, bottom)
    faces = np.empty((len(f) + len(walls), 3), dtype=np.uint32)  # as uint32 straight away, no int64 concatenation (#16)
    faces[:len(f)] = f
    faces[len(f):] = walls
    out = {
        "vertices": np.concatenate([top, bot_pos]),
        "faces": faces,
        "part": np.r_[np.zeros(len(f), np.uint8), np.ones(len(walls), np.uint8)],
        "origin": np.r_[origin, bot_orig].astype(np.uint32),
        "offset": np.concatenate([offset, np.zeros((len(bot_orig), 3))]),
        "bottom": bottom,
        "n_top": nv,
    }
    for key, fill in (("crack_distance", 0.0), ("glaze", 1.0)):
        if key in result:
            out[key] = np.r_[np.asarray(result[key], dtype=np.float64), np.full(len(bot_orig), fill)]
    return out


def inverted_faces(before: np.ndarray, after: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Indices of faces whose normal turned by more than 90° between two vertex arrays."""
    f = np.asarray(faces, dtype=np.int64)
    n0 = face_normals(np.asarray(before, dtype=np.float64), f, unit=False)
    n1 = face_normals(np.asarray(after, dtype=np.float64), f, unit=False)
    return np.flatnonzero(np.einsum("ij,ij->i", n0, n1) <= 0)


# --------------------------------------------------------------------------- §6.3 curling


def _ring_operator(f: np.ndarray, nv: int):
    """Sparse row-normalised (I + A): the mean over a vertex and its one-ring."""
    from scipy import sparse

    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
    a = sparse.coo_matrix((np.ones(len(i)), (i, j)), shape=(nv, nv)).tocsr()
    a.data[:] = 1.0  # each neighbour once
    a = a + sparse.identity(nv, format="csr")
    deg = np.asarray(a.sum(axis=1)).ravel()
    return sparse.diags(1.0 / deg) @ a


def _seam_images(result: Mapping[str, Any]) -> np.ndarray | None:
    """On a tile (``period``): per vertex, one representative of the vertices that are images
    of the same copy across a seam (the unwrapped mesh gives each its own id), found as the
    ends of the same periodic edge in the faces on either side of a seam (crack sides, which
    separate copies, left out); None on other results."""
    period = result.get("period") if hasattr(result, "get") else None
    if period is None:
        return None
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    v = np.asarray(result["vertices"], dtype=np.float64).reshape(-1, 3)
    f = np.asarray(result["faces"], dtype=np.int64).reshape(-1, 3)
    o = np.asarray(result["origin"], dtype=np.int64)
    nv = len(v)
    a, b = f.reshape(-1), f[:, [1, 2, 0]].reshape(-1)
    sides = np.asarray(result["crack_sides"], dtype=np.int64).reshape(-1, 4)
    cut = np.zeros(0, np.int64) if not len(sides) else np.unique(np.r_[sides[:, 0] * nv + sides[:, 1],
                                                                        sides[:, 1] * nv + sides[:, 0]])
    keep = ~np.isin(a * nv + b, cut)
    a, b = a[keep], b[keep]
    vec = np.round((v[b, :2] - v[a, :2]) * 1e6).astype(np.int64)  # an edge's vector names it among those of a node pair
    fwd = np.stack([o[a], o[b], vec[:, 0], vec[:, 1]], axis=1)
    rev = np.stack([o[b], o[a], -vec[:, 0], -vec[:, 1]], axis=1)
    both = np.concatenate([fwd, rev])
    _, inv = np.unique(both, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    k1, k2 = inv[:len(a)], inv[len(a):]
    # half-edge i (a→b) meets half-edge j (b'→a') where fwd[i] == rev[j]: a ~ a', b ~ b'
    order = np.argsort(k2, kind="stable")
    pos = np.searchsorted(k2[order], k1)
    pos = np.minimum(pos, len(order) - 1)
    hit = k2[order][pos] == k1
    i, j = np.flatnonzero(hit), order[pos[hit]]
    pairs = np.r_[np.c_[a[i], b[j]], np.c_[b[i], a[j]]]
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(nv, nv))
    _, comp = connected_components(g, directed=False)
    return comp


def curl_displacement(result: Mapping[str, Any], offset: np.ndarray, params: Mapping[str, Any] | None = None) -> np.ndarray:
    """(V, 3) curl displacement d_n of each vertex copy (eqs. 6.3–6.5, module doc), from the
    widening offset f_n of the crack vertices. On a tile the one-ring means run over the
    periodic mesh (a vertex's images across a seam are one vertex), so the curl wraps."""
    v = np.asarray(result["vertices"], dtype=np.float64).reshape(-1, 3)
    f = np.asarray(result["faces"], dtype=np.int64).reshape(-1, 3)
    n_hat = vertex_normals(v, f)
    crack = crack_vertex_mask(result)
    off = np.asarray(offset, dtype=np.float64)[:len(v)]
    images = _seam_images(result)
    if images is None:
        return _curl(f, n_hat, crack, off, params)
    # the curl of the wrapped mesh (normals and offsets as at the first image), read back at every image
    _, first, rep = np.unique(images, return_index=True, return_inverse=True)
    rep = rep.reshape(-1)
    return _curl(rep[f], n_hat[first], crack[first], off[first], params)[rep]


def _curl(f: np.ndarray, n_hat: np.ndarray, crack: np.ndarray, off: np.ndarray, params) -> np.ndarray:
    """eqs. 6.3–6.5 on a mesh's faces ``f``: vertex normals ``n_hat``, ``crack`` marks the crack
    vertices, ``off`` their widening offsets."""
    nv = len(n_hat)
    xi, mu = _param(params, "curl_xi"), _param(params, "curl_mu")
    m = int(_param(params, "curl_iterations"))
    gamma = _param(params, "curl_gamma")
    l_f = np.linalg.norm(off, axis=1)
    d = np.zeros((nv, 3))
    d[crack] = (mu * l_f[crack])[:, None] * (xi * unit_rows(off[crack]) + (1.0 - xi) * n_hat[crack])  # eq. 6.3
    if m <= 0:
        return d
    ring = _ring_operator(f, nv)
    for i in range(m):
        w = gamma - i * (gamma / m)
        c_avg = ring @ d
        l_c = np.linalg.norm(c_avg, axis=1, keepdims=True)
        new = l_c * ((1.0 - w) * unit_rows(c_avg) + w * n_hat)  # eq. 6.4
        new[crack] = w * c_avg[crack] + (1.0 - w) * l_c[crack] * n_hat[crack]  # eq. 6.5 (docs/thesis-notes.md, "Curling (eq. 6.5)")
        d = new
    return d


def curl(result: Mapping[str, Any], widened: Mapping[str, Any] | None = None,
         params: Mapping[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(curled layer, under-layer) (§6.3, Fig. 6.7; module doc). Both are dicts like
    :func:`widen`'s; the curled layer's ``curl`` holds each vertex's curl displacement."""
    if widened is None:
        widened = widen(result, params)
    v = np.asarray(result["vertices"], dtype=np.float64).reshape(-1, 3)
    f = np.asarray(result["faces"], dtype=np.int64).reshape(-1, 3)
    sides = np.asarray(result["crack_sides"], dtype=np.int64).reshape(-1, 4)
    nv = len(v)
    me = mean_edge(result)
    d = curl_displacement(result, widened["offset"], params)
    top = widened["vertices"][:nv] + d
    n_hat = vertex_normals(v, f)
    crack = np.flatnonzero(crack_vertex_mask(result))
    bottom = np.arange(nv)
    bottom[crack] = nv + np.arange(len(crack))  # a rim vertex below every crack copy
    rim = top[crack] - _param(params, "crack_depth") * me * n_hat[crack]
    walls = _walls(f, sides, nv, bottom)
    origin = np.asarray(result["origin"], dtype=np.int64)
    curled = {
        "vertices": np.concatenate([top, rim]),
        "faces": np.concatenate([f, walls]).astype(np.uint32),
        "part": np.r_[np.zeros(len(f), np.uint8), np.ones(len(walls), np.uint8)],
        "origin": np.r_[origin, origin[crack]].astype(np.uint32),
        "curl": np.concatenate([d, d[crack]]),
        "n_top": nv,
    }
    for key in ("crack_distance", "glaze"):
        if key in widened:
            curled[key] = np.r_[widened[key][:nv], widened[key][crack]]
    # the under-layer: the widened mesh, moved inward along its normals
    wv = np.asarray(widened["vertices"], dtype=np.float64)
    nodes_n = np.asarray(result["normals"], dtype=np.float64).reshape(-1, 3)
    wn = np.concatenate([n_hat, nodes_n[np.asarray(widened["origin"], dtype=np.int64)[nv:]]])
    under = {k: val for k, val in widened.items()}
    under["vertices"] = wv - UNDERLAYER_GAP * me * wn
    return curled, under
