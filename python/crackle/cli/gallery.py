"""``crackle gallery``: every preset on its own mesh, one contact sheet.

The tiles are plain line drawings, made here with numpy so that the gallery depends on nothing
but matplotlib for the sheet: an orthographic z-buffer of the surface (flat grey, Lambert
shaded, back faces darker so the inside of a cup reads as inside) with the crack edges drawn
over it where the z-buffer shows them. They are for judging crack *patterns* against the
thesis's figures, not renders (the Mitsuba renders are ``crackle render``'s job).

    crackle gallery --out DIR          # DIR/gallery.png, plus one folder per preset
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

#: camera per built-in mesh name: (azimuth, elevation) in degrees; planar meshes are seen from +z
VIEWS = {
    "plane": (0.0, 90.0),
    "disk": (0.0, 90.0),
    "grid48": (0.0, 90.0),
    "torus": (-60.0, 40.0),
    "sphere": (-60.0, 25.0),
    "cylinder": (-60.0, 15.0),
    "vase": (-60.0, 12.0),
    "teacup": (-60.0, 28.0),
}


#: presets whose cracks sit where the mesh's usual camera does not look
PRESET_VIEWS = {
    "curvature-concentration": (-60.0, 62.0),  # the inside of the ring
}


def view_for(mesh_source: str, vertices: np.ndarray, preset: str = "") -> tuple[float, float]:
    """The camera for a mesh: by preset, by built-in name, else top-down for flat meshes, else
    a 3/4 view."""
    if preset in PRESET_VIEWS:
        return PRESET_VIEWS[preset]
    if mesh_source.startswith("builtin:"):
        name = mesh_source[len("builtin:"):].partition("?")[0]
        if name in VIEWS:
            return VIEWS[name]
    ext = np.ptp(np.asarray(vertices), axis=0)
    if ext[2] <= 1e-9 * max(ext.max(), 1e-300):
        return (0.0, 90.0)
    return (-60.0, 20.0)


def _camera(azimuth: float, elevation: float) -> np.ndarray:
    """Rows: screen right, screen up, toward the viewer (world z is up)."""
    a, e = math.radians(azimuth), math.radians(elevation)
    toward = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    up0 = np.array([0.0, 0.0, 1.0]) if abs(toward[2]) < 0.999 else np.array([-math.sin(a), math.cos(a), 0.0])
    if abs(toward[2]) >= 0.999:  # top-down: x to the right, y up
        return np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]) * (1 if toward[2] > 0 else -1)
    right = np.cross(up0, toward)
    right /= np.linalg.norm(right)
    up = np.cross(toward, right)
    return np.stack([right, up, toward])


def _rasterize(P: np.ndarray, F: np.ndarray, W: int, H: int):
    """Z-buffer of triangles in pixel coordinates (x, y, depth; depth grows toward the viewer).
    Returns (depth, face id) per pixel, -inf / -1 where empty."""
    depth = np.full(H * W, -np.inf)
    fid = np.full(H * W, -1, dtype=np.int64)
    T = P[F]  # (m, 3, 3)
    lo = np.floor(T[:, :, :2].min(axis=1)).astype(np.int64)
    hi = np.ceil(T[:, :, :2].max(axis=1)).astype(np.int64)
    size = np.maximum(hi[:, 0] - lo[:, 0], hi[:, 1] - lo[:, 1]) + 1
    cand_pix, cand_d, cand_f = [], [], []
    b = 1
    remaining = np.arange(len(F))
    while len(remaining):
        sel = remaining[size[remaining] <= b]
        remaining = remaining[size[remaining] > b]
        for chunk in np.array_split(sel, max(1, len(sel) * b * b // 2_000_000 + 1)):
            if len(chunk) == 0:
                continue
            oy, ox = np.meshgrid(np.arange(b), np.arange(b), indexing="ij")
            px = lo[chunk, 0][:, None] + ox.ravel()[None, :]
            py = lo[chunk, 1][:, None] + oy.ravel()[None, :]
            cx, cy = px + 0.5, py + 0.5
            t = T[chunk]
            x0, y0 = t[:, 0, 0:1], t[:, 0, 1:2]
            x1, y1 = t[:, 1, 0:1], t[:, 1, 1:2]
            x2, y2 = t[:, 2, 0:1], t[:, 2, 1:2]
            den = (y1 - y2) * (x0 - x2) + (x2 - x1) * (y0 - y2)
            den = np.where(np.abs(den) < 1e-12, np.nan, den)
            l0 = ((y1 - y2) * (cx - x2) + (x2 - x1) * (cy - y2)) / den
            l1 = ((y2 - y0) * (cx - x2) + (x0 - x2) * (cy - y2)) / den
            l2 = 1.0 - l0 - l1
            inside = (l0 >= -1e-9) & (l1 >= -1e-9) & (l2 >= -1e-9) & (px >= 0) & (px < W) & (py >= 0) & (py < H)
            d = l0 * t[:, 0, 2:3] + l1 * t[:, 1, 2:3] + l2 * t[:, 2, 2:3]
            cand_pix.append((py * W + px)[inside])
            cand_d.append(d[inside])
            cand_f.append(np.broadcast_to(chunk[:, None], px.shape)[inside])
        b *= 2
    if cand_pix:
        pix = np.concatenate(cand_pix)
        d = np.concatenate(cand_d)
        f = np.concatenate(cand_f)
        order = np.lexsort((-d, pix))
        pix, d, f = pix[order], d[order], f[order]
        first = np.ones(len(pix), dtype=bool)
        first[1:] = pix[1:] != pix[:-1]
        depth[pix[first]] = d[first]
        fid[pix[first]] = f[first]
    return depth.reshape(H, W), fid.reshape(H, W)


def draw(vertices: np.ndarray, faces: np.ndarray, segments: np.ndarray | None = None,
         view: tuple[float, float] = (-60.0, 20.0), size: int = 480, line_px: int = 1,
         base_rgb=(0.86, 0.84, 0.80), crack_rgb=(0.08, 0.06, 0.05)) -> np.ndarray:
    """An (size, size, 3) float image of the surface with the crack segments ((k, 2, 3) world
    points) drawn where visible."""
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    R = _camera(*view)
    C = V @ R.T
    lo, hi = C[:, :2].min(axis=0), C[:, :2].max(axis=0)
    margin = 0.04
    scale = (1 - 2 * margin) * size / max(float((hi - lo).max()), 1e-300)
    off = 0.5 * size - scale * 0.5 * (lo + hi)

    def to_px(X):
        Q = X @ R.T
        return np.c_[Q[:, 0] * scale + off[0], Q[:, 1] * scale + off[1], Q[:, 2] * scale]

    P = to_px(V)
    depth, fid = _rasterize(P, F, size, size)
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    nc = fn @ R.T
    light = np.array([-0.35, 0.45, 0.82])
    light /= np.linalg.norm(light)
    front = nc[:, 2] >= 0
    lam = np.where(front, 0.35 + 0.65 * np.clip(nc @ light, 0, 1), 0.22 + 0.35 * np.clip(-(nc @ light), 0, 1))
    img = np.ones((size, size, 3))
    hit = fid >= 0
    img[hit] = np.asarray(base_rgb)[None, :] * lam[fid[hit]][:, None]
    img[hit & ~front[np.maximum(fid, 0)]] *= np.array([0.85, 0.88, 1.0])
    if segments is not None and len(segments):
        S = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 3)
        a, b = to_px(S[:, 0]), to_px(S[:, 1])
        n = np.maximum(2, np.ceil(2 * np.linalg.norm(a[:, :2] - b[:, :2], axis=1)).astype(np.int64) + 1)
        rep = np.repeat(np.arange(len(S)), n)
        t = _ramp(n)
        Q = a[rep] + (b[rep] - a[rep]) * t[:, None]
        x = np.floor(Q[:, 0]).astype(np.int64)
        y = np.floor(Q[:, 1]).astype(np.int64)
        ok = (x >= 0) & (x < size) & (y >= 0) & (y < size)
        x, y, z = x[ok], y[ok], Q[ok, 2]
        # visible where it is no further than the surface seen there (tolerance: about an edge)
        edge = float(np.median(np.linalg.norm(V[F[:, 0]] - V[F[:, 1]], axis=1))) * scale
        tol = max(1.5, 1.2 * edge)
        vis = z >= depth[y, x] - tol
        mask = np.zeros((size, size), dtype=bool)
        mask[y[vis], x[vis]] = True
        for _ in range(max(0, line_px - 1)):
            m = mask.copy()
            m[1:] |= mask[:-1]
            m[:, 1:] |= mask[:, :-1]
            mask = m
        img[mask] = crack_rgb
    return np.flipud(img)  # image rows run top-down


def _ramp(n: np.ndarray) -> np.ndarray:
    """Concatenated linspace(0, 1, k) for each k in n, vectorised."""
    starts = np.repeat(np.cumsum(n) - n, n)
    idx = np.arange(int(n.sum())) - starts
    return idx / np.repeat(n - 1, n)


def segments_of(result: Mapping[str, Any]) -> np.ndarray:
    """(k, 2, 3) crack segments of a result (input units)."""
    from crackle.base.geometry import network_segments

    return network_segments(result)


def tile(result: Mapping[str, Any], mesh_source: str = "", size: int = 480, preset: str = "",
         up: str | None = None) -> np.ndarray:
    """The gallery tile of a result: its cracked surface, stood on its up axis (``up``, else the
    mesh's convention: crackle.outputs.axes), seen from the mesh's camera."""
    from crackle.outputs.axes import to_z_up, up_of

    R = to_z_up(up_of(mesh_source, up))
    V = np.asarray(result["vertices"], dtype=np.float64) @ R.T
    return draw(V, np.asarray(result["faces"]), segments_of(result) @ R.T, view_for(mesh_source, V, preset), size=size,
                line_px=2 if size >= 400 else 1)


def contact_sheet(tiles: Sequence[tuple[str, np.ndarray]], path: str | Path, columns: int = 4,
                  title: str = "crackle gallery") -> Path:
    """One PNG of captioned tiles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = max(1, math.ceil(len(tiles) / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 4.5 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (caption, img) in zip(axes.ravel(), tiles):
        ax.imshow(np.clip(img, 0, 1), interpolation="lanczos")
        ax.set_title(caption, fontsize=9)
    fig.suptitle(title, fontsize=12)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


#: the presets of the gallery's tiled row (issue 13): each on builtin:tile, its mask repeated 2 × 2
TILE_PRESETS = ("mud", "mud-jagged", "glaze", "crackle-glass", "wood-grain", "rock-crosscut")
TILE_MESH = "builtin:tile?triangles=20000"


def tiled_preview(folder: str | Path, size: int = 480) -> np.ndarray:
    """A tile result's seamless mask (crackle.outputs.textures) repeated 2 × 2, as RGB in [0, 1]
    (cracks dark on a light ground)."""
    import tempfile

    from crackle.outputs import textures

    with tempfile.TemporaryDirectory() as tmp:
        textures.bake(folder, size=max(16, size), out_dir=tmp)
        m = textures.read_png(Path(tmp) / "tile.png")
    g = 0.92 - 0.8 * m
    return np.repeat(g[..., None], 3, axis=2)


def run_gallery(out_dir: str | Path, names: Sequence[str] | None = None, seed: int = 0, size: int = 480,
                sets: Sequence[str] = (), log: Callable[[str], None] | None = None, up: str | None = None,
                tiled: Sequence[str] | None = None) -> Path:
    """Runs every preset (or ``names``) on its own mesh, saves each run's folder under
    ``out_dir/<preset>/`` and the contact sheet ``out_dir/gallery.png``; returns the sheet. The
    sheet ends with a row of tiled previews: ``tiled`` (default :data:`TILE_PRESETS` when no
    ``names`` are given) on ``builtin:tile``, saved under ``out_dir/tile-<preset>/``."""
    from crackle.api.simulation import Simulation  # lazy: the core loads only for a run
    from crackle.config import params as _params
    from crackle.config import presets as _presets

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tiles = []
    for name in names or _presets.names():
        t0 = time.perf_counter()
        config = _params.resolve(preset=name, sets=list(sets))
        sim = Simulation(config["mesh"], config, seed=seed)
        sim.run(progress=False)
        res = sim.result()
        if up is not None:  # the GLBs' orientation too
            res.config["up"] = up
        res.save(out / name)
        img = tile(res, sim.mesh_source, size=size, preset=name, up=up)
        dt = time.perf_counter() - t0
        c = res.counts
        cap = f"{name} ({config.get('figure', '')})\n{c['triangles_in']} tri, {c['crack_edges']} crack edges, {dt:.0f} s"
        tiles.append((cap, img))
        if log:
            log(f"{name}: {c['crack_edges']} crack edges, {dt:.1f} s")
    columns = 4
    row = list(TILE_PRESETS if tiled is None and not names else (tiled or ()))
    if row:
        tiles += [("", np.ones((8, 8, 3)))] * (-len(tiles) % columns)  # the tiled row starts a row
    for name in row:
        t0 = time.perf_counter()
        config = _params.resolve(preset=name, sets=list(sets))
        sim = Simulation(TILE_MESH, config, seed=seed)
        sim.run(progress=False)
        if config.get("finish"):
            sim.finish()
        res = sim.result()
        res.save(out / f"tile-{name}")
        img = tiled_preview(out / f"tile-{name}", size)
        dt = time.perf_counter() - t0
        tiles.append((f"{name} on builtin:tile, 2 x 2\n{res.counts['crack_edges']} crack edges, {dt:.0f} s", img))
        if log:
            log(f"tile {name}: {res.counts['crack_edges']} crack edges, {dt:.1f} s")
    return contact_sheet(tiles, out / "gallery.png", columns=columns)
