"""Scenes with depth: the two-range cross-covariance and depth-map helpers (docs/depth.md).

Two image points whose scene points lie at different ranges share the layers of the
path: a layer at distance z from the camera sits at the same image angle for every
range, contributes only where z < R, and has the footprint D(1 − z/R) with the
spherical-wave tilt weight (1 − z/R) for range R.
"""

from __future__ import annotations

import math

import numpy as np

from . import _errors, _turb
from .params import Params
from .physics import _real, _real_array


def _params_dict(params: Params) -> dict:
    if not isinstance(params, Params):
        raise TypeError(f"params must be turb.Params, got {type(params).__name__}")
    d = dict(params._inputs)
    d["cn2_profile"] = None if params.cn2_profile is None else params.cn2_profile.tolist()
    return d


def depth_covariance(params: Params, r, range1, range2) -> "tuple[np.ndarray, np.ndarray]":
    """Cross-covariance of the distortion at two image points at different ranges.

    Parameters
    ----------
    params : Params
        The scene: its turbulent path is [0, L] with L = ``params.distance`` (Cn² or the
        Cn² profile along it); beyond L the air is still.
    r : array_like
        Separation of the two image points [px], in [0, 1e5·f_theta_d_px].
    range1, range2 : array_like
        Ranges of their scene points from the camera [m], in [1e-6 L, 1e6 L]; broadcast
        against ``r``.

    Returns
    -------
    (b_par, b_perp) : ndarrays (floats for scalar inputs)
        The covariance [px²] of the displacement components along the separation and
        across it (at r = 0 both are the zero-lag covariance). For range1 = range2 = L
        it is ``sigma_px**2 * turb.correlation(r / f_theta_d_px, rho, geometry="spherical")``.

    Notes
    -----
    One table is built per distinct range pair (0.1-0.5 s on the 2-core EPYC); the points
    are grouped by pair before the call.
    """
    d = _params_dict(params)
    a, lo, hi, order, shape = _pairs(params, "r_px", r, range1, range2, 1e5 * float(params.f_theta_d_px))
    bp, bq = _turb.depth_covariance(d, a, lo, hi)
    out_p, out_q = np.empty_like(bp), np.empty_like(bq)
    out_p[order], out_q[order] = bp, bq
    if shape == ():
        return float(out_p[0]), float(out_q[0])
    return out_p.reshape(shape), out_q.reshape(shape)


def _pairs(params, name, x, range1, range2, x_max):
    """Validated, broadcast, flattened (x, lo, hi) sorted by range pair, the order, the shape."""
    a, b, c = np.broadcast_arrays(_real_array(name, x), _real_array("range1", range1), _real_array("range2", range2))
    shape = a.shape
    L = float(params.distance)
    bad = ~(np.isfinite(a) & (a >= 0) & (a <= x_max))
    if bad.any():
        raise _errors.InvalidArgumentError(f"{name} = {a[bad].flat[0]!r}: must be in [0, {x_max:g}]")
    for nm, v in (("range1", b), ("range2", c)):
        bad = ~(np.isfinite(v) & (v >= 1e-6 * L) & (v <= 1e6 * L))
        if bad.any():
            raise _errors.InvalidArgumentError(f"{nm} = {v[bad].flat[0]!r} m: must be in [1e-6 L, 1e6 L] = "
                                               f"[{1e-6 * L:g}, {1e6 * L:g}] m (L = distance)")
    a, b, c = (np.ascontiguousarray(v, dtype=np.float64).ravel() for v in (a, b, c))
    lo, hi = np.minimum(b, c), np.maximum(b, c)
    order = np.lexsort((hi, lo))  # equal pairs together: each table is built once
    return (np.ascontiguousarray(a[order]), np.ascontiguousarray(lo[order]), np.ascontiguousarray(hi[order]),
            order, shape)


def depth_spectrum(params: Params, k, range1, range2) -> np.ndarray:
    """Cross-spectrum S12(|k|) [px² · px²] of the distortion fields at two ranges.

    The covariance of :func:`depth_covariance` is (2π)⁻² ∫ S12 k̂k̂ᵀ e^{ik·v} d²k (the
    convention of :func:`turb.spectrum`); for range1 = range2 = L it is
    ``sigma_px**2 * turb.spectrum(k, params, geometry="spherical")``.

    Parameters
    ----------
    params : Params
    k : array_like
        Wavenumbers [rad/px], finite and >= 0 (S12 = inf at 0).
    range1, range2 : array_like
        Ranges [m], in [1e-6 L, 1e6 L], broadcast against ``k``.

    Returns
    -------
    ndarray (a float for scalar inputs)
    """
    d = _params_dict(params)
    a, lo, hi, order, shape = _pairs(params, "k", k, range1, range2, math.inf)
    S = _turb.depth_spectrum(d, a, lo, hi)
    out = np.empty_like(S)
    out[order] = S
    return float(out[0]) if shape == () else out.reshape(shape)


def sigma_at_range(params: Params, ranges) -> np.ndarray:
    """Standard deviation [px] of each displacement component for scene points at ``ranges`` [m].

    The square root of :func:`depth_covariance` at zero separation; for ranges up to L
    with a constant Cn² it is the ``sigma_px`` of the same scene at ``distance = range``.
    """
    R = _real_array("ranges", ranges)
    bp, _ = depth_covariance(params, np.zeros(R.shape), R, R)
    return np.sqrt(bp)


def ground_plane_depth(shape, focal_length: float, pixel_pitch: float, camera_height: float, tilt: float,
                       sky: float = math.inf) -> np.ndarray:
    """Range map [m] of a flat ground seen by a pinhole camera above it.

    Parameters
    ----------
    shape : (int, int)
        Image size (H, W); the principal point is the image centre.
    focal_length, pixel_pitch : float
        f and the pixel pitch [m], > 0.
    camera_height : float
        Height of the camera's centre above the ground [m], > 0.
    tilt : float
        Angle of the optical axis below the horizontal [rad], in (-pi/2, pi/2).
    sky : float, optional
        Range given to pixels whose ray does not meet the ground (at or above the horizon),
        default inf; pass a finite range (> 0) for a depth map the simulator accepts.

    Returns
    -------
    ndarray, float64, shape (H, W)
        The distance from the camera to the ground point along each pixel's ray (the range
        the physics uses, not the planar z-depth). Rows run down the image: row 0 is the top.
    """
    if not isinstance(shape, (tuple, list)) or len(shape) != 2:
        raise TypeError(f"shape must be a (height, width) tuple, got {shape!r}")
    h, w = (int(s) for s in shape)
    if h < 1 or w < 1 or h > 65536 or w > 65536 or h != shape[0] or w != shape[1]:
        raise ValueError(f"shape = {tuple(shape)!r}: each side must be an int in 1..65536")
    f = _real("focal_length", focal_length)
    p = _real("pixel_pitch", pixel_pitch)
    H = _real("camera_height", camera_height)
    t = _real("tilt", tilt)
    s = _real("sky", sky)
    for name, v in (("focal_length", f), ("pixel_pitch", p), ("camera_height", H)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} = {v!r}: must be finite and > 0")
    if not (math.isfinite(t) and abs(t) < math.pi / 2):
        raise ValueError(f"tilt = {t!r} rad: must be in (-pi/2, pi/2)")
    if not (s > 0) or math.isnan(s):
        raise ValueError(f"sky = {s!r} m: must be > 0 (inf allowed)")
    x = (np.arange(w) - 0.5 * (w - 1)) * p
    y = (np.arange(h) - 0.5 * (h - 1)) * p
    X, Y = np.meshgrid(x, y)
    # camera frame: x right, y down, optical axis forward; tilting the axis down by t
    # gives the ray's downward component y cos t + f sin t
    down = Y * math.cos(t) + f * math.sin(t)
    norm = np.sqrt(X * X + Y * Y + f * f)
    with np.errstate(divide="ignore", invalid="ignore"):
        R = np.where(down > 0, H * norm / np.where(down > 0, down, 1.0), s)
    return R
