"""Depth in dataset configs: ``simulator_options.depth`` (docs/depth.md, "Depth in datasets").

Two forms:

- ``{"model": "ground_plane", "camera_height": h, "tilt": t, "sky": s}``: the ranges of a
  flat ground seen by the scene's camera (turb.ground_plane_depth with the scene's focal
  length and pixel pitch and the config's size; tilt in rad below the horizontal; sky, the
  range of pixels above the horizon, default 1e9 m, i.e. beyond the turbulent path).
- ``{"model": "files", "scale": s}``: one depth map per source image, the sibling file
  ``NAME.depth.exr`` or ``NAME.depth.png`` of the image ``NAME.EXT`` (same folder; exactly
  one of the two), read by turb.io.depth.read_depth: ranges [m] along each pixel's ray,
  EXR values times ``scale`` (default 1), 16-bit grey PNG integers times ``scale`` (then
  required, metres per unit). The map must have the source image's height and width; it is
  cropped to the sample's window with the image and, where the image is resized, resampled
  by nearest neighbour (a depth edge keeps the two sides' ranges, no range between them).
  Every map is read and checked before any work; the manifest records each sample's file,
  its sha256 and the planes used, and simulator_of(row) rebuilds the scene from them.
"""

from __future__ import annotations

import hashlib
import math
import numbers
import os

import numpy as np

MODELS = ("ground_plane", "files")
_KEYS = {"ground_plane": ("model", "camera_height", "tilt", "sky"), "files": ("model", "scale")}
#: The sibling depth files of an image NAME.EXT, in the folder of the image.
SUFFIXES = (".depth.exr", ".depth.png")


def check_depth(v, err):
    """The normalised depth option, or the config error naming the key."""
    key = "simulator_options.depth"
    if not isinstance(v, dict):
        raise err(key, f'must be an object such as {{"model": "ground_plane", "camera_height": 1.6, "tilt": 0.01}} '
                       f'or {{"model": "files", "scale": 0.001}}, got {v!r}')
    if v.get("model") not in MODELS:
        raise err(f"{key}.model", f"must be one of {list(MODELS)}, got {v.get('model')!r}")
    keys = _KEYS[v["model"]]
    for k in v:
        if k not in keys:
            raise err(f"{key}.{k}", f"unknown key for model {v['model']!r}; valid keys are {list(keys)}")
    out = {"model": v["model"]}
    if v["model"] == "files":
        s = v.get("scale")
        if s is not None and (isinstance(s, bool) or not isinstance(s, numbers.Real) or not math.isfinite(s)
                              or not s > 0):
            raise err(f"{key}.scale", f"must be a finite number > 0 (metres per stored unit), got {s!r}")
        out["scale"] = None if s is None else float(s)
        return out
    for k, lo, hi, default in (("camera_height", 0.0, math.inf, None), ("tilt", -math.pi / 2, math.pi / 2, None),
                               ("sky", 0.0, math.inf, 1e9)):
        x = v.get(k, default)
        if x is None:
            raise err(f"{key}.{k}", "required")
        if isinstance(x, bool) or not isinstance(x, numbers.Real) or not math.isfinite(x) or not lo < x < hi:
            raise err(f"{key}.{k}", f"must be a finite number in ({lo:g}, {hi:g}), got {x!r}")
        out[k] = float(x)
    return out


def depth_array(v, params, size):
    """The (H, W) range map [m] of a normalised ground-plane option for a scene and image size."""
    from ..depth import ground_plane_depth
    return ground_plane_depth(tuple(size), params.focal_length, params.pixel_pitch, v["camera_height"], v["tilt"],
                              sky=v["sky"])


def drop_depth_files(images, origin, err):
    """The config's images without the depth maps its globs matched (names ending in SUFFIXES),
    and their patterns' indices; a pattern left with no image is refused."""
    keep = [(s, i) for s, i in zip(images, origin) if not s.lower().endswith(SUFFIXES)]
    for i in sorted(set(origin) - {i for _, i in keep}):
        raise err(f"images[{i}]", "matches only depth maps (NAME.depth.exr / NAME.depth.png), no image")
    return [s for s, _ in keep], [i for _, i in keep]


def depth_file_of(src):
    """The sibling depth file of image ``src`` (the rule above); FileNotFoundError or
    ValueError (both siblings present) naming what was looked for."""
    if src == "chart":
        raise FileNotFoundError('the built-in "chart" has no depth file (give image files with '
                                'NAME.depth.exr or NAME.depth.png beside them)')
    stem = os.path.splitext(src)[0]
    hits = [stem + s for s in SUFFIXES if os.path.isfile(stem + s)]
    if not hits:
        raise FileNotFoundError(f"no depth file beside {src!r}: looked for "
                                f"{' and '.join(repr(os.path.basename(stem + s)) for s in SUFFIXES)}")
    if len(hits) > 1:
        raise ValueError(f"two depth files beside {src!r}: {[os.path.basename(h) for h in hits]}; keep one")
    return hits[0]


def read_depth_file(path, scale):
    """(range map float64 (H, W), sha256 of the file's bytes), the map checked: finite or +inf,
    >= 0, and not 0 everywhere (a map of zeros renders the clean image: a wrong scale)."""
    from ..io.depth import read_depth
    with open(path, "rb") as fh:
        digest = hashlib.sha256(fh.read()).hexdigest()
    d = read_depth(path, scale)
    if not (d > 0).any():
        raise ValueError(f"depth map {path!r}: every range is 0 m (no pixel is distorted; a wrong scale?)")
    if np.isneginf(d).any():
        raise ValueError(f"depth map {path!r}: -inf ranges")
    return d, digest


def fit_depth(d, box, size):
    """The depth map of a sample: the source window ``box`` = (y0, x0, h, w) of the image's fit
    (sampling._fit_box), resampled to ``size`` by nearest neighbour (pixel centres)."""
    y0, x0, ch, cw = box
    h, w = size
    iy = y0 + np.minimum(ch - 1, ((np.arange(h) + 0.5) * ch / h).astype(np.intp))
    ix = x0 + np.minimum(cw - 1, ((np.arange(w) + 0.5) * cw / w).astype(np.intp))
    return np.ascontiguousarray(d[np.ix_(iy, ix)], dtype=np.float64)


_CACHE = {}


def sample_depth(v, src, box, size):
    """(range map of the sample, manifest columns) of a ``"files"`` option; maps cached per
    process by (path, mtime, size)."""
    path = depth_file_of(src)
    st = os.stat(path)
    key = (path, st.st_mtime_ns, st.st_size, v["scale"])
    if key not in _CACHE:
        if len(_CACHE) >= 16:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = read_depth_file(path, v["scale"])
    d, digest = _CACHE[key]
    return fit_depth(d, box, size), {"depth_file": path, "depth_sha256": digest, "depth_scale": v["scale"]}


def depth_of_row(meta, params, shape):
    """The range map a manifest row's scene was rendered with (the file checked against its sha256)."""
    import json
    v = json.loads(meta["simulator_options"])["depth"]
    if v["model"] != "files":
        return depth_array(v, params, shape)
    from .._errors import TurbIOError
    path = meta["depth_file"]
    try:
        d, digest = read_depth_file(path, v["scale"])
    except (OSError, ValueError) as e:
        raise TurbIOError(f"sample {meta['index']}: its depth map cannot be read: {e}") from None
    if digest != meta["depth_sha256"]:
        raise TurbIOError(f"sample {meta['index']}: depth map {path!r} has changed since the dataset was made "
                          f"(sha256 {digest}, the manifest has {meta['depth_sha256']})")
    return fit_depth(d, tuple(meta["source_box"]), shape)

