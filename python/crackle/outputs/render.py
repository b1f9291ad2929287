"""``crackle render DIR``: a path-traced picture of an output folder (Mitsuba 3, ``scalar_rgb``,
on the CPU).

The look (:mod:`crackle.looks`) picks the meshes and materials:

- ``mud``: ``widened.ply`` (or, after ``--curl``, ``curled.ply`` over ``underlayer.ply``),
  rough diffuse earth, walls shading from the wall colour to the crack colour;
- ``glaze``: ``cracked.ply`` with its glaze falloff (eq. 6.1) as vertex colour under a glossy
  coat (principled BSDF, roughness 0.12): dark fuzzy cracks in ivory ceramic;
- ``glass``: ``widened.ply`` as a thin dielectric blended with white scatter by the falloff,
  walls white, over a checkered ground so that the glass reads.

The camera (:func:`camera`) frames the object: planar meshes from 60° above, looking along
their second axis (image x is the crackmap's x), other meshes from 25° above at an azimuth of
−60°, standing on their up axis; the distance is the smallest one at which every vertex
projects inside the frame with a 4% margin. The up axis (``--up``, :mod:`crackle.outputs.axes`)
defaults to the folder's: the one its ``cracked.glb`` records, which is the run's ``--up`` or
the mesh's convention (y for OBJ/PLY/glTF files, z for the built-ins), so that a y-up bunny
sits upright; the scene is built in a z-up frame and the returned camera is in the folder's own
coordinates. :func:`project` gives the pixel of a world point for that camera (tests use it
to check that dark pixels lie on projected cracks). Non-planar meshes stand on a grey ground.
Progress: the samples are taken in passes (4 per pixel each) with a progress bar.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from crackle.base.errors import InputError
from crackle.base.files import atomic_write
from crackle.base.geometry import plane_frame, vertex_normals
from crackle.base.progress import progress_callback
from crackle.outputs import axes, looks, post
from crackle.outputs.ply import read_ply

PLANAR_ELEVATION = 60.0
ELEVATION = 25.0
AZIMUTH = -60.0
FOV = 30.0  # degrees, across the smaller image dimension
MARGIN = 0.04
PASS_SPP = 4
SKY_SAMPLES = 2
#: Mitsuba's AOV integrator for the denoiser's guide buffers (albedo, shading normal)
GUIDES = {"type": "aov", "aovs": "albedo:albedo,nn:sh_normal"}
#: samples per pixel of the guide buffers (at most the render's own)
GUIDE_SPP = 16
#: sky radiance and key-light irradiance per look
#: per look: sky radiance, key-light irradiance, fill and top lights as fractions of the key
SKY = {"mud": 0.12, "glaze": 0.15, "glass": 0.7}
KEY = {"mud": 2.2, "glaze": 2.0, "glass": 1.4}
FILL = {"mud": 0.3, "glaze": 0.35, "glass": 0.0}
TOP = {"mud": 0.25, "glaze": 0.3, "glass": 0.0}


@dataclass
class Camera:
    origin: np.ndarray
    target: np.ndarray
    up: np.ndarray
    fov: float  # degrees along x (Mitsuba's default fov_axis)
    width: int
    height: int

    def basis(self):
        d = self.target - self.origin
        d = d / np.linalg.norm(d)
        left = np.cross(self.up, d)
        left /= np.linalg.norm(left)
        return left, np.cross(d, left), d

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(pixel x y, depth) of world points: x to the right, y down, pixel centres at +0.5."""
        left, up, d = self.basis()
        q = np.asarray(points, dtype=np.float64).reshape(-1, 3) - self.origin
        z = q @ d
        t = np.tan(np.radians(self.fov) / 2.0)
        zz = np.where(np.abs(z) > 1e-12, z, 1e-12)
        px = self.width / 2.0 * (1.0 - (q @ left) / (zz * t))
        py = self.height / 2.0 - (q @ up) / (zz * t) * (self.width / 2.0)
        return np.c_[px, py], z


def _planar_frame(v: np.ndarray):
    """(planar?, u, v, n): the crackmap's axes (:func:`crackle.base.geometry.plane_frame`)."""
    planar, axes, _ = plane_frame(v)
    return planar, axes[0], axes[1], axes[2]


def camera(vertices: np.ndarray, size: tuple[int, int] = (512, 512), normals: np.ndarray | None = None) -> Camera:
    """A camera that frames ``vertices`` (module doc)."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    w, h = int(size[0]), int(size[1])
    lo, hi = v.min(axis=0), v.max(axis=0)
    centre = 0.5 * (lo + hi)
    radius = float(np.linalg.norm(hi - lo)) / 2.0 or 1.0
    planar, u_ax, v_ax, n_ax = _planar_frame(v)
    if planar:
        if normals is not None and np.mean(np.asarray(normals).reshape(-1, 3) @ n_ax) < 0:
            n_ax, v_ax = -n_ax, -v_ax
        el = np.radians(PLANAR_ELEVATION)
        direction = np.cos(el) * -v_ax + np.sin(el) * n_ax
        up = n_ax
    else:
        el, az = np.radians(ELEVATION), np.radians(AZIMUTH)
        direction = np.array([np.cos(el) * np.sin(az) * -1.0, -np.cos(el) * np.cos(az), np.sin(el)])
        up = np.array([0.0, 0.0, 1.0])
    direction /= np.linalg.norm(direction)
    fov_small = FOV
    fov_x = fov_small if w <= h else float(np.degrees(2 * np.arctan(np.tan(np.radians(FOV) / 2) * w / h)))
    sample = v[:: max(1, len(v) // 4000)]

    def fits(dist: float) -> float:
        cam = Camera(centre + dist * direction, centre, up, fov_x, w, h)
        px, z = cam.project(sample)
        if (z <= 0).any():
            return np.inf
        mx, my = MARGIN * w, MARGIN * h
        over = max((mx - px[:, 0]).max(), (px[:, 0] - (w - mx)).max(), (my - px[:, 1]).max(), (px[:, 1] - (h - my)).max())
        return over

    def fit() -> float:
        lo_d, hi_d = radius * 0.05, radius * 40.0
        for _ in range(40):  # the smallest distance at which everything fits
            mid = 0.5 * (lo_d + hi_d)
            if fits(mid) <= 0:
                hi_d = mid
            else:
                lo_d = mid
        return hi_d

    for _ in range(4):  # fit, then centre the projected extent on the frame, and again
        dist = fit()
        cam = Camera(centre + dist * direction, centre, up, fov_x, w, h)
        px, _ = cam.project(sample)
        left, cup, _ = cam.basis()
        t = np.tan(np.radians(fov_x) / 2.0) * dist / (w / 2.0)  # world units per pixel at the target
        dx = 0.5 * (px[:, 0].min() + px[:, 0].max()) - w / 2.0
        dy = 0.5 * (px[:, 1].min() + px[:, 1].max()) - h / 2.0
        centre = centre - left * dx * t - cup * dy * t
    dist = fit()
    return Camera(centre + dist * direction, centre, up, fov_x, w, h)


# --------------------------------------------------------------------------- the scene


def _mi():
    try:
        import mitsuba as mi
    except ImportError as exc:  # pragma: no cover - mitsuba is a dependency
        raise InputError(f"rendering needs Mitsuba 3 (pip install mitsuba): {exc}") from None
    if mi.variant() != "scalar_rgb":
        mi.set_variant("scalar_rgb")
    return mi


def _mesh(mi, name: str, v: np.ndarray, f: np.ndarray, bsdf, color: np.ndarray | None = None,
          scalar: Mapping[str, np.ndarray] | None = None, smooth: bool = True):
    import drjit as dr

    keep = np.unique(f)
    remap = np.full(len(v), -1, dtype=np.int64)
    remap[keep] = np.arange(len(keep))
    f = remap[f]
    vv = v[keep]
    props = mi.Properties()
    props["bsdf"] = bsdf
    mesh = mi.Mesh(name, vertex_count=len(vv), face_count=len(f), has_vertex_normals=smooth,
                   has_vertex_texcoords=False, props=props)
    p = mi.traverse(mesh)
    p["vertex_positions"] = dr.scalar.ArrayXf(np.ascontiguousarray(vv, dtype=np.float32).ravel())
    p["faces"] = dr.scalar.ArrayXu(np.ascontiguousarray(f, dtype=np.uint32).ravel())
    if smooth:
        p["vertex_normals"] = dr.scalar.ArrayXf(np.ascontiguousarray(vertex_normals(vv, f), dtype=np.float32).ravel())
    p.update()
    if color is not None:
        mesh.add_attribute("vertex_color", 3, dr.scalar.ArrayXf(np.ascontiguousarray(color[keep], dtype=np.float32).ravel()))
    for key, val in (scalar or {}).items():
        mesh.add_attribute(f"vertex_{key}", 1, dr.scalar.ArrayXf(np.ascontiguousarray(val[keep], dtype=np.float32)))
    return mesh


def _read_layer(path: Path) -> dict[str, np.ndarray]:
    ply = read_ply(path)
    vx = ply["vertex"]
    out = {"vertices": np.c_[vx["x"], vx["y"], vx["z"]], "faces": np.asarray(ply["face"]["vertex_indices"], np.int64)}
    for k in ("glaze", "crack_distance", "origin"):
        if k in vx.dtype.names:
            out[k] = np.asarray(vx[k], np.float64)
    out["part"] = np.asarray(ply["face"]["part"]) if "part" in ply["face"].dtype.names else np.zeros(len(out["faces"]), np.uint8)
    return out


def plate_tones(faces: np.ndarray, n: int, spread: float = 0.08) -> np.ndarray:
    """(n,) brightness factors in [1 − spread, 1 + spread], one per plate (a set of faces
    connected through shared vertices: cracks separate plates), fixed by the plate's order."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces, dtype=np.int64)
    i = np.concatenate([f[:, 0], f[:, 1]])
    j = np.concatenate([f[:, 1], f[:, 2]])
    _, label = connected_components(coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)), directed=False)
    tone = 1.0 + spread * (2.0 * np.random.default_rng(7).random(label.max() + 1) - 1.0)
    return tone[label]


def _layer_colors(layer: Mapping[str, np.ndarray], look: str, under: bool = False) -> np.ndarray:
    lk = looks.get(look)
    n = len(layer["vertices"])
    if under:
        col = np.tile(np.asarray(lk["under"]), (n, 1))
    else:
        col = looks.surface_colors(look, layer.get("glaze") if look == "glaze" else None, n)
    f, part = layer["faces"], layer["part"]
    if look == "mud" and (part == 0).any():  # each plate of mud a slightly different tone
        col *= plate_tones(f[part == 0], n)[:, None]
    # wall vertices (used only by walls): the crack colour at the bottom
    wall_only = np.zeros(n, bool)
    wall_only[np.unique(f[part == 1])] = True if (part == 1).any() else False
    wall_only[np.unique(f[part == 0])] = False
    col[wall_only] = np.asarray(lk["crack"]) * (0.6 if under else 1.0)
    return col


def _twosided(b):
    return {"type": "twosided", "material": b}


def _layers(out: Path, look: str) -> list[tuple[str, dict, bool]]:
    """[(name, layer, under)]: the meshes of an output folder that the look shows."""
    layers: list[tuple[str, dict, bool]] = []
    if look == "glaze":
        layers.append(("cracked", _read_layer(out / "cracked.ply"), False))
    elif look == "mud" and (out / "curled.ply").is_file():
        layers += [("curled", _read_layer(out / "curled.ply"), False),
                   ("underlayer", _read_layer(out / "underlayer.ply"), True)]
    elif (out / "widened.ply").is_file():
        layers.append(("widened", _read_layer(out / "widened.ply"), False))
    else:
        layers.append(("cracked", _read_layer(out / "cracked.ply"), False))
    return layers


def _base_scene(mi, cam: Camera, look: str) -> dict[str, Any]:
    """The scene dict with integrator, sensor and the sky (under "sky"), before any mesh or light."""
    return {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": 8 if look == "glass" else 2},
        "sensor": {
            "type": "perspective", "fov": cam.fov, "fov_axis": "x",
            "to_world": mi.ScalarTransform4f().look_at(origin=cam.origin.tolist(), target=cam.target.tolist(),
                                                        up=cam.up.tolist()),
            "film": {"type": "hdrfilm", "width": cam.width, "height": cam.height,
                     "rfilter": {"type": "gaussian"}, "pixel_format": "rgb"},
            "sampler": {"type": "stratified", "sample_count": PASS_SPP},
        },
        "sky": {"type": "constant", "radiance": {"type": "rgb", "value": SKY[look]}},
    }


def _light_directions(cam: Camera, shading_v: np.ndarray, planar: bool, look: str):
    """[(direction, irradiance)] of the key, fill and top lights, placed relative to the camera."""
    left, up, d = cam.basis()
    n_ax = _planar_frame(shading_v)[3] if planar else np.array([0.0, 0.0, 1.0])
    side = np.cross(n_ax, left)
    fwd = side if planar else d
    key_dir = -0.75 * n_ax + 0.45 * left - 0.35 * fwd if planar else -0.82 * n_ax + 0.45 * left + 0.35 * d
    return [(key_dir, KEY[look]), (-0.5 * n_ax - 0.7 * left + 0.3 * fwd, FILL[look] * KEY[look]),
            (-n_ax + 0.3 * fwd, TOP[look] * KEY[look])]


def _layer_meshes(mi, name: str, lay: Mapping[str, np.ndarray], under: bool, look: str, lk) -> dict[str, Any]:
    """{"NAME_surface", "NAME_walls"}: a layer's surface and wall meshes with the look's materials."""
    v, f, part = lay["vertices"], lay["faces"], lay["part"]
    col = _layer_colors(lay, look, under)
    vc = {"type": "mesh_attribute", "name": "vertex_color"}
    if look == "glass":
        surf = mi.load_dict({"type": "blendbsdf",
                             "weight": {"type": "mesh_attribute", "name": "vertex_glaze"},
                             "bsdf_0": {"type": "thindielectric", "int_ior": 1.5},
                             "bsdf_1": _twosided({"type": "diffuse", "reflectance": {"type": "rgb", "value": lk["crack"]}})})
        wall = mi.load_dict(_twosided({"type": "roughplastic", "diffuse_reflectance": {"type": "rgb", "value": lk["wall"]},
                                       "alpha": 0.2}))
        g = lay.get("glaze", np.zeros(len(v)))
        scalar = {"glaze": np.clip(g, 0, 1) ** 2 * 0.9}  # squared: a sharp white core, a faint halo
    elif look == "glaze":
        surf = mi.load_dict(_twosided({"type": "principled", "base_color": vc, "roughness": 0.12,
                                       "specular": 0.6}))
        wall = surf
        scalar = None
    else:
        surf = mi.load_dict(_twosided({"type": "diffuse", "reflectance": vc}))
        wall = surf
        scalar = None
    meshes = {}
    if (part == 0).any():
        meshes[f"{name}_surface"] = _mesh(mi, f"{name}_surface", v, f[part == 0], surf, col, scalar)
    if (part == 1).any():
        meshes[f"{name}_walls"] = _mesh(mi, f"{name}_walls", v, f[part == 1], wall, col, scalar, smooth=False)
    return meshes


#: mud's hairlines: half-width and lift over the surface, in the cracked mesh's mean edges
HAIRLINE_HALF_WIDTH = 0.04
HAIRLINE_LIFT = 0.002
#: a node whose crack is open wider than this many half-widths has no hairline (its gap shows;
#: a ribbon down the middle of a wide trench reads as a second crack)
HAIRLINE_OPEN = 4.0


def _hairlines(path: Path, shading: Mapping[str, np.ndarray], widened: Mapping[str, np.ndarray],
               period: np.ndarray | None = None):
    """(vertices, faces) of a thin dark ribbon along the crack edges of ``cracked.ply``, just over
    the surface, for the mud look, or None. A crack is a fracture whether or not it has opened, and
    where the widening (eq. 6.2) leaves a stretch unopened — often the last stretch before the
    crack it ends on — the gap alone draws nothing there. The ribbon is HAIRLINE_HALF_WIDTH mean
    edges wide at a node whose gap (the spread of its widened copies) is under HAIRLINE_OPEN
    half-widths, tapering to nothing towards one open wider, where the gap shows. ``period``: a
    tile's period as a vector in the layers' frame."""
    ply = read_ply(path)
    if "crack_edge" not in ply or len(ply["crack_edge"]) == 0:
        return None
    e = ply["crack_edge"]
    ab = np.c_[e["vertex1"], e["vertex2"]].astype(np.int64)
    V, F = shading["vertices"], shading["faces"]
    origin = np.asarray(shading["origin"], np.int64) if "origin" in shading else np.arange(len(V))
    # each node's gap, over the copies on both sides (the widened mesh's top copies are the
    # cracked mesh's vertices, in order; on a tile its copies across a seam are one point)
    nodes, gap = post.node_gaps(V, np.asarray(widened["vertices"])[: len(V)], origin, ab, period)
    _, one = np.unique(np.sort(origin[ab], axis=1), axis=0, return_index=True)  # a crack's two sides: one ribbon
    ab = ab[np.sort(one)]
    edge = post.mean_edge({"vertices": V, "faces": F})
    hw, lift = HAIRLINE_HALF_WIDTH * edge, HAIRLINE_LIFT * edge
    half = np.where(gap[np.searchsorted(nodes, origin[ab])] < HAIRLINE_OPEN * hw, hw, 0.0)  # (E, 2)
    keep = half.max(axis=1) > 0.05 * hw
    ab, half = ab[keep], half[keep]
    if not len(ab):
        return None
    n = vertex_normals(V, F)
    a, b = V[ab[:, 0]], V[ab[:, 1]]
    t = b - a
    t = t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
    side = np.cross(n[ab[:, 0]] + n[ab[:, 1]], t)
    side /= np.maximum(np.linalg.norm(side, axis=1, keepdims=True), 1e-300)
    ha, hb = half[:, :1], half[:, 1:]
    a = a - ha * t + lift * n[ab[:, 0]]  # each ribbon runs its half-width past its ends: no gaps at bends
    b = b + hb * t + lift * n[ab[:, 1]]
    quad = np.stack([a - ha * side, a + ha * side, b + hb * side, b - hb * side], axis=1).reshape(-1, 3)
    k = 4 * np.arange(len(ab))[:, None]
    return quad, np.concatenate([k + [0, 1, 2], k + [0, 2, 3]])


def _ground(mi, allv: np.ndarray, shading_v: np.ndarray, planar: bool, look: str) -> dict[str, Any]:
    """The ground rectangle under the object: grey, or a checkerboard for glass (behind a planar one)."""
    lo, hi = allv.min(axis=0), allv.max(axis=0)
    ext = float(np.linalg.norm(hi - lo))
    if planar:
        n_ax = _planar_frame(shading_v)[3]
        c = 0.5 * (lo + hi) - 0.25 * ext * n_ax
    else:
        n_ax = np.array([0.0, 0.0, 1.0])
        c = np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), lo[2] - 1e-4 * ext])
    tex = ({"type": "checkerboard", "color0": {"type": "rgb", "value": [0.15, 0.15, 0.17]},
            "color1": {"type": "rgb", "value": [0.75, 0.75, 0.72]},
            "to_uv": mi.ScalarTransform4f().scale([12, 12, 1])} if look == "glass"
           else {"type": "rgb", "value": [0.55, 0.55, 0.55]})
    t = mi.ScalarTransform4f().look_at(origin=c.tolist(), target=(c + n_ax).tolist(),
                                       up=np.cross(n_ax, [1, 0, 0] if abs(n_ax[0]) < 0.9 else [0, 1, 0]).tolist())
    return {"type": "rectangle", "to_world": t @ mi.ScalarTransform4f().scale([ext * 3, ext * 3, 1]),
            "bsdf": {"type": "diffuse", "reflectance": tex}}


def _light_scenes(mi, scene: dict[str, Any], sky, lights, look: str):
    """[(kind, scene)]: the scene loaded once per directional light ("light") and once under the sky."""
    direct_sun = {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0}
    direct_sky = {"type": "direct", "emitter_samples": SKY_SAMPLES, "bsdf_samples": SKY_SAMPLES}
    out_scenes = []
    for k, (direction, power) in enumerate(lights):
        if power <= 0:
            continue
        sun = {"type": "directional", "direction": (direction / np.linalg.norm(direction)).tolist(),
               "irradiance": {"type": "rgb", "value": power}}
        extra = {} if look == "glass" else {"integrator": direct_sun}  # glass: refraction needs paths
        out_scenes.append(("light", mi.load_dict({**scene, f"light{k}": sun, **extra})))
    extra = {} if look == "glass" else {"integrator": direct_sky}
    out_scenes.append(("sky", mi.load_dict({**scene, "sky": sky, **extra})))
    # the denoiser's guides: albedo and shading normal at the first hit
    out_scenes.append(("guides", mi.load_dict({**scene, "sky": sky, "integrator": GUIDES})))
    return out_scenes


def folder_up(out_dir: str | os.PathLike, up: str | None = None) -> str:
    """The up axis of an output folder: ``up`` if given, else the one its cracked.glb records,
    else the convention of the mesh that params.toml names (:func:`crackle.outputs.axes.up_of`)."""
    import tomllib

    explicit = axes.check(up)
    if explicit:
        return explicit
    from crackle.outputs.export import glb_up

    out = Path(out_dir)
    recorded = glb_up(out / "cracked.glb")
    if recorded:
        return recorded
    config = tomllib.loads((out / "params.toml").read_text()) if (out / "params.toml").is_file() else {}
    return axes.up_of(config.get("mesh"))


def _rotated(cam: Camera, R: np.ndarray) -> Camera:
    return Camera(R @ cam.origin, R @ cam.target, R @ cam.up, cam.fov, cam.width, cam.height)


def build_scene(out_dir: str | os.PathLike, size: tuple[int, int], spp: int, look: str | None = None,
                cam: Camera | None = None, up: str | None = None):
    """([(kind, scene)], camera, look) for an output folder: the same geometry and camera under
    each light set ("light": one directional light, "sky": the constant sky); the image is the
    sum of their renders. The scenes are in the z-up frame of ``up`` (:func:`folder_up`);
    ``cam`` and the returned camera are in the folder's coordinates."""
    import tomllib

    mi = _mi()
    out = Path(out_dir)
    if not (out / "cracked.ply").is_file():
        raise InputError(f"{out} is not a crackle output folder (no cracked.ply)")
    config = tomllib.loads((out / "params.toml").read_text()) if (out / "params.toml").is_file() else {}
    look = look or looks.look_for(config)
    lk = looks.get(look)
    R = axes.to_z_up(folder_up(out, up))
    layers = _layers(out, look)
    shading = _read_layer(out / "cracked.ply")
    for lay in [shading] + [lay for _, lay, _ in layers]:
        lay["vertices"] = lay["vertices"] @ R.T
    allv = np.concatenate([lay["vertices"] for _, lay, _ in layers])
    cam = _rotated(cam, R) if cam is not None else camera(shading["vertices"], size)
    planar = _planar_frame(shading["vertices"])[0]

    scene = _base_scene(mi, cam, look)
    # Light sets rendered apart and summed (module doc): Mitsuba picks one emitter per shading
    # point, so several in one scene add selection noise; apart, each directional light (a
    # delta light) adds none, and the dim sky's noise is that of ambient occlusion.
    lights = _light_directions(cam, shading["vertices"], planar, look)
    sky = scene.pop("sky")
    for name, lay, under in layers:
        scene.update(_layer_meshes(mi, name, lay, under, look, lk))
    if look == "mud" and [name for name, _, _ in layers] == ["widened"]:
        period = json.loads((out / "cracks.json").read_text()).get("period") if (out / "cracks.json").is_file() else None
        lines = _hairlines(out / "cracked.ply", shading, layers[0][1],
                           None if period is None else R @ np.array([period[0], period[1], 0.0]))
        if lines is not None:
            mat = mi.load_dict(_twosided({"type": "diffuse", "reflectance": {"type": "rgb", "value": lk["crack"]}}))
            scene["hairlines"] = _mesh(mi, "hairlines", lines[0], lines[1], mat, None, None, smooth=False)
    if not planar or look == "glass":
        scene["ground"] = _ground(mi, allv, shading["vertices"], planar, look)
    return _light_scenes(mi, scene, sky, lights, look), _rotated(cam, R.T), look


def render(out_dir: str | os.PathLike, out_file: str | os.PathLike | None = None, size: tuple[int, int] = (512, 512),
           spp: int = 16, look: str | None = None,
           progress: bool | Callable[[int, int], None] | None = None, cam: Camera | None = None,
           up: str | None = None, denoise: bool = True, linear: bool = False) -> dict[str, Any]:
    """Renders an output folder to ``out_file`` (default DIR/render.png); returns
    {"path", "seconds", "look", "camera", "triangles", "up", "denoised", "note"} (and with
    ``linear`` the linear RGB image as "image"). ``up``: the up axis (:func:`folder_up`);
    ``denoise``: Intel Open Image Denoise (pyoidn) with albedo and normal guides; "denoised"
    says whether it ran, "note" why not."""
    t0 = time.perf_counter()
    if spp < 1:
        raise InputError(f"--spp must be at least 1, got {spp}")
    if size[0] < 8 or size[1] < 8:
        raise InputError(f"--size must be at least 8x8, got {size[0]}x{size[1]}")
    mi = _mi()
    up = folder_up(out_dir, up)
    all_scenes, cam, look = build_scene(out_dir, size, spp, look, cam, up=up)
    scenes = [(kind, sc) for kind, sc in all_scenes if kind != "guides"]
    guides = next(sc for kind, sc in all_scenes if kind == "guides")
    triangles = sum(int(s.face_count()) for s in scenes[0][1].shapes() if hasattr(s, "face_count"))
    # samples per pixel: spp under the sky (half of it for the opaque looks, whose sky is
    # dim), spp/4 (at least 4) under each directional light, in passes of PASS_SPP
    plan = []
    for k, (kind, _) in enumerate(scenes):
        if kind == "sky":
            share = spp if look == "glass" else max(1, spp // 2)
        else:
            share = max(min(spp, 4), spp // 4)
        plan += [(k, min(PASS_SPP, share - j)) for j in range(0, share, PASS_SPP)]
    denoiser, note = _denoiser() if denoise else (None, "--no-denoise")
    n_guides = min(spp, GUIDE_SPP) if denoiser else 0
    plan += [(-1, min(PASS_SPP, n_guides - j)) for j in range(0, n_guides, PASS_SPP)]
    cb, ctx = _progress(progress, len(plan))
    acc = [None] * len(scenes)
    count = [0] * len(scenes)
    aux, aux_n = None, 0
    with ctx:
        for i, (k, n) in enumerate(plan):
            if k < 0:
                g = np.array(mi.render(guides, spp=n, seed=10_000 + i), dtype=np.float64) * n
                aux, aux_n = (g if aux is None else aux + g), aux_n + n
            else:
                img = np.array(mi.render(scenes[k][1], spp=n, seed=i), dtype=np.float64) * n
                acc[k] = img if acc[k] is None else acc[k] + img
                count[k] += n
            if cb:
                cb(i + 1, len(plan))
    img = sum(a / c for a, c in zip(acc, count))
    if denoiser is not None:
        aux = aux / aux_n
        img = denoise_image(img, aux[..., 0:3], aux[..., 3:6], denoiser)
    png = to_png(img)
    path = Path(out_file) if out_file is not None else Path(out_dir) / "render.png"
    atomic_write(path, png)
    info = {"path": path, "seconds": time.perf_counter() - t0, "look": look, "camera": cam, "triangles": triangles,
            "up": up, "denoised": denoiser is not None, "note": None if denoiser is not None else note}
    if linear:
        info["image"] = img
    return info


def _denoiser():
    """(pyoidn.denoise, None), or (None, why not) where pyoidn is missing or cannot load."""
    try:
        import pyoidn
    except Exception as exc:  # ImportError, or its shared library failing to load
        return None, f"not denoised: pyoidn (Intel Open Image Denoise) is not available ({exc})"
    return pyoidn.denoise, None


def denoise_image(color: np.ndarray, albedo: np.ndarray, normal: np.ndarray, denoiser=None) -> np.ndarray:
    """A linear RGB image denoised by Intel Open Image Denoise (the RT filter, HDR input, with
    albedo in [0, 1] and unit normals as guides, which OIDN prefilters)."""
    if denoiser is None:
        denoiser, note = _denoiser()
        if denoiser is None:
            raise InputError(note)
    c = np.ascontiguousarray(np.maximum(np.nan_to_num(color[..., :3]), 0.0), dtype=np.float32)
    a = np.ascontiguousarray(np.clip(np.nan_to_num(albedo), 0.0, 1.0), dtype=np.float32)
    nrm = np.nan_to_num(normal)
    length = np.linalg.norm(nrm, axis=-1, keepdims=True)
    nrm = np.ascontiguousarray(np.where(length > 1e-6, nrm / np.maximum(length, 1e-6), 0.0), dtype=np.float32)
    return np.asarray(denoiser(c, a, nrm, hdr=True), dtype=np.float64)


def to_png(linear: np.ndarray) -> bytes:
    """8-bit sRGB PNG bytes of a linear RGB image (clipped)."""
    import io as _io

    from PIL import Image

    x = np.clip(np.nan_to_num(linear[..., :3]), 0.0, 1.0)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    buf = _io.BytesIO()
    Image.fromarray(np.round(srgb * 255).astype(np.uint8), "RGB").save(buf, format="PNG")
    return buf.getvalue()


def _progress(progress, total: int):
    return progress_callback(progress, "rendering", total)
