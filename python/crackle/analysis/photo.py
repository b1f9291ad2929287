"""Crack pixels of a photograph: polarity, background flattening, ridge filter, hysteresis.

A photograph of real cracks is not a drawing: light falls off across it, the ground has grain,
fine hairlines are a pixel wide and fainter than the wide cracks, and JPEG adds blocks. A global
threshold takes the grain for cracks (thousands of spurs after thinning). This module gives
`crackle.analysis.image` a crack mask built from what scikit-image provides:

1. **polarity** — cracks are the thin minority: on a two-level image the minority class, on a
   photograph the heavier tail of the grey levels around their local mean (dark cracks on a
   light ground give a long dark tail);
2. **background flattening** — a grey closing wider than the cracks removes them, a Gaussian
   smooths what is left: that is the light falling on the ground; the relative darkness
   (background - grey) / background is the same crack under bright and dim light;
3. **ridge filter** — Sato's tubeness at 1-3 px scales: lines respond, grain specks and smooth
   shading much less;
4. **hysteresis** — pixels above the high threshold seed cracks, the connected ones above the
   low threshold follow them (faint stretches of a crack stay, isolated grain goes); thresholds
   from Otsu's split of the ridge response;
5. **small objects** — connected pieces shorter (bounding-box diagonal) than `min_len` are dropped.

Every stage can be kept (the `debug` dict) and written out by `crackle analyze --debug DIR`.
"""

import numpy as np

RIDGE_SIGMAS = (1.0, 2.0, 3.0)
CLOSE_PX = 15          # wider than any crack the ridge filter is tuned to (2 * 3 sigma + 1)
BG_SIGMA = 8.0         # smoothing of the closed background
HYST_LOW, HYST_HIGH = 1.0, 2.5  # times Otsu's threshold of the ridge response
HAIR_LOW, HAIR_HIGH = 2.0, 4.0  # robust sigmas above the median of the line response


def grey_levels(grey: np.ndarray):
    """(lo, hi): the 0.5 and 99.5 percentiles, the image's usable grey range."""
    lo, hi = np.percentile(grey, [0.5, 99.5])
    return float(lo), float(hi)


def is_two_level(grey: np.ndarray, share: float = 0.97) -> bool:
    """True for a drawing or mask: almost every pixel within 15% of the range of its darkest or
    lightest level (a JPEG of a line drawing still is; a photograph's ground is not)."""
    lo, hi = float(grey.min()), float(grey.max())
    if hi - lo < 1e-6:
        return True
    band = 0.15 * (hi - lo)
    near = (grey <= lo + band) | (grey >= hi - band)
    return float(near.mean()) >= share


def light_cracks(grey: np.ndarray, two_level: bool) -> bool:
    """Whether the cracks are lighter than the ground (see the module docstring)."""
    from scipy import ndimage

    if two_level:
        mid = 0.5 * (float(grey.min()) + float(grey.max()))
        return float((grey > mid).mean()) < 0.5
    sigma = max(4.0, 0.01 * float(np.sqrt(grey.size)))
    d = grey - ndimage.gaussian_filter(grey, sigma)
    lo, hi = np.percentile(d, [0.5, 99.5])
    return abs(float(hi)) > abs(float(lo))


def flatten(dark: np.ndarray) -> np.ndarray:
    """Relative darkness of thin dark structures under uneven light (cracks dark in `dark`)."""
    from scipy import ndimage

    bg = ndimage.gaussian_filter(ndimage.grey_closing(dark, size=(CLOSE_PX, CLOSE_PX)), BG_SIGMA)
    return np.clip((bg - dark) / np.maximum(bg, 0.05), 0.0, None)


def ridges(flat: np.ndarray) -> np.ndarray:
    from skimage.filters import sato

    return sato(flat, sigmas=RIDGE_SIGMAS, black_ridges=False)


def line_response(r: np.ndarray, length: int = 15, angles: int = 12) -> np.ndarray:
    """The ridge response averaged along the best of `angles` line directions, `length` px long,
    on the image max-pooled 2 x 2 (so 2 * length px of the original), upsampled back: a long faint
    hairline keeps its response, a grain speck of a few pixels is averaged away."""
    from scipy import signal

    H, W = r.shape
    h2, w2 = (H + 1) // 2, (W + 1) // 2
    rp = np.pad(r, ((0, 2 * h2 - H), (0, 2 * w2 - W)), mode="edge")
    r2 = rp.reshape(h2, 2, w2, 2).max(axis=(1, 3))
    best = np.zeros_like(r2)
    c = (length - 1) / 2.0
    t = np.linspace(-c, c, 4 * length)
    for k in range(angles):
        a = np.pi * k / angles
        ker = np.zeros((length, length))
        ker[np.round(c + t * np.sin(a)).astype(int), np.round(c + t * np.cos(a)).astype(int)] = 1.0
        best = np.maximum(best, signal.fftconvolve(r2, ker / ker.sum(), mode="same"))
    return np.repeat(np.repeat(best, 2, axis=0), 2, axis=1)[:H, :W]


def _robust(a: np.ndarray):
    med = float(np.median(a))
    return med, 1.4826 * float(np.median(np.abs(a - med)))


def drop_short(mask: np.ndarray, min_len: float) -> np.ndarray:
    """The mask without its 8-connected pieces whose bounding-box diagonal is under `min_len` px."""
    from scipy import ndimage

    lab, n = ndimage.label(mask, structure=np.ones((3, 3), bool))
    if n == 0:
        return mask
    ext = np.zeros(n + 1)
    for i, sl in enumerate(ndimage.find_objects(lab), start=1):
        ext[i] = np.hypot(sl[0].stop - sl[0].start, sl[1].stop - sl[1].start)
    return mask & (ext[lab] >= min_len)


def photo_mask(dark: np.ndarray, min_len: float, debug=None):
    """(crack mask, meta) of a photograph with dark cracks (grey in [0, 1])."""
    from skimage.filters import apply_hysteresis_threshold, threshold_otsu

    flat = flatten(dark)
    r = ridges(flat)
    if float(r.max()) - float(r.min()) < 1e-9:
        return np.zeros(dark.shape, bool), {"ridge_low": None, "ridge_high": None}
    t = float(threshold_otsu(r))
    # Otsu on a response that is mostly grain can fall into the grain: never below a robust
    # noise floor (median + 6 MAD-sigmas)
    med, sig = _robust(r)
    floor = med + 2.0 * sig
    low = max(HYST_LOW * t, med + 6.0 * sig)
    high = max(HYST_HIGH * t, 1.5 * low)
    strong = apply_hysteresis_threshold(r, low, high)
    # hairlines: too faint for `low`, but long; found on the line response, kept where they are ridges
    lr = line_response(r)
    lmed, lsig = _robust(lr)
    hair = apply_hysteresis_threshold(lr, lmed + HAIR_LOW * lsig, lmed + HAIR_HIGH * lsig) & (r > floor)
    hair = drop_short(hair, 1.5 * min_len)
    mask = strong | hair
    if debug is not None:
        debug["flattened"] = flat
        debug["ridge"] = r
        debug["line_response"] = lr
        debug["hysteresis"] = mask.copy()
    mask = drop_short(mask, min_len)
    return mask, {"ridge_low": low, "ridge_high": high, "ridge_floor": floor, "min_len_px": float(min_len)}
