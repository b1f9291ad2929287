"""Images for the image heuristics (thesis §4.2.5): the built-in letters, image files, and
sampling an image at texture coordinates."""

from __future__ import annotations

import os

import numpy as np

from crackle.base.errors import InputError

def letters_image(text: str = "ABC", width: int = 1024, height: int = 1024) -> np.ndarray:
    """The package's sample image for image-defined stress (Fig. 4.16): black capital letters on
    white, as a grey-level array in [0, 1] (rows top-down). Made with Pillow's bundled font."""
    from PIL import Image, ImageDraw, ImageFont

    img = Image.new("L", (width, height), 255)
    draw = ImageDraw.Draw(img)
    size = height // 2
    for _ in range(20):
        font = ImageFont.load_default(size=size)
        box = draw.textbbox((0, 0), text, font=font)
        if box[2] - box[0] <= 0.9 * width:
            break
        size = int(size * 0.9)
    stroke = max(1, size // 12)  # bold strokes: the letters are regions to crack, not hairlines
    box = draw.textbbox((0, 0), text, font=font, stroke_width=stroke)
    w, h = box[2] - box[0], box[3] - box[1]
    draw.text(((width - w) / 2 - box[0], (height - h) / 2 - box[1]), text, fill=0, font=font,
              stroke_width=stroke, stroke_fill=0)
    return np.asarray(img, dtype=np.float64) / 255.0


def load_image(spec: str) -> np.ndarray:
    """A grey-level image in [0, 1] (rows top-down) from ``builtin:letters[?text=...]`` or a file."""
    if not isinstance(spec, str) or not spec:
        raise InputError(f"image must be 'builtin:letters' or an image file, got {spec!r}")
    if spec.startswith("builtin:"):
        name, _, query = spec[len("builtin:"):].partition("?")
        if name != "letters":
            raise InputError(f"unknown built-in image {name!r}; the one built-in image is 'builtin:letters'")
        opts = dict(item.partition("=")[::2] for item in query.split("&") if item)
        bad = set(opts) - {"text", "blur"}
        if bad:
            raise InputError(f"builtin:letters takes text=... and blur=PIXELS, got {', '.join(sorted(bad))}")
        img = letters_image(opts.get("text", "ABC") or "ABC")
        if opts.get("blur"):
            from scipy.ndimage import gaussian_filter

            try:
                blur = float(opts["blur"])
            except ValueError:
                raise InputError(f"builtin:letters: blur must be a number of pixels, got {opts['blur']!r}") from None
            img = gaussian_filter(img, blur, mode="nearest")
        return img
    from PIL import Image, UnidentifiedImageError

    path = os.path.expanduser(spec)
    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("L"), dtype=np.float64) / 255.0
    except FileNotFoundError:
        raise InputError(f"image file not found: {spec}") from None
    except (UnidentifiedImageError, OSError) as exc:
        raise InputError(f"cannot read image {spec}: {exc}") from None


def sample_image(img: np.ndarray, uv: np.ndarray, wrap: bool = False) -> np.ndarray:
    """Bilinear grey level at texture coordinates (u right, v up). By default over [0, 1]²,
    clamped, u = 0 and 1 at the centres of the first and last columns. ``wrap``: the image
    tiles the plane (a periodic domain, ``builtin:tile``): it spans [0, 1)² pixel edge to pixel
    edge, coordinates wrap modulo 1 and the last column blends into the first, so u and u + 1
    read the same grey and a tileable image gives a seamless stress."""
    H, W = img.shape
    uv = np.asarray(uv, dtype=np.float64)
    if wrap:
        x = np.mod(uv[:, 0], 1.0) * W - 0.5
        y = np.mod(1.0 - uv[:, 1], 1.0) * H - 0.5
        x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
        fx, fy = x - x0, y - y0
        x0, y0 = x0 % W, y0 % H
        x1, y1 = (x0 + 1) % W, (y0 + 1) % H
    else:
        x = np.clip(uv[:, 0], 0, 1) * (W - 1)
        y = (1.0 - np.clip(uv[:, 1], 0, 1)) * (H - 1)
        x0 = np.clip(np.floor(x).astype(np.int64), 0, W - 2 if W > 1 else 0)
        y0 = np.clip(np.floor(y).astype(np.int64), 0, H - 2 if H > 1 else 0)
        x1 = np.minimum(x0 + 1, W - 1)
        y1 = np.minimum(y0 + 1, H - 1)
        fx, fy = x - x0, y - y0
    top = img[y0, x0] * (1 - fx) + img[y0, x1] * fx
    bot = img[y1, x0] * (1 - fx) + img[y1, x1] * fx
    return top * (1 - fy) + bot * fy
