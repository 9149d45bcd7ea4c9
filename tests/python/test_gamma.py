"""Tests of turb.gamma (corrected Eq. 3) and turb.fresnel_number (Eq. 2).

References live in reference_gamma.py: a 30-digit mpmath evaluation of the
corrected formula, and a hypergeometric-free double integral derived from the
physics (spherical-wave G-tilt, Kolmogorov spectrum, Gaussian aperture).
"""
import math

import mpmath
import numpy as np
import pytest

import turb
import reference_gamma as ref

P = float(ref.prefactor_mp())
Q_INDEPENDENT = [1e-2, 3e-2, 0.1, 0.3, 1.0, 1.5297, 1.6152393459523051, 3.0, 10.0, 100.0, 1e3]


def rel(a, b):
    return abs(a - b) / abs(b)


# ---------------------------------------------------------------- against mpmath
def test_matches_mpmath_over_logspace():
    qs = np.logspace(-3, 5, 41)
    got = turb.gamma(qs)
    assert isinstance(got, np.ndarray) and got.shape == qs.shape
    want = np.array([float(ref.gamma_mpmath(q)) for q in qs])
    err = np.abs(got - want) / want
    assert err.max() <= 1e-10, f"max rel err {err.max():.2e} at q = {qs[err.argmax()]:g}"


def test_scalar_returns_float_and_matches_array():
    g = turb.gamma(1.0)
    assert isinstance(g, float)
    assert g == turb.gamma(np.array([1.0]))[0]
    assert rel(g, float(ref.gamma_mpmath(1.0))) <= 1e-12


def test_limits():
    assert rel(turb.gamma(0.0), 3 * P / 8) <= 1e-12          # q -> 0: 3P/8
    assert rel(turb.gamma(1e8), 3 * P / 4) <= 1e-10          # q -> inf: 3P/4
    assert abs(3 * P / 4 - 1.0643) < 5e-5
    assert np.all(np.isfinite(turb.gamma(np.array([0.0, 1e-300, 1e200]))))


# ---------------------------------------------------------------- independent physics check
def test_contour_rotation_of_inner_integral():
    # the reference evaluates the xi (t) integral on a rotated contour; check it
    # against the oscillatory integral itself (QUADPACK QAWF) and at w = 0
    assert abs(ref.C_rotated(0.0) - 3.0 / 8.0) < 1e-15
    for w in (0.05, 0.3, 1.0, 3.0, 30.0):
        assert rel(ref.C_rotated(w), ref.C_direct(w)) < 1e-12


@pytest.mark.parametrize("q", Q_INDEPENDENT)
def test_integral_derivation_equals_corrected_formula(q):
    # NOTES.md: the double integral agrees with P [3/8 + (6/17) Re X] at every q
    assert rel(ref.gamma_integral(q), float(ref.gamma_mpmath(q))) <= 1e-9


@pytest.mark.parametrize("q", Q_INDEPENDENT)
def test_turb_matches_independent_integral(q):
    assert rel(turb.gamma(q), ref.gamma_integral(q)) <= 1e-9


def test_beta_fits_hard_aperture_tilt():
    # beta = 0.5216 makes the Gaussian aperture reproduce the hard aperture's G-tilt
    ratio = ref.hard_aperture_tilt_integral() / ref.gaussian_tilt_integral()
    assert abs(ratio - 1) < 1e-5
    assert abs(3 * P / 4 * ratio - 1.06427) < 1e-5   # hard-aperture q -> inf limit


def test_printed_eq3_contradicts_eq6():
    big = 1e4
    printed = float(ref.gamma_printed_mpmath(big))
    corrected = float(ref.gamma_mpmath(big))
    # printed Eq. (3): Re X -> 17/16, bracket -> 2, gamma -> 2P = 2.838
    assert abs(float(mpmath.re(ref.X_mpmath(big))) - 17 / 16) < 1e-9
    assert rel(printed, 2 * P) < 1e-9 and abs(printed - 2.838) < 1e-3
    assert abs(printed - 1.09) > 1.7                         # not Eq. (6)
    # corrected reading -> 3P/4 = 1.0643, within 2.5 % of Eq. (6)'s 1.09
    assert rel(corrected, 3 * P / 4) < 1e-9 and abs(corrected - 1.0643) < 1e-4
    assert abs(corrected - 1.09) / 1.09 < 0.025
    # the physics integral sides with the corrected reading at large q
    assert rel(ref.gamma_integral(1e3), 3 * P / 4) < 1e-9
    # the printed formula is 8/3 times the corrected one at every q
    for q in (1e-2, 1.0, 100.0):
        assert rel(float(ref.gamma_printed_mpmath(q)) / float(ref.gamma_mpmath(q)), 8 / 3) < 1e-12


# ---------------------------------------------------------------- worked example (Sec. 4.3)
def test_worked_example():
    e = ref.EXAMPLE
    D = e["focal_length"] / e["f_number"]
    ex = ref.example_numbers()                      # mpmath
    q = turb.fresnel_number(D, e["wavelength"], e["distance"])
    assert rel(q, float(ex["q"])) < 1e-14
    assert rel(q, 1.6152393459523051) < 1e-14
    g = turb.gamma(q)
    assert rel(g, float(ex["gamma"])) < 1e-12
    assert rel(g, 1.0496641218133888) < 1e-12
    sigma_aa = math.sqrt(g * e["cn2"] * e["distance"] * D ** (-1 / 3))
    sigma_px = sigma_aa * e["focal_length"] / e["pixel_pitch"]
    assert rel(sigma_px, float(ex["sigma_px"])) < 1e-12
    assert abs(sigma_px - 3.358) < 1e-3                       # corrected
    assert abs(float(ex["sigma_px_printed"]) - 5.484) < 1e-3  # as printed


def test_fresnel_number_is_eq2():
    for D, lam, L in [(0.05, 550e-9, 2000.0), (1.0, 1e-6, 1.0), (1e-3, 4.5e-7, 1e4)]:
        assert rel(turb.fresnel_number(D, lam, L), D / math.sqrt(lam * L)) < 1e-15


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("q", [-1.0, -1e-300, math.nan, math.inf, -math.inf])
def test_gamma_rejects_bad_q(q):
    with pytest.raises(ValueError, match=r"\bq\b"):
        turb.gamma(q)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
@pytest.mark.parametrize("which", ["aperture", "wavelength", "distance"])
def test_fresnel_number_rejects_bad_input(which, bad):
    args = dict(aperture=0.05, wavelength=550e-9, distance=2000.0)
    args[which] = bad
    with pytest.raises(ValueError, match=which):
        turb.fresnel_number(args["aperture"], args["wavelength"], args["distance"])
