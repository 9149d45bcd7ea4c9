"""Depth in dataset configs: ``simulator_options.depth`` as a built-in depth model.

``{"model": "ground_plane", "camera_height": h, "tilt": t, "sky": s}``: the ranges of a
flat ground seen by the scene's camera (turb.ground_plane_depth with the scene's focal
length and pixel pitch and the config's size; tilt in rad below the horizontal; sky, the
range of pixels above the horizon, default 1e9 m, i.e. beyond the turbulent path).
Constants only (the plan is cached per scene and depth model). Per-image depth files are
not built.
"""

from __future__ import annotations

import math
import numbers

MODELS = ("ground_plane",)
_KEYS = ("model", "camera_height", "tilt", "sky")


def check_depth(v, err):
    """The normalised depth option, or the config error naming the key."""
    key = "simulator_options.depth"
    if not isinstance(v, dict):
        raise err(key, f'must be an object such as {{"model": "ground_plane", "camera_height": 1.6, "tilt": 0.01}}, '
                       f"got {v!r}")
    for k in v:
        if k not in _KEYS:
            raise err(f"{key}.{k}", f"unknown key; valid keys are {list(_KEYS)}")
    if v.get("model") not in MODELS:
        raise err(f"{key}.model", f"must be one of {list(MODELS)}, got {v.get('model')!r}")
    out = {"model": v["model"]}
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
    """The (H, W) range map [m] of a normalised depth option for a scene and image size."""
    from ..depth import ground_plane_depth
    return ground_plane_depth(tuple(size), params.focal_length, params.pixel_pitch, v["camera_height"], v["tilt"],
                              sky=v["sky"])
