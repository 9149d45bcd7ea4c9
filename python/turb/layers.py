"""Frozen-flow layers and the theoretical space-time correlation (docs/frozen_flow.md).

The path is cut into layers of equal ∫Cn²Q dξ; the spectrum splits over them exactly
(docs/frozen_flow.md). Each layer is a frozen screen carried by the crosswind at its
centre ξ; at distance z = ξL from the camera it crosses the image at v·f/(z·p) px/s.
"""

import numbers

import numpy as np

from . import _turb
from .params import Params
from .physics import _geometry, _real, _real_array


def _wind_array(wind):
    """(vx, vy) or samples (ξ, vx, vy) -> C-contiguous (n, 3) float64."""
    if wind is None:
        raise TypeError("wind must be (vx, vy) in m/s or an (n, 3) array of (xi, vx, vy) samples, got None")
    a = _real_array("wind", wind)
    if a.shape == (2,):
        a = np.array([[0.0, a[0], a[1]]])
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] < 1:
        raise ValueError(f"wind must be (vx, vy) or an (n, 3) array of (xi, vx, vy) samples, got shape {a.shape}")
    return np.ascontiguousarray(a)


def _check(params, n_layers, frame_rate):
    if not isinstance(params, Params):
        raise TypeError(f"params must be turb.Params, got {type(params).__name__}")
    if isinstance(n_layers, bool) or not isinstance(n_layers, numbers.Integral):
        raise TypeError(f"n_layers must be an int, got {type(n_layers).__name__}")
    d = dict(params._inputs)
    d["cn2_profile"] = None if params.cn2_profile is None else params.cn2_profile.tolist()
    return d, int(n_layers), _real("frame_rate", frame_rate)


def layers(params: "Params", n_layers: int, wind, frame_rate: float, geometry: str = "spherical") -> "list[dict]":
    """The frozen-flow layers of a scene.

    Parameters
    ----------
    params : Params
        Scene.
    n_layers : int
        Number of layers, 1..256 (equal shares of ∫Cn²Q dξ).
    wind : (vx, vy) or array_like of shape (n, 3)
        Crosswind in m/s in the scene plane (x to the image's right, y down): one
        constant vector, or samples (ξ, vx, vy) along the path (ξ from the camera,
        strictly increasing, linearly interpolated).
    frame_rate : float
        Frames per second, > 0.
    geometry : {"spherical", "paper"}, optional
        Path geometry (docs/geometry.md).

    Returns
    -------
    list of dict
        Per layer: ``xi_a``, ``xi_b`` (its interval), ``xi`` (variance-weighted centre),
        ``share`` (of the variance; the shares sum to 1), ``vx``, ``vy`` (m/s at ``xi``),
        ``shift`` ((x, y) image shift in px per frame).
    """
    d, n, fr = _check(params, n_layers, frame_rate)
    rows = _turb.layers(d, _geometry(geometry), n, _wind_array(wind), fr)
    return [dict(xi_a=r[0], xi_b=r[1], xi=r[2], share=r[3], vx=r[4], vy=r[5], shift=(r[6], r[7])) for r in rows]


def space_time_correlation(params: "Params", lags, tau, n_layers: int, wind, frame_rate: float, boiling: float = 0.0,
                           geometry: str = "spherical") -> np.ndarray:
    """Theoretical space-time correlation B(Δ, τ) = E[e(p, t) e(p + Δ, t + τ)ᵀ] / σ².

    ``B = Σ_j share_j C_j(Δ − shift_j τ) exp(−boiling |τ| / frame_rate)``, with C_j the
    2×2 correlation (Eq. 30) of layer j's own b∥, b⊥.

    Parameters
    ----------
    params : Params
    lags : array_like of shape (n, 2)
        Separations Δ = (dx, dy) in pixels.
    tau : float or array_like of shape (n,)
        Time lags in frames.
    n_layers, wind, frame_rate, geometry
        As for :func:`layers`.
    boiling : float, optional
        Rate [1/s] at which each layer's screen decorrelates in its own frame (eddy
        lifetime 1/boiling seconds); 0 = pure frozen flow.

    Returns
    -------
    ndarray of shape (n, 2, 2)
    """
    d, n, fr = _check(params, n_layers, frame_rate)
    lg = _real_array("lags", lags)
    if lg.ndim != 2 or lg.shape[1] != 2:
        raise ValueError(f"lags must have shape (n, 2), got {lg.shape}")
    t = np.broadcast_to(_real_array("tau", tau), (lg.shape[0],))
    return _turb.space_time_correlation(d, _geometry(geometry), n, _wind_array(wind), fr, _real("boiling", boiling),
                                        np.ascontiguousarray(lg[:, 0]), np.ascontiguousarray(lg[:, 1]),
                                        np.ascontiguousarray(t, dtype=np.float64))
