"""Depth maps from files: one range [m] per pixel (docs/depth.md).

EXR: one FLOAT/HALF channel (named Z, Y, R, depth or the file's only one), times ``scale``
(default 1: metres). 16-bit PNG (one grey channel): the stored integers times ``scale``
(required: a 16-bit PNG has no unit). 8-bit PNGs hold only 256 ranges and are refused.
"""

from __future__ import annotations

import math
import os

import numpy as np

#: Channel names an EXR depth map may use, in order of preference.
DEPTH_CHANNELS = ("Z", "depth", "Y", "R")


def read_depth(path: "str | os.PathLike", scale: "float | None" = None) -> np.ndarray:
    """Read a depth map as float64 (H, W) ranges [m].

    Parameters
    ----------
    path : str or os.PathLike
        An ``.exr`` (one channel, or one named Z, depth, Y or R) or a 16-bit grey ``.png``.
    scale : float, optional
        Metres per stored unit, finite and > 0. Default 1 for EXR; required for PNG.

    Returns
    -------
    ndarray, float64, shape (H, W)

    Raises
    ------
    FileNotFoundError, ValueError
        A missing file, another format, a PNG without ``scale`` or not 16-bit grey, an EXR
        with several channels none of which is named as above, or a NaN or negative range.
    """
    path = os.fspath(path)
    if scale is not None:
        if isinstance(scale, bool) or not isinstance(scale, (int, float, np.floating, np.integer)):
            raise TypeError(f"depth scale must be a real number (metres per unit), got {type(scale).__name__}")
        scale = float(scale)
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"depth scale = {scale!r}: must be finite and > 0 (metres per stored unit)")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"depth map {path!r}: no such file")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".exr":
        from .exr import read_exr
        a, names = read_exr(path)
        if a.ndim == 2:
            a = a[:, :, None]
        if len(names) == 1:
            d = a[:, :, 0]
        else:
            pick = [n for n in DEPTH_CHANNELS if n in names]
            if not pick:
                raise ValueError(f"depth map {path!r}: channels {names}: give one channel or one named "
                                 f"{', '.join(DEPTH_CHANNELS)}")
            d = a[:, :, names.index(pick[0])]
        d = d.astype(np.float64) * (1.0 if scale is None else scale)
    elif ext == ".png":
        if scale is None:
            raise ValueError(f"depth map {path!r}: a 16-bit PNG needs its scale (metres per unit, --depth-scale)")
        import png
        try:
            w, h, rows, info = png.Reader(filename=path).read()
            if info["bitdepth"] != 16 or info["planes"] != 1:
                raise ValueError(f"depth map {path!r}: {info['bitdepth']}-bit PNG with {info['planes']} channel(s): "
                                 "must be 16-bit grey (8 bits hold only 256 ranges)")
            d = np.vstack([np.asarray(r, dtype=np.uint16) for r in rows]).reshape(h, w)
        except png.Error as e:
            raise ValueError(f"depth map {path!r}: not a readable PNG ({e})") from None
        d = d.astype(np.float64) * scale
    else:
        raise ValueError(f"depth map {path!r}: must be .exr or a 16-bit .png")
    if np.isnan(d).any():
        raise ValueError(f"depth map {path!r}: NaN ranges (give every pixel a range; inf: beyond the path)")
    if (d < 0).any():
        raise ValueError(f"depth map {path!r}: negative range {float(d.min())!r} m")
    return d
