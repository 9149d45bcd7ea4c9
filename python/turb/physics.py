"""Closed-form physics of the paper: γ(q) (Eq. 3), b∥ and b⊥ (Eqs. 13–15), the spectrum."""

import numbers

import numpy as np

from . import _turb
from .params import Params


def _real_array(name, x):
    a = np.asarray(x)
    if a.dtype.kind not in "biuf" or a.dtype.kind == "b":
        raise TypeError(f"{name} must be real numbers, got dtype {a.dtype}")
    return np.asarray(a, dtype=np.float64, order="C")  # keeps 0-d (ascontiguousarray would not)


def _real(name, x):
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(x).__name__}")
    return float(x)


def _unwrap(a, scalar):
    return float(a) if scalar else a


#: Path geometries of Eq. (13) (docs/geometry.md): "spherical" is derived from the
#: two-beam geometry (M = 2 eta xi / (1 - xi), outer scale on the footprint), the
#: default; "paper" is Eq. (12) as printed (M = 2 eta xi (1 - xi)), which keeps the
#: frames of the releases up to 0.3 bit for bit.
GEOMETRIES = {"spherical": 0, "paper": 1}


def _geometry(geometry):
    if geometry not in GEOMETRIES:
        raise ValueError(f"geometry must be one of {sorted(GEOMETRIES)}, got {geometry!r}")
    return GEOMETRIES[geometry]


#: Models of the layers near the object under the spherical geometry (docs/geometry.md,
#: "Limit of the model near the object"): "geometric" optics down to the object (the
#: default), or "rytov": each layer's phase filtered by first-order wave optics,
#: cos²(K² r_F²/4π) with r_F² = λLξ(1−ξ), the factor whose path integral gives γ(q).
NEAR_OBJECT = {"geometric": 0, "rytov": 1}


def _near_object(near_object, geometry):
    if near_object not in NEAR_OBJECT:
        raise ValueError(f"near_object must be one of {sorted(NEAR_OBJECT)}, got {near_object!r}")
    if near_object == "rytov" and geometry != "spherical":
        raise ValueError(f'near_object="rytov" needs geometry="spherical" (the filter is read on each '
                         f"layer's footprint), got geometry={geometry!r}")
    return NEAR_OBJECT[near_object]


def _fresnel_q(near_object, fresnel_number):
    """q for the binding: +inf for the geometric form; the Rytov form needs a finite q > 0."""
    if near_object != "rytov":
        if fresnel_number is not None:
            raise ValueError('fresnel_number is used only with near_object="rytov"')
        return float("inf")
    if fresnel_number is None:
        raise ValueError('near_object="rytov" needs fresnel_number (q = D / sqrt(lambda L), Eq. 2)')
    q = _real("fresnel_number", fresnel_number)
    if not (0.05 <= q <= 1e6):
        raise ValueError(f"fresnel_number must be in [0.05, 1e6], got {q!r}")
    return q


def gamma(q: "float | np.ndarray") -> "float | np.ndarray":
    """AA variance coefficient γ(q) of Eq. (3), corrected reading (see README).

    Parameters
    ----------
    q : float or array_like
        Fresnel number (Eq. 2), >= 0.

    Returns
    -------
    float or ndarray
    """
    a = _real_array("q", q)
    return _unwrap(_turb.gamma(a), a.ndim == 0)


def fresnel_number(aperture: float, wavelength: float, distance: float) -> float:
    """Fresnel number q = D / sqrt(λ L) (Eq. 2); all inputs in metres, > 0."""
    return _turb.fresnel_number(_real("aperture", aperture), _real("wavelength", wavelength),
                                _real("distance", distance))


def correlation(eta: "float | np.ndarray", rho: float, geometry: str = "spherical",
                profile: "np.ndarray | None" = None, near_object: str = "geometric",
                fresnel_number: "float | None" = None) -> "tuple[np.ndarray, np.ndarray]":
    """Correlation functions b∥(η), b⊥(η) of Eq. (13) (constant Cn², Eq. 15, by default).

    Parameters
    ----------
    eta : float or array_like
        Normalised separation η = θ/θ_D >= 0 (Eq. 10).
    rho : float
        Normalised outer scale ρ = L0/D > 0 (Eq. 11).
    geometry : {"spherical", "paper"}, optional
        Two-beam path geometry (docs/geometry.md). "paper" is Eq. (12) as printed.
    profile : array_like, optional
        Cn² samples at ξ_i = i/(n−1), ξ measured from the camera (Eq. 13).
    near_object : {"geometric", "rytov"}, optional
        Model of the layers near the object (:data:`NEAR_OBJECT`); "rytov" needs
        ``geometry="spherical"`` and ``fresnel_number``.
    fresnel_number : float, optional
        q = D/√(λL) (Eq. 2) in [0.05, 1e6], for ``near_object="rytov"`` only.

    Returns
    -------
    (b_par, b_perp) : tuple of float or ndarray
        Absolute error <= 1e-8.
    """
    g = _geometry(geometry)
    _near_object(near_object, geometry)
    q = _fresnel_q(near_object, fresnel_number)
    a = _real_array("eta", eta)
    prof = None if profile is None else _real_array("profile", profile).ravel().tolist()
    if near_object == "rytov":
        bp, bq = _turb.correlation_rytov(a, _real("rho", rho), q, prof)
    else:
        bp, bq = _turb.correlation(a, _real("rho", rho), g, prof)
    s = a.ndim == 0
    return _unwrap(bp, s), _unwrap(bq, s)


class CorrelationTable:
    """b∥, b⊥ tabulated on [0, eta_max] with a measured interpolation error.

    Parameters
    ----------
    rho : float
        Normalised outer scale ρ > 0.
    eta_max : float
        Largest η the table covers, > 0.
    tolerance : float, optional
        Requested absolute interpolation error, default 1e-7.
    profile : array_like, optional
        Cn² samples along the path (Eq. 13), ξ from the camera; None for constant Cn².

    Attributes
    ----------
    max_error : float
        Measured max |interpolant − direct evaluation| over the table.
    c_inf : float
        b⊥(η) → c_inf/η for large η.
    n_nodes : int
        Table size.
    """

    def __init__(self, rho, eta_max, tolerance=1e-7, profile=None, geometry="spherical", near_object="geometric",
                 fresnel_number=None):
        g = _geometry(geometry)
        _near_object(near_object, geometry)
        q = _fresnel_q(near_object, fresnel_number)
        prof = None if profile is None else _real_array("profile", profile).ravel().tolist()
        self._t = _turb.CorrelationTable(_real("rho", rho), _real("eta_max", eta_max),
                                         _real("tolerance", tolerance), prof, g, q)

    def eval(self, eta):
        """(b_par, b_perp) at eta (float or array) within [0, eta_max]."""
        a = _real_array("eta", eta)
        bp, bq = self._t.eval(a)
        s = a.ndim == 0
        return _unwrap(bp, s), _unwrap(bq, s)

    rho = property(lambda self: self._t.rho)
    eta_max = property(lambda self: self._t.eta_max)
    n_nodes = property(lambda self: self._t.n_nodes)
    max_error = property(lambda self: self._t.max_error)
    c_inf = property(lambda self: self._t.c_inf)


def correlation_table(rho: float, eta_max: float, tolerance: float = 1e-7, profile: "np.ndarray | None" = None,
                      geometry: str = "spherical", near_object: str = "geometric",
                      fresnel_number: "float | None" = None) -> "CorrelationTable":
    """Build a :class:`CorrelationTable` (see there; near_object as for :func:`correlation`)."""
    return CorrelationTable(rho, eta_max, tolerance, profile, geometry, near_object, fresnel_number)


def spectrum(k: "float | np.ndarray", params: "Params", geometry: str = "spherical",
             near_object: str = "geometric") -> "float | np.ndarray":
    """Scalar spectrum S(k) of the curl-free distortion field, unit variance per component.

    The 2×2 spectral matrix is S(|k|) k̂k̂ᵀ in the convention
    C(v) = (2π)⁻² ∫ S(k) k̂k̂ᵀ e^{ik·v} d²k.

    Parameters
    ----------
    k : float or array_like
        Spatial frequency [rad/px], > 0.
    params : Params
        Scene (uses ``rho`` and ``f_theta_d_px``).
    geometry : {"spherical", "paper"}, optional
        Two-beam path geometry (docs/geometry.md).
    near_object : {"geometric", "rytov"}, optional
        Model of the layers near the object (:data:`NEAR_OBJECT`); "rytov" (spherical
        geometry only) uses ``params.fresnel_number``.

    Returns
    -------
    float or ndarray
    """
    if not isinstance(params, Params):
        raise TypeError(f"params must be turb.Params, got {type(params).__name__}")
    g = _geometry(geometry)
    _near_object(near_object, geometry)
    a = _real_array("k", k)
    if near_object == "rytov":
        return _unwrap(_turb.spectrum_rytov(a, params.rho, params.fresnel_number, params.f_theta_d_px), a.ndim == 0)
    return _unwrap(_turb.spectrum(a, params.rho, params.f_theta_d_px, g), a.ndim == 0)
