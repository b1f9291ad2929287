"""The clean measures (crackle.analysis.clean, issue 12): doubled-crack share, outline-band
density and degenerate faces, on networks and meshes built by hand."""

import numpy as np
import pytest

from crackle.analysis import clean, network
from crackle.base.geometry import degenerate_counts

SQUARE = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]


def polyline(points):
    """(nodes, edges) of one polyline."""
    n = len(points)
    return [list(map(float, p)) for p in points], [[i, i + 1, 0, 0] for i in range(n - 1)]


def network_of(*lines, outline=SQUARE, area=1.0):
    nodes, edges = [], []
    for pts in lines:
        nd, ed = polyline(pts)
        o = len(nodes)
        nodes += nd
        edges += [[a + o, b + o, 0, 0] for a, b, _, _ in ed]
    return {"nodes": nodes, "edges": edges, "outline": [outline] if outline else [], "area": area}


def line(y, x0=0.1, x1=0.9, h=0.01):
    k = int(round((x1 - x0) / h))
    return [[x0 + i * h, y, 0.0] for i in range(k + 1)]


def test_two_parallel_cracks_one_edge_apart_are_doubled():
    net = network_of(line(0.5), line(0.51))
    d = clean.doubled_share(net)
    assert d["h"] == pytest.approx(0.01)
    assert d["share"] == pytest.approx(1.0)


def test_cracks_three_edges_apart_are_not_doubled():
    assert clean.doubled_share(network_of(line(0.5), line(0.53)))["share"] == 0.0


def test_a_crack_and_its_own_continuation_or_a_t_are_not_doubled():
    straight = network_of(line(0.5))
    assert clean.doubled_share(straight)["share"] == 0.0
    # a stem ending on the crossbar: connected, so not doubled, though its end runs beside it
    stem = [[0.5, 0.1 + i * 0.01, 0.0] for i in range(41)]
    bar = line(0.5)
    nodes, edges = polyline(bar)
    o = len(nodes)
    mid = bar.index([0.5, 0.5, 0.0]) if [0.5, 0.5, 0.0] in bar else int(np.argmin([abs(p[0] - 0.5) for p in bar]))
    snodes, sedges = polyline(stem[:-1])
    nodes += snodes
    edges += [[a + o, b + o, 0, 0] for a, b, _, _ in sedges] + [[o + len(snodes) - 1, mid, 0, 0]]
    net = {"nodes": nodes, "edges": edges, "outline": [SQUARE], "area": 1.0}
    assert clean.doubled_share(net)["share"] == 0.0


def test_crossing_cracks_are_not_doubled():
    vertical = [[0.505, 0.1 + i * 0.01, 0.0] for i in range(81)]
    assert clean.doubled_share(network_of(line(0.5), vertical))["share"] == 0.0


def chords(k, seed=0, h=0.01):
    """k random chords of the unit square (an isotropic, uniform line process), as polylines."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(k):
        th, r = rng.uniform(0, np.pi), rng.uniform(-0.75, 0.75)
        n = np.array([np.cos(th), np.sin(th)])
        p0 = 0.5 + r * n
        d = np.array([-n[1], n[0]])
        t = np.linspace(-1.5, 1.5, 3001)
        pts = p0 + t[:, None] * d
        pts = pts[(pts >= 0).all(axis=1) & (pts <= 1).all(axis=1)]
        if len(pts) < 2:
            continue
        step = max(1, int(round(h / 0.001)))
        pts = pts[::step]
        out.append([[x, y, 0.0] for x, y in pts])
    return out


def test_outline_band_of_a_uniform_network_is_one_and_a_fringe_is_more():
    uniform = chords(400)
    band = clean.outline_band(network_of(*uniform))
    assert band["width"] == pytest.approx(0.04)
    assert 0.85 < band["ratio"] < 1.15, band
    xs = np.arange(0.002, 1.0, 0.004)  # teeth 0.03 long on all four sides
    comb = [[[x, 0.0, 0.0], [x, 0.03, 0.0]] for x in xs] + [[[x, 1.0, 0.0], [x, 0.97, 0.0]] for x in xs]
    comb += [[[0.0, y, 0.0], [0.03, y, 0.0]] for y in xs] + [[[1.0, y, 0.0], [0.97, y, 0.0]] for y in xs]
    fringe = clean.outline_band(network_of(*(uniform + comb)))
    assert fringe["ratio"] > 1.5, fringe
    assert clean.outline_band(network_of(line(0.5), outline=None))["ratio"] is None


def test_degenerate_counts_see_stacked_vertices_and_vanishing_edges():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [1, 1e-11, 0]], float)
    F = np.array([[0, 1, 2], [1, 3, 2], [0, 4, 1]])
    d = degenerate_counts(V, F)
    assert d["faces"] == 1 and d["edges"] == 1, d
    assert degenerate_counts(V[:4], F[:2])["faces"] == 0


def test_analyze_reports_the_clean_measures(tmp_path):
    import json

    net = network_of(line(0.5), line(0.51))
    p = tmp_path / "cracks.json"
    p.write_text(json.dumps(net))
    s = network.analyze(p)
    assert s["clean"]["doubled"]["share"] == pytest.approx(1.0)
    assert "clean.doubled.share" in dict(network._flatten(s))


def test_two_ts_facing_across_a_crack_read_as_one_crossing():
    def net(dx):
        xs = sorted(set(np.round(np.r_[np.arange(0.1, 0.9001, 0.01), 0.5 + dx], 6)))
        nodes, edges = polyline([[x, 0.5, 0.0] for x in xs])
        for x0, sign in ((0.5, 1.0), (0.5 + dx, -1.0)):  # a stem up at 0.5, one down at 0.5 + dx
            j = xs.index(round(x0, 6))
            o = len(nodes)
            nodes += [[x0, 0.5 + sign * 0.01 * i, 0.0] for i in range(1, 20)]
            edges += [[j, o, 0, 0]] + [[o + i, o + i + 1, 0, 0] for i in range(18)]
        return {"nodes": nodes, "edges": edges, "outline": [SQUARE], "area": 1.0}

    close = clean.crossings(net(0.002))  # 0.2 h apart: one crossing to the eye
    assert close["x"] == 1 and close["clusters"] == 1, close
    apart = clean.crossings(net(0.03))  # 3 h apart: two T junctions
    assert apart["x"] == 0 and apart["clusters"] == 2, apart
