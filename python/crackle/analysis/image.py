"""Crack network from a photograph or mask, for `crackle analyze IMAGE`.

The image becomes a network in the same form as `cracks.json` (nodes, edges, outline, area), so
that `crackle.analyze.analyze_network` measures photographs and simulated patterns by one code
path. Pipeline: greyscale -> threshold (Otsu unless given; dark cracks unless inverted) -> small
specks and holes removed -> skeleton (scikit-image) -> pixel paths (skan) -> spurs pruned,
junction pairs joined by a path shorter than `merge_px` merged into one node (a thick X crossing
skeletonises into two Y's less than a crack width apart) -> junctions moved onto their branches'
meeting point -> cracks that reach the image edge snapped onto it.

Coordinates are pixels with x to the right and y *up* (x = column, y = height - 1 - row), so that
orientations match `crackmap.png`-style drawings of planar patterns; the outline is the image
rectangle [-0.5, W - 0.5] x [-0.5, H - 0.5] and the area is W * H. Crop frames and dark margins
off a photograph first: anything dark along the edge is taken for a crack running along it.
"""

import math

import numpy as np

from crackle.base.errors import AnalyzeError

MERGE_WIDTHS = 1.0  # junctions joined by a skeleton path shorter than this many crack widths are one
MOVE_WIDTHS = 1.5  # the farthest a junction moves onto its branches' meeting point, in crack widths
BRIDGE_SHARE = 0.6  # share of a bridge's pixels (between the crack ends) that must be ridge
IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".gif", ".webp", ".pgm", ".ppm"}


class ImageError(AnalyzeError):
    """The image cannot be read or holds nothing to analyse (a user-fixable problem)."""


def load_grey(image) -> np.ndarray:
    """Greyscale in [0, 1] (float) from a path or an array; a boolean array passes through as a mask.

    Transparent pixels are composited onto white, the background colour of a crack map.
    """
    if isinstance(image, np.ndarray):
        arr = image
    else:
        from PIL import Image, UnidentifiedImageError

        try:
            with Image.open(image) as im:
                im.load()
                if im.mode in ("RGBA", "LA", "PA") or "transparency" in im.info:
                    im = im.convert("RGBA")
                    bg = Image.new("RGBA", im.size, (255, 255, 255, 255))
                    im = Image.alpha_composite(bg, im)
                arr = np.asarray(im.convert("L"), dtype=np.float64) / 255.0
        except FileNotFoundError:
            raise ImageError(f"{image}: no such file") from None
        except (UnidentifiedImageError, OSError, ValueError) as exc:
            msg = " ".join(str(exc).split())
            raise ImageError(f"{image}: cannot read image ({msg})") from None
        return arr
    if arr.dtype == bool:
        if arr.ndim != 2:
            raise ImageError(f"a mask must be 2-D, got shape {arr.shape}")
        return arr
    arr = np.asarray(arr, dtype=np.float64)
    if arr.ndim == 3 and arr.shape[2] in (3, 4):
        arr = arr[..., :3] @ np.array([0.2125, 0.7154, 0.0721])
    if arr.ndim != 2:
        raise ImageError(f"an image array must be 2-D (grey) or H x W x 3/4 (colour), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ImageError("the image array holds NaN or infinite values")
    hi = float(arr.max()) if arr.size else 0.0
    if hi > 1.0:
        arr = arr / (255.0 if hi <= 255.0 else hi)
    return arr


def crack_mask(grey: np.ndarray, invert: bool = False, threshold=None):
    """Boolean crack mask and the threshold used (grey units in [0, 1]; a value > 1 means 0-255)."""
    if grey.dtype == bool:
        return grey.copy(), None
    if threshold is None:
        from skimage.filters import threshold_otsu

        if float(grey.max()) - float(grey.min()) < 1e-12:
            raise ImageError("the image has a single grey level: nothing to threshold")
        t = float(threshold_otsu(grey))
    else:
        t = float(threshold)
        if t > 1.0:
            t /= 255.0
    mask = grey > t if invert else grey < t
    return mask, t


def _remove_small(mask: np.ndarray, min_px: int, holes: bool) -> np.ndarray:
    """Drop connected components (or fill holes) smaller than `min_px` pixels (8-connected objects)."""
    from scipy import ndimage

    target = ~mask if holes else mask
    structure = np.ones((3, 3), bool) if not holes else None
    lab, n = ndimage.label(target, structure=structure)
    if n == 0:
        return mask
    sizes = np.bincount(lab.ravel())
    small = sizes < min_px
    small[0] = False
    if holes:
        # background touching the image edge is not a hole
        edge = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
        small[edge] = False
        return mask | small[lab]
    return mask & ~small[lab]


def _components(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    g = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    return connected_components(g, directed=False)[1]


def _scales(mask: np.ndarray, merge_px):
    """(width, merge_px, border_px) in pixels: the crack width measured from the distance transform on
    the skeleton (edge-padded: the image border is not background), `merge_px` (default
    `MERGE_WIDTHS` widths, at least 3) and the distance from the edge within which a crack end
    counts as on it (a crack width, at least 2 px)."""
    from scipy import ndimage
    from skimage.morphology import skeletonize

    dt = ndimage.distance_transform_edt(np.pad(mask, 1, mode="edge"))[1:-1, 1:-1]
    sk0 = skeletonize(mask) if mask.any() else mask
    width = max(1.0, 2.0 * float(np.median(dt[sk0])) - 1.0) if sk0.any() else 1.0
    if merge_px is None:
        merge_px = max(3.0, MERGE_WIDTHS * width)
    merge_px = float(merge_px)
    if not merge_px >= 0:
        raise ImageError(f"--merge must be >= 0, got {merge_px}")
    border_px = max(2.0, float(width), 0.5 * merge_px)
    return width, merge_px, border_px


def _prune_spurs(npx, src, dst, lengths, near_border, keep, spur_px, min_len, edge_dist=None, fork_px=0.0):
    """Iterative spur pruning on the kept skeleton paths (in place on `keep`).

    A free end's chain (through nodes left with two branches) that reaches a junction within
    `spur_px` is a spur — grain or a burr of the thinning — and goes, unless the end is at the
    image edge; a chain with a free end at both ends goes when shorter than `min_len`. Removing
    a spur can leave its junction with two branches (it dissolves) or one (its chain is measured
    again), so forked burrs go as a whole while a crack that forks near its tip keeps one fork.
    A crack that widens where it meets the image edge thins into a fork there: a chain to the
    edge shorter than `fork_px` from a junction within `fork_px` of the edge (`edge_dist`, px) goes.
    """
    if edge_dist is None:
        edge_dist = np.full(npx, np.inf)
    deg = np.zeros(npx, np.int64)
    adj = {}
    for p in np.flatnonzero(keep).tolist():
        a, b = int(src[p]), int(dst[p])
        deg[a] += 1
        deg[b] += 1
        adj.setdefault(a, set()).add(p)
        adj.setdefault(b, set()).add(p)
    lengths = lengths.tolist()
    src_l, dst_l = src.tolist(), dst.tolist()
    queue = [v for v in adj if deg[v] == 1]
    while queue:
        e = queue.pop()
        if deg[e] != 1:
            continue
        chain, total, v, p = [], 0.0, e, next(iter(adj[e]))
        seen = set()
        while True:
            chain.append(p)
            seen.add(p)
            total += lengths[p]
            w = dst_l[p] if src_l[p] == v else src_l[p]
            if deg[w] != 2 or w == e:
                break
            nxt = [q for q in adj[w] if q not in seen]
            if not nxt:
                break
            v, p = w, nxt[0]
        if deg[w] == 1:  # a lone piece; one from edge to edge (a crack across a corner) stays
            drop = total < min_len and not (near_border[e] and near_border[w])
        elif deg[w] >= 3:  # a spur; one to the image edge stays unless it forks off a crack at the edge
            drop = total < spur_px and (not near_border[e] or (total < fork_px and edge_dist[w] < fork_px + 2))
        else:
            drop = False
        if not drop:
            continue
        for q in chain:
            keep[q] = False
            for u in (src_l[q], dst_l[q]):
                deg[u] -= 1
                adj[u].discard(q)
        if deg[w] == 1:
            queue.append(w)
    return keep


def _prune_paths(skel, deg, src, dst, lengths, near_border, merge_px, spur_px=None, min_len=None, edge_dist=None,
                 blob_px=None):
    """(keep, label): which skeleton paths stay (spurs, specks, tiny loops and the short paths
    between two junctions dropped) and, per pixel, the cluster of junctions merged into one node."""
    npx = len(deg)
    keep = np.ones(skel.n_paths, bool)
    e1, e2 = deg[src] == 1, deg[dst] == 1
    blob_px = merge_px if blob_px is None else max(float(blob_px), merge_px)
    speck = e1 & e2 & (lengths < blob_px)
    tiny_loop = (src == dst) & (lengths < 4.0 * blob_px)  # a loop smaller than a blob_px square
    keep &= ~(speck | tiny_loop)
    spur_px = blob_px if spur_px is None else max(float(spur_px), blob_px)
    min_len = blob_px if min_len is None else max(float(min_len), blob_px)
    _prune_spurs(npx, src, dst, lengths, near_border, keep, spur_px, min_len, edge_dist, blob_px)

    ends = np.bincount(src[keep], minlength=npx) + np.bincount(dst[keep], minlength=npx)
    junction = ends >= 3
    merge = keep & (src != dst) & junction[src] & junction[dst] & (lengths < merge_px)
    # junctions around a hole in a blob (short paths between them closing a loop, each shorter
    # than blob_px) are one junction too: the hole is the thinning's, not a cell
    near = keep & (src != dst) & junction[src] & junction[dst] & (lengths < blob_px)
    if near.any():
        lab = _components(npx, src[near], dst[near])
        n_edges = np.bincount(lab[src[near]], minlength=npx)
        n_nodes = np.bincount(lab[np.unique(np.concatenate([src[near], dst[near]]))], minlength=npx)
        merge |= near & (n_edges[lab[src]] >= n_nodes[lab[src]])
    label = _components(npx, src[merge], dst[merge])
    # paths inside a merged cluster disappear; the cluster becomes one node at its centroid
    keep &= ~merge
    return keep, label


def _path_graph(skel, coords, keep, label, H):
    """(pos, node_of_px, edges) of the kept paths, or None where fewer than two pixels are left:
    one node per merged cluster at its centroid (x, y up), one edge per step along a path."""
    indptr = skel.paths.indptr
    ind = skel.paths.indices
    npx = len(coords)
    in_kept = np.repeat(keep, np.diff(indptr))
    pid = np.repeat(np.arange(skel.n_paths), np.diff(indptr))[in_kept]
    flat = ind[in_kept]
    if len(flat) < 2:
        return None
    used = np.unique(flat)
    # node ids: one per cluster label among used pixels
    lab_used = label[used]
    uniq_lab, node_of_used = np.unique(lab_used, return_inverse=True)
    n_nodes = len(uniq_lab)
    xy = np.column_stack([coords[used, 1], H - 1 - coords[used, 0]])
    cnt = np.bincount(node_of_used, minlength=n_nodes).astype(np.float64)
    pos = np.column_stack([np.bincount(node_of_used, xy[:, 0], n_nodes) / cnt,
                           np.bincount(node_of_used, xy[:, 1], n_nodes) / cnt])
    node_of_label = np.full(npx, -1, np.int64)
    node_of_label[uniq_lab] = np.arange(n_nodes)
    node_of_px = node_of_label[label]  # every pixel of a merged cluster maps to the cluster's node

    a = node_of_px[flat[:-1]]
    b = node_of_px[flat[1:]]
    same_path = pid[:-1] == pid[1:]
    ok = same_path & (a != b)
    edges = np.column_stack([a[ok], b[ok]])
    return pos, node_of_px, edges


def _refine_junctions(pos, skel, coords, keep, node_of_px, edges, H: int, width: float) -> int:
    """Move each junction node (in place) to the least-squares meeting point of its branches' lines;
    the number moved.

    A skeleton junction is not where the cracks meet: the medial axis of a T sits at the centre of
    the largest circle inside the blob, pulled towards the stem by about half a crack width, and
    the through crack's two branches then read as bent (a T read as a Y), the short piece between
    two T's facing across a crack as slanting. Each branch's line is fitted (principal axis) to its
    pixels at arc `width` to `5 width` from the junction (at least 8 px), past the blob; a branch
    shorter than that has no line of its own. The node goes to the point nearest to all lines
    (two of them at least, not parallel), unless that is more than `MOVE_WIDTHS` crack widths away.
    """
    indptr, ind = skel.paths.indptr, skel.paths.indices
    deg = np.bincount(edges.ravel(), minlength=len(pos))
    n = len(pos)
    A = np.zeros((n, 2, 2))
    b = np.zeros((n, 2))
    lines = np.zeros(n, np.int64)
    skip = max(1.0, float(width))
    reach = skip + max(8.0, 4.0 * float(width))
    for p in np.flatnonzero(keep).tolist():
        px = ind[indptr[p]:indptr[p + 1]]
        if len(px) < 4:
            continue
        xy = np.column_stack([coords[px, 1], H - 1 - coords[px, 0]])
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        for end, a in ((px[0], arc), (px[-1], arc[-1] - arc)):
            v = int(node_of_px[end])
            if deg[v] < 3:
                continue
            sel = (a >= skip) & (a <= reach)
            if sel.sum() < 3 or arc[-1] < reach:
                continue
            q = xy[sel]
            c = q.mean(axis=0)
            u = np.linalg.svd(q - c, full_matrices=False)[2][0]
            M = np.eye(2) - np.outer(u, u)
            A[v] += M
            b[v] += M @ c
            lines[v] += 1
    moved = np.zeros(n, bool)
    zone = np.zeros(n)
    for v in np.flatnonzero((lines >= 2) & (deg >= 3)).tolist():
        w = np.linalg.eigvalsh(A[v])
        if w[0] < 0.05 * w[1]:  # all lines nearly parallel: no meeting point
            continue
        x = np.linalg.solve(A[v], b[v])
        step = float(np.hypot(*(x - pos[v])))
        if step <= MOVE_WIDTHS * max(1.0, width):
            pos[v] = x
            moved[v] = True
            zone[v] = max(skip, 2.0 * step)
    if not moved.any():
        return 0
    # the blob's pixels (within `skip`, or twice the step, of a moved junction) go onto the
    # straight line from the junction to the branch's pixel there: no branch crosses another
    for p in np.flatnonzero(keep).tolist():
        px = ind[indptr[p]:indptr[p + 1]]
        m0, m1 = bool(moved[node_of_px[px[0]]]), bool(moved[node_of_px[px[-1]]])
        if len(px) < 3 or not (m0 or m1):
            continue
        xy = np.column_stack([coords[px, 1], H - 1 - coords[px, 0]])
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        total = arc[-1]
        s0, s1 = float(zone[node_of_px[px[0]]]), float(zone[node_of_px[px[-1]]])
        a_end, b_start = pos[node_of_px[px[0]]], pos[node_of_px[px[-1]]]
        inner = np.arange(1, len(px) - 1)
        if s0 + s1 >= total:  # a short piece between two junctions: straight from one to the other
            f = arc[inner] / max(total, 1e-9)
            pos[node_of_px[px[inner]]] = a_end + f[:, None] * (b_start - a_end)
            continue
        if m0:
            i0 = int(np.searchsorted(arc, s0))
            sel = inner[inner < i0]
            f = arc[sel] / max(arc[i0], 1e-9)
            pos[node_of_px[px[sel]]] = a_end + f[:, None] * (xy[i0] - a_end)
        if m1:
            i1 = int(np.searchsorted(arc, total - s1, side="right")) - 1
            sel = inner[inner > i1]
            f = (total - arc[sel]) / max(total - arc[i1], 1e-9)
            pos[node_of_px[px[sel]]] = b_start + f[:, None] * (xy[i1] - b_start)
    return int(moved.sum())


def _snap_to_edge(pos: np.ndarray, end_nodes: np.ndarray, edges: np.ndarray, W: int, H: int, border_px: float):
    """Move the free crack ends within `border_px` of the image edge onto the outline rectangle (in place)."""
    node_deg = np.bincount(edges.ravel(), minlength=len(pos))
    snap = end_nodes[node_deg[end_nodes] == 1]
    if len(snap):
        x, y = pos[snap, 0], pos[snap, 1]
        d = np.column_stack([x + 0.5, W - 0.5 - x, y + 0.5, H - 0.5 - y])
        side = d.argmin(axis=1)
        close = d[np.arange(len(snap)), side] <= border_px + 0.5
        s, sd = snap[close], side[close]
        pos[s[sd == 0], 0] = -0.5
        pos[s[sd == 1], 0] = W - 0.5
        pos[s[sd == 2], 1] = -0.5
        pos[s[sd == 3], 1] = H - 0.5


def _lengths(H: int, W: int, width: float, merge_px: float):
    """(spur_px, min_len): the longest spur pruned and the shortest lone piece kept, in pixels:
    four crack widths, and at least 1.2% of the image's mean side (a burr of the thinning or a
    grain speck is small against the picture, a crack is not)."""
    side = float(np.sqrt(H * W))
    spur = max(merge_px, 4.0 * width, 0.012 * side)
    return spur, max(spur, 0.02 * side)


def extract_mask(grey: np.ndarray, invert=None, threshold=None, debug=None):
    """(crack mask, meta) of a grey image: drawings and masks thresholded (Otsu, or `threshold`),
    photographs through `crackle.analysis.photo`; `invert` None detects the polarity."""
    from crackle.analysis import photo

    meta = {}
    if grey.dtype == bool:
        meta.update(mode="mask", polarity="given", invert=False, threshold=None)
        return grey.copy(), meta
    lo, hi = photo.grey_levels(grey)
    if float(grey.max()) - float(grey.min()) < 1e-12 or (threshold is None and hi - lo < 0.02):
        raise ImageError("the image is blank (a single grey level): no cracks to find")
    two = threshold is not None or photo.is_two_level(grey)
    if invert is None:
        invert = photo.light_cracks(grey, two)
        meta["polarity"] = "detected"
    else:
        meta["polarity"] = "given"
    meta["invert"] = bool(invert)
    if two:
        mask, t = crack_mask(grey, invert, threshold)
        meta.update(mode="drawing", threshold=t)
        return mask, meta
    dark = 1.0 - grey if invert else grey
    H, W = grey.shape
    mask, pm = photo.photo_mask(dark, _lengths(H, W, 1.0, 3.0)[1], debug)
    meta.update(mode="photo", threshold=None, **pm)
    return mask, meta


def _kept_pixels(skel, coords, keep, shape):
    """Boolean image of the pixels on the kept paths."""
    indptr, ind = skel.paths.indptr, skel.paths.indices
    pix = ind[np.repeat(keep, np.diff(indptr))]
    out = np.zeros(shape, bool)
    out[coords[pix, 0].astype(int), coords[pix, 1].astype(int)] = True
    return out


def _bridges(kept: np.ndarray, gap_px: float, border_px: float, evidence=None, floor=None, end_px=0.0):
    """Line segments (r0, c0, r1, c1) that close the gaps in front of free crack ends.

    A crack whose last stretch is too faint for the threshold ends a few pixels short of the
    crack it runs into. From each free end (one neighbour, not at the image edge) the direction
    is taken over its last `gap_px / 2` pixels; the nearest crack pixel within `gap_px`, inside
    a 40 deg cone ahead and not on the end's own chain, is joined to it: always on drawings; on
    photographs where `evidence` (the ridge response) is above `floor` on `BRIDGE_SHARE` of the
    joining line's pixels between the two cracks' blurred ends (`end_px` from either end) - a faint
    stretch of crack is a ridge all along, a gap of clean ground between a crack's tip and its
    neighbour is not.
    """
    from scipy import ndimage
    from scipy.spatial import cKDTree
    from skimage.draw import line

    H, W = kept.shape
    nb = ndimage.convolve(kept.astype(np.int8), np.ones((3, 3), np.int8), mode="constant") - 1
    ends = np.argwhere(kept & (nb == 1))
    if not len(ends):
        return []
    ends = ends[np.minimum.reduce([ends[:, 0], ends[:, 1], H - 1 - ends[:, 0], W - 1 - ends[:, 1]]) >= border_px]
    pts = np.argwhere(kept)
    tree = cKDTree(pts)
    offs = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]
    back = max(4, int(round(gap_px / 2)))
    out = []
    for r0, c0 in ends.tolist():
        # walk back along the chain: its pixels are not targets, its direction is the end's
        own = {(r0, c0)}
        chain = [(r0, c0)]
        cur = (r0, c0)
        for _ in range(int(2 * gap_px)):
            nxt = [(cur[0] + dr, cur[1] + dc) for dr, dc in offs
                   if 0 <= cur[0] + dr < H and 0 <= cur[1] + dc < W and kept[cur[0] + dr, cur[1] + dc]
                   and (cur[0] + dr, cur[1] + dc) not in own]
            if len(nxt) != 1:
                own.update(nxt)
                break
            cur = nxt[0]
            own.add(cur)
            chain.append(cur)
        if len(chain) < 4:
            continue
        ref = np.asarray(chain[min(back, len(chain) - 1)], float)
        d = np.array([r0, c0], float) - ref
        if np.linalg.norm(d) < 1e-9:
            continue
        d /= np.linalg.norm(d)
        cand = tree.query_ball_point([r0, c0], gap_px)
        best, best_score = None, np.inf
        for k in cand:
            q = (int(pts[k, 0]), int(pts[k, 1]))
            if q in own:
                continue
            v = pts[k] - [r0, c0]
            dist = float(np.hypot(*v))
            if dist < 1.5:
                continue
            cosang = float(v @ d) / dist
            if cosang < np.cos(np.radians(40.0)):
                continue
            score = dist * (2.0 - cosang)
            if score < best_score:
                best, best_score = q, score
        if best is None:
            continue
        rr, cc = line(r0, c0, best[0], best[1])
        if evidence is not None and floor is not None:
            # the stretch between the two cracks' blurred ends must itself look like a crack
            t = np.hypot(rr - r0, cc - c0)
            mid = (t > end_px) & (t < np.hypot(best[0] - r0, best[1] - c0) - end_px)
            if mid.any() and float(np.mean(evidence[rr[mid], cc[mid]] > floor)) < BRIDGE_SHARE:
                continue
        out.append((r0, c0, best[0], best[1]))
    return out


def _skeleton_graph(sk, H, W, border_px, merge_px, spur_px, min_len, blob_px=None):
    """(skel, coords, src, dst, keep, label) of a skeleton image, pruned, or None when empty."""
    import skan

    if sk.sum() < 2:
        return None
    skel = skan.Skeleton(sk)
    if skel.n_paths == 0:
        return None
    coords = np.asarray(skel.coordinates, dtype=np.float64)  # (row, col)
    npx = len(coords)
    deg = np.asarray(skel.degrees)[:npx]
    indptr = skel.paths.indptr
    ind = skel.paths.indices
    lengths = np.asarray(skel.path_lengths(), dtype=np.float64)
    src = ind[indptr[:-1]]
    dst = ind[indptr[1:] - 1]
    row, col = coords[:, 0], coords[:, 1]
    edge_dist = np.minimum.reduce([row, col, H - 1 - row, W - 1 - col])
    keep, label = _prune_paths(skel, deg, src, dst, lengths, edge_dist < border_px, merge_px, spur_px, min_len,
                               edge_dist, blob_px)
    return skel, coords, src, dst, keep, label


def image_network(image, invert=None, merge_px=None, threshold=None, debug=None):
    """(cracks dict, meta dict) for an image path or array.

    `invert` None (the default) detects whether the cracks are dark or light. `merge_px`
    defaults to the measured crack width (at least 3 px): junctions closer than the crack is
    wide cannot be resolved in the photograph, so they are one junction (a thick X crossing
    skeletonises into two Y's less than a width apart); two T's facing across a crack further
    apart than that stay two T's. Junction nodes are then moved onto the meeting point of their
    branches (:func:`_refine_junctions`). `debug`, a dict,
    receives each stage's image (grey, flattened, ridge, hysteresis, mask, skeleton, pruned).
    """
    from skimage.draw import line
    from skimage.morphology import skeletonize

    grey = load_grey(image)
    H, W = grey.shape
    if H < 3 or W < 3:
        raise ImageError(f"image too small ({W} x {H} px)")
    dbg = {} if debug is None else debug
    dbg["grey"] = grey
    mask, meta = extract_mask(grey, invert, threshold, dbg)
    meta.update(width=W, height=H)
    if mask.all():
        raise ImageError("every pixel is classed as crack: no background left (try --invert or --threshold)")

    width, merge_px, border_px = _scales(mask, merge_px)
    spur_px, min_len = _lengths(H, W, width, merge_px)
    blob_px = max(3.0, 2.0 * width)  # specks, spurs and loops smaller than this are the thinning's burrs
    gap_px = max(3.0 * max(3.0, 2.0 * width), 3.0 * merge_px, 0.03 * float(np.sqrt(H * W)))
    meta.update(line_width_px=width, merge_px=merge_px, border_px=border_px, spur_px=spur_px, min_len_px=min_len,
                gap_px=gap_px)

    small = int(max(4, round(width * width)))
    mask = _remove_small(_remove_small(mask, small, holes=True), small, holes=False)
    dbg["mask"] = mask

    # skeleton of the edge-padded mask, cropped: cracks run straight off the image instead of
    # forking or shrinking at its edge, so they end on the border
    pad = int(math.ceil(merge_px)) + 2
    sk = skeletonize(np.pad(mask, pad, mode="edge"))[pad:-pad, pad:-pad]
    dbg["skeleton"] = sk
    outline = [[-0.5, -0.5, 0.0], [W - 0.5, -0.5, 0.0], [W - 0.5, H - 0.5, 0.0], [-0.5, H - 0.5, 0.0]]
    cracks = {"nodes": np.zeros((0, 3)), "normals": np.zeros((0, 3)), "edges": np.zeros((0, 4), int),
              "tips": [], "outline": [outline], "area": float(W * H), "scale": 1.0}
    meta["skeleton_px"] = int(sk.sum())
    g = _skeleton_graph(sk, H, W, border_px, merge_px, spur_px, min_len, blob_px)
    if g is None:
        return cracks, meta
    kept = _kept_pixels(g[0], g[1], g[4], (H, W))
    # close the gaps in front of free ends, then measure the joined skeleton again
    evidence = dbg.get("ridge")
    floor = meta.get("ridge_floor")
    bridges = _bridges(kept, gap_px, border_px, evidence, floor, 1.5 * width)
    meta["bridges"] = len(bridges)
    if bridges:
        joined = kept.copy()
        for r0, c0, r1, c1 in bridges:
            rr, cc = line(r0, c0, r1, c1)
            joined[rr, cc] = True
        dbg["bridged"] = joined
        g = _skeleton_graph(skeletonize(joined), H, W, border_px, merge_px, spur_px, min_len, blob_px)
        if g is None:
            return cracks, meta
    skel, coords, src, dst, keep, label = g
    dbg["pruned"] = _kept_pixels(skel, coords, keep, (H, W))
    graph = _path_graph(skel, coords, keep, label, H)
    if graph is None:
        return cracks, meta
    pos, node_of_px, edges = graph
    n_nodes = len(pos)

    # junctions onto the meeting point of their branches' lines, then the ends near the image
    # edge onto the outline rectangle
    meta["junctions_moved"] = _refine_junctions(pos, skel, coords, keep, node_of_px, edges, H, width)
    end_nodes = node_of_px[np.unique(np.concatenate([src[keep], dst[keep]]))]
    _snap_to_edge(pos, end_nodes, edges, W, H, border_px)

    nodes = np.column_stack([pos, np.zeros(n_nodes)])
    normals = np.tile([0.0, 0.0, 1.0], (n_nodes, 1))
    cracks.update(nodes=nodes, normals=normals,
                  edges=np.column_stack([edges, np.zeros((len(edges), 2), np.int64)]))
    return cracks, meta


def save_debug(debug: dict, out_dir) -> list:
    """Write each stage's image of `image_network(..., debug=d)` as DIR/NN-stage.png; the paths."""
    from pathlib import Path

    from PIL import Image

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ImageError(f"{out}: cannot create the debug folder ({exc})") from None
    order = ["grey", "flattened", "ridge", "line_response", "hysteresis", "mask", "skeleton", "bridged", "pruned", "network"]
    paths = []
    for i, name in enumerate([n for n in order if n in debug]):
        a = debug[name]
        if a.dtype == bool:  # crack pixels black on white, as in the photograph
            img = np.where(a, 0, 255).astype(np.uint8)
        elif a.ndim == 3:
            img = np.asarray(a, np.uint8)
        elif name == "grey":
            img = np.clip(np.round(a * 255), 0, 255).astype(np.uint8)
        else:  # a response: 0 white, its 99.5th percentile and above black
            top = float(np.percentile(a, 99.5)) or float(a.max()) or 1.0
            img = np.clip(np.round(255 * (1 - a / top)), 0, 255).astype(np.uint8)
        p = out / f"{i:02d}-{name}.png"
        try:
            Image.fromarray(img).save(p)
        except OSError as exc:
            raise ImageError(f"{p}: cannot write ({exc})") from None
        paths.append(p)
    return paths


# ----------------------------------------------------------------------------- a network photographed


def photograph(cracks: dict, width: int = 640, seed: int = 0, crack_px=(2.0, 4.0), grain: float = 0.06,
               light: float = 0.35, blur: float = 0.8, quality: int = 75, box=None) -> np.ndarray:
    """A planar crack network (the `cracks.json` dict; x right, y up) as a greyscale photograph
    (uint8, H x W), for the round-trip self-check of the extraction.

    Not a path tracer: each crack is drawn dark on a light glaze, anti-aliased (4x supersampled
    distance to the segments), its width varying smoothly along the network between `crack_px`
    and its darkness between 55% and 85%; then the ground gets grain (fine noise plus a coarser
    mottle, `grain` of the grey range), the light falls off across the picture (a linear ramp and
    a vignette, `light` from brightest to dimmest), a Gaussian blur of `blur` px and JPEG at
    `quality`. `box` (x0, y0, x1, y1) is the part of the plane in the picture (default: the
    network's outline, else its nodes' bounds); the height follows its aspect ratio.
    """
    from scipy import ndimage

    P = np.asarray(cracks["nodes"], float)[:, :2]
    E = np.asarray(cracks["edges"], int)[:, :2]
    if box is None:
        outline = cracks.get("outline") or []
        pts = np.asarray([q[:2] for loop in outline for q in loop], float).reshape(-1, 2)
        if len(pts) == 0:
            pts = P
        box = (*pts.min(0), *pts.max(0))
    x0, y0, x1, y1 = map(float, box)
    W = int(width)
    H = max(8, int(round(W * (y1 - y0) / (x1 - x0))))
    rng = np.random.default_rng(seed)
    ss = 4  # supersampling
    sc = W * ss / (x1 - x0)
    a = (P[E[:, 0]] - [x0, y0]) * sc
    b = (P[E[:, 1]] - [x0, y0]) * sc
    a[:, 1] = H * ss - a[:, 1]
    b[:, 1] = H * ss - b[:, 1]
    # a smooth random field sets each segment's width and darkness (cracks widen and fade along their run)
    field = ndimage.gaussian_filter(rng.standard_normal((H // 8 + 2, W // 8 + 2)), 2.0)
    field = (field - field.min()) / max(float(np.ptp(field)), 1e-12)
    mid = 0.5 * (a + b) / (8 * ss)
    f = field[np.clip(mid[:, 1].astype(int), 0, field.shape[0] - 1), np.clip(mid[:, 0].astype(int), 0, field.shape[1] - 1)]
    half = 0.5 * ss * (crack_px[0] + (crack_px[1] - crack_px[0]) * f)
    dark = 0.55 + 0.3 * f
    ink = np.zeros((H * ss, W * ss))
    for (ax, ay), (bx, by), h, dk in zip(a, b, half, dark):
        r0 = int(max(0, math.floor(min(ay, by) - h - 1)))
        r1 = int(min(H * ss, math.ceil(max(ay, by) + h + 2)))
        c0 = int(max(0, math.floor(min(ax, bx) - h - 1)))
        c1 = int(min(W * ss, math.ceil(max(ax, bx) + h + 2)))
        if r0 >= r1 or c0 >= c1:
            continue
        yy, xx = np.mgrid[r0:r1, c0:c1] + 0.5
        dx, dy = bx - ax, by - ay
        L2 = dx * dx + dy * dy
        t = np.clip(((xx - ax) * dx + (yy - ay) * dy) / L2, 0, 1) if L2 > 0 else 0.0
        d = np.hypot(xx - ax - t * dx, yy - ay - t * dy)
        sub = ink[r0:r1, c0:c1]
        np.maximum(sub, np.where(d <= h, dk, 0.0), out=sub)
    ink = ink.reshape(H, ss, W, ss).mean(axis=(1, 3))
    ground = 0.82 + grain * (rng.standard_normal((H, W))
                             + 1.5 * ndimage.gaussian_filter(rng.standard_normal((H, W)), 3.0) * 3.0)
    return camera_effects(ground * (1.0 - ink), rng, grain=0.0, light=light, blur=blur, quality=quality)


def camera_effects(img: np.ndarray, rng, grain: float = 0.06, light: float = 0.35, blur: float = 0.8,
                   quality: int = 75) -> np.ndarray:
    """What a camera adds to a picture (grey in [0, 1], H x W): grain (fine noise plus a coarser
    mottle, `grain` of the grey range, multiplied in), light falling off across the picture (a
    linear ramp in a random direction and a vignette, `light` from brightest to dimmest), a
    Gaussian blur of `blur` px and JPEG at `quality`; uint8."""
    import io

    from PIL import Image
    from scipy import ndimage

    H, W = img.shape
    if grain > 0:
        img = img * (1.0 + grain * (rng.standard_normal((H, W))
                                    + 4.5 * ndimage.gaussian_filter(rng.standard_normal((H, W)), 3.0)))
    yy, xx = np.mgrid[0:H, 0:W]
    th = rng.uniform(0, 2 * np.pi)
    ramp = ((xx / W - 0.5) * math.cos(th) + (yy / H - 0.5) * math.sin(th))
    vign = ((xx / W - 0.5) ** 2 + (yy / H - 0.5) ** 2)
    illum = 1.0 - light * (0.5 + ramp) * 0.7 - light * 0.6 * vign
    img = ndimage.gaussian_filter(img * illum, blur) if blur > 0 else img * illum
    out = np.clip(np.round(img * 255), 0, 255).astype(np.uint8)
    buf = io.BytesIO()
    Image.fromarray(out).save(buf, format="JPEG", quality=int(quality))
    buf.seek(0)
    with Image.open(buf) as im:
        return np.asarray(im.convert("L"))
