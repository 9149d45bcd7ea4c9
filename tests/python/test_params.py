"""Scene parameters: the derived quantities of Eqs. 1, 2, 9, 11 and 17 against an
independent computation (mpmath for gamma), the presets, hard cases, bad input."""

import math

import numpy as np
import pytest

import turb
from reference_gamma import gamma_mpmath


def _independent(cn2, L, f, N, lam, pitch, h):
    D = f / N
    q = D / math.sqrt(lam * L)
    g = float(gamma_mpmath(q))
    sigma_aa = math.sqrt(g * cn2 * L * D ** (-1 / 3))
    return dict(fresnel_number=q, gamma=g, sigma_aa=sigma_aa, sigma_px=sigma_aa * f / pitch,
                theta_d=D / L, f_theta_d_px=f * (D / L) / pitch, rho=0.4 * h / D)


@pytest.mark.parametrize("name,L,f,N,h", [("fig10", 2000, 0.3, 5.6, 4), ("fig11", 1300, 0.38, 5.6, 4),
                                          ("fig12", 2000, 0.2, 3.2, 20)])
def test_presets_match_independent_formulas(name, L, f, N, h):
    p = turb.preset(name)
    ref = _independent(3.6e-13, L, f, N, 550e-9, 4e-6, h)
    for k, v in ref.items():
        assert getattr(p, k) == pytest.approx(v, rel=1e-12), k


def test_worked_example_numbers():
    p = turb.preset("fig10")
    assert p.sigma_px == pytest.approx(3.358, abs=1e-3)        # NOTES.md: 3.36 px (corrected Eq. 3)
    assert p.f_theta_d_px == pytest.approx(2.009, abs=1e-3)
    assert p.rho == pytest.approx(29.87, abs=1e-2)
    # Sec. 7: fig11 keeps the variance "nearly the same" and about doubles the correlation range
    p11 = turb.preset("fig11")
    assert abs(p11.sigma_px / p.sigma_px - 1) < 0.2
    assert 2 < p11.f_theta_d_px / p.f_theta_d_px < 3


def test_params_equivalent_inputs():
    a = turb.Params(cn2=1e-14, distance=1000, focal_length=0.5, f_number=4, pixel_pitch=5e-6, height=10)
    b = turb.Params(cn2=1e-14, distance=1000, focal_length=0.5, aperture=0.125, pixel_pitch=5e-6, outer_scale=4)
    for k in ("fresnel_number", "gamma", "sigma_px", "f_theta_d_px", "rho"):
        assert getattr(a, k) == pytest.approx(getattr(b, k), rel=1e-14)
    c = a.replace(distance=2000)
    assert c.distance == 2000 and c.sigma_aa > a.sigma_aa
    with pytest.raises(AttributeError):
        a.cn2 = 1.0


def test_zero_turbulence_and_extreme_fresnel_numbers():
    base = dict(distance=1000, focal_length=0.5, pixel_pitch=5e-6, height=10)
    assert turb.Params(cn2=0.0, f_number=4, **base).sigma_px == 0.0
    tiny = turb.Params(cn2=1e-14, aperture=1e-5, **base)         # q ~ 4e-4
    huge = turb.Params(cn2=1e-14, aperture=10.0, **base)         # q ~ 4e2
    P = math.sqrt(3) / 16 * math.gamma(1 / 6) * math.gamma(8 / 3) * (2 / 0.5216) ** (1 / 3)
    for p in (tiny, huge):
        assert p.gamma == pytest.approx(float(gamma_mpmath(p.fresnel_number)), rel=1e-12)
    # gamma -> 3P/8 only like (beta q)^(1/3) as q -> 0, and -> 3P/4 for q >> 1
    assert 0 < tiny.gamma - 3 * P / 8 < 2 * P * (0.5216 * tiny.fresnel_number) ** (1 / 3)
    assert huge.gamma == pytest.approx(3 * P / 4, rel=1e-3)


def test_cn2_profile():
    base = dict(distance=2000, focal_length=0.3, f_number=5.6, pixel_pitch=4e-6, height=4)
    const = turb.Params(cn2=3.6e-13, **base)
    prof = turb.Params(cn2=0.0, cn2_profile=[3.6e-13] * 7, **base)
    assert prof.sigma_px == pytest.approx(const.sigma_px, rel=1e-9)
    # a profile that is zero at the camera half weights the far half only (Q = (1-xi)^(5/3))
    far = turb.Params(cn2=0.0, cn2_profile=[0, 0, 0, 1e-13, 1e-13], **base)
    xi = np.linspace(0, 1, 200001)
    c = np.interp(xi, np.linspace(0, 1, 5), [0, 0, 0, 1e-13, 1e-13])
    q = (1 - xi) ** (5 / 3)
    assert far.cn2_path == pytest.approx(np.trapezoid(c * q, xi) / np.trapezoid(q, xi), rel=1e-6)
    with pytest.raises(ValueError, match="cn2"):
        turb.Params(cn2=1e-13, cn2_profile=[1e-13, 1e-13], **base)
    with pytest.raises(ValueError, match="cn2_profile"):
        turb.Params(cn2=0.0, cn2_profile=[1e-13], **base)
    with pytest.raises(ValueError, match="cn2_profile"):
        turb.Params(cn2=0.0, cn2_profile=[1e-13, -1.0], **base)


@pytest.mark.parametrize("change,name", [
    (dict(distance=-1.0), "distance"), (dict(distance=float("nan")), "distance"),
    (dict(focal_length=0.0), "focal_length"), (dict(pixel_pitch=float("inf")), "pixel_pitch"),
    (dict(wavelength=-5e-7), "wavelength"), (dict(cn2=-1e-14), "cn2"),
    (dict(aperture=0.05), "aperture"),           # both aperture and f_number
    (dict(f_number=None), "f_number"),           # neither
    (dict(outer_scale=2.0), "outer_scale"),      # both height and outer_scale
    (dict(height=None), "height"),               # neither
])
def test_bad_params(change, name):
    kw = dict(cn2=1e-14, distance=1000, focal_length=0.5, f_number=4, pixel_pitch=5e-6, height=10)
    kw.update(change)
    with pytest.raises(ValueError, match=name):
        turb.Params(**kw)


def test_bad_param_types():
    with pytest.raises(TypeError, match="distance"):
        turb.Params(cn2=1e-14, distance="far", focal_length=0.5, f_number=4, pixel_pitch=5e-6, height=10)
    with pytest.raises(TypeError):
        turb.Params(cn2=True, distance=1, focal_length=0.5, f_number=4, pixel_pitch=5e-6, height=10)
    with pytest.raises(TypeError):
        turb.preset(10)
    with pytest.raises(ValueError, match="fig10"):
        turb.preset("fig99")
