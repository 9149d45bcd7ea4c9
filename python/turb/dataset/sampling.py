"""Pure functions of (seed, sample): each scene's physics and each sample's source image
and crop, drawn from counter-based Philox streams, so any worker renders any sample."""

import math
import zlib

import numpy as np

from .config import _base_inputs, _is_dist

# Philox stream tags: one stream per (purpose, unit, key), so adding a distribution to
# the config never shifts the draws of another.
_STREAM_PARAM, _STREAM_IMAGE = 1, 2


def _uniform01(seed, stream, *key):
    """A double in [0, 1) from the first output of Philox keyed on (seed, stream, key).

    Built from the raw 64-bit output (53 high bits), not from Generator methods, so the
    value does not depend on numpy's sampling algorithms, only on Philox4x32-10 and
    SeedSequence, whose outputs numpy keeps fixed.
    """
    ss = np.random.SeedSequence(seed, spawn_key=(stream,) + tuple(int(k) for k in key))
    raw = int(np.random.Philox(ss).random_raw())
    return (raw >> 11) * (1.0 / 9007199254740992.0)


def _draw(v, seed, stream, *key):
    if isinstance(v, float):
        return v
    (kind, arg), = v.items()
    u = _uniform01(seed, stream, *key)
    if kind == "uniform":
        lo, hi = arg
        return min(hi, lo + (hi - lo) * u)
    if kind == "loguniform":
        lo, hi = arg
        return min(hi, math.exp(math.log(lo) + (math.log(hi) - math.log(lo)) * u))
    return arg[min(len(arg) - 1, int(u * len(arg)))]


def _name_key(name):
    return zlib.crc32(name.encode())


def scene_of(cfg, scene):
    """(Params keywords, simulator options) of scene ``scene``: pure in (seed, scene)."""
    seed = cfg["seed"]
    vals = {"preset": cfg["scene"]["preset"]}
    for k, v in cfg["scene"].items():
        if k != "preset":
            vals[k] = _draw(v, seed, _STREAM_PARAM, scene, _name_key(k))
    opts = {}
    for k, v in cfg["simulator_options"].items():
        opts[k] = _draw(v, seed, _STREAM_PARAM, scene, _name_key("sim." + k)) if _is_dist(v) else v
    from . import camera
    opts = camera.draw_options(opts, seed, scene, _draw, _name_key, _STREAM_PARAM)
    from . import clip
    opts = clip.draw_options(opts, cfg, seed, scene, _draw, _name_key, _STREAM_PARAM)
    return _base_inputs(vals), opts


def image_choice(cfg, k):
    """(source, (u_y, u_x)) of sample k: which image and where to crop, pure in (seed, k)."""
    unit = k // cfg["frames_per_scene"] if cfg["image_per"] == "scene" else k
    n = len(cfg["images"])
    seed = cfg["seed"]
    i = 0 if n == 1 else min(n - 1, int(_uniform01(seed, _STREAM_IMAGE, unit, 0) * n))
    return cfg["images"][i], (_uniform01(seed, _STREAM_IMAGE, unit, 1), _uniform01(seed, _STREAM_IMAGE, unit, 2))


def _resize(a, h, w):
    """Lanczos resampling of each channel, clipped to the channel's range in ``a``: Lanczos
    rings (an upscaled 8-bit chart reached [-0.29, 1.25]); the clip keeps the clean image
    within the source's values, as an interpolating filter without negative lobes would."""
    from PIL import Image
    if a.shape[:2] == (h, w):
        return a
    chans = []
    for c in range(a.shape[2]):
        src = np.ascontiguousarray(a[..., c])
        r = np.asarray(Image.fromarray(src).resize((w, h), Image.Resampling.LANCZOS), dtype=np.float32)
        chans.append(np.clip(r, src.min(), src.max()))
    return np.stack(chans, axis=2)


def _fit_box(H, W, cfg, u):
    """The window ``(y0, x0, h, w)`` of an H x W source that sample size is fitted from."""
    h, w = cfg["size"]
    if cfg["fit"] == "crop" and H >= h and W >= w:
        y0 = min(H - h, int(u[0] * (H - h + 1)))
        x0 = min(W - w, int(u[1] * (W - w + 1)))
        return (y0, x0, h, w)
    # the largest centred window of the target aspect, resized
    s = min(H / h, W / w)
    ch, cw = max(1, min(H, round(h * s))), max(1, min(W, round(w * s)))
    return ((H - ch) // 2, (W - cw) // 2, ch, cw)


def _fit(a, cfg, u):
    """Crop/resize float32 (H, W, C) to the config's size; returns (image, box)."""
    h, w = cfg["size"]
    y0, x0, ch, cw = box = _fit_box(a.shape[0], a.shape[1], cfg, u)
    out = _resize(a[y0:y0 + ch, x0:x0 + cw], h, w)
    c = out.shape[2]
    if cfg["channels"] == 3:
        out = np.repeat(out, 3, axis=2) if c == 1 else out[..., :3]
    else:
        out = out[..., :1] if c == 1 else (out[..., :3] @ np.array([0.2126, 0.7152, 0.0722], np.float32))[..., None]
    out = np.ascontiguousarray(out, dtype=np.float32)
    return out, box


def _load_source(src, cfg):
    from ..chart import test_chart
    from ..io.images import read_image
    if src == "chart":
        h, w = cfg["size"]
        return test_chart(max(h, 64), max(w, 64))
    return read_image(src)
