"""The layered-pupil reference (tests/reference/layered_pupil.py) against theory, then
libturb's blur="random" against the reference (docs/blur.md, "Reference").

Reference against theory:
- the constants 6.88, 0.423, I by quadrature; the path cut's r0 and theta0 against the
  closed forms (constant Cn^2) and direct quadrature (a profile);
- the screens: their exact structure function against 6.88 (r/r0)^{5/3}, and the draws against
  that exact structure function within Monte Carlo error;
- the tilt-removed residual phase over the pupil against Noll's 0.134 (D/r0)^{5/3};
- the long-exposure MTF (point sources, tilt kept) against exp(-3.44 (r/r0)^{5/3}) x the
  closed-form diffraction OTF;
- Cn^2 = 0: the PSF is the Airy pattern, its OTF the circular-aperture OTF.

blur="random" against the reference, sharpness = a pixel's PSF energy near its centroid
(blur_layered_measure.py), at fig10 (f theta_D = 2 px, theta0 = 0.04 px) and in a long-focal
scene (f = 1 m, f/8, 1 km, D/r0 = 3.07, f theta_D = 25 px): the mean PSF, the spread, the
correlation against separation and against frame lag under a crosswind. Where the library is
wrong today the tests are strict xfails whose reasons carry the measured numbers."""

import math

import numpy as np
import pytest
from scipy import integrate, special

import turb
from reference import blur_layered_measure as bm
from reference import layered_pupil as lp
from reference import sharpness_theory as st


# ---- the reference against theory -----------------------------------------------------------

def test_constants_against_quadrature():
    f = lambda x: x ** (-8 / 3) * (1 - special.j0(x))  # noqa: E731
    I = integrate.quad(f, 0, 1)[0] + integrate.quad(f, 1, 200, limit=400)[0]
    # tail beyond 200: x^{-8/3} (1 - J0) with J0 ~ sqrt(2/(pi x)) cos(..): int x^{-8/3} = (3/5) 200^{-5/3}
    I += 0.6 * 200 ** (-5 / 3)
    assert abs(I / lp.I_J0 - 1) < 2e-5
    assert abs(lp.K688 - 6.883877) < 1e-6
    assert abs(lp.K0423 - 0.423363) < 1e-6
    # the phase PSD in cycles/m: 0.0229 r0^{-5/3} f^{-11/3}
    assert abs(lp.psd(1.0, 1.0) - 0.022896) < 1e-5


def test_path_cut_has_the_scenes_r0_and_theta0():
    sc = lp.fig10_scene()
    k2 = sc.k ** 2
    # constant Cn^2: int (1 - z/L)^{5/3} dz = 3L/8, int z^{5/3} dz = 3 L^{8/3} / 8
    assert abs(sc.r0 / (0.423363 * k2 * 3.6e-13 * 2000 * 3 / 8) ** (-3 / 5) - 1) < 1e-6
    assert abs(sc.theta0 / (2.914380 * k2 * 3.6e-13 * 2000 ** (8 / 3) * 3 / 8) ** (-3 / 5) - 1) < 1e-6
    # a profile growing 4x towards the object: the layers' sums against one quadrature
    prof = lambda z: 1e-14 * (1 + 3 * z / 1000.0)  # noqa: E731
    cut = lp.cut_path(prof, 1000.0, 7)
    # closed forms: int_0^1 (1 + 3 x)(1 - x)^{5/3} dx = 3/8 + 3 B(2, 8/3) = 3/8 + 27/88,
    # int_0^1 (1 + 3 x) x^{5/3} dx = 3/8 + 9/11
    w = 1e-14 * 1000 * (3 / 8 + 27 / 88)
    m = 1e-14 * 1000 ** (8 / 3) * (3 / 8 + 9 / 11)
    assert abs(cut["w"].sum() / w - 1) < 1e-10 and abs(cut["m53"].sum() / m - 1) < 1e-10
    # the layered model's point-phase structure function is (theta/theta0)^{5/3} at any theta
    r0j = (lp.K0423 * k2 * sc.layers["w"]) ** (-3 / 5)
    for th in (0.3 * sc.theta0, sc.theta0, 4 * sc.theta0):
        d = np.sum(lp.K688 * r0j ** (-5 / 3) * (sc.layers["t"] * sc.distance * th) ** (5 / 3))
        assert abs(d / (th / sc.theta0) ** (5 / 3) - 1) < 1e-9
    # and the same numbers as the library's optics
    p = turb.preset("fig10")
    assert abs(sc.r0 / p.r0 - 1) < 1e-9 and abs(sc.theta0 / p.isoplanatic_angle - 1) < 1e-9
    # the equal-weight cut (the library's blur layers) has the same r0 and theta0, in equal shares
    sw = lp.fig10_scene(n_layers=5, cut="weight")
    assert abs(sw.r0 / sc.r0 - 1) < 1e-9 and abs(sw.theta0 / sc.theta0 - 1) < 1e-9
    assert np.allclose(sw.layers["w"], sw.layers["w"].sum() / 5, rtol=1e-9)


@pytest.mark.parametrize("n", [128, 384])
def test_screen_structure_function_is_kolmogorovs(n):
    r0 = 10.0
    r = np.array([4, 8, 16, n // 8, n // 4], float)
    d = lp.screen_structure_function(r, n, n, 1.0, r0)
    ratio = d / (lp.K688 * (r / r0) ** (5 / 3))
    print(n, ratio)
    assert np.all(np.abs(ratio - 1) < 0.012)
    # the classic 3 subharmonic levels fall 10-25 % short at these lags (why 10 are used)
    d3 = lp.screen_structure_function(r, n, n, 1.0, r0, subharmonics=3)
    assert np.all(d3 / (lp.K688 * (r / r0) ** (5 / 3)) < 0.93)


def test_screen_draws_match_their_structure_function():
    rng = np.random.default_rng(2)
    n, r0, lags = 128, 10.0, [2, 8, 32]
    est = []
    for _ in range(30):
        for s in lp.screen_pair(rng, n, n, 1.0, r0):
            est.append([np.mean((s[:, l:] - s[:, :-l]) ** 2) for l in lags])  # no wrap: not periodic
    est = np.array(est)
    exact = lp.screen_structure_function(lags, n, n, 1.0, r0)
    z = (est.mean(0) - exact) / (est.std(0, ddof=1) / math.sqrt(len(est)))
    print(est.mean(0) / exact, z)
    assert np.all(np.abs(z) < 4)
    # y axis too
    exy = lp.screen_structure_function(lags, n, n, 1.0, r0, axis="y")
    assert np.allclose(exy, exact, rtol=1e-12)


@pytest.mark.parametrize("which", ["long_focal", pytest.param("fig10", marks=pytest.mark.slow)])
def test_residual_phase_variance_is_nolls(which):
    sc = lp.long_focal_scene() if which == "long_focal" else lp.fig10_scene()
    rng = np.random.default_rng(3)
    dirs = np.array([[0, 0], [40, 0], [0, 40], [40, 40]], float)
    v = np.array([lp.tilt_removed_variance(sc, lp.pupil_phases(sc, dirs, rng)).mean() for _ in range(12)])
    want = lp.NOLL_3 * (sc.aperture / sc.r0) ** (5 / 3)
    rel = v.mean() / want - 1
    err = v.std(ddof=1) / math.sqrt(len(v)) / want
    print(which, "rel", rel, "mc", err)
    # 3 MC sigma + 3 % for the pupil's digitisation (38 / 85 samples across)
    assert abs(rel) < 3 * err + 0.03


def test_long_exposure_mtf_is_kolmogorov_times_diffraction():
    sc = lp.long_focal_scene()
    rng = np.random.default_rng(5)
    pix = np.array([[0, 0], [60, 0], [0, 60], [60, 60], [-60, 0], [0, -60]], float)
    O = []
    for _ in range(10):
        P = lp.pixel_psfs(sc, pix, rng, n_sub=1)[0]  # point sources, tilt kept
        O.append(np.real(np.fft.fft2(np.fft.ifftshift(P, axes=(-2, -1)))).mean(0))
    O = np.array(O)
    k = np.fft.fftfreq(sc.M)
    nu = np.hypot(*np.meshgrid(k, k))
    le = lp.long_exposure_otf(nu, sc)
    m, e = O.mean(0), O.std(0, ddof=1) / math.sqrt(len(O))
    sel = le > 0.02
    # the frequencies share the realisations' few tilts, so their errors are strongly
    # correlated (no chi^2): each within 4 MC sigma + 0.01
    print("max abs", np.abs(m - le)[sel].max(), "max z", (np.abs(m - le) / e)[sel].max())
    assert np.all(np.abs(m - le)[sel] < 4 * e[sel] + 0.01)
    # tilt kept matters: the tilt-removed mean is far above the long exposure at 0.2 cycles/px
    j = int(round(0.2 * sc.M))
    Orc = np.real(np.fft.fft2(np.fft.ifftshift(lp.recentre(P), axes=(-2, -1)))).mean(0)
    assert Orc[0, j] > le[0, j] + 0.1


def test_diffraction_only_is_airy():
    sc = lp.Scene(
        wavelength=550e-9, aperture=1 / 8, focal_length=1.0, pixel_pitch=5e-6, distance=1000.0, cn2=0.0,
        oversample=4, fft=256)
    ph = lp.pupil_phases(sc, np.array([[0.0, 0.0]]), np.random.default_rng(0))
    assert np.all(ph == 0)
    I = lp.os_psf(sc, ph[0, 0])
    c = sc.fft // 2
    row = I[c, c:c + 24] / I[c, c]
    r = np.arange(24) / sc.oversample
    print(np.abs(row - lp.airy(r, sc)).max())
    assert np.abs(row - lp.airy(r, sc)).max() < 0.01  # disc digitisation, 38 samples across
    # the pixel PSF's OTF on the band is the circular-aperture OTF
    P = lp.pixel_psfs(sc, np.array([[0.0, 0.0]]), np.random.default_rng(0), n_sub=1)[0, 0]
    k = np.fft.fftfreq(sc.M)
    NX, NY = np.meshgrid(k, k)
    T = np.real(np.fft.fft2(np.fft.ifftshift(P)))
    assert np.abs(T - lp.diffraction_otf(np.hypot(NX, NY), sc)).max() < 0.02
    # a sub-pixel shift through the pupil ramp moves the centroid by exactly that much
    cx, cy = lp.centroid(lp.pixel_psf_from_os(sc, lp.os_psf(sc, ph[0, 0], (0.25, -0.125))))
    assert abs(cx - 0.25) < 1e-9 and abs(cy + 0.125) < 1e-9


def test_sharpness_is_tilt_free_and_bounded():
    sc = lp.long_focal_scene()
    P = lp.pixel_psfs(sc, np.array([[0.0, 0.0], [5.0, 0.0]]), np.random.default_rng(1))[0]
    s = lp.sharpness(P, lp.sharpness_radius(sc))
    # a whole-pixel roll (a pure tilt) leaves it unchanged
    s2 = lp.sharpness(np.roll(P, (2, -3), (-2, -1)), lp.sharpness_radius(sc))
    assert np.allclose(s, s2, atol=1e-12)
    assert np.all((s > 0) & (s < 1))


def test_bad_input():
    with pytest.raises(ValueError, match="fft must be a multiple of oversample"):
        lp.long_focal_scene(fft=130)
    with pytest.raises(ValueError, match="twice the pupil"):
        lp.long_focal_scene(oversample=1, fft=32)
    with pytest.raises(ValueError, match="cut = 'layers'"):
        lp.long_focal_scene(cut="layers")


# ---- blur="random" against the reference ---------------------------------------------------

@pytest.fixture(scope="module")
def lf():
    return lp.long_focal_scene()


@pytest.fixture(scope="module")
def f10():
    return lp.fig10_scene()


def _mean_otf(P):
    return np.real(np.fft.fft2(np.fft.ifftshift(P, axes=(-2, -1)))).reshape(-1, *P.shape[-2:])


def _otf_axes(lf):
    k = np.fft.fftfreq(lf.M)
    NX, NY = np.meshgrid(k, k)
    # strictly inside the pixel band: the Nyquist row is folded differently by the two
    return np.hypot(NX, NY), (np.abs(NX) < 0.5) & (np.abs(NY) < 0.5) & (np.hypot(NX, NY) > 0)


_MEAN_OTFS = {}


def _mean_otfs(ctx, sc, name):
    """Point sources 60 px apart: the reference's OTFs with the tilt kept and centroid-removed
    (8 realisations x 6 sources), and blur="random"'s frame-average OTF (20 frames; its PSFs carry
    no tilt), with the library's tilt sigma [px]."""
    if name not in _MEAN_OTFS:
        rng = np.random.default_rng(9)
        pix = np.array([[0, 0], [60, 0], [0, 60], [60, 60], [-60, 0], [0, -60]], float)
        le, se = [], []
        for _ in range(8):
            P = lp.pixel_psfs(sc, pix, rng, n_sub=1)[0]
            le.append(_mean_otf(P).mean(0))
            se.append(_mean_otf(lp.recentre(P)).mean(0))
        sim = turb.Simulator(bm.turb_params(sc), (64, 64), blur="random", blur_model="physical", seed=3,
                             context=ctx)
        lib = np.array([_mean_otf(sim.blur_psfs(f)["psfs"].astype(np.float64)).mean(0) for f in range(20)])
        _MEAN_OTFS[name] = (np.array(le), np.array(se), lib, sim.params.sigma_px)
    return _MEAN_OTFS[name]


@pytest.fixture(scope="module")
def mean_otfs(ctx, lf):
    return _mean_otfs(ctx, lf, "long_focal")


def _mean_err(a):
    return a.mean(0), a.std(0, ddof=1) / math.sqrt(len(a))


@pytest.mark.parametrize("which", ["long_focal", pytest.param("fig10", marks=pytest.mark.slow)])
def test_mean_psf_with_tilt(ctx, which, lf, f10):
    """The mean PSF of a frame: blur="random"'s mean OTF times its own Gaussian tilt jitter
    exp(-2 pi^2 sigma^2 nu^2) against the reference's long exposure (tilt kept)."""
    sc = lf if which == "long_focal" else f10
    le, _, lib, sigma = _mean_otfs(ctx, sc, which)
    nu, band = _otf_axes(sc)
    m, e = _mean_err(le)
    ml, el = _mean_err(lib)
    want = ml * np.exp(-2 * math.pi ** 2 * sigma ** 2 * nu ** 2)
    d = (m - want)[band]
    print(which, "max abs", np.abs(d).max(), "max z", (np.abs(d) / e[band]).max())
    # the frequencies share the few tilts (correlated errors): each within 4 MC sigma + 0.01
    assert np.all(np.abs(d) < 4 * np.hypot(e, el)[band] + 0.01)


@pytest.mark.xfail(strict=True, reason="blur='random' is calibrated to the mean short exposure made consistent "
                   "with the library's Gaussian tilt (LE / jitter), which assumes the tilt independent of the "
                   "residual. The physical centroid-removed mean OTF lies above it at D/r0 = 3.07: "
                   "0.645 +- 0.006 vs 0.630 at 0.125, 0.358 +- 0.012 vs 0.332 at 0.25, 0.171 +- 0.008 vs 0.129 "
                   "at 0.44 cycles/px (8 realisations x 6 sources; library 20 frames)")
def test_mean_tilt_removed_psf_long_focal(lf, mean_otfs):
    _, se, lib, _ = mean_otfs
    nu, band = _otf_axes(lf)
    m, e = _mean_err(se)
    ml, el = _mean_err(lib)
    d = (m - ml)[band]
    print("max abs", np.abs(d).max(), "max z", (np.abs(d) / np.hypot(e, el)[band]).max())
    assert np.all(np.abs(d) < 3 * np.hypot(e, el)[band] + 0.005)


# ---- sharpness in space and time ------------------------------------------------------------

@pytest.fixture(scope="module")
def lf_space(ctx, lf):
    # the sharpness field is heavy-tailed over realisations: 16 realisations gave CV 0.11 +- 0.015,
    # 40 gave 0.070-0.085 +- 0.003-0.006; 200 x 49 px (~5 min) resolves the numbers below
    ref = np.concatenate([bm.reference_sharpness(lf, 49, 40, seed=100 + c)[:, 0] for c in range(5)])
    lib = bm.library_sharpness(lf, (64, 96), 49, range(200), seed=5, context=ctx)  # (frames, 49 px)
    return ref, lib


@pytest.fixture(scope="module")
def f10_space(ctx, f10):
    ref = bm.reference_sharpness(f10, 9, 6, seed=21)[:, 0]
    lib = bm.library_sharpness(f10, (64, 96), 33, range(40), seed=5, context=ctx)
    return ref, lib


def _corr(S, seps):
    return lp.jackknife(lambda s: lp.corr_vs_separation(s, seps), S)


def _cv(S):
    return lp.jackknife(lambda s: s.std() / s.mean(), S)


@pytest.mark.parametrize("which", [pytest.param("long_focal", marks=pytest.mark.slow), "fig10"])
def test_sharpness_spread(which, request):
    """Coefficient of variation of the sharpness over the field and the realisations. Long focal
    (position-keyed layer screens shared by the patches): 0.0732 +- 0.0029 (200 frames) against
    0.0781 +- 0.0025 (200 realisations x 49 px); within a frame 0.048 against 0.057. The pooled
    layout before gave 0.0672 +- 0.0020."""
    ref, lib = request.getfixturevalue("lf_space" if which == "long_focal" else "f10_space")
    (cr, er), (cl, el) = _cv(ref), _cv(lib)
    print(which, "ref", cr, er, "lib", cl, el)
    assert abs(cr - cl) < 3 * math.hypot(er, el)


LF_SHORT = ("long focal (f theta_D = 25 px, theta0 = 2.6 px): blur='random' is too correlated within a patch "
            "spacing (4.85 px) because it blends the patch PSFs bilinearly: the reference's own sharpness blended "
            "the same way gives 0.989 / 0.961 / 0.869 at 1 / 2 / 4 px (its patch-centre values 0.724 apart at one "
            "spacing; the library's, on its 4-layer equal-weight cut, 0.581, as the reference on that cut: "
            "test_patch_psfs_are_the_physics_of_the_librarys_layers_long_focal). Reference (200 realisations x 49 "
            "px) 0.963 +- 0.002 / 0.896 +- 0.006 / 0.760 +- 0.014; library (200 frames, position-keyed layer "
            "screens) 0.985 +- 0.001 / 0.945 +- 0.004 / 0.829 +- 0.013 (z = 8.6 / 6.5 / 3.6)")


@pytest.mark.slow
@pytest.mark.parametrize("seps", [pytest.param([1, 2, 4], marks=pytest.mark.xfail(strict=True, reason=LF_SHORT)),
                                  [8, 12, 16, 24, 32]], ids=["short", "tail"])
def test_sharpness_correlation_vs_separation_long_focal(lf_space, seps):
    """The tail from the near-camera layers that every source sees: reference 0.563 / 0.432 / 0.330 /
    0.137 / 0.101 (+- 0.025-0.05) at 8 / 12 / 16 / 24 / 32 px, library (position-keyed layer screens
    shared by the patches) 0.649 / 0.532 / 0.448 / 0.292 / 0.233 (+- 0.025-0.055), z = 1.8-2.4, high
    throughout; the pooled layout before ended at 2 cells (0.192 / -0.064 / -0.074 at 16 / 24 / 32 px)."""
    ref, lib = lf_space
    (cr, er), (cl, el) = _corr(ref, seps), _corr(lib, seps)
    print("ref", cr, er, "lib", cl, el)
    assert np.all(np.abs(cr - cl) < 3 * np.hypot(er, el))


def _patch_row_sharpness_reference(scene, shape, patches, spacing, row, realisations, seed):
    """The reference's sharpness (realisations, patches_x) of point sources at the centres of
    one row of the library's patch grid (directions from the image centre)."""
    H, W = shape
    dirs = np.array([[i * spacing[1] - 0.5 * (W - 1), row * spacing[0] - 0.5 * (H - 1)]
                     for i in range(patches[1])])
    rng = np.random.default_rng(seed)
    R = lp.sharpness_radius(scene)
    return np.array([lp.sharpness(lp.pixel_psfs(scene, dirs, rng, n_sub=1)[0], R) for _ in range(realisations)])


@pytest.mark.slow
def test_patch_psfs_are_the_physics_of_the_librarys_layers_long_focal(ctx):
    """Where the 1 / 2 / 4 px gap above comes from. The library's patch PSFs themselves (no blend:
    point sources at one row of patch centres, 4.75 px apart) against the reference drawn on the
    library's own layer cut (4 layers of equal spherical-wave weight, t = 0.060 / 0.202 / 0.468 /
    2.17: cut="weight"): the same statistics. Measured (200 frames; 200 realisations): library
    0.581 / 0.443 / 0.347 / 0.300 at 1-4 patch spacings, the reference on the same cut 0.591 / 0.434
    / 0.355 / 0.269; CV 0.0855 and 0.0842. On its own 12 equal-length segments the reference gives
    0.724 / 0.508 / 0.378 / 0.294 (4 equal-length segments: 0.717 / 0.501, 24: 0.750 / 0.564): the
    equal-weight cut puts a quarter of the variance at t = 2.17, which decorrelates too fast
    between patches, and the bilinear blend between the patch centres then over-correlates within
    a spacing (the reference's own sharpness blended the same way: 0.989 / 0.961 / 0.869 at 1 / 2 /
    4 px against its 0.962 / 0.894 / 0.758; docs/blur.md, "What the gap is")."""
    cut = lp.long_focal_scene(n_layers=4, cut="weight")
    shape = (64, 96)
    sim = turb.Simulator(bm.turb_params(cut), shape, blur="random", blur_model="physical", seed=5, context=ctx)
    info = sim.blur_info["random"]
    assert info["layout"] == "patches" and info["layers"] == 4
    py, px = info["patches"]
    row = py // 2
    # blur_random.c's layer_positions: equal shares of int (1 - x)^{5/3} dx (constant Cn^2), edges
    # x_j = 1 - (1 - j/4)^{3/8}, t_j^{5/3} = int x^{5/3} / int (1 - x)^{5/3} over the bin, in closed form
    x = 1 - (1 - np.arange(5) / 4) ** (3 / 8)
    t = ((x[1:] ** (8 / 3) - x[:-1] ** (8 / 3)) / ((1 - x[:-1]) ** (8 / 3) - (1 - x[1:]) ** (8 / 3))) ** 0.6
    np.testing.assert_allclose(cut.layers["t"], t, rtol=1e-8)
    R = lp.sharpness_radius(cut)
    lib = np.array([lp.sharpness(sim.blur_psfs(f)["psfs"][row].astype(np.float64), R) for f in range(200)])
    ref = np.concatenate([_patch_row_sharpness_reference(cut, shape, (py, px), info["spacing"], row, 40, 300 + c)
                          for c in range(5)])
    lags = [1, 2, 3, 4]
    (cr, er), (cl, el) = _corr(ref, lags), _corr(lib, lags)
    (vr, evr), (vl, evl) = _cv(ref), _cv(lib)
    print("ref", cr, er, vr, "lib", cl, el, vl)
    assert np.all(np.abs(cr - cl) < 3 * np.hypot(er, el))
    assert abs(vr - vl) < 3 * math.hypot(evr, evl)


@pytest.mark.slow
def test_sharpness_correlation_second_order_theory_long_focal(lf_space, lf):
    """The sharpness covariance derived (tests/reference/sharpness_theory.py: second order in the
    tilt-removed phase, Cov = 2 tr(M C12 M C21) over the layers' shifted footprints; no fitted
    constant) against the Monte Carlo reference at long focal: theory 0.964 / 0.906 / 0.789 / 0.604 /
    0.389 at 1 / 2 / 4 / 8 / 16 px (converged: pupil 16-28 samples across, 12-48 layers within
    0.004), reference 0.963 / 0.896 / 0.760 / 0.563 / 0.330. At the patch centres of the library's
    4-layer cut the theory gives 0.615 / 0.473 / 0.398 / 0.327 at 1-4 spacings (Monte Carlo on that
    cut 0.591 / 0.434 / 0.355 / 0.269, the library 0.581 / 0.443 / 0.347 / 0.300), and it follows the
    cut as the Monte Carlo does (12 equal-length segments 0.749 against 0.724). The second-order
    model error stated here is 0.03 (its departure at the patch centres). The planner's
    footprint-overlap model gives 0.89 / 0.78 / 0.64 at 1 / 2 / 4 px, which this test would fail.
    Not yet used by the library (docs/blur.md, "What the gap is")."""
    ref, _ = lf_space
    seps = [1, 2, 4, 8, 16]
    th = st.sharpness_correlation(lf, seps)
    cr, er = _corr(ref, seps)
    print("theory", th, "ref", cr, er)
    assert np.all(np.abs(th - cr) < 3 * er + 0.03)
    # in time, the same formula with the layers moved by v dt: 0.5 m/s, one frame at 30 frames/s,
    # pixel-wide sources: theory 0.685 (point sources 0.677); Monte Carlo 0.70 +- 0.03 (60
    # realisations, docs/blur.md), here 10
    cr_t, er_t = _temporal_reference(lf, 0.5, step=16, realisations=10)
    th_t = st.sharpness_correlation(lf, [0], n_sub=2, flow_m=0.5 / 30)[0]
    print("one frame later: theory", th_t, "ref", cr_t, er_t)
    assert abs(th_t - cr_t) < 3 * er_t + 0.03


LF_SIZE = ("long focal at a real image size: the patch grid is at most 17 x 17, so at 256^2 with wind the "
           "patches are 16 px apart (1024^2: 64 px) where the physical sharpness decorrelates over ~10 px, and "
           "the bilinear blend over-correlates it: library (60 frames 16 apart) 0.993 / 0.974 / 0.902 / 0.667 "
           "at 1 / 2 / 4 / 8 px (1024^2: 0.999 / 0.998 / 0.991 / 0.963) against the reference's 0.962 / 0.894 / "
           "0.758 / 0.557; without wind (pooled 13 px cells) 1024^2 gives 0.991 / 0.966 / 0.877 / 0.600")


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=LF_SIZE)
def test_sharpness_correlation_vs_separation_long_focal_256_wind(ctx, lf_space, lf):
    ref, _ = lf_space
    lib = bm.library_sharpness(lf, (256, 256), 49, range(0, 60 * 16, 16), seed=5, wind=(0.5, 0.0), context=ctx)
    seps = [1, 2, 4, 8]
    (cr, er), (cl, el) = _corr(ref, seps), _corr(lib, seps)
    print("ref", cr, er, "lib", cl, el)
    assert np.all(np.abs(cr - cl) < 3 * np.hypot(er, el))


def test_sharpness_correlation_vs_separation_fig10(f10_space):
    """fig10 (f theta_D = 2 px, theta0 = 0.04 px): the physical sharpness decorrelates within ~1 px
    (reference, 20 realisations x 17 px: 0.54 +- 0.04 at 1 px, 0.20 +- 0.05 at 2 px, -0.01 +- 0.06
    at 4 px). The pooled layout (psf_scales.c: pixel decorrelation 1.21 px, a 1.61 px lattice)
    gives 0.12 +- 0.03 / -0.01 +- 0.04 at 2 / 4 px (40 frames); the patch grid 16 px apart gave
    0.98 / 0.91. The 0.05 is the stated model error of the blend's shape (docs/blur.md)."""
    ref, lib = f10_space
    seps = [2, 4]
    (cr, er), (cl, el) = _corr(ref, seps), _corr(lib, seps)
    print("ref", cr, er, "lib", cl, el)
    assert np.all(np.abs(cr - cl) < 3 * np.hypot(er, el) + 0.05)


def _temporal_reference(sc, wind, step, realisations, rate=30.0):
    """The reference's correlation of a pixel's sharpness one frame later (frozen flow, every layer
    moving by wind / rate per frame; 9 sources `step` px apart)."""
    shifts = np.array([[0.0, 0.0], [wind / rate, 0.0]])
    ref = bm.reference_sharpness(sc, 9, realisations, seed=31, shifts_m=shifts, step=step)  # (R, 2, 9)
    cr, er = lp.jackknife(lp.corr_vs_frame, ref)
    return cr[1], er[1]


def _temporal(ctx, sc, wind, step, realisations, rate=30.0):
    """The reference (above) and blur="random" with the same wind along a 256 px row (independent
    patch screens at both scenes: the layer screens would not fit)."""
    cr, er = _temporal_reference(sc, wind, step, realisations, rate)
    cl, el = bm.library_lag_correlation(sc, (wind, 0.0), frames=48, block=64, frame_rate=rate, context=ctx,
                                        lags=(0, 1))
    return cr, er, cl[1], el[1]


# Model error allowed beyond the Monte Carlo errors: 0.05. The library has 4 layers (the flow's
# cut) where the reference has 12, its screens are renewed every T frames (crossfade: the phase's
# correlation one frame later is cos(pi / 2T) of frozen flow's, 0.975 at the shortest T = 7 here),
# and its sharpness is read off a patch grid.
def test_sharpness_correlation_vs_frame_lag_long_focal(ctx, lf):
    """Layered screens shared by the patches (a 64 px wide image; 6 seeds x 24 frames x 48 px)."""
    cr, er = _temporal_reference(lf, 0.5, step=16, realisations=10)
    cl, el = bm.library_lag_correlation_seeds(lf, (0.5, 0.0), (64, 64), 48, 24, seeds=range(1, 7), context=ctx)
    print("ref", cr, er, "lib", cl[1], el[1])
    assert abs(cr - cl[1]) < 3 * math.hypot(er, el[1]) + 0.05


# A wind profile that reverses along the path: 0.5 m/s across at the camera, -0.5 m/s at the
# object, linear in between (layered_pupil.profile_shifts: each of the reference's 12 segments at
# the wind of its own distance; the library's flow layers at their centres'). Its mean over the
# path is 0, so a blur that moved with one mean wind would hardly decorrelate.
REVERSING = np.array([[0.0, 0.5, 0.0], [1.0, -0.5, 0.0]])


def test_per_layer_shifts_read_the_profile_as_the_library_does(lf):
    """profile_shifts: a one-sample profile is every layer's shift (the (F, 2) form, phase for
    phase); a two-sample profile is linear in xi between them and constant beyond, as libturb's
    flow layers read it (turb.layers: the wind at each layer's centre)."""
    uni = lp.profile_shifts(lf, [[0.3, 0.5, -0.2]], 1 / 30, [0, 1, 3])
    every = np.array([0.0, 1, 3])[:, None] * np.array([0.5, -0.2]) / 30  # (F, 2)
    assert np.array_equal(uni, np.repeat(every[:, None], 12, 1))
    dirs = np.array([[0.0, 0.0], [7.0, 3.0]])
    a = lp.pupil_phases(lf, dirs, np.random.default_rng(3), uni[:, 0])
    b = lp.pupil_phases(lf, dirs, np.random.default_rng(3), uni)
    assert np.array_equal(a, b)
    prof = [[0.2, 1.0, 0.0], [0.6, -1.0, 2.0]]
    xi = lf.layers["z"] / lf.distance
    v = lp.profile_shifts(lf, prof, 1.0, [1])[0]
    want_x = np.clip(1.0 - 2.0 * (xi - 0.2) / 0.4, -1.0, 1.0)
    assert np.allclose(v[:, 0], want_x, atol=1e-12) and np.allclose(v[:, 1], (1 - want_x), atol=1e-12)
    params = bm.turb_params(lf)
    for layer in turb.layers(params, 3, np.array(prof), 30.0):
        want = np.clip(1.0 - 2.0 * (layer["xi"] - 0.2) / 0.4, -1.0, 1.0)
        assert abs(layer["vx"] - want) < 1e-12 and abs(layer["vy"] - (1 - want)) < 1e-12
    # the theory: a scalar flow is the (n_layers, 2) form with every layer along x
    f = lp.profile_shifts(lf, [[0.0, 0.5, 0.0]], 1 / 30, [1])[0]
    assert st.sharpness_correlation(lf, [0], n=12, flow_m=0.5 / 30)[0] == \
        st.sharpness_correlation(lf, [0], n=12, flow_m=f)[0]


def test_sharpness_correlation_vs_frame_lag_reversing_profile_long_focal(ctx, lf):
    """One and two frames later under the reversing profile at 30 frames/s, layered screens shared
    by the patches (64 px image, 6 seeds x 24 frames x 48 px) against the reference (40
    realisations, 9 sources 16 px apart) within 3 MC sigma + 0.05 (the model error above), and the
    reference against the second-order theory (sharpness_theory.py with the same per-layer motions)
    within 3 sigma + 0.03. Measured: reference 0.843 +- 0.018 / 0.623 +- 0.046, theory 0.822 /
    0.595, library 0.843 +- 0.018 / 0.591 +- 0.041 (12 seeds; the uniform 0.5 m/s: reference 0.635
    +- 0.037, library 0.672 +- 0.036). Where the reversal is a step (+0.5 m/s up to xi = 0.30, -0.5 m/s
    beyond 0.32; 120 realisations 0.458 +- 0.025 one frame later) the flow's default 4 layers give 0.583
    +- 0.042: its layer [0.23, 0.41] straddles the step and moves at the wind of its centre (-0.05 m/s);
    layers=12 gives 0.404 +- 0.037 (docs/blur.md)."""
    sh = lp.profile_shifts(lf, REVERSING, 1 / 30, [0, 1, 2])
    ref = bm.reference_sharpness(lf, 9, 40, seed=41, shifts_m=sh, step=16)
    cr, er = lp.jackknife(lambda s: lp.corr_vs_lag(s, [1, 2]), ref)
    th = np.array([st.sharpness_correlation(lf, [0], n_sub=2, flow_m=sh[k])[0] for k in (1, 2)])
    cl, el = bm.library_lag_correlation_seeds(lf, REVERSING, (64, 64), 48, 24, seeds=range(1, 7), context=ctx,
                                              lags=(1, 2))
    print("ref", cr, er, "theory", th, "lib", cl, el)
    assert np.all(np.abs(th - cr) < 3 * er + 0.03)
    assert np.all(np.abs(cl - cr) < 3 * np.hypot(er, el) + 0.05)


@pytest.mark.slow
def test_sharpness_correlation_vs_frame_lag_long_focal_patch_screens(ctx, lf):
    """The same with independent patch screens (256 px row: the layer screens would not fit)."""
    cr, er, cl, el = _temporal(ctx, lf, 0.5, step=16, realisations=10)
    print("ref", cr, er, "lib", cl, el)
    assert abs(cr - cl) < 3 * math.hypot(er, el) + 0.05


@pytest.mark.slow
def test_sharpness_correlation_vs_frame_lag_fig10(ctx, f10):
    """fig10 at 0.25 m/s, 30 frames/s (8.3 mm per frame): the reference's sharpness correlation one
    frame later is 0.81 +- 0.05 (6 realisations x 9 sources 3 px apart; 0.69 +- 0.05 in
    bench_blur_layered.py). The library's position-keyed patch screens (frozen flow without wrap,
    blur_random_keyed.c) give 0.54 +- 0.06 (48 frames; before, 256-sample periodic screens
    crossfaded every 2-5 frames: 0.44 +- 0.01). It passes within 3 MC sigma + 0.05, narrowly
    (0.26 against 0.28). Part of what is left is the layer cut (the model error above): the flow's
    4 layers give the far quarter of the phase (xi = 0.41-1) one motion, 0.47 D per frame, where
    the reference spreads it over its segments; 12 library layers give 0.62 +- 0.02. The rest is
    the source's size: the library's patch PSFs are point sources, and the reference's point
    sources (n_sub=1, 8 realisations) give 0.53 +- 0.11 against 0.82 +- 0.04 for its pixel-wide
    ones (docs/blur.md)."""
    cr, er, cl, el = _temporal(ctx, f10, 0.25, step=3, realisations=6)
    print("ref", cr, er, "lib", cl, el)
    assert abs(cr - cl) < 3 * math.hypot(er, el) + 0.05
