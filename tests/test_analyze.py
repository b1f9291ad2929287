"""Known-answer tests for `crackle analyze`: networks built here (square grid, brick, honeycomb,
Voronoi), their jagged versions (each edge subdivided and wiggled at the "mesh" scale), the same
networks drawn into images, and the CLI (`crackle.cli.analyze.register`).

Tolerances, and why:
* smooth networks: exact counts; lengths and areas to 1e-9 (pure geometry);
* jagged networks (sub-edge h, perpendicular wiggle +-0.25 h, junctions and border nodes fixed):
  exact junction counts where no angle is near the 160 deg T/Y threshold; for the Voronoi diagram
  a junction (or corner) whose exact angle is within 6 deg of a threshold may go either way;
  areas to 1 %, tortuosity < 1.02 (lengths are measured on the polyline resampled every
  `dir_len`, so the wiggle does not count);
* images (3 px lines, cells of 38-100 px): exact junction and cell counts (Voronoi: 10 deg band),
  lengths and areas to 3 % (lines are rounded to pixel centres), orientation to 0.03.
"""

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

try:
    import crackle.analysis.network as A
except ImportError:  # running from a checkout without `maturin develop`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))
    import crackle.analysis.network as A
from crackle.cli import analyze as analyze_cli  # noqa: E402


# ----------------------------------------------------------------------------- builders


def from_segments(segs, box):
    """A planar cracks dict from straight pieces ((x0, y0), (x1, y1)), outline = the box."""
    x0, y0, x1, y1 = box
    ids, nodes, edges = {}, [], []

    def nid(p):
        k = (round(p[0], 9), round(p[1], 9))
        if k not in ids:
            ids[k] = len(nodes)
            nodes.append([float(p[0]), float(p[1]), 0.0])
        return ids[k]

    for a, b in segs:
        i, j = nid(a), nid(b)
        if i != j:
            edges.append([i, j, 0, 0])
    outline = [[[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]]]
    return {"nodes": nodes, "normals": [[0.0, 0.0, 1.0]] * len(nodes), "edges": edges, "tips": [],
            "outline": outline, "area": (x1 - x0) * (y1 - y0), "scale": 1.0}


def grid(n):
    """n x n square cells in the unit square; interior lines only (the outline is not a crack)."""
    segs = []
    for k in range(1, n):
        for m in range(n):
            segs.append(((k / n, m / n), (k / n, (m + 1) / n)))
            segs.append(((m / n, k / n), ((m + 1) / n, k / n)))
    return from_segments(segs, (0, 0, 1, 1))


BRICK_BOX = (0, 0, 12, 6)


def brick():
    """2 x 1 bricks in [0, 12] x [0, 6], rows offset by 1: every junction is a T."""
    segs = [((x, y), (x + 1, y)) for y in range(1, 6) for x in range(12)]
    for k in range(6):
        for x in range(2 - k % 2, 12, 2):
            segs.append(((x, k), (x, k + 1)))
    return from_segments(segs, BRICK_BOX)


HONEY_BOX = (0.02, 0.06, 1.02, 1.06)  # no hexagon vertex within 0.019 of its sides


def honeycomb(s=0.08, box=HONEY_BOX):
    """Pointy-top hexagons of side s clipped to the box; also returns the number of whole hexagons."""
    import shapely

    x0, y0, x1, y1 = box
    bx = shapely.box(*box)
    w = math.sqrt(3) * s
    segs, whole = set(), 0
    for j in range(-1, int((y1 + 2 * s) / (1.5 * s)) + 2):
        for i in range(-1, int((x1 + 2 * w) / w) + 2):
            cx, cy = w * (i + 0.5 * (j % 2)), 1.5 * s * j
            v = [(cx + s * math.cos(math.radians(30 + 60 * k)), cy + s * math.sin(math.radians(30 + 60 * k)))
                 for k in range(6)]
            if all(x0 < x < x1 and y0 < y < y1 for x, y in v):
                whole += 1
            assert all(min(abs(x - x0), abs(x - x1), abs(y - y0), abs(y - y1)) > 0.2 * s for x, y in v)
            for k in range(6):
                a, b = v[k], v[(k + 1) % 6]
                key = tuple(sorted([(round(a[0], 9), round(a[1], 9)), (round(b[0], 9), round(b[1], 9))]))
                segs.add(key)
    pieces = []
    for a, b in segs:
        g = shapely.LineString([a, b]).intersection(bx)
        if not g.is_empty and g.length > 0:
            c = np.asarray(g.coords)
            assert g.length > 0.2 * s  # no sliver pieces at the border
            pieces.append((tuple(c[0]), tuple(c[-1])))
    return from_segments(pieces, box), whole


def voronoi(n_side, seed, lloyd=0):
    """Bounded Voronoi diagram of jittered-grid seeds in the unit square (mirrored seeds).

    Returns the network and the exact cells (vertex arrays) for the known answers."""
    from scipy.spatial import Voronoi
    from shapely.geometry import Polygon

    rng = np.random.default_rng(seed)
    g = (np.stack(np.meshgrid(np.arange(n_side), np.arange(n_side)), -1).reshape(-1, 2) + 0.5) / n_side
    pts = g + rng.uniform(-0.45, 0.45, g.shape) / n_side

    def vor(p):
        return Voronoi(np.vstack([p, p * [-1, 1], p * [-1, 1] + [2, 0], p * [1, -1], p * [1, -1] + [0, 2]]))

    for _ in range(lloyd):
        v = vor(pts)
        pts = np.array([Polygon(v.vertices[v.regions[v.point_region[i]]]).centroid.coords[0] for i in range(len(pts))])
    v = vor(pts)
    n = len(pts)
    vid, nodes, edges = {}, [], []

    def nid(k):
        if k not in vid:
            vid[k] = len(nodes)
            nodes.append([float(v.vertices[k][0]), float(v.vertices[k][1]), 0.0])
        return vid[k]

    for (p, q), rv in zip(v.ridge_points, v.ridge_vertices):
        if p < n and q < n:
            edges.append([nid(rv[0]), nid(rv[1]), 0, 0])
    cells = [v.vertices[v.regions[v.point_region[i]]] for i in range(n)]
    cr = {"nodes": nodes, "normals": [[0.0, 0.0, 1.0]] * len(nodes), "edges": edges, "tips": [],
          "outline": [[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]], "area": 1.0, "scale": 1.0}
    return cr, cells


def jagged(cr, h, amp, seed=0):
    """Subdivide every edge into pieces of about h and wiggle the interior points by +-amp
    perpendicular to the edge; the original nodes stay where they are."""
    rng = np.random.default_rng(seed)
    nodes = [list(p) for p in cr["nodes"]]
    edges = []
    for i, j, *_ in cr["edges"]:
        p, q = np.asarray(nodes[i]), np.asarray(nodes[j])
        d = q - p
        L = float(np.linalg.norm(d))
        k = max(1, int(math.ceil(L / h)))
        perp = np.array([-d[1], d[0], 0.0]) / L
        ids = [i]
        for t in np.arange(1, k) / k:
            ids.append(len(nodes))
            nodes.append((p + t * d + rng.uniform(-amp, amp) * perp).tolist())
        ids.append(j)
        edges += [[a, b, 0, 0] for a, b in zip(ids[:-1], ids[1:])]
    return dict(cr, nodes=nodes, normals=[[0.0, 0.0, 1.0]] * len(nodes), edges=edges)


def render(cr, box, W, H, width=3):
    """Draw the network as dark lines `width` px wide on white (y up, pixel centres)."""
    from scipy import ndimage
    from skimage.draw import line

    x0, y0, x1, y1 = box
    P = np.asarray(cr["nodes"], float)
    xp = (P[:, 0] - x0) / (x1 - x0) * W - 0.5
    yp = (P[:, 1] - y0) / (y1 - y0) * H - 0.5
    col = np.clip(np.round(xp), 0, W - 1).astype(int)
    row = np.clip(np.round(H - 1 - yp), 0, H - 1).astype(int)
    m = np.zeros((H, W), bool)
    for i, j, *_ in cr["edges"]:
        rr, cc = line(row[i], col[i], row[j], col[j])
        m[rr, cc] = True
    m = ndimage.binary_dilation(m, np.ones((width, width), bool))
    return np.where(m, 0, 255).astype(np.uint8)


# ----------------------------------------------------------------------------- exact answers


def voronoi_expected(cr, cells, band=0.0):
    """Independent answers from the Voronoi geometry; `band` widens the T/Y and corner thresholds."""
    P = np.asarray(cr["nodes"])[:, :2]
    E = np.asarray(cr["edges"])[:, :2]
    on_b = (np.minimum.reduce([P[:, 0], 1 - P[:, 0], P[:, 1], 1 - P[:, 1]]) < 1e-9)
    nb = [[] for _ in P]
    for i, j in E:
        nb[i].append(j)
        nb[j].append(i)
    t_lo = t_hi = 0
    n_int = 0
    for v in range(len(P)):
        if on_b[v] or len(nb[v]) < 3:
            continue
        assert len(nb[v]) == 3
        n_int += 1
        ang = np.sort([math.atan2(*(P[w] - P[v])[::-1]) for w in nb[v]])
        gaps = np.degrees(np.diff(np.append(ang, ang[0] + 2 * np.pi)))
        t_lo += gaps.max() >= 160 + band
        t_hi += gaps.max() >= 160 - band
    c_lo = c_hi = 0
    areas = []
    inner_cells = 0
    for c in cells:
        if (np.minimum.reduce([c[:, 0], 1 - c[:, 0], c[:, 1], 1 - c[:, 1]]) < 1e-9).any():
            continue
        inner_cells += 1
        x, y = c[:, 0], c[:, 1]
        a = 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
        if a < 0:
            c = c[::-1]
        areas.append(abs(a))
        for k in range(len(c)):
            f, b = c[(k + 1) % len(c)] - c[k], c[k - 1] - c[k]
            ang = math.degrees(math.atan2(f[0] * b[1] - f[1] * b[0], f @ b)) % 360
            c_lo += abs(ang - 180) > 20 + band
            c_hi += abs(ang - 180) > 20 - band
    L = np.linalg.norm(P[E[:, 0]] - P[E[:, 1]], axis=1)
    th = np.arctan2(*(P[E[:, 1]] - P[E[:, 0]]).T[::-1])
    return {"junctions": n_int, "border": int(on_b.sum()), "T": (t_lo, t_hi), "cells": inner_cells,
            "cells_total": len(cells), "corners": (c_lo / inner_cells, c_hi / inner_cells),
            "area_mean": float(np.mean(areas)), "area_cv": float(np.std(areas) / np.mean(areas)),
            "length": float(L.sum()), "order_x": float(np.sum(L * np.cos(2 * th)) / L.sum()), "segments": len(E)}


def check_grid(s, n, scale=1.0, rel=1e-9, corners_tol=1e-9):
    j = s["junctions"]
    assert (j["X"], j["T"], j["Y"], j["free_ends"], j["border"]) == ((n - 1) ** 2, 0, 0, 0, 4 * (n - 1))
    assert s["fractions"]["X"] == 1.0
    c = s["cells"]
    assert (c["count"], c["border"]["count"], c["total"]) == ((n - 2) ** 2, 4 * (n - 1), n * n)
    assert c["area_mean"] == pytest.approx(scale**2 / n**2, rel=rel)
    assert c["corners_mean"] == pytest.approx(4, abs=corners_tol)
    assert c["border"]["corners_mean"] == pytest.approx(4, abs=corners_tol)
    assert s["segments"]["count"] == 2 * (n - 1) * n
    assert s["segments"]["length_mean"] == pytest.approx(scale / n, rel=rel)
    assert s["crack_length_per_area"] == pytest.approx(2 * (n - 1) / scale, rel=rel)
    assert s["spacing_mean"] == pytest.approx(scale / (n - 1), rel=rel)


def angle_share(s, lo, hi):
    """Fraction of junction angles in [lo, hi) degrees (from the 10-degree histogram)."""
    h = np.asarray(s["angles"]["histogram_deg"])
    e = np.asarray(s["angles"]["bin_edges_deg"])
    return h[(e[:-1] >= lo) & (e[1:] <= hi)].sum() / h.sum()


# ----------------------------------------------------------------------------- networks


def test_grid():
    s = A.analyze_network(grid(6), axis=[1, 0, 0])
    check_grid(s, 6)
    assert s["cells"]["area_cv"] == pytest.approx(0, abs=1e-9)
    assert s["segments"]["tortuosity"] == pytest.approx(1.0)
    assert s["angles"]["histogram_deg"][9] == 4 * 25  # all 90 deg, in [90, 100)
    assert s["orientation"]["order_cos2"] == pytest.approx(0, abs=1e-9)
    json.dumps(A._jsonable(s))  # the result is JSON-ready


def test_brick():
    s = A.analyze_network(brick(), axis="1,0,0")
    j = s["junctions"]
    assert (j["T"], j["Y"], j["X"], j["free_ends"], j["border"]) == (55, 0, 0, 0, 21)
    assert s["fractions"] == {"T": 1.0, "Y": 0.0, "X": 0.0}
    c = s["cells"]
    assert (c["count"], c["total"], c["border"]["count"]) == (18, 39, 21)
    assert c["area_mean"] == pytest.approx(2.0)
    assert c["area_cv"] == pytest.approx(0, abs=1e-9)
    assert c["corners_mean"] == 4.0  # the T's on a brick's long sides are not its corners
    assert s["segments"]["count"] == 93
    assert s["segments"]["length_mean"] == pytest.approx(1.0)
    assert angle_share(s, 90, 100) == pytest.approx(2 / 3) and angle_share(s, 180, 190) == pytest.approx(1 / 3)
    assert s["orientation"]["order_cos2"] == pytest.approx((60 - 33) / 93)
    assert s["crack_length_per_area"] == pytest.approx(93 / 72)


def test_honeycomb():
    cr, whole = honeycomb()
    s = A.analyze_network(cr)
    j = s["junctions"]
    assert j["Y"] > 100 and (j["T"], j["X"], j["free_ends"]) == (0, 0, 0)
    assert s["angles"]["histogram_deg"][12] == 3 * j["Y"]  # all 120 deg
    c = s["cells"]
    assert c["count"] == whole
    assert c["area_mean"] == pytest.approx(1.5 * math.sqrt(3) * 0.08**2)
    assert c["corners_mean"] == 6.0
    assert s["spacing_mean"] == pytest.approx(math.sqrt(3) * 0.08, rel=0.1)  # width across flats


def test_voronoi():
    cr, cells = voronoi(8, seed=1)
    e = voronoi_expected(cr, cells)
    s = A.analyze_network(cr, axis=[1, 0, 0])
    j = s["junctions"]
    assert j["total"] == e["junctions"] and j["border"] == e["border"] and j["X"] == 0
    assert j["T"] == e["T"][0] and j["Y"] == e["junctions"] - e["T"][0]
    c = s["cells"]
    assert (c["count"], c["total"]) == (e["cells"], e["cells_total"])
    assert c["area_mean"] == pytest.approx(e["area_mean"])
    assert c["area_cv"] == pytest.approx(e["area_cv"])
    assert c["corners_mean"] == pytest.approx(e["corners"][0])
    assert s["segments"]["count"] == e["segments"]
    assert s["crack_length_per_area"] == pytest.approx(e["length"])
    assert s["orientation"]["order_cos2"] == pytest.approx(e["order_x"])


@pytest.mark.parametrize("name", ["grid", "brick", "honeycomb"])
def test_jagged_regular(name):
    if name == "grid":
        cr, h = grid(6), 1 / 60
    elif name == "brick":
        cr, h = brick(), 0.1
    else:
        cr, h = honeycomb()[0], 0.008
    smooth = A.analyze_network(cr, axis=[1, 0, 0])
    jag = jagged(cr, h, 0.25 * h, seed=3)
    assert len(jag["edges"]) > 5 * len(cr["edges"])
    s = A.analyze_network(jag, axis=[1, 0, 0])
    assert s["junctions"] == smooth["junctions"]
    assert s["segments"]["count"] == smooth["segments"]["count"]
    c, c0 = s["cells"], smooth["cells"]
    assert (c["count"], c["total"], c["corners_mean"]) == (c0["count"], c0["total"], c0["corners_mean"])
    assert c["area_mean"] == pytest.approx(c0["area_mean"], rel=0.01)
    assert s["segments"]["tortuosity"] < 1.02
    assert s["crack_length_per_area"] == pytest.approx(smooth["crack_length_per_area"], rel=0.02)
    assert s["orientation"]["order_cos2"] == pytest.approx(smooth["orientation"]["order_cos2"], abs=0.02)
    main = int(np.argmax(smooth["angles"]["histogram_deg"])) * 10
    assert angle_share(s, main - 10, main + 20) == pytest.approx(angle_share(smooth, main, main + 10), abs=0.02)


@pytest.mark.parametrize("n_side, seed, lloyd, h", [(5, 78, 2, 0.005), (8, 1, 0, 0.002)])
def test_jagged_voronoi(n_side, seed, lloyd, h):
    cr, cells = voronoi(n_side, seed=seed, lloyd=lloyd)
    e = voronoi_expected(cr, cells, band=6.0)
    s = A.analyze_network(jagged(cr, h, 0.25 * h, seed=5))
    j = s["junctions"]
    assert j["total"] == e["junctions"] and j["border"] == e["border"] and j["X"] == 0 and j["free_ends"] == 0
    assert e["T"][0] <= j["T"] <= e["T"][1]
    c = s["cells"]
    assert (c["count"], c["total"]) == (e["cells"], e["cells_total"])
    assert e["corners"][0] - 1e-9 <= c["corners_mean"] <= e["corners"][1] + 1e-9
    assert c["area_mean"] == pytest.approx(e["area_mean"], rel=0.01)


def test_free_ends_tortuosity_radial():
    # a straight crack with one free end, a bent one, and four radial spokes from the centre
    spokes = [((0.5, 0.5), (0.5 + 0.4 * math.cos(a), 0.5 + 0.4 * math.sin(a))) for a in (0.3, 1.9, 3.4, 4.9)]
    cr = from_segments(spokes, (0, 0, 1, 1))
    s = A.analyze_network(cr, center=[0.5, 0.5, 0])
    assert s["junctions"]["X"] == 1 and s["junctions"]["free_ends"] == 4 and s["junctions"]["border"] == 0
    assert s["orientation"]["radial_cos2"] == pytest.approx(1.0)
    assert s["cells"]["count"] == 0 and s["cells"]["border"]["count"] == 1  # dangles cut nothing
    # a crack with a real bend, made of mesh-scale edges (a bend within one edge would count as zig-zag)
    bent = jagged(from_segments([((0.2, 0.2), (0.5, 0.5)), ((0.5, 0.5), (0.8, 0.2))], (0, 0, 1, 1)), 0.02, 0.0)
    s = A.analyze_network(bent)
    assert s["segments"]["count"] == 1 and s["junctions"]["free_ends"] == 2
    assert s["segments"]["tortuosity"] == pytest.approx(math.sqrt(2))


def test_non_planar_cells_not_computed():
    # the grid wrapped onto a cylinder of radius 1 around the y axis (a quarter turn)
    cr = grid(4)
    P = np.asarray(cr["nodes"])
    a = P[:, 0] * np.pi / 2
    cr = dict(cr, nodes=np.column_stack([np.sin(a), P[:, 1], np.cos(a)]).tolist(),
              normals=np.column_stack([np.sin(a), 0 * a, np.cos(a)]).tolist(), outline=[], area=np.pi / 2)
    s = A.analyze_network(cr)
    assert s["junctions"]["X"] == 9 and s["angles"]["histogram_deg"][9] == 36  # right angles in the tangent plane
    assert s["cells"]["count"] is None and s["cells"]["computed"] is False


def test_degenerate_inputs():
    empty = A.analyze_network({"nodes": [], "edges": []})
    assert empty["junctions"]["total"] == 0 and empty["segments"]["count"] == 0 and empty["fractions"]["T"] is None
    # a closed loop with no junction, and no outline at all: one cell without corners
    a = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    ring = {"nodes": np.column_stack([np.cos(a), np.sin(a), 0 * a]).tolist(),
            "edges": [[i, (i + 1) % 40] for i in range(40)]}
    s = A.analyze_network(ring)
    assert s["segments"]["closed_loops"] == 1 and s["junctions"]["total"] == 0
    assert s["cells"]["count"] == 1 and s["cells"]["corners_mean"] == 0
    assert s["cells"]["area_mean"] == pytest.approx(np.pi, rel=0.01)
    for blank in (dict(threshold=128), {}):  # blank: nothing to find, with or without a threshold
        with pytest.raises(A.AnalyzeError, match="blank"):
            A.analyze_image(np.full((50, 60), 255, np.uint8), **blank)
    line_only = np.full((80, 120), 255, np.uint8)
    line_only[40:43, :] = 0  # one crack, no junction: no network to measure
    with pytest.raises(A.AnalyzeError, match="no crack network"):
        A.analyze_image(line_only)
    with pytest.raises(A.AnalyzeError):
        A.analyze_network({"nodes": [[0, 0, 0]], "edges": [[0, 3]]})


def test_large_jagged_network_keeps_its_cells():
    """A network of > 50,000 short edges (a finely jagged Voronoi diagram) still yields the
    diagram's 196 cells (speed is the benchmark's business, not a test's)."""
    cr, _ = voronoi(14, seed=2)
    jag = jagged(cr, 0.0005, 0.0001, seed=1)
    assert len(jag["edges"]) > 50_000
    s = A.analyze_network(jag)
    assert s["cells"]["total"] == 196


# ----------------------------------------------------------------------------- images


def scaled(s, k):
    return {"len": s["segments"]["length_mean"] * k, "area": s["cells"]["area_mean"] * k * k,
            "lpa": s["crack_length_per_area"] / k}


def check_image_matches(si, sn, k, t_band=None):
    ji, jn = si["junctions"], sn["junctions"]
    if t_band is None:
        assert ji == jn
    else:
        same = ("total", "X", "free_ends", "border")
        assert [ji[k] for k in same] == [jn[k] for k in same]
        assert t_band[0] <= ji["T"] <= t_band[1]
    ci, cn = si["cells"], sn["cells"]
    assert (ci["count"], ci["total"]) == (cn["count"], cn["total"])
    assert ci["corners_mean"] == pytest.approx(cn["corners_mean"], abs=0.15)
    assert ci["area_cv"] == pytest.approx(cn["area_cv"], abs=0.03)
    assert si["segments"]["count"] == sn["segments"]["count"]
    assert si["segments"]["tortuosity"] == pytest.approx(sn["segments"]["tortuosity"], abs=0.02)
    ex = scaled(sn, k)
    assert ci["area_mean"] == pytest.approx(ex["area"], rel=0.03)
    assert si["segments"]["length_mean"] == pytest.approx(ex["len"], rel=0.03)
    assert si["crack_length_per_area"] == pytest.approx(ex["lpa"], rel=0.03)
    assert si["orientation"]["order_cos2"] == pytest.approx(sn["orientation"]["order_cos2"], abs=0.03)
    main = int(np.argmax(sn["angles"]["histogram_deg"])) * 10
    assert angle_share(si, main - 10, main + 20) >= angle_share(sn, main, main + 10) - 0.03


def test_image_grid(tmp_path):
    from PIL import Image

    cr = grid(6)
    p = tmp_path / "grid.png"
    Image.fromarray(render(cr, (0, 0, 1, 1), 480, 480)).save(p)
    si = A.analyze(p, axis=[1, 0, 0])
    assert si["units"] == "px" and si["area"] == 480 * 480
    check_grid(si, 6, scale=480, rel=0.03, corners_tol=0.01)
    check_image_matches(si, A.analyze_network(cr, axis=[1, 0, 0]), 480)


def test_image_brick_and_invert():
    cr = brick()
    img = render(cr, BRICK_BOX, 600, 300)
    si = A.analyze_image(img, axis=[1, 0, 0])
    check_image_matches(si, A.analyze_network(cr, axis=[1, 0, 0]), 50)
    light = A.analyze_image(255 - img, axis=[1, 0, 0], invert=True)
    assert light["junctions"] == si["junctions"] and light["cells"]["count"] == si["cells"]["count"]


def test_image_honeycomb():
    cr, _ = honeycomb()
    si = A.analyze_image(render(cr, HONEY_BOX, 480, 480), axis=[1, 0, 0])
    check_image_matches(si, A.analyze_network(cr, axis=[1, 0, 0]), 480)
    assert si["fractions"]["Y"] == 1.0 and si["cells"]["corners_mean"] == pytest.approx(6, abs=0.05)


def test_image_voronoi():
    cr, cells = voronoi(5, seed=78, lloyd=2)
    e = voronoi_expected(cr, cells, band=10.0)
    si = A.analyze_image(render(cr, (0, 0, 1, 1), 480, 480), axis=[1, 0, 0])
    check_image_matches(si, A.analyze_network(cr, axis=[1, 0, 0]), 480, t_band=e["T"])


def test_image_merge_px_controls_x():
    # a thick X crossing skeletonises into two close Y's: merged into one X by default, not with --merge 0
    cr = from_segments([((0.2, 0.5), (0.8, 0.5)), ((0.5, 0.2), (0.5, 0.8))], (0, 0, 1, 1))
    img = render(cr, (0, 0, 1, 1), 200, 200, width=7)
    s = A.analyze_image(img)
    assert (s["junctions"]["X"], s["junctions"]["free_ends"]) == (1, 4)
    s0 = A.analyze_image(img, merge_px=0)
    assert s0["junctions"]["X"] + s0["junctions"]["Y"] + s0["junctions"]["T"] >= 1


def test_photo_like_image(tmp_path):
    """Blurred, noisy, grey-on-grey JPEG with 5 px cracks: the same topology as the network."""
    from PIL import Image
    from scipy import ndimage

    cr, cells = voronoi(5, seed=78, lloyd=2)
    img = render(cr, (0, 0, 1, 1), 480, 480, width=5).astype(float)
    img = ndimage.gaussian_filter(img, 1.2) + np.random.default_rng(0).normal(0, 12, img.shape)
    img = np.clip(0.7 * img + 40, 0, 255).astype(np.uint8)
    p = tmp_path / "photo.jpg"
    Image.fromarray(img).save(p, quality=70)
    si, sn = A.analyze(p), A.analyze_network(cr)
    assert si["junctions"] == sn["junctions"]
    assert (si["cells"]["count"], si["cells"]["total"]) == (sn["cells"]["count"], sn["cells"]["total"])
    assert si["cells"]["corners_mean"] == pytest.approx(sn["cells"]["corners_mean"], abs=0.15)
    assert si["cells"]["area_per_spacing2"] == pytest.approx(sn["cells"]["area_per_spacing2"], rel=0.03)


# ----------------------------------------------------------------------------- compare, plot, CLI


def test_compare_network_and_image():
    cr = grid(5)
    a = A.analyze_network(cr)
    b = A.analyze_image(render(cr, (0, 0, 1, 1), 400, 400))
    cmp = A.compare(a, b)
    m = cmp["metrics"]
    assert m["junctions.X"]["diff"] == 0 and m["fractions.X"]["rel"] == 0
    assert m["cells.area_mean"]["dimensioned"] and not m["cells.corners_mean"]["dimensioned"]
    assert m["cells.area_mean"]["b"] == pytest.approx(m["cells.area_mean"]["a"] * 400**2, rel=0.03)
    assert m["cells.area_mean"]["diff"] is None  # different units: no difference of dimensioned values
    assert m["cells.area_per_spacing2"]["rel"] == pytest.approx(0, abs=0.03)
    assert cmp["histogram_distance"]["angles"] == pytest.approx(0, abs=0.05)
    assert cmp["units"] == {"a": "input", "b": "px"}


def test_plot(tmp_path):
    from PIL import Image

    out = A.plot(brick(), tmp_path / "p.png")
    with Image.open(out) as im:
        assert im.format == "PNG" and im.size[0] > 500


@pytest.fixture
def cli():
    import typer
    from typer.testing import CliRunner

    app = typer.Typer()
    analyze_cli.register(app)
    runner = CliRunner()
    return lambda *args: runner.invoke(app, [str(a) for a in args])


def test_cli_analyze_and_compare(tmp_path, cli):
    from PIL import Image

    d = tmp_path / "out"
    d.mkdir()
    (d / "cracks.json").write_text(json.dumps(brick()))
    r = cli("analyze", d, "--json", tmp_path / "s.json", "--plot", tmp_path / "s.png", "--axis", "1,0,0")
    assert r.exit_code == 0, r.output
    s = json.loads((tmp_path / "s.json").read_text())
    for k in ("junctions", "fractions", "angles", "segments", "cells", "orientation", "crack_length_per_area",
              "spacing_mean"):
        assert k in s
    assert set(s["junctions"]) >= {"T", "Y", "X", "free_ends"} and "histogram_deg" in s["angles"]
    assert set(s["cells"]) >= {"count", "area_mean", "area_cv", "corners_mean"}
    assert set(s["orientation"]) >= {"order_cos2", "axis"} and s["junctions"]["T"] == 55
    assert (tmp_path / "s.png").stat().st_size > 1000
    Image.fromarray(render(brick(), BRICK_BOX, 600, 300)).save(tmp_path / "b.png")
    r = cli("compare", tmp_path / "s.json", tmp_path / "b.png", "--json", tmp_path / "c.json")
    assert r.exit_code == 0, r.output
    c = json.loads((tmp_path / "c.json").read_text())
    assert c["metrics"]["junctions.T"]["diff"] == 0


def test_cli_errors(tmp_path, cli):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"\x00not an image")
    empty = tmp_path / "empty"
    empty.mkdir()
    good = tmp_path / "good.json"
    good.write_text(json.dumps(grid(3)))
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"hello": 1}))
    for args in (("analyze", tmp_path / "missing.json"), ("analyze", bad), ("analyze", junk), ("analyze", empty),
                 ("analyze", other), ("analyze", good, "--axis", "a,b"), ("analyze", good, "--axis", "1,2,3,4"),
                 ("compare", bad, good), ("compare", good, junk)):
        r = cli(*args)
        assert r.exit_code == 2, (args, r.output)
        text = r.output if "error:" in r.output else getattr(r, "stderr", "")
        lines = [ln for ln in text.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("crackle: error: ") and "Traceback" not in text, text


def test_cli_debug_stages_and_light_cracks(tmp_path, cli):
    """A grainy, unevenly lit photo of light cracks: polarity detected (no --invert), each stage
    written by --debug, and the network of the drawing found."""
    from PIL import Image
    from scipy import ndimage

    cr, _ = voronoi(5, seed=78, lloyd=2)
    img = 255.0 - render(cr, (0, 0, 1, 1), 400, 400, width=4).astype(float)  # light cracks
    yy, xx = np.mgrid[0:400, 0:400]
    img = ndimage.gaussian_filter(img, 1.0) * 0.5 + 60 + 50 * xx / 400  # uneven light
    img += ndimage.gaussian_filter(np.random.default_rng(1).normal(0, 25, img.shape), 1.0)  # grain
    p = tmp_path / "light.jpg"
    Image.fromarray(np.clip(img, 0, 255).astype(np.uint8)).save(p, quality=60)
    r = cli("analyze", p, "--json", tmp_path / "s.json", "--debug", tmp_path / "dbg", "--plot", tmp_path / "p.png")
    assert r.exit_code == 0, r.output
    s = json.loads((tmp_path / "s.json").read_text())
    sn = A.analyze_network(cr)
    assert s["image"]["mode"] == "photo" and s["image"]["invert"] is True
    assert s["cells"]["count"] == sn["cells"]["count"]
    assert abs(s["junctions"]["total"] - sn["junctions"]["total"]) <= 2
    names = sorted(f.name for f in (tmp_path / "dbg").iterdir())
    assert names[0] == "00-grey.png" and any("ridge" in n for n in names) and any("pruned" in n for n in names)
    r = cli("analyze", tmp_path / "s.json", "--debug", tmp_path / "dbg2")
    assert r.exit_code == 2 and "not an image" in r.output


SAMPLE = Path("/work/shared/data/photos")
if not SAMPLE.is_dir():
    SAMPLE = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "photos"


@pytest.mark.skipif(not (SAMPLE / "craquelure-3.jpg").is_file(), reason="the sample photo (../shared/data/photos) is not here")
def test_sample_photo_targets():
    """Issue 14's targets on a real craquelure photograph against its own hand-traced skeleton:
    free-end share 20-45% (Sidorov & Hardeberg measured 26-42% on 36 paintings), 4-7 corners per
    cell, 0.65-1.5x the skeleton's cells; and the photo and its skeleton, one network, read the
    same junction types (the reading of a T does not depend on how wide or blurred the cracks are)."""
    from crackle.cli.fit import summary

    photo = A.analyze(SAMPLE / "craquelure-3.jpg")
    skel = A.analyze(SAMPLE / "craquelure-3-skeleton.tif")
    s = summary(photo)
    assert 0.20 <= s["free_share"] <= 0.45, s
    assert 4.0 <= s["corners"] <= 7.0, s
    assert 0.65 <= photo["cells"]["count"] / skel["cells"]["count"] <= 1.5, (photo["cells"], skel["cells"])
    assert s["T"] == pytest.approx(summary(skel)["T"], abs=0.10), (s, summary(skel))


def _pixel_network(polylines, box):
    """A picture-like network: each polyline cut into 1-px pieces (a skeleton's pixel nodes)."""
    segs = []
    for line in polylines:
        for a, b in zip(line[:-1], line[1:]):
            a, b = np.asarray(a, float), np.asarray(b, float)
            n = max(1, int(round(np.hypot(*(b - a)))))
            pts = [a + (b - a) * k / n for k in range(n + 1)]
            segs += list(zip(pts[:-1], pts[1:]))
    return from_segments(segs, box)


def test_picture_close_t_pair_side_by_side():
    """Two T's facing across a crack closer than it is wide, their nodes side by side across the
    through crack (4 px across, 5 px along: the piece between them 39 deg off the crack), read
    as two T's on a picture; a Voronoi-like
    close Y pair (branches 120 deg apart, piece 10 px, 3 px wide cracks) stays two Y's."""
    box = (0.0, 0.0, 200.0, 200.0)
    w = 6.0
    kw = dict(border_tol=1e-6, units="px", dir_skip=w, resolution=0.8 * w)
    t_pair = _pixel_network([[(0, 100), (95, 100), (100, 104), (200, 104)],
                             [(95, 100), (95, 0)], [(100, 104), (100, 200)]], box)
    s = A._analyze_network(t_pair, **kw)[0]
    assert (s["junctions"]["T"], s["junctions"]["Y"]) == (2, 0), s["junctions"]
    r = 60.0
    arm = lambda p, deg: (p[0] + r * math.cos(math.radians(deg)), p[1] + r * math.sin(math.radians(deg)))
    a, b = (95.0, 100.0), (105.0, 100.0)
    y_pair = _pixel_network([[a, b], [a, arm(a, 120)], [a, arm(a, 240)], [b, arm(b, 60)], [b, arm(b, -60)]], box)
    s = A._analyze_network(y_pair, **{**kw, "dir_skip": 3.0, "resolution": 2.4})[0]
    assert (s["junctions"]["T"], s["junctions"]["Y"]) == (0, 2), s["junctions"]
