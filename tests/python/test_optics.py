"""Optics of blur (optics.c): r0, theta0 and the transfer functions against independent
references (tests/reference/optics_reference.py: quadrature of the Kolmogorov and von
Karman spectra, mpmath path integrals, an FFT pupil autocorrelation)."""

import mpmath as mp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import turb
from reference import optics_reference as ref


@pytest.fixture(scope="module")
def consts():
    return ref.kolmogorov_constants()


def _k(p):
    return 2 * np.pi / p.wavelength


def _nu_of_r(p, r):
    return np.asarray(r) * p.pixel_pitch / (p.wavelength * p.focal_length)


def test_constants_are_fried_s(consts):
    A, I, K, C = consts
    assert abs(ref.kolmogorov_integral() / I - 1) < 1e-8
    assert abs(A - 0.0330054) < 1e-7
    assert abs(K - 2.91438) < 1e-4 and abs(C - 6.88388) < 1e-4
    assert abs(K / C - 0.42336) < 1e-5


@pytest.mark.parametrize("name", ["fig10", "fig11", "fig12"])
def test_r0_theta0_constant_cn2(name, consts):
    _, _, K, C = consts
    p = turb.preset(name)
    L, k = p.distance, _k(p)
    mp.mp.dps = 30
    # closed forms for constant Cn^2: \int (z/L)^(5/3) dz = 3L/8, \int z^(5/3) dz = 3 L^(8/3)/8
    r0 = (mp.mpf(K) / C * k ** 2 * p.cn2 * L * mp.mpf(3) / 8) ** (-mp.mpf(3) / 5)
    th = (mp.mpf(K) * k ** 2 * p.cn2 * mp.mpf(L) ** (mp.mpf(8) / 3) * mp.mpf(3) / 8) ** (-mp.mpf(3) / 5)
    assert abs(p.r0 / float(r0) - 1) < 1e-12
    assert abs(p.isoplanatic_angle / float(th) - 1) < 1e-12
    assert abs(p.d_over_r0 - p.aperture_m / p.r0) < 1e-12 * p.d_over_r0
    assert abs(p.isoplanatic_angle_px - p.isoplanatic_angle * p.focal_length / p.pixel_pitch) < 1e-12
    # the form with an extra (1 - z/L)^(5/3) (docs/blur.md says why not) is (B(8/3,8/3) / (3/8))^(-3/5)
    # = 3.1 times larger; it is not what a point-phase difference gives (next test)
    beta = float(mp.beta(mp.mpf(8) / 3, mp.mpf(8) / 3))
    assert abs((0.375 / beta) ** 0.6 - 3.12) < 0.01


def test_theta0_is_where_the_point_phase_difference_is_one_rad2(consts):
    """Two object points theta L apart, one pupil point: with z_s from the object the rays are
    theta L (1 - z_s/L) apart (the general separation s (1 - z_s/L) + x z_s/L of a point-source
    ray with source offset s and pupil offset x), so D(theta) = 2.91 k^2 \\int Cn^2 |sep|^(5/3)."""
    _, _, K, _ = consts
    prof = np.array([6e-13, 2e-13, 1e-13, 3e-13, 0.5e-13])
    p = turb.Params(cn2=0, cn2_profile=prof, distance=1500, focal_length=0.3, f_number=4, pixel_pitch=4e-6,
                    height=5)
    L, k, th = p.distance, _k(p), p.isoplanatic_angle
    # profile given from the camera (xi); in source coordinates z_s = L - z
    path = ref.path_integral(L, profile=prof, weight=lambda z: (th * L * (1 - (L - z) / L)) ** (mp.mpf(5) / 3))
    assert abs(K * k ** 2 * path - 1) < 1e-10


def test_r0_profile_against_quadrature(consts):
    _, _, K, C = consts
    prof = np.array([6e-13, 2e-13, 1e-13, 3e-13, 0.5e-13, 0.0, 1e-13])
    p = turb.Params(cn2=0, cn2_profile=prof, distance=1500, focal_length=0.3, f_number=4, pixel_pitch=4e-6,
                    height=5)
    L, k = p.distance, _k(p)
    # spherical-wave weight (z_s/L)^(5/3), z_s = L - z from the object
    path = ref.path_integral(L, profile=prof, weight=lambda z: ((L - z) / L) ** (mp.mpf(5) / 3))
    assert abs(p.r0 / (K / C * k ** 2 * path) ** -0.6 - 1) < 1e-10
    path2 = ref.path_integral(L, profile=prof, weight=lambda z: z ** (mp.mpf(5) / 3))
    assert abs(p.isoplanatic_angle / (K * k ** 2 * path2) ** -0.6 - 1) < 1e-10


def test_diffraction_against_pupil_autocorrelation():
    p = turb.preset("fig10")
    s = np.linspace(0, 1.05, 43)  # shift / D
    nu = s * p.cutoff
    got = turb.mtf(nu, p, "diffraction")
    want = ref.pupil_autocorrelation(s)
    assert np.max(np.abs(got - want)) < 1.5e-3
    assert got[0] == 1 and np.all(got[s >= 1] == 0)


@pytest.mark.parametrize("name", ["fig10", "fig12"])
def test_long_exposure_kolmogorov_against_quadrature(name, consts):
    A, _, K, C = consts
    p = turb.preset(name)
    L, k = p.distance, _k(p)
    path = ref.path_integral(L, cn2=p.cn2, weight=lambda z: ((L - z) / L) ** (mp.mpf(5) / 3))
    r = np.linspace(0, 0.6, 25) * p.aperture_m
    nu = _nu_of_r(p, r)
    Dphi = ref.structure_function(r, k, path, A=A)
    atm = np.exp(-Dphi / 2)
    got = turb.mtf(nu, p, "long")
    diff = turb.mtf(nu, p, "diffraction")
    m = atm > 1e-300
    assert np.allclose(got[m] / diff[m], atm[m], rtol=2e-6, atol=0)
    # the whole OTF against the pupil autocorrelation times the quadrature exponential
    whole = ref.pupil_autocorrelation(r / p.aperture_m) * atm
    assert np.max(np.abs(got - whole)) < 1.5e-3


def test_von_karman_against_quadrature_and_kolmogorov_limit(consts):
    A = consts[0]
    p = turb.preset("fig10")  # L0 = 1.6 m
    L, k = p.distance, _k(p)
    path = ref.path_integral(L, cn2=p.cn2, weight=lambda z: ((L - z) / L) ** (mp.mpf(5) / 3))
    r = np.linspace(0, 1.0, 21) * p.aperture_m
    nu = _nu_of_r(p, r)
    Dvk = ref.structure_function(r, k, path, L0=p.outer_scale_m, A=A)
    got = turb.mtf(nu, p, "long", model="von_karman") / np.where(r < p.aperture_m, turb.mtf(nu, p, "diffraction"), 1)
    m = r < p.aperture_m
    assert np.allclose(-2 * np.log(got[m][1:]), Dvk[m][1:], rtol=1e-6)
    # the outer scale lowers D: von Karman above Kolmogorov
    kol = turb.mtf(nu, p, "long")
    assert np.all(turb.mtf(nu, p, "long", model="von_karman")[1:-1] > kol[1:-1])
    # Kolmogorov limit: L0 -> inf (x = r/L0 through both the series and the integral branch)
    for L0 in (1e3, 1e5):
        q = p.replace(outer_scale=L0)
        vk = -np.log(turb.mtf(nu[m], q, "long", model="von_karman"))
        ko = -np.log(turb.mtf(nu[m], q, "long"))
        rel = np.abs(vk[1:] / ko[1:] - 1)
        # the leading correction is ~ (r/L0)^(1/3)
        assert rel.max() < 3 * (p.aperture_m / L0) ** (1 / 3)
    # x > 2: the integral branch of K_nu against the quadrature (L0 = 1 cm < D)
    q = p.replace(outer_scale=0.01)
    r2 = np.array([0.021, 0.03, 0.05]) # r/L0 = 2.1 .. 5
    D2 = ref.structure_function(r2, k, path, L0=0.01, A=A)
    got2 = -2 * np.log(turb.mtf(_nu_of_r(q, r2), q, "long", model="von_karman") /
                       turb.mtf(_nu_of_r(q, r2), q, "diffraction"))
    assert np.allclose(got2, D2, rtol=1e-6)


def test_pixel_mtf_against_box_integral():
    p = turb.preset("fig10")
    nu = np.array([0.0, 0.1, 0.37, 0.5, 1.0, 1.3])
    from scipy import integrate
    want = [integrate.quad(lambda x: np.cos(2 * np.pi * v * x), -0.5, 0.5)[0] for v in nu]
    assert np.allclose(turb.mtf(nu, p, "pixel"), want, atol=1e-12)
    pairs = np.stack([nu, nu[::-1]], axis=-1)
    assert np.allclose(turb.mtf(pairs, p, "pixel"), np.array(want) * np.array(want[::-1]), atol=1e-12)


@pytest.mark.parametrize("name", ["fig10", "fig11", "fig12"])
def test_short_exposure_is_long_over_the_library_jitter(name):
    p = turb.preset(name)
    nu = np.linspace(0, 0.5, 101)
    le, se, diff = (turb.mtf(nu, p, k) for k in ("long", "short", "diffraction"))
    jitter = np.exp(-2 * np.pi ** 2 * p.sigma_px ** 2 * nu ** 2)
    m = le > 1e-250
    # SE x jitter = LE wherever the clamp is inactive (it never is below cut-off here)
    assert np.allclose((se * jitter)[m], le[m], rtol=1e-10)
    assert np.all(se <= diff + 1e-15) and np.all(se >= le)
    # against Fried: alpha_eff = sigma^2 / sigma_Fried(alpha = 1)^2 -- G-tilt vs Z-tilt
    a_eff = (p.sigma_px / p.sigma_fried_px) ** 2
    assert 0.9 < a_eff < 1.0
    fn, ff = turb.mtf(nu, p, "fried_near"), turb.mtf(nu, p, "fried_far")
    # consistent SE lies between Fried's far-field (alpha 1/2) and near-field (alpha 1) forms
    assert np.all(se[1:] <= fn[1:] * (1 + 1e-12)) and np.all(se[1:] >= ff[1:])


def test_hard_cases():
    base = turb.preset("fig10")
    nu = np.linspace(0, 0.7, 141)
    # Cn^2 = 0: r0, theta0 infinite, every atmospheric kind is the diffraction OTF
    p0 = base.replace(cn2=0.0)
    assert p0.r0 == np.inf and p0.d_over_r0 == 0 and p0.isoplanatic_angle == np.inf
    d = turb.mtf(nu, p0, "diffraction")
    for kind in ("long", "short", "fried_near"):
        assert np.array_equal(turb.mtf(nu, p0, kind), d)
    # D/r0 -> 0
    pt = base.replace(cn2=1e-22)
    assert pt.d_over_r0 < 1e-4
    assert np.max(np.abs(turb.mtf(nu, pt, "short") - d)) < 1e-6
    # D/r0 = 50: finite, in [0, diffraction], no overflow of LE / jitter
    c50 = base.cn2 * (50 / base.d_over_r0) ** (5 / 3)
    p50 = base.replace(cn2=c50)
    assert abs(p50.d_over_r0 - 50) < 1e-9 * 50
    for kind in ("long", "short", "fried_near", "fried_far"):
        v = turb.mtf(nu, p50, kind)
        assert np.all(np.isfinite(v)) and np.all(v >= 0) and np.all(v <= d + 1e-15)
    # LE underflows to exactly 0 at 0.7 cycles/px (D/2 = 843): the ratio LE / jitter would be
    # 0/0 there; the log form gives exp(-843 + 2 pi^2 sigma^2 nu^2) = e^-79
    i = np.argmin(np.abs(nu - 0.7))
    le, se = turb.mtf(nu, p50, "long"), turb.mtf(nu, p50, "short")
    assert le[i] == 0 and 0 < se[i] < 1e-30
    # the clamp min(1, LE/jitter) acts only where alpha_eff (r/D)^(1/3) > 1 below cut-off; with the
    # library's sigma alpha_eff = gamma(q) / 1.0929 <= gamma(inf) / 1.0929 = 0.974, so it is inactive
    # (a bound, not an active branch, for this sigma): check across Fresnel numbers
    for q in (0.05, 0.3, 1.0, 3.0, 30.0):
        s = turb.Params(cn2=1e-14, distance=1000, focal_length=0.3, aperture=q * np.sqrt(550e-9 * 1000),
                        pixel_pitch=4e-6, height=10)
        a_eff = (s.sigma_px / s.sigma_fried_px) ** 2
        assert abs(a_eff - s.gamma / 1.0929) < 1e-3 and a_eff < 0.975
        v = turb.mtf(nu, s, "short")
        assert np.all(v <= turb.mtf(nu, s, "diffraction") + 1e-15)


def test_bad_input():
    p = turb.preset("fig10")
    with pytest.raises(ValueError, match="kind"):
        turb.mtf([0.1], p, "blurry")
    with pytest.raises(ValueError, match="model"):
        turb.mtf([0.1], p, "long", model="tatarskii")
    with pytest.raises(ValueError, match="finite"):
        turb.mtf([0.1, np.nan], p, "long")
    with pytest.raises(ValueError, match="Kolmogorov"):
        turb.mtf([0.1], p, "short", model="von_karman")
    with pytest.raises(TypeError):
        turb.mtf([0.1], {"cn2": 1}, "long")
    with pytest.raises(TypeError):
        turb.mtf(["a"], p, "long")


@settings(max_examples=40, deadline=None)
@given(cn2=st.floats(1e-17, 1e-11), distance=st.floats(50, 20000), f=st.floats(0.02, 2.0),
       n=st.floats(1.0, 22.0), pitch=st.floats(1e-6, 2e-5), scale=st.floats(0.1, 10.0))
def test_properties_of_random_scenes(cn2, distance, f, n, pitch, scale):
    p = turb.Params(cn2=cn2, distance=distance, focal_length=f, f_number=n, pixel_pitch=pitch, height=10)
    nu = np.linspace(0, 0.75, 61)
    le, se, d = (turb.mtf(nu, p, k) for k in ("long", "short", "diffraction"))
    assert np.all(np.isfinite(se)) and np.all((0 <= le) & (le <= se + 1e-300) & (se <= d + 1e-15) & (d <= 1))
    # homogeneity: r0 and theta0 scale as Cn^2^(-3/5); theta0 L / r0 does not depend on Cn^2
    q = p.replace(cn2=cn2 * scale)
    assert abs(q.r0 / p.r0 - scale ** -0.6) < 1e-9 * scale ** -0.6
    assert abs(q.isoplanatic_angle / p.isoplanatic_angle - scale ** -0.6) < 1e-9 * scale ** -0.6
