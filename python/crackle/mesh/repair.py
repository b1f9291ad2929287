"""Real meshes in: repair what can be repaired, refuse the rest clearly, warn about regular
triangulations, remesh on request (thesis §4.3: regular triangulations bias the crack directions).

:func:`repair` runs on every loaded file (``crackle.load``) and says what it changed, one line
per kind of change, in the mesh's ``notes``:

- exact duplicate vertices merged (texture coordinates stay per face corner, so UV seams survive);
- faces that use a vertex twice, or have zero area, removed;
- duplicate faces (the same three vertices) removed;
- faces flipped so that every connected piece is consistently oriented, closed pieces outward;
- non-manifold vertices (faces around them in more than one fan) split, one copy per fan;
- vertices no face uses dropped.

What it cannot repair raises a :class:`crackle.CrackleError` that names the faces: an edge shared
by more than two faces, a piece that cannot be oriented (a Möbius strip). ``--remesh`` does not
help there (``remesh_botsch`` needs a manifold too): the message says to repair the file first.

:func:`regularity` measures how much of a mesh is a regular lattice (valence 6 everywhere, or the
4-8 pattern of Fig. 4.17): such meshes print their pattern into the cracks (Figs. 4.18-4.19), so
loading warns and suggests ``--remesh``; :func:`remesh` is gpytoolbox's ``remesh_botsch``
(isotropic remeshing), which breaks the regularity as the thesis's re-tiling did.
"""

from __future__ import annotations

import numpy as np

from crackle.base.errors import CrackleError, MeshError
from crackle.base.geometry import barycentric, face_areas, face_normals
from crackle.mesh import meshes
from crackle.mesh.meshes import boundary_vertices
from crackle.mesh.surface import InputSurface

#: share of interior vertices in a regular neighbourhood above which a mesh counts as regular
REGULAR_SHARE = 0.5


def _edge_table(F: np.ndarray, n: int):
    """Undirected edges of the faces' half-edges: (edge id per half-edge (3m,), edge count,
    faces per edge). Half-edge k of face f is F[f, k] -> F[f, (k+1) % 3], at row k*m + f."""
    a = np.concatenate([F[:, 0], F[:, 1], F[:, 2]])
    b = np.concatenate([F[:, 1], F[:, 2], F[:, 0]])
    key = np.minimum(a, b) * n + np.maximum(a, b)
    uniq, eid, count = np.unique(key, return_inverse=True, return_counts=True)
    return a, b, eid.reshape(-1), count, uniq


def _drop_unused(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """(V, F) without the vertices no face uses (the rest in order), and how many went."""
    used = np.zeros(len(V), dtype=bool)
    used[F.ravel()] = True
    if used.all():
        return V, F, 0
    return V[used], (np.cumsum(used) - 1)[F], int((~used).sum())


def _plural(k: int, word: str) -> str:
    return f"{k} {word}" + ("" if k == 1 else "s")


def _orient(V: np.ndarray, F: np.ndarray, uv):
    """Consistent orientation per connected piece (closed pieces outward); returns (F, uv,
    number of faces flipped). Raises on a piece that cannot be oriented."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import breadth_first_order, connected_components

    m = len(F)
    a, b, eid, count, _ = _edge_table(F, len(V))
    face = np.tile(np.arange(m), 3)
    two = count[eid] == 2
    order = np.argsort(eid[two], kind="stable")
    hf = face[two][order]
    ha = a[two][order]
    f1, f2 = hf[0::2], hf[1::2]
    # same direction along the shared edge means the two faces disagree
    same = ha[0::2] == ha[1::2]
    G = sp.coo_matrix((np.ones(len(f1)), (f1, f2)), shape=(m, m)).tocsr()
    G = G + G.T
    ncomp, label = connected_components(G, directed=False)
    # a spanning forest (breadth first from each piece's first face), then the parity of each
    # face relative to its root by pointer jumping along the tree: flip[f] = xor of `same`
    # along the path to the root
    key_e = np.minimum(f1, f2) * m + np.maximum(f1, f2)
    order_e = np.argsort(key_e)
    key_s, same_s = key_e[order_e], same[order_e]
    # one breadth-first search from a virtual node joined to each piece's first face
    roots = np.unique(label, return_index=True)[1]
    Gs = sp.coo_matrix((np.ones(len(f1) + len(roots)), (np.r_[f1, np.full(len(roots), m)], np.r_[f2, roots])),
                       shape=(m + 1, m + 1)).tocsr()
    _, p = breadth_first_order(Gs, m, directed=False, return_predecessors=True)
    pred = p[:m].astype(np.int64)
    pred[roots] = roots
    child = np.nonzero(pred != np.arange(m))[0]
    x = np.zeros(m, dtype=bool)
    k = np.minimum(child, pred[child]) * m + np.maximum(child, pred[child])
    x[child] = same_s[np.searchsorted(key_s, k)]
    # pointer jumping: X[f] is the xor along the path from f up to P[f]
    X, P = x.copy(), pred.copy()
    while not (P[P] == P).all():
        X = X ^ X[P]
        P = P[P]
    flip = X
    bad = (flip[f1] ^ flip[f2]) != same
    if bad.any():
        i = int(np.nonzero(bad)[0][0])
        raise MeshError(
            f"the mesh cannot be oriented consistently: faces {int(f1[i])} and {int(f2[i])} (and the piece "
            "they belong to) form a one-sided surface such as a Möbius strip; repair the file first"
        )
    flip = flip.astype(bool)
    # keep each piece's majority orientation (fewest faces flipped)
    turned = np.bincount(label, weights=flip, minlength=ncomp) > 0.5 * np.bincount(label, minlength=ncomp)
    flip ^= turned[label]
    F = F.copy()
    F[flip] = F[flip][:, [0, 2, 1]]
    if uv is not None:
        uv = uv.copy()
        uv[flip] = uv[flip][:, [0, 2, 1]]
    # closed pieces: outward (positive signed volume)
    a, b, eid, count, _ = _edge_table(F, len(V))
    open_edge = count[eid] == 1
    piece_open = np.zeros(ncomp, dtype=bool)
    piece_open[label[np.tile(np.arange(m), 3)[open_edge]]] = True
    vol = np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]]))
    pvol = np.bincount(label, weights=vol, minlength=ncomp)
    inward = ~piece_open & (pvol < 0)
    turn = inward[label]
    F[turn] = F[turn][:, [0, 2, 1]]
    if uv is not None:
        uv[turn] = uv[turn][:, [0, 2, 1]]
    return F, uv, int(np.sum(flip ^ turn))


def _split_fans(V: np.ndarray, F: np.ndarray):
    """One vertex copy per fan of faces around each vertex (fans are joined through the
    vertex's manifold edges); returns (V, F, number of vertices split)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    m = len(F)
    a, b, eid, count, _ = _edge_table(F, len(V))
    face = np.tile(np.arange(m), 3)
    k = np.repeat(np.arange(3), m)
    corner_a = face * 3 + k  # corner of face at vertex a (a = F[face, k])
    corner_b = face * 3 + (k + 1) % 3
    two = count[eid] == 2
    order = np.argsort(eid[two], kind="stable")
    ca, cb = corner_a[two][order], corner_b[two][order]
    va = a[two][order]
    # pair the two half-edges of each edge: the corners at the same vertex get joined
    x1, x2 = slice(0, None, 2), slice(1, None, 2)
    same = va[x1] == va[x2]
    i = np.concatenate([ca[x1], cb[x1]])
    j = np.concatenate([np.where(same, ca[x2], cb[x2]), np.where(same, cb[x2], ca[x2])])
    G = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(3 * m, 3 * m))
    _, comp = connected_components(G, directed=False)
    vert = F.ravel()  # corner c = 3 f + k -> F[f, k]
    pairs, inverse = np.unique(np.c_[vert, comp], axis=0, return_inverse=True)
    fans = np.bincount(pairs[:, 0], minlength=len(V))
    if not (fans > 1).any():
        return V, F, 0
    # the first fan keeps the vertex, the others get copies
    is_first = np.ones(len(pairs), dtype=bool)
    is_first[1:] = pairs[1:, 0] != pairs[:-1, 0]
    new_id = pairs[:, 0].copy()
    extra = np.nonzero(~is_first)[0]
    new_id[extra] = len(V) + np.arange(len(extra))
    Fn = new_id[inverse.reshape(-1)].reshape(-1, 3)
    # the copies sit at the same point, and the core merges vertices with equal positions: move
    # each copy a hair (1e-4 of its fan's size) toward the middle of its fan
    copies = new_id[extra]
    Vn = np.vstack([V, V[pairs[extra, 0]]])
    mid = np.zeros((len(Vn), 3))
    cnt = np.zeros(len(Vn))
    for k in range(3):
        others = (Vn[Fn[:, (k + 1) % 3]] + Vn[Fn[:, (k + 2) % 3]]) / 2
        np.add.at(mid, Fn[:, k], others)
        np.add.at(cnt, Fn[:, k], 1)
    mid = mid[copies] / cnt[copies, None]
    Vn[copies] += 1e-4 * (mid - Vn[copies])
    return Vn, Fn, int((fans > 1).sum())


def repair(vertices: np.ndarray, faces: np.ndarray, corner_uv: np.ndarray | None = None, name: str = "mesh"):
    """(vertices, faces, corner_uv, notes): the mesh repaired as far as it can be, and one line
    per kind of change. Raises CrackleError (naming faces) for what cannot be repaired."""

    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    uv = None if corner_uv is None else np.asarray(corner_uv, dtype=np.float64).reshape(len(F), 3, 2)
    notes: list[str] = []
    if len(F) and (F.min() < 0 or F.max() >= len(V)):
        bad = int(np.nonzero((F < 0).any(1) | (F >= len(V)).any(1))[0][0])
        raise MeshError(f"{name}: face {bad} refers to vertex {F[bad].tolist()} but there are {len(V)} vertices")
    n0 = len(V)
    V, F = merge_duplicate_vertices(V, F)
    if len(V) < n0:
        notes.append(f"merged {_plural(n0 - len(V), 'duplicate vertex')}".replace("vertexs", "vertices"))
    orig = np.arange(len(F))  # the file's face numbers, for messages
    keep = (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])
    diag = float(np.linalg.norm(np.ptp(V, axis=0))) if len(V) else 0.0
    area2 = np.linalg.norm(face_normals(V, F, unit=False), axis=1)
    flat = keep & (area2 <= 1e-12 * diag**2)
    if (~keep).any():
        notes.append(f"removed {_plural(int((~keep).sum()), 'face')} that use a vertex twice")
    if flat.any():
        notes.append(f"removed {_plural(int(flat.sum()), 'zero-area face')}")
    keep &= ~flat
    F, orig = F[keep], orig[keep]
    uv = None if uv is None else uv[keep]
    # duplicate faces: a group with both orientations is a two-sided flap (remove it all),
    # one with a single orientation is repeated (keep the first)
    _, inv, cnt = np.unique(np.sort(F, axis=1), axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    even = (F[:, 0] < F[:, 1]).astype(int) + (F[:, 1] < F[:, 2]) + (F[:, 2] < F[:, 0])  # 2: even permutation
    pos = np.bincount(inv, weights=(even == 2), minlength=len(cnt))
    mixed = (pos > 0) & (pos < cnt)
    keep = ~mixed[inv]
    first = np.zeros(len(F), dtype=bool)
    first[np.unique(inv, return_index=True)[1]] = True
    keep &= first | (cnt[inv] == 1)
    if not keep.all():
        flaps = int(mixed[inv].sum())
        repeated = int((~keep).sum()) - flaps
        if flaps:
            notes.append(f"removed {_plural(flaps, 'face')} that come in pairs facing both ways (two-sided flaps)")
        if repeated:
            notes.append(f"removed {_plural(repeated, 'duplicate face')}")
        F, orig = F[keep], orig[keep]
        uv = None if uv is None else uv[keep]
    if len(F) == 0:
        raise MeshError(f"{name}: no triangle with non-zero area is left")
    # edges of more than two faces: remove the faces around them (leaves small holes)
    a, b, eid, count, _ = _edge_table(F, len(V))
    if (count > 2).any():
        bad_e = np.nonzero(count > 2)[0]
        face = np.tile(np.arange(len(F)), 3)
        drop = np.zeros(len(F), dtype=bool)
        drop[face[np.isin(eid, bad_e)]] = True
        if drop.mean() > 0.05:
            e0 = int(bad_e[0])
            fs = sorted(orig[face[eid == e0]].tolist())
            raise MeshError(
                f"{name}: {_plural(len(bad_e), 'edge')} shared by more than two faces (non-manifold), for "
                f"example the edge of faces {fs}; too many to cut out ({100 * drop.mean():.0f}% of the "
                "faces). --remesh cannot help (remesh_botsch needs a manifold too): fix the file in a mesh "
                "editor first (e.g. MeshLab: Repair non-manifold edges)"
            )
        notes.append(f"removed {_plural(int(drop.sum()), 'face')} around {_plural(len(bad_e), 'non-manifold edge')} "
                     "(edges of more than two faces), leaving small holes")
        F, orig = F[~drop], orig[~drop]
        uv = None if uv is None else uv[~drop]
    F, uv, flipped = _orient(V, F, uv)
    if flipped:
        notes.append(f"flipped {_plural(flipped, 'face')} to orient the surface consistently")
    V, F, split = _split_fans(V, F)
    if split:
        notes.append(f"split {_plural(split, 'non-manifold vertex')} into one copy per fan of faces".replace("vertexs", "vertices"))
    V, F, unused = _drop_unused(V, F)
    if unused:
        notes.append(f"dropped {_plural(unused, 'vertex')} no face uses".replace("vertexs", "vertices"))
    return V, F, uv, notes


def regularity(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Share of interior vertices that sit in a regular lattice neighbourhood: valence 6 with
    six valence-6 neighbours, or valence 4/8 with only 4/8 neighbours (the 4-8 mesh of
    Fig. 4.17). About 0.1-0.2 on unstructured meshes, near 1 on grids and subdivided
    icosahedra."""
    import scipy.sparse as sp

    V = np.asarray(vertices)
    F = np.asarray(faces, dtype=np.int64)
    n = len(V)
    E = np.unique(np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1), axis=0)
    A = sp.coo_matrix((np.ones(2 * len(E)), (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])), shape=(n, n)).tocsr()
    val = np.asarray(A.sum(axis=1)).ravel()
    nb6 = A @ (val == 6).astype(np.float64)
    nb48 = A @ np.isin(val, (4, 8)).astype(np.float64)
    reg = ((val == 6) & (nb6 == val)) | (np.isin(val, (4, 8)) & (nb48 == val))
    interior = ~boundary_vertices(F, n) & (val > 0)
    return float(reg[interior].mean()) if interior.any() else 0.0


def regularity_warning(vertices: np.ndarray, faces: np.ndarray) -> str | None:
    share = regularity(vertices, faces)
    if share <= REGULAR_SHARE:
        return None
    return (f"the mesh looks regular ({100 * share:.0f}% of its interior vertices sit in a defect-free "
            "valence-6 or 4-8 lattice); a regular triangulation prints its pattern into the cracks "
            "(thesis §4.3, Figs. 4.17-4.19): add --remesh to break it")


def remesh(vertices: np.ndarray, faces: np.ndarray, edge: float | None = None, corner_uv=None, iterations: int = 10):
    """Isotropic remeshing with gpytoolbox's ``remesh_botsch`` (target edge length ``edge``,
    input units; default: the input's mean edge length), projected onto the input surface.
    Boundaries are kept. Texture coordinates are carried over per face: each new face takes the
    chart of the input face under its centroid. Returns (vertices, faces, corner_uv, note)."""
    gpy = meshes.gpytoolbox()

    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    E = np.unique(np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1), axis=0)
    mean_edge = float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())
    h = mean_edge if edge is None else float(edge)
    if not np.isfinite(h) or h <= 0:
        raise MeshError(f"--remesh: the edge length must be positive, got {edge}")
    area = float(face_areas(V, F).sum())
    expect = 4.0 * area / (np.sqrt(3.0) * h * h)
    if expect > 5e6:
        raise MeshError(f"--remesh {h:g} would make about {expect:.3g} triangles; choose a longer edge "
                           f"(the mesh's mean edge is {mean_edge:.4g})")
    # remeshing a much finer mesh down is slow (32 s for 320k -> 19k triangles): decimate it
    # first (quadric error, fast-simplification) to 1.5x the target, then remesh that
    Vs, Fs = V, F
    if len(F) > 3 * expect:
        Vs, Fs = decimate(V, F, int(1.5 * expect))
        if len(gpy.non_manifold_edges(Fs.astype(np.int32))):
            # quadric collapses can pinch a thin part into edges of three or more faces
            # (dragon-203k to crackle-glass's spacing), which remesh_botsch refuses: repaired as a
            # loaded mesh is, or, failing that, the mesh is remeshed as it is (slower)
            try:
                Vs, Fs, _, _ = repair(Vs, Fs, name="the decimated mesh")
            except CrackleError:
                Vs, Fs = V, F
    try:
        Vn, Fn = gpy.remesh_botsch(Vs, Fs.astype(np.int32), i=int(iterations), h=h, project=True)
    except Exception as exc:  # gpytoolbox raises assorted errors on bad input
        raise MeshError(f"remeshing the surface (remesh_botsch, edge {h:.4g}) failed ({type(exc).__name__}: {exc}); "
                        "repair the mesh first") from None
    Vn = np.asarray(Vn, dtype=np.float64)
    Fn = np.asarray(Fn, dtype=np.int64)
    Vn, Fn, _ = _drop_unused(Vn, Fn)
    Vn, Fn = _break_regularity(V, F, Vn, Fn, h)
    Vn, Fn = _drop_degenerate(Vn, Fn)
    uv = None
    if corner_uv is not None:
        S = InputSurface(V, F)
        f, _ = S.locate(Vn[Fn].mean(axis=1))
        T = V[F[f]]  # (m, 3, 3): the chart's face
        uv = np.empty((len(Fn), 3, 2))
        for k in range(3):
            L = barycentric(Vn[Fn[:, k]], T)
            uv[:, k] = np.einsum("nk,nkj->nj", L, np.asarray(corner_uv)[f])
    note = (f"remeshed isotropically (remesh_botsch, edge {h:.4g}): {len(F)} -> {len(Fn)} triangles"
            + ("; texture coordinates carried over" if uv is not None else ""))
    return Vn, Fn, uv, note


def decimate(vertices: np.ndarray, faces: np.ndarray, target_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """The mesh simplified to about ``target_faces`` triangles by quadric error collapses
    (fast-simplification, the library trimesh uses for the same)."""
    import fast_simplification

    V = np.ascontiguousarray(vertices, dtype=np.float64)
    F = np.ascontiguousarray(faces, dtype=np.int64)
    reduction = min(max(1.0 - target_faces / max(len(F), 1), 0.0), 0.99)
    Vd, Fd = fast_simplification.simplify(V.astype(np.float32), F.astype(np.int32), target_reduction=reduction)
    return np.asarray(Vd, dtype=np.float64), np.asarray(Fd, dtype=np.int64)


class _MeshSurface:
    """The input mesh as the surface the built-ins' quality pass keeps vertices on
    (crackle.mesh.meshes._smooth): closest point by face location, normals per located face."""

    def __init__(self, V, F):
        self.S = InputSurface(V, F)

    def project(self, P):
        f, b = self.S.locate(P)
        b = b / np.maximum(b.sum(axis=1, keepdims=True), 1e-300)
        return np.einsum("nk,nkj->nj", b, self.S.V[self.S.F[f]])

    def normal(self, P):
        _, f = self.S._tree.query(P)
        return self.S.normals[f]


def _drop_degenerate(V, F):
    """remesh_botsch can leave faces of zero area (the core's rule, base.geometry.degenerate_
    counts) on thin parts — dragon-48k at glaze's spacing: six with two vertices at one point,
    one whose third vertex sits on its boundary edge. A vanishing edge is collapsed by merging
    its ends (its faces, left with a repeated vertex, go); a flat face on a boundary edge whose
    third vertex is interior is removed (that vertex joins the outline, which keeps its shape).
    A mesh with no degenerate face is returned as it is."""
    from crackle.base.geometry import DEGENERATE_AREA, DEGENERATE_EDGE, degenerate_counts

    if not any(degenerate_counts(V, F)[k] for k in ("faces", "edges")):
        return V, F
    n = len(V)
    *_, uniq = _edge_table(F, n)
    ea, eb = uniq // n, uniq % n
    L = np.linalg.norm(V[ea] - V[eb], axis=1)
    short = L <= DEGENERATE_EDGE * np.median(L)
    to = np.arange(n)
    for a, b in zip(ea[short], eb[short]):
        while to[a] != a:
            a = to[a]
        while to[b] != b:
            b = to[b]
        to[max(a, b)] = min(a, b)
    while not np.array_equal(to[to], to):  # each vertex to its root
        to = to[to]
    F = to[F]
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])]
    a = face_areas(V, F)
    flat = np.nonzero(a <= DEGENERATE_AREA * np.median(a))[0]
    if len(flat):
        _, _, eid, count, _ = _edge_table(F, n)
        on_boundary = (count[eid] == 1).reshape(3, -1).T  # per face: half-edges k -> k+1
        bv = boundary_vertices(F, n)
        drop = [f for f in flat  # the third vertex of half-edge k is F[f, (k + 2) % 3]
                if on_boundary[f].sum() == 1 and not bv[F[f][(int(np.argmax(on_boundary[f])) + 2) % 3]]]
        F = np.delete(F, drop, axis=0)
    V, F, _ = _drop_unused(V, F)
    return V, F


def _break_regularity(V0, F0, V, F, h, seed=0):
    """remesh_botsch keeps a regular grid regular when the target edge is near the grid's
    spacing (its splits and collapses are regular too). So: jitter the interior vertices along
    the surface by up to 0.35 h (seeded: the same mesh every time), put them back on the input
    surface, remesh once more from there (a few iterations), and make the result Delaunay by
    edge flips. Boundary vertices stay where remeshing left them."""
    surface = _MeshSurface(V0, F0)
    rng = np.random.default_rng(seed)
    fixed = boundary_vertices(F, len(V))
    fn, A = face_normals(V, F, areas=True)
    N = np.zeros_like(V)
    for k in range(3):
        np.add.at(N, F[:, k], fn * A[:, None])
    N /= np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-300)
    J = rng.uniform(-0.35 * h, 0.35 * h, V.shape)
    J -= np.einsum("ij,ij->i", J, N)[:, None] * N
    J[fixed] = 0.0
    P = V.copy()
    P[~fixed] = surface.project(V[~fixed] + J[~fixed])
    # the jitter must not fold triangles: undo it around any face that turned over
    for _ in range(10):
        fp = face_normals(P, F, unit=False)
        bad = np.einsum("ij,ij->i", fp, fn) <= 0
        if not bad.any():
            break
        idx = np.unique(F[bad])
        P[idx] = V[idx]
    gpy = meshes.gpytoolbox()
    V, F = gpy.remesh_botsch(P, F.astype(np.int32), i=5, h=h, project=True)  # onto the jittered mesh
    V, F = np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64)
    F = meshes.delaunay_flips(V, F, surface.normal)
    return V, F


def merge_duplicate_vertices(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merges vertices with exactly equal coordinates; kept vertices stay in first-occurrence
    order, unreferenced vertices are kept (the core reports them)."""
    _, first, inverse = np.unique(vertices, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    order = np.argsort(first, kind="stable")  # unique rows by first occurrence
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return vertices[np.sort(first)], rank[inverse][faces].astype(np.int64)
