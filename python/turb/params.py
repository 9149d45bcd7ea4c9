"""Scene parameters in SI units and the quantities derived from them."""

import numbers

import numpy as np

from . import _turb

# The one list of names lives in C (libturb/src/plan/param_names.h); the binding hands it over.
_INPUTS: "tuple[str, ...]" = tuple(_turb.PARAM_INPUTS)
_DERIVED: "tuple[str, ...]" = tuple(_turb.PARAM_DERIVED)
# Optics of blur (optics.c, issue 11): derived on demand by turb_optics_derive
_OPTICS = ("r0", "d_over_r0", "isoplanatic_angle", "isoplanatic_angle_px", "lambda_over_r0_px", "cutoff",
           "sigma_fried_px")


def _as_real(name, value):
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    return float(value)


class Params:
    """Physical inputs of a scene and the derived distortion statistics.

    Parameters
    ----------
    cn2 : float
        Refractive-index structure constant Cn² [m^-2/3], >= 0 (0: no turbulence).
    distance : float
        Path length L between camera and object [m], > 0.
    focal_length : float
        Focal length f [m], > 0.
    f_number, aperture : float
        Give exactly one: the f-number N (aperture D = f/N) or the aperture diameter D [m].
    wavelength : float, optional
        Wavelength λ [m], default 550e-9.
    pixel_pitch : float
        Pixel pitch [m], > 0.
    height, outer_scale : float
        Give exactly one: height above ground h [m] (outer scale L0 = 0.4 h, Sec. 3.1)
        or the outer scale L0 [m].
    cn2_profile : array_like, optional
        Cn²(Lξ) samples [m^-2/3] at ξ = 0..1 (uniform, ξ measured from the camera) for
        Eq. (13); ``cn2`` must then be 0. σ² uses the Q-weighted path mean of Cn².

    Attributes
    ----------
    fresnel_number : float
        q = D / sqrt(λ L) (Eq. 2).
    gamma : float
        γ(q), Eq. (3) in its corrected reading (see README).
    sigma_aa : float
        Angle-of-arrival standard deviation per axis [rad] (Eq. 1).
    sigma_px : float
        The same in pixels: σ_AA f / pixel_pitch.
    theta_d : float
        θ_D = D / L [rad] (Eq. 9).
    f_theta_d_px : float
        f θ_D in pixels; η = r / f_theta_d_px (Eq. 17).
    rho : float
        ρ = L0 / D (Eq. 11).
    r0 : float
        Spherical-wave Fried parameter [m], [0.423 k² ∫ Cn²(z) (z/L)^{5/3} dz]^{-3/5} with z
        measured from the object (inf for Cn² = 0).
    d_over_r0 : float
        D / r0.
    isoplanatic_angle : float
        θ0 [rad] of the point-source path, [2.91 k² ∫ Cn²(z) z^{5/3} dz]^{-3/5} with z measured
        from the camera (docs/blur.md says why this form); ``isoplanatic_angle_px`` in pixels.
    lambda_over_r0_px : float
        λ / r0 in pixels, the width scale of the long-exposure PSF.
    cutoff : float
        Diffraction cut-off D·pitch / (λ f) [cycles/px].
    sigma_fried_px : float
        Fried's one-axis Z-tilt σ (α = 1) in pixels, to compare with ``sigma_px``.

    Raises
    ------
    TypeError
        A value is not a real number.
    ValueError
        A value is out of range (the message names it and the valid range).
    """

    __slots__ = ("_inputs", "_derived", "_profile", "_optics")

    def __init__(self, *, cn2, distance, focal_length, pixel_pitch, f_number=None, aperture=None,
                 wavelength=550e-9, height=None, outer_scale=None, cn2_profile=None):
        given = dict(cn2=cn2, distance=distance, focal_length=focal_length, aperture=aperture,
                     f_number=f_number, wavelength=wavelength, pixel_pitch=pixel_pitch,
                     height=height, outer_scale=outer_scale)
        inputs = {k: (0.0 if v is None else _as_real(k, v)) for k, v in given.items()}
        profile = None
        if cn2_profile is not None:
            profile = np.asarray(cn2_profile, dtype=np.float64)
            if profile.ndim != 1:
                raise ValueError(f"cn2_profile must be 1-D, got shape {profile.shape}")
        d = dict(inputs)
        d["cn2_profile"] = None if profile is None else profile.tolist()
        derived = _turb.derive(d)
        object.__setattr__(self, "_inputs", inputs)
        object.__setattr__(self, "_profile", profile)
        object.__setattr__(self, "_derived", {k: derived[k] for k in _DERIVED})
        object.__setattr__(self, "_optics", _turb.optics(d))

    @classmethod
    def _from_dict(cls, d):
        kw = {k: (d[k] if d[k] != 0 else None) for k in _INPUTS}
        kw["cn2"] = d["cn2"]
        kw["wavelength"] = d["wavelength"]
        return cls(**kw)

    def __getattr__(self, name):
        if name in _DERIVED:
            return self._derived[name]
        if name in _INPUTS:
            return self._inputs[name]
        if name in _OPTICS:
            return self._optics[name]
        if name == "cn2_profile":
            return self._profile
        raise AttributeError(name)

    def __setattr__(self, name, value):
        raise AttributeError("Params is immutable; use Params.replace(**changes)")

    def replace(self, **changes: float) -> "Params":
        """Return a copy with some inputs changed (the derived values are recomputed)."""
        kw = {k: (v if v != 0 else None) for k, v in self._inputs.items()}
        kw["cn2"] = self._inputs["cn2"]
        kw["cn2_profile"] = self._profile
        if "aperture" in changes:
            kw["f_number"] = None
        if "f_number" in changes:
            kw["aperture"] = None
        if "height" in changes:
            kw["outer_scale"] = None
        if "outer_scale" in changes:
            kw["height"] = None
        kw.update(changes)
        return Params(**kw)

    def as_dict(self) -> "dict[str, float]":
        """Inputs and derived values as a plain dict."""
        d = dict(self._inputs)
        d.update(self._derived)
        return d

    def __repr__(self):
        ins = ", ".join(f"{k}={v:g}" for k, v in self._inputs.items() if v)
        return (f"Params({ins}) -> sigma_px={self.sigma_px:.4g}, "
                f"f_theta_d_px={self.f_theta_d_px:.4g}, rho={self.rho:.4g}")


PRESETS = ("fig10", "fig11", "fig12")


def preset(name: str) -> Params:
    """The paper's examples as Params.

    Parameters
    ----------
    name : {"fig10", "fig11", "fig12"}
        ``"fig10"`` is the worked example of Sec. 4.3; ``"fig11"`` and ``"fig12"`` change it
        as in Table 1.

    Returns
    -------
    Params
    """
    if not isinstance(name, str):
        raise TypeError(f"preset name must be a str, got {type(name).__name__}")
    return Params._from_dict(_turb.preset(name))
