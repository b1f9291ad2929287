"""The cracking as an animation (Fig. 8.6): ``crackle run --frames K``.

:func:`crackle.sim.frames.capture` steps a simulation and keeps the crack state every K
iterations (and the first and last); :func:`write` draws each state into ``frames/frame_NNNN.png`` and assembles
``animation.gif`` (and ``animation.mp4`` when imageio-ffmpeg, the ``[video]`` extra, is
installed).

Frames are drawn by a small painter's-algorithm rasteriser (Pillow polygons, far to near, flat
Lambert shading), through the same camera as ``crackle render``, so a frame takes a fraction of
a second. The look decides what is drawn: mud and glass show the widened mesh, gaps and walls
(every frame uses the *final* state's widening scale, so gaps open as the run goes on instead of
being renormalised per frame); glaze draws dark, blurred crack lines on ivory.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from crackle.base.files import atomic_path, atomic_write
from crackle.base.geometry import face_normals, network_segments
from crackle.outputs import looks, post, render
from crackle.sim.frames import FRAME_KEYS, capture, snapshot  # noqa: F401  (re-exported)

FRAME_SIZE = 512  # pixels on the long side
SUPERSAMPLE = 2
FRAME_MS = 80
LAST_FRAME_MS = 1500


def _shade(normals: np.ndarray, light: np.ndarray, two_sided: bool = True) -> np.ndarray:
    lam = normals @ light
    lam = np.abs(lam) if two_sided else np.maximum(lam, 0.0)
    return 0.45 + 0.55 * lam


def draw_frame(state: Mapping[str, Any], look: str, cam, widen_scale: float, params: Mapping[str, Any] | None = None):
    """One frame (a PIL RGB image of the camera's size) of a crack state."""
    from PIL import Image, ImageDraw, ImageFilter

    lk = looks.get(look)
    w, h = cam.width * SUPERSAMPLE, cam.height * SUPERSAMPLE
    bg = tuple(int(255 * c) for c in (0.12, 0.12, 0.13))
    img = Image.new("RGB", (w, h), bg)
    draw = ImageDraw.Draw(img)
    if look == "glaze":
        mesh = {"vertices": np.asarray(state["vertices"]), "faces": np.asarray(state["faces"], np.int64),
                "part": np.zeros(len(state["faces"]), np.uint8)}
    else:
        offset = post.widening_offset(state, params, scale=widen_scale)
        mesh = post.widen(state, params, offset=offset)
    v = np.asarray(mesh["vertices"], dtype=np.float64)
    f = np.asarray(mesh["faces"], dtype=np.int64)
    part = np.asarray(mesh["part"])
    px, z = cam.project(v)
    px = px * SUPERSAMPLE
    fn = face_normals(v, f)
    left, up, d = cam.basis()
    light = -(0.5 * d - 0.45 * left - 0.75 * up)
    light /= np.linalg.norm(light)
    shade = _shade(fn, light)
    base = np.where(part[:, None] == 1, np.asarray(lk["wall"])[None, :], np.asarray(lk["surface"])[None, :])
    col = np.clip(base * shade[:, None], 0, 1)
    order = np.argsort(-z[f].mean(axis=1), kind="stable")  # far to near
    pts = px[f[order]].reshape(len(order), 6).tolist()
    cols = [tuple(c) for c in np.round(col[order] * 255).astype(int).tolist()]
    for p, c in zip(pts, cols):
        draw.polygon(p, fill=c, outline=c)
    edges = np.asarray(state["edges"], dtype=np.int64).reshape(-1, 4)
    ends = network_segments(state)  # (k, 2, 3): on a tile an edge across a seam keeps its length
    halo = look in ("glaze", "glass")
    if look != "glaze":  # gaps show the open cracks; lines only for merged joint sets (§7)
        keep = ~_open(edges, state)
        edges, ends = edges[keep], ends[keep]
    if len(edges) and look != "glass":  # opaque: only the cracks in front
        keep = _visible(ends, v, f, z, px, order, cam, w, h)
        edges, ends = edges[keep], ends[keep]
    if len(edges):
        ep, _ = cam.project(ends.reshape(-1, 3))
        ep = (ep * SUPERSAMPLE).reshape(-1, 2, 2)
        mask = Image.new("L", (w, h), 0)
        md = ImageDraw.Draw(mask)
        lw = max(1, SUPERSAMPLE)
        for a, b in ep.tolist():
            md.line([tuple(a), tuple(b)], fill=255, width=lw)
        alpha = np.asarray(mask, np.float64) / 255.0
        if halo:
            blur = np.asarray(mask.filter(ImageFilter.GaussianBlur(2.5 * SUPERSAMPLE)), np.float64) / 255.0
            alpha = np.maximum(alpha, np.minimum(1.0, 2.0 * blur) * 0.6)
        colour = np.asarray(lk["crack"]) * 255.0
        arr = np.asarray(img, np.float64)
        arr = arr * (1 - alpha[..., None]) + colour[None, None, :] * alpha[..., None]
        img = Image.fromarray(np.round(arr).astype(np.uint8), "RGB")
    return img.resize((cam.width, cam.height), Image.LANCZOS)


def _open(edges: np.ndarray, state: Mapping[str, Any]) -> np.ndarray:
    """Mask of the crack edges that are open (have crack sides) in ``state``; the others are
    edges of merged joint sets (§7), closed while a later set runs."""
    sides = np.asarray(state["crack_sides"], dtype=np.int64).reshape(-1, 4)
    if len(edges) == 0:
        return np.zeros(0, bool)
    o = np.asarray(state["origin"], dtype=np.int64)
    n = int(max(edges[:, :2].max(), o.max() if len(o) else 0)) + 1
    a, b = o[sides[:, 0]], o[sides[:, 1]]
    keys = np.unique(np.minimum(a, b) * n + np.maximum(a, b))
    e = np.minimum(edges[:, 0], edges[:, 1]) * n + np.maximum(edges[:, 0], edges[:, 1])
    return np.isin(e, keys)


def _visible(ends, v, f, z, px, order, cam, w, h) -> np.ndarray:
    """Mask of the crack edges not hidden by the surface: the face the painter leaves on top at
    an edge's midpoint lies at about the edge's depth (within two mean edge lengths)."""
    from PIL import Image, ImageDraw

    ids = Image.new("I", (w, h), -1)
    d = ImageDraw.Draw(ids)
    for k, p in zip(order.tolist(), px[f[order]].reshape(len(order), 6).tolist()):
        d.polygon(p, fill=int(k), outline=int(k))
    idbuf = np.asarray(ids, dtype=np.int64)
    mid = 0.5 * (ends[:, 0] + ends[:, 1])
    mp, mz = cam.project(mid)
    mp = mp * SUPERSAMPLE
    x = np.clip(mp[:, 0].astype(np.int64), 0, w - 1)
    y = np.clip(mp[:, 1].astype(np.int64), 0, h - 1)
    top = idbuf[y, x]
    face_z = z[f].mean(axis=1)
    seg = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
    tol = 2.0 * max(float(np.median(seg)) if len(seg) else 0.0, 1e-12)
    return (top < 0) | (np.abs(face_z[np.maximum(top, 0)] - mz) < tol)


def _png(img) -> bytes:
    import io as _io

    buf = _io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()


def write(out_dir: str | os.PathLike, frames: Sequence[tuple[int, Mapping[str, Any]]], config: Mapping[str, Any],
          size: int = FRAME_SIZE) -> dict[str, Path]:
    """Writes frames/frame_NNNN.png, animation.gif and (with imageio-ffmpeg) animation.mp4;
    returns {name: path}. Stale frames of an earlier, longer animation are removed."""
    out = Path(out_dir)
    if not frames:
        return {}
    look = looks.look_for(config)
    params = config.get("params", {})
    final = frames[-1][1]
    scale = post.widening_scale(final, params)
    fv = np.asarray(final["vertices"], dtype=np.float64)
    w = h = size
    cam = render.camera(fv, (w - w % 16, h - h % 16))
    fdir = out / "frames"
    fdir.mkdir(exist_ok=True)
    images = []
    paths: dict[str, Path] = {}
    for k, (_, state) in enumerate(frames):
        img = draw_frame(state, look, cam, scale, params)
        images.append(img)
        atomic_write(fdir / f"frame_{k:04d}.png", _png(img))
    for stale in fdir.glob("frame_*.png"):
        try:
            if int(stale.stem.split("_")[1]) >= len(frames):
                stale.unlink()
        except (ValueError, IndexError):
            pass
    paths["frames/"] = fdir
    import io as _io

    buf = _io.BytesIO()
    durations = [FRAME_MS] * (len(images) - 1) + [LAST_FRAME_MS]
    images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], duration=durations, loop=0,
                   optimize=False)
    paths["animation.gif"] = atomic_write(out / "animation.gif", buf.getvalue())
    mp4 = write_mp4(out / "animation.mp4", images)
    if mp4 is not None:
        paths["animation.mp4"] = mp4
    return paths


def write_mp4(path: Path, images: Sequence[Any], fps: int = 12) -> Path | None:
    """animation.mp4 through imageio-ffmpeg (None when it is not installed), atomically."""
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return None
    with atomic_path(path, suffix=".mp4") as tmp:
        writer = imageio.get_writer(tmp, fps=fps, codec="libx264", quality=8, macro_block_size=16,
                                    ffmpeg_log_level="error", output_params=["-pix_fmt", "yuv420p"])
        try:
            for img in images:
                writer.append_data(np.asarray(img))
            hold = max(1, fps * LAST_FRAME_MS // 1000)
            for _ in range(hold):
                writer.append_data(np.asarray(images[-1]))
        finally:
            writer.close()
    return path
