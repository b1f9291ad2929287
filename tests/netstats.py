"""Small crack-network measures for the trend tests (independent of crackle.analyze)."""

from collections import defaultdict

import numpy as np


def chains(edges: np.ndarray, stops: set[int] | None = None) -> list[list[int]]:
    """Node paths between junctions/ends (nodes of degree != 2, or in ``stops``)."""
    adj = defaultdict(list)
    for i, j in edges[:, :2]:
        adj[int(i)].append(int(j))
        adj[int(j)].append(int(i))
    stops = stops or set()
    ends = {n for n, a in adj.items() if len(a) != 2 or n in stops}
    seen = set()
    out = []
    for s in sorted(ends):
        for nb in adj[s]:
            if (s, nb) in seen:
                continue
            path = [s, nb]
            seen.add((s, nb)); seen.add((nb, s))
            while path[-1] not in ends:
                a, b = adj[path[-1]]
                nxt = a if a != path[-2] else b
                seen.add((path[-1], nxt)); seen.add((nxt, path[-1]))
                path.append(nxt)
            out.append(path)
    return out


def measures(result) -> dict:
    nodes, edges = result["nodes"], result["edges"]
    if len(edges) == 0:
        return {"edges": 0, "segment_edges": 0.0, "turning_deg": 0.0}
    outline = {int(o) for lp in result["outline"] for o in lp}
    paths = chains(edges, outline)
    turns = []
    for p in paths:
        pts = nodes[p]
        d = np.diff(pts, axis=0)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        c = np.clip((d[1:] * d[:-1]).sum(1), -1, 1)
        turns.extend(np.degrees(np.arccos(c)))
    return {
        "edges": len(edges),
        "segment_edges": float(np.mean([len(p) - 1 for p in paths])),
        "turning_deg": float(np.mean(turns)) if turns else 0.0,
    }
