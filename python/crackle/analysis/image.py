"""Crack network from a photograph or mask, for `crackle analyze IMAGE`.

The image becomes a network in the same form as `cracks.json` (nodes, edges, outline, area), so
that `crackle.analyze.analyze_network` measures photographs and simulated patterns by one code
path. Pipeline: greyscale -> threshold (Otsu unless given; dark cracks unless inverted) -> small
specks and holes removed -> skeleton (scikit-image) -> pixel paths (skan) -> spurs pruned,
junction pairs joined by a path shorter than `merge_px` merged into one node (a thick X crossing
skeletonises into two Y's a few pixels apart) -> cracks that reach the image edge snapped onto it.

Coordinates are pixels with x to the right and y *up* (x = column, y = height - 1 - row), so that
orientations match `crackmap.png`-style drawings of planar patterns; the outline is the image
rectangle [-0.5, W - 0.5] x [-0.5, H - 0.5] and the area is W * H. Crop frames and dark margins
off a photograph first: anything dark along the edge is taken for a crack running along it.
"""

import math

import numpy as np

from crackle.base.errors import AnalyzeError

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
    the skeleton (edge-padded: the image border is not background), `merge_px` (default twice the
    width, at least 3) and the distance from the edge within which a crack end counts as on it."""
    from scipy import ndimage
    from skimage.morphology import skeletonize

    dt = ndimage.distance_transform_edt(np.pad(mask, 1, mode="edge"))[1:-1, 1:-1]
    sk0 = skeletonize(mask) if mask.any() else mask
    width = max(1.0, 2.0 * float(np.median(dt[sk0])) - 1.0) if sk0.any() else 1.0
    if merge_px is None:
        merge_px = max(3.0, 2.0 * width)
    merge_px = float(merge_px)
    if not merge_px >= 0:
        raise ImageError(f"--merge must be >= 0, got {merge_px}")
    border_px = max(2.0, 0.5 * merge_px)
    return width, merge_px, border_px


def _prune_paths(skel, deg, src, dst, lengths, near_border, merge_px):
    """(keep, label): which skeleton paths stay (spurs, specks, tiny loops and the short paths
    between two junctions dropped) and, per pixel, the cluster of junctions merged into one node."""
    npx = len(deg)
    keep = np.ones(skel.n_paths, bool)
    e1, e2 = deg[src] == 1, deg[dst] == 1
    j1, j2 = deg[src] >= 3, deg[dst] >= 3
    spur = ((e1 & j2 & ~near_border[src]) | (e2 & j1 & ~near_border[dst])) & (lengths < merge_px)
    speck = e1 & e2 & (lengths < merge_px)
    tiny_loop = (src == dst) & (lengths < 4.0 * merge_px)  # a loop smaller than a merge_px square
    keep &= ~(spur | speck | tiny_loop)

    ends = np.bincount(src[keep], minlength=npx) + np.bincount(dst[keep], minlength=npx)
    junction = ends >= 3
    merge = keep & (src != dst) & junction[src] & junction[dst] & (lengths < merge_px)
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


def image_network(image, invert: bool = False, merge_px=None, threshold=None):
    """(cracks dict, meta dict) for an image path or array.

    `merge_px` defaults to twice the measured crack width (at least 3 px): junctions closer than
    the crack is wide cannot be resolved in the photograph, so they are one junction.
    """
    from skimage.morphology import skeletonize

    grey = load_grey(image)
    H, W = grey.shape
    if H < 3 or W < 3:
        raise ImageError(f"image too small ({W} x {H} px)")
    mask, t = crack_mask(grey, invert, threshold)
    meta = {"width": W, "height": H, "threshold": t, "invert": bool(invert)}
    if mask.all():
        raise ImageError("every pixel is classed as crack: no background left (try --invert or --threshold)")

    width, merge_px, border_px = _scales(mask, merge_px)
    meta.update(line_width_px=width, merge_px=merge_px, border_px=border_px)

    small = int(max(4, round(width * width)))
    mask = _remove_small(_remove_small(mask, small, holes=True), small, holes=False)

    # skeleton of the edge-padded mask, cropped: cracks run straight off the image instead of
    # forking or shrinking at its edge, so they end on the border
    pad = int(math.ceil(merge_px)) + 2
    sk = skeletonize(np.pad(mask, pad, mode="edge"))[pad:-pad, pad:-pad]
    outline = [[-0.5, -0.5, 0.0], [W - 0.5, -0.5, 0.0], [W - 0.5, H - 0.5, 0.0], [-0.5, H - 0.5, 0.0]]
    cracks = {"nodes": np.zeros((0, 3)), "normals": np.zeros((0, 3)), "edges": np.zeros((0, 4), int),
              "tips": [], "outline": [outline], "area": float(W * H), "scale": 1.0}
    if sk.sum() < 2:
        return cracks, meta

    import skan

    skel = skan.Skeleton(sk)
    if skel.n_paths == 0:
        return cracks, meta
    coords = np.asarray(skel.coordinates, dtype=np.float64)  # (row, col)
    npx = len(coords)
    deg = np.asarray(skel.degrees)[:npx]
    indptr = skel.paths.indptr
    ind = skel.paths.indices
    lengths = np.asarray(skel.path_lengths(), dtype=np.float64)
    src = ind[indptr[:-1]]
    dst = ind[indptr[1:] - 1]
    row, col = coords[:, 0], coords[:, 1]
    near_border = np.minimum.reduce([row, col, H - 1 - row, W - 1 - col]) < border_px

    keep, label = _prune_paths(skel, deg, src, dst, lengths, near_border, merge_px)
    graph = _path_graph(skel, coords, keep, label, H)
    if graph is None:
        return cracks, meta
    pos, node_of_px, edges = graph
    n_nodes = len(pos)

    # snap the crack ends near the image edge onto the outline rectangle
    end_nodes = node_of_px[np.unique(np.concatenate([src[keep], dst[keep]]))]
    _snap_to_edge(pos, end_nodes, edges, W, H, border_px)

    nodes = np.column_stack([pos, np.zeros(n_nodes)])
    normals = np.tile([0.0, 0.0, 1.0], (n_nodes, 1))
    cracks.update(nodes=nodes, normals=normals,
                  edges=np.column_stack([edges, np.zeros((len(edges), 2), np.int64)]))
    meta["skeleton_px"] = int(sk.sum())
    return cracks, meta
