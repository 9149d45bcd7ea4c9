"""blur="random", blur_model="field": the breathing field (libturb/src/imaging/blur_field.c,
docs/blur.md "The breathing field").

- the frame against an independent numpy composition: the mean blur of the warped frame plus c
  times the breathing mode's convolution (tests/reference/blur_reference.py, psi's OTF from
  turb.mtf), so the frame average is the mean blur's wherever c averages to 0;
- c's realised mean, variance and correlation at 1 / 2 / 4 px against its design (Monte Carlo
  z-scores over independent frames), the design against an independent numpy evaluation of the
  planner's layer model (docs/blur.md "Spatial scales");
- pixel sharpness from the pixel PSFs Kbar + c psi (numpy, lp.sharpness) against the layered
  reference's stored statistics at fig10 (docs/blur.md "The breathing field"): CV, correlation at
  1 / 2 / 4 px (2 x 2 and 4 x 4 sub-pixel sources), and with wind 0.25 m/s one frame later, as
  z-scores without a model allowance;
- with wind, the drift fraction: c one frame later equals the second-order theory's sharpness
  correlation (the library's physics/sharpness_theory.c against the numpy form,
  tests/reference/sharpness_theory.py), and that theory against the layered Monte Carlo;
- what blur="random" picks (blur_model "auto"): the field at fig10/11/12, physical at long focal;
- bits: any frame order, stream vs render, a second plan; bad input."""

import math

import numpy as np
import pytest

import turb
from reference import blur_layered_measure as bm
from reference import blur_reference as bref
from reference import layered_pupil as lp
from reference import sharpness_theory as st

SHAPE = (48, 64)


def _sim(ctx, shape=SHAPE, geometry="spherical", **kw):
    return turb.Simulator(turb.preset("fig10"), shape, blur="random", blur_model="field", seed=11,
                          context=ctx, geometry=geometry, **kw)


def _otfs(p):
    """Kbar's OTF T and psi's T ln(T / diffraction), from turb.mtf (numpy callables of nu_x, nu_y)."""
    def T(nx, ny):
        nu = np.hypot(nx, ny).ravel()
        return turb.mtf(nu, p, "short").reshape(np.shape(nx))

    def psi(nx, ny):
        nu = np.hypot(nx, ny).ravel()
        t = turb.mtf(nu, p, "short")
        d = turb.mtf(nu, p, "diffraction")
        with np.errstate(divide="ignore", invalid="ignore"):
            v = np.where((t > 0) & (d > 0), t * np.log(np.where(t > 0, t, 1) / np.where(d > 0, d, 1)), 0.0)
        return np.minimum(v, 0).reshape(np.shape(nx))
    return T, psi


@pytest.mark.parametrize("fft", [None, "clfft"])
def test_frame_is_mean_blur_plus_field_times_psi(ctx, fft):
    """field frame = mean blur of the warped frame + c (psi * warped), both convolutions by numpy on the
    plan's mirror grid (FFTW: the full mirror by DCTs; clFFT: the padded grid), with wind."""
    p = turb.preset("fig10")
    rng = np.random.default_rng(3)
    img = rng.random(SHAPE + (3,)).astype(np.float32)
    cx = ctx if fft is None else turb.Context(fft=fft)
    kw = dict(seed=11, context=cx, geometry="spherical", wind=(0.25, 0.0))
    sim = turb.Simulator(p, SHAPE, blur="random", blur_model="field", **kw)
    warp = turb.Simulator(p, SHAPE, blur="none", **kw)
    My, Mx = sim.blur_info["grid_height"], sim.blur_info["grid_width"]
    T, psi = _otfs(p)
    for t in (0, 5):
        out = sim.render(img, t)
        w = warp.render(img, t).astype(np.float64)
        c = sim.blur_field(t).astype(np.float64)
        mean = bref.blur(w, T, My, Mx)
        expect = mean + c[..., None] * bref.blur(w, psi, My, Mx)
        err = np.abs(out - expect).max()
        print(fft, t, err, np.abs(out - mean).max())
        # the frame average is Kbar's: the field's part is c (psi * I), and c's mean is 0 (below)
        assert err < 2e-5


def test_exposed_frame_is_mean_blur_plus_the_exposure_mean_field(ctx):
    """With an exposure (3 frames, 15 sub-frames) the frame is the mean blur of the exposed tilt-only
    frame plus c (psi * it), c = blur_field(t): the exposure's mean of c over its sub-frame times (the
    PSF of an exposed frame is the mean of its sub-frames' PSFs); numpy convolutions as above."""
    p = turb.preset("fig10")
    img = np.random.default_rng(5).random(SHAPE + (3,)).astype(np.float32)
    kw = dict(seed=11, context=ctx, geometry="spherical", wind=(0.25, 0.0), exposure=0.1)
    sim = turb.Simulator(p, SHAPE, blur="random", blur_model="field", **kw)
    warp = turb.Simulator(p, SHAPE, blur="none", **kw)
    assert sim.exposure_subframes > 1
    My, Mx = sim.blur_info["grid_height"], sim.blur_info["grid_width"]
    T, psi = _otfs(p)
    plain = turb.Simulator(p, SHAPE, blur="random", blur_model="field", seed=11, context=ctx, geometry="spherical",
                           wind=(0.25, 0.0))
    for t in (3, 1000):
        out = sim.render(img, t)
        w = warp.render(img, t).astype(np.float64)
        c = sim.blur_field(t).astype(np.float64)
        expect = bref.blur(w, T, My, Mx) + c[..., None] * bref.blur(w, psi, My, Mx)
        assert np.abs(out - expect).max() < 2e-5
        assert not np.allclose(c, plain.blur_field(t))  # not frame t's own c


@pytest.mark.parametrize("exposure", [0.01, 0.1])
def test_exposure_averages_the_field_as_the_theory_does(ctx, exposure):
    """The variance of the exposure's mean of c over sigma^2, over 40 independent frames of 64^2
    (50 frames apart: other epochs), against the second-order theory's (1/K^2) sum_kl C(u_k - u_l) at
    the sub-frames' lags u_k = (k + 1/2) E / K (the theory that sets the drift; within 1.2 sigma of the
    layered Monte Carlo at 1-4 frames): fig10, 0.25 m/s, 30 frames/s. Measured: 10 ms (K = 2) 0.987 +-
    0.010 against 0.989; 100 ms (K = 15, 3 frames) 0.747 +- 0.009 against 0.746 (with the grid's room as
    the epoch and the draws by FFT: 0.995, 0.757). Allowed: 3 sigma + 0.02, the field's departure from the theory at
    fractional lags (the design's is below 0.01 at 1-4 frames; between them not designed)."""
    p = turb.preset("fig10")
    sim = turb.Simulator(p, (64, 64), blur="random", blur_model="field", seed=4, context=ctx, geometry="spherical",
                         wind=(0.25, 0.0), frame_rate=30.0, exposure=exposure)
    K, sigma = sim.exposure_subframes, sim.blur_info["field"]["sigma"]
    C = np.array([sim.blur_field(t) for t in range(0, 40 * 50, 50)], np.float64)
    per = np.mean(C.reshape(len(C), -1) ** 2, 1) / sigma ** 2
    r, re = per.mean(), per.std() / math.sqrt(len(per))
    u = (np.arange(K) + 0.5) * exposure * 30.0 / K
    lags = np.round(np.abs(u[:, None] - u[None, :]), 9)
    sc = lp.fig10_scene()
    th = {l: 1.0 if l == 0 else st.sharpness_correlation(sc, [0], n=18, n_sub=2, flow_m=0.25 * l / 30)[0]
          for l in np.unique(lags)}
    r_th = np.mean(np.vectorize(th.get)(lags))
    print(exposure, "K", K, "library", r, re, "theory", r_th)
    assert abs(r - r_th) < 3 * re + 0.02
    if exposure == 0.1:
        assert r_th < 0.8  # the averaging is resolved: well below the instantaneous 1


def _model_cpix(p, xi_cuts, d):
    """The planner's layer model (docs/blur.md "Spatial scales"), per layer [xi_a, xi_b): the
    unnormalised box average <sum w A(kappa |d + a - b| t / f theta_D)^2> in numpy."""
    N, nb = 128, 6
    xi = (np.arange(N) + 0.5) / N
    w = (1 - xi) ** (5 / 3)
    w /= w.sum()
    t = xi / (1 - xi)
    o = p.optics if hasattr(p, "optics") else None
    D = p.focal_length / p.f_number
    fp = D / p.distance * p.focal_length / p.pixel_pitch
    kappa = 1.14 * math.sqrt(D / p.r0)
    k = np.arange(-(nb - 1), nb)
    K, L = np.meshgrid(k, k, indexing="ij")
    wt = (nb - abs(K)) * (nb - abs(L))
    r = np.hypot(d + K / nb, L / nb)[..., None]
    u = np.minimum(kappa / fp * r * t, 1)
    A2 = ((2 / np.pi) * (np.arccos(u) - u * np.sqrt(1 - u * u))) ** 2
    out = []
    for a, b in xi_cuts:
        sel = (xi >= a) & (xi < b)
        out.append(((wt[..., None] * A2 * (w * sel)).sum() / wt.sum()))
    del o
    return np.array(out)


def test_design_is_the_planners_layer_model(ctx):
    """blur_info["field"]["corr"] against the layer model in numpy: sum_j share_j rho_j(d) with
    rho_j = the layer's part at d over its part at 0; within the kernels' cut (kernel_mass)."""
    sim = _sim(ctx)
    f = sim.blur_info["field"]
    p = turb.preset("fig10")
    layers = turb.layers(p, 4, (0.0, 0.0), 30.0, geometry="spherical")
    cuts = [(L["xi_a"], L["xi_b"]) for L in layers]
    c0 = _model_cpix(p, cuts, 0.0)
    exp = [(_model_cpix(p, cuts, d)).sum() / c0.sum() for d in (1, 2, 4)]
    print(f, exp)
    assert f["layers"] == len(cuts)
    assert np.allclose(f["corr"], exp, atol=0.01 + 2 * f["kernel_mass"])
    # and the planner's own half-length: c_pix(1.21 px) = 1/2 sits between 1 and 2 px
    assert exp[0] > 0.5 > exp[1]


@pytest.mark.parametrize("wind", [None, (0.25, 0.0)])
def test_field_realised_statistics_against_design(ctx, wind):
    """Without wind c is redrawn per frame: over 40 independent frames its mean is 0, its variance
    sigma^2 and its correlation at 1 / 2 / 4 px (x and y) the design's, each within 4 MC sigma
    (jackknife over frames). With wind the same over 40 frames 1000 apart (other epochs), whose noise
    spectra are drawn in frequency (blur_field_noise_spectrum) instead of transformed from white noise."""
    sim = _sim(ctx, shape=(64, 64), **({} if wind is None else dict(wind=wind, frame_rate=30.0)))
    f = sim.blur_info["field"]
    step = 1 if wind is None else 1000
    C = np.array([sim.blur_field(t * step) for t in range(40)], np.float64)  # (F, H, W)
    z_mean = C.mean() / (C.std() / math.sqrt(len(C) * 64 * 64 / 16))  # ~16 px per independent cell (conservative)
    assert abs(z_mean) < 4
    v, ve = lp.jackknife(lambda s: np.array([np.mean(s ** 2)]), C.reshape(len(C), -1))
    print("var", v, ve, f["sigma"] ** 2)
    assert abs(v[0] - f["sigma"] ** 2) < 4 * ve[0]

    def corr(s):
        m2 = np.mean(s ** 2)
        return np.array([np.mean(s[:, :, d:] * s[:, :, :-d]) / m2 for d in (1, 2, 4)]
                        + [np.mean(s[:, d:, :] * s[:, :-d, :]) / m2 for d in (1, 2, 4)])
    c, ce = lp.jackknife(corr, C)
    print("corr", c, ce, f["corr"])
    design = np.array(list(f["corr"]) * 2)
    assert np.all(np.abs(c - design) < 4 * ce + 1e-3)


def _pixel_psfs(p, M=64):
    """Kbar and psi as M x M pixel PSFs, centred (the random blur's pixel PSF convention: the
    inverse DFT of the OTF at k / M)."""
    k = np.fft.fftfreq(M)
    NX, NY = np.meshgrid(k, k)
    T, psi = _otfs(p)
    return (np.real(np.fft.fftshift(np.fft.ifft2(T(NX, NY)))),
            np.real(np.fft.fftshift(np.fft.ifft2(psi(NX, NY)))))


def _pixel_sharpness(sim, p, C):
    """Sharpness of the pixel PSFs Kbar + c psi (_pixel_psfs), linear in c: s = s(Kbar) + c s'(psi)."""
    Kb, Ps = _pixel_psfs(p)
    R = p.wavelength / (2 * p.r0) * p.focal_length / p.pixel_pitch
    s0 = lp.sharpness(Kb[None], R)[0]
    s1 = lp.sharpness((Kb + 1e-3 * Ps)[None], R)[0]
    return s0 + (s1 - s0) / 1e-3 * C


# The layered reference's fig10 statistics (docs/blur.md "The breathing field", tests/reference/layered_pupil.py,
# pixel-wide sources of 2 x 2 sub-pixel directions, the pooled-mean correlation of corr_vs_separation on rows
# of 17 px): 80 independent realisations (seed 11: 20, the earlier bench sample; seeds 101 and 102: 30 each,
# the central 17 px of 25 px rows): CV 0.0415 +- 0.0012; correlation 0.561 +- 0.020 / 0.264 +- 0.032 /
# 0.088 +- 0.045 at 1 / 2 / 4 px. One frame later at 0.25 m/s, 30 frames/s (9 sources 3 px apart):
# 82 realisations (seed 31: 6, test_blur_layered_reference.py's, 0.808 +- 0.046; seed 201: 16, 0.751 +- 0.037;
# seeds 51 and 52: 30 each, 0.727 +- 0.032 and 0.755 +- 0.035) REF_FRAME (the first 22 alone: 0.769 +- 0.029).
# The field's design is the pixel box's (psf_scales.c: 6 x 6 box samples); the reference's 2 x 2 sub-pixel
# directions correlate less: pixel sources of 4 x 4 directions (seed 301, 24 realisations x 15 px, close to
# the box) give REF_BOX, and 2 x 2 of their directions 0.5 px apart 0.500 / 0.250 / 0.072 on the same draws.
REF_CV = (0.0415, 0.0012)
REF_CORR = ((0.561, 0.020), (0.264, 0.032), (0.088, 0.045))
REF_BOX_CV = (0.0383, 0.0025)
REF_BOX = ((0.558, 0.054), (0.286, 0.069), (0.107, 0.063))
REF_FRAME = (0.750, 0.019)


def test_pixel_sharpness_against_layered_reference_fig10(ctx):
    p = turb.preset("fig10")
    sim = _sim(ctx, shape=(64, 64))
    C = np.array([sim.blur_field(t) for t in range(30)], np.float64)
    S = _pixel_sharpness(sim, p, C)  # (F, H, W)
    cv, cve = lp.jackknife(lambda s: np.array([s.std() / s.mean()]), S.reshape(len(S), -1))
    rows = S.reshape(-1, 64)  # every row one realisation of a row of pixels
    c, ce = lp.jackknife(lambda s: lp.corr_vs_separation(s, [1, 2, 4]), rows.reshape(len(S), -1, 64))
    print("cv", cv, cve, "corr", c, ce)
    # z-scores against the reference in both geometries, no model allowance (the field is the planner's pick)
    for ref_cv, ref_corr in ((REF_CV, REF_CORR), (REF_BOX_CV, REF_BOX)):
        assert abs(cv[0] - ref_cv[0]) < 3 * math.hypot(cve[0], ref_cv[1])
        for (r, re), x, xe in zip(ref_corr, c, ce):
            assert abs(x - r) < 3 * math.hypot(xe, re)


# The reference 1 / 2 / 3 / 4 frames later at 0.25 m/s (seeds 61..66, 180 realisations, 9 sources 3 px
# apart; bench/blur_field_reference.py), and the second-order theory there (pupil 18 across, 2 x 2)
REF_LAGS = ((0.742, 0.011), (0.412, 0.023), (0.206, 0.026), (0.106, 0.026))
THEORY_LAGS = (0.7551, 0.4382, 0.2184, 0.1058)


def test_pixel_sharpness_one_frame_later_fig10_wind(ctx):
    """0.25 m/s crosswind, 30 frames/s: the correlation of a pixel's sharpness 1 to 4 frames later over
    24 frames of 32 x 64 px (jackknife over 4 blocks of 8 rows), against the design (the drift and the
    epoch length chosen together) within 4 MC sigma, and against the reference (REF_LAGS) within 3 sigma
    (no model allowance). The design's theory against the numpy theory (THEORY_LAGS). Measured (96
    frames, bench/blur_field_time.py): 0.749 / 0.431 / 0.212 / 0.098 +- 0.005-0.015, design 0.755 /
    0.443 / 0.227 / 0.112 (epochs of 6 frames), reference 0.742 / 0.412 / 0.206 / 0.106; with epochs of
    the grid's room (9 frames, the drift alone matched to lag 1) the field gave 0.759 / 0.457 / 0.247 /
    0.137 (z 1.1-1.8)."""
    p = turb.preset("fig10")
    sim = turb.Simulator(p, (32, 64), blur="random", blur_model="field", seed=4, context=ctx,
                         geometry="spherical", wind=(0.25, 0.0), frame_rate=30.0)
    f = sim.blur_info["field"]
    np.testing.assert_allclose(f["corr_lags_theory"], THEORY_LAGS, atol=1e-4)
    assert abs(f["corr_lags"][0] - f["corr_frame"]) < 2e-3
    # the design's departure from the theory: 0.009 at 3 frames (with the grid's room as the epoch, the
    # realised field was 0.03-0.065 above the theory at 4 frames in 96 and 48 frames)
    assert np.max(np.abs(np.array(f["corr_lags"]) - THEORY_LAGS)) < 0.01
    C = np.array([sim.blur_field(t) for t in range(24)], np.float64)
    S = _pixel_sharpness(sim, p, C).reshape(24, 4, 8 * 64).transpose(1, 0, 2)  # (blocks, F, px)
    c, ce = lp.jackknife(lambda s: lp.corr_vs_lag(s, [1, 2, 3, 4]), S)
    print("1 / 2 / 3 / 4 frames later", c, ce, "design", f["corr_lags"], "epochs", f["epoch_frames"])
    for x, xe, d in zip(c, ce, f["corr_lags"]):
        assert abs(x - d) < 4 * xe + 0.02
    r, re = REF_FRAME
    assert abs(c[0] - r) < 3 * math.hypot(ce[0], re)
    for (r, re), x, xe in zip(REF_LAGS, c, ce):
        assert abs(x - r) < 3 * math.hypot(xe, re)


def test_second_order_theory_against_the_reference_in_time_fig10():
    """The theory that sets the drift, 1 to 4 frames later at 0.25 m/s (numpy, tests/reference/
    sharpness_theory.py, computed here), against the layered Monte Carlo (REF_LAGS) within 3 sigma,
    no allowance: 0.755 / 0.438 / 0.218 / 0.106 against 0.742 / 0.412 / 0.206 / 0.106 (z <= 1.2)."""
    sc = lp.fig10_scene()
    th = [st.sharpness_correlation(sc, [0], n=18, n_sub=2, flow_m=k * 0.25 / 30)[0] for k in (1, 2, 3, 4)]
    print("theory", th)
    np.testing.assert_allclose(th, THEORY_LAGS, atol=1e-4)
    for (r, re), x in zip(REF_LAGS, th):
        assert abs(x - r) < 3 * re


@pytest.mark.slow
def test_pixel_sharpness_one_frame_later_fig10_reversing_profile(ctx):
    """A wind profile that reverses along the path (0.25 m/s across at the camera, -0.25 m/s at the
    object, linear; the flow's 4 layers at 5.66 / 1.29 / 0.38 / -0.08 px per frame): each layer's part
    of c drifts its own way. c one frame later (24 frames of 32 x 64 px) against its design within 4 MC
    sigma, and against the layered reference under the same profile (layered_pupil.profile_shifts: 60
    realisations, 9 sources 3 px apart, ~30 s) within 3 sigma. Measured: 0.838 +- 0.012, design 0.848,
    reference 0.836 +- 0.013 (the uniform 0.25 m/s in the same run: 0.742 +- 0.024)."""
    p = turb.preset("fig10")
    prof = np.array([[0.0, 0.25, 0.0], [1.0, -0.25, 0.0]])
    sim = turb.Simulator(p, (32, 64), blur="random", blur_model="field", seed=4, context=ctx,
                         geometry="spherical", wind=prof, frame_rate=30.0)
    assert [l["shift_px_per_frame"][0] > 0 for l in sim.layers] == [True, True, True, False]
    C = np.array([sim.blur_field(t) for t in range(24)], np.float64)
    S = _pixel_sharpness(sim, p, C).reshape(24, 4, 8 * 64).transpose(1, 0, 2)  # (blocks, F, px)
    c, ce = lp.jackknife(lambda s: lp.corr_vs_lag(s, [1]), S)
    design = sim.blur_info["field"]["corr_frame"]
    f10 = lp.fig10_scene()
    sh = lp.profile_shifts(f10, prof, 1 / 30, [0, 1])
    ref = np.concatenate([bm.reference_sharpness(f10, 9, 30, seed=s, shifts_m=sh, step=3) for s in (51, 52)])
    r, re = lp.jackknife(lp.corr_vs_frame, ref)
    print("one frame later", c, ce, "design", design, "reference", r[1], re[1])
    assert abs(c[0] - design) < 4 * ce[0] + 0.02
    assert abs(c[0] - r[1]) < 3 * math.hypot(ce[0], re[1])


REVERSING = np.array([[0.0, 0.25, 0.0], [1.0, -0.25, 0.0]])
# the layered reference one frame later under REVERSING (60 realisations,
# test_pixel_sharpness_one_frame_later_fig10_reversing_profile)
REF_FRAME_REVERSING = (0.836, 0.013)


def _scene_of(name, **kw):
    p = turb.preset(name)
    return lp.Scene(wavelength=p.wavelength, aperture=p.aperture, focal_length=p.focal_length,
                    pixel_pitch=p.pixel_pitch, distance=p.distance, cn2=p.cn2 * kw.pop("cn2_factor", 1.0), **kw)


def _theory_one_frame_later(sc, wind, rate=30.0):
    """The numpy second-order theory of a pixel's sharpness one frame later, every screen of the
    reference's 12-segment cut moving with the wind of its own distance; pupil samples as the
    library takes them (min(24, max(16, ceil(D/r0))))."""
    w = np.asarray(wind, np.float64)
    prof = w if w.ndim == 2 else np.array([[0.0, w[0], w[1]]])
    sh = lp.profile_shifts(sc, prof, 1 / rate, [0, 1])
    n = min(24, max(16, math.ceil(sc.aperture / sc.r0)))
    return st.sharpness_correlation(sc, [0], n=n, n_sub=2, flow_m=sh[1] - sh[0])[0]


@pytest.mark.parametrize("name,wind", [("fig10", (0.25, 0.0)), ("fig10", "reversing"), ("fig10", (0.5, 0.3)),
                                       ("fig10", (0.0, 0.0)),
                                       ("fig12", (0.25, 0.0)), ("fig11", (0.0, -0.4))])
def test_drift_is_set_by_the_second_order_theory(ctx, name, wind):
    """With wind, c's layers drift at the fraction of the flow layers' shifts that makes c one frame
    later the second-order theory's correlation of a pixel's sharpness one frame later (no fitted
    constant). The library's theory (physics/sharpness_theory.c) against the numpy form of the same
    derivation (an independent implementation: 1e-9 in the runs here), and the design, crossfade
    included, against it. The theory against the layered Monte Carlo: fig10 0.25 m/s 0.755 against
    0.750 +- 0.019, the reversing profile 0.849 against 0.836 +- 0.013 (no allowance)."""
    w = REVERSING if isinstance(wind, str) else wind
    sim = turb.Simulator(turb.preset(name), (32, 64), blur="random", blur_model="field", seed=4, context=ctx,
                         geometry="spherical", wind=w, frame_rate=30.0)
    f = sim.blur_info["field"]
    th = _theory_one_frame_later(_scene_of(name, oversample=6) if name == "fig12" else _scene_of(name), w)
    print(name, wind, "library", f["corr_frame_theory"], "numpy", th, "design", f["corr_frame"],
          "fraction", f["drift_fraction"])
    assert abs(f["corr_frame_theory"] - th) < 1e-6
    assert abs(f["corr_frame"] - th) < 2e-3
    if wind == (0.0, 0.0):  # nothing moves: the identity, and no drift
        assert f["corr_frame_theory"] == pytest.approx(1, abs=1e-12) and f["corr_frame"] == pytest.approx(1, abs=1e-12)
        assert f["drift_fraction"] == 0
    else:
        assert 0 < f["drift_fraction"] < 1
    assert "second-order theory" in sim.plan_report()
    if name == "fig10" and wind in ((0.25, 0.0), "reversing"):
        r, re = REF_FRAME if wind == (0.25, 0.0) else REF_FRAME_REVERSING
        assert abs(th - r) < 3 * re


def test_drift_beyond_the_theory_is_the_overlap_models(ctx):
    """D/r0 = 39 (fig10 at 4 Cn^2): beyond the 36 that the theory's pupil samples resolve, the drift is
    1/kappa of the layers' shifts, kappa = 1.14 sqrt(D/r0), and the report says so."""
    p = turb.preset("fig10")
    p4 = turb.Params(cn2=4 * p.cn2, distance=p.distance, focal_length=p.focal_length, f_number=p.f_number,
                     wavelength=p.wavelength, pixel_pitch=p.pixel_pitch, height=p.height)
    sim = turb.Simulator(p4, (32, 64), blur="random", blur_model="field", seed=4, context=ctx,
                         geometry="spherical", wind=(0.25, 0.0), frame_rate=30.0)
    f, d_r0 = sim.blur_info["field"], sim.blur_info["optics"]["d_over_r0"]
    assert d_r0 > 36 and "corr_frame_theory" not in f
    assert abs(f["drift_fraction"] - 1 / (1.14 * math.sqrt(d_r0))) < 1e-12
    assert "1/kappa" in sim.plan_report()


def test_fast_winds_redraw_and_keep_the_grid_bounded(ctx):
    """Where the theory decorrelates c within a frame (5000 m/s: |c one frame later| < 0.01), c is redrawn
    every frame (epochs of one frame, no drift), on the image's own grid: consecutive fields are
    uncorrelated. A fast wind short of that (a profile swinging at 1 m/s) gets at most max(256, W) px of
    room per axis (before: a grid that grew with the drift, 90 x 1666980 cells at 5000 m/s), with
    shorter epochs, and the design still follows the frames."""
    p = turb.preset("fig10")
    sim = turb.Simulator(p, (32, 64), blur="random", blur_model="field", seed=4, context=ctx, geometry="spherical",
                         wind=(5000.0, 0.0), frame_rate=30.0)
    f = sim.blur_info["field"]
    assert abs(f["corr_frame_theory"]) < 0.01 and f["epoch_frames"] == 1 and f["drift_fraction"] == 0
    assert abs(f["corr_frame"]) < 1e-12 and "redrawn every frame" in sim.plan_report()
    R = f["radius"]
    assert f["grid"][1] <= 2 * (64 + 2 * R + 2) and f["grid"][0] <= 2 * (32 + 2 * R + 2)
    a, b = (sim.blur_field(t).astype(np.float64) for t in (7, 8))
    assert abs(np.mean(a * b) / math.sqrt(np.mean(a * a) * np.mean(b * b))) < 0.25  # ~10 px decorrelation, 2048 px
    x = np.linspace(0, 1, 50)
    prof = np.column_stack([x, np.sin(9 * x), np.cos(9 * x)])
    sim = turb.Simulator(p, (32, 64), blur="random", blur_model="field", seed=4, context=ctx, geometry="spherical",
                         wind=prof, frame_rate=30.0)
    f = sim.blur_info["field"]
    R = f["radius"]
    assert f["grid"][1] <= 2 * (64 + 2 * R + 2 + 256) and f["grid"][0] <= 2 * (32 + 2 * R + 2 + 256)
    assert 1 <= f["epoch_frames"] < 8
    assert np.isfinite(sim.blur_field(10 ** 6)).all()


def test_diffraction_limit_with_wind(ctx):
    """D/r0 -> 0 (Cn^2 = 1e-30: 5e-10) with wind and the field forced: the plan is made (the drift at
    1/kappa of the layers' shifts, kappa ~ 2.5e-5, asked for a grid beyond any buffer: TooLargeError),
    the theory's pupil lags stay within the pupil (no loop over r0 / dx ~ 1e10 lags), the drift is
    clamped at the layers' own speed and the report says so; the frame is finite."""
    p = turb.preset("fig10")
    pp = turb.Params(cn2=1e-30, distance=p.distance, focal_length=p.focal_length, f_number=p.f_number,
                     wavelength=p.wavelength, pixel_pitch=p.pixel_pitch, height=p.height)
    sim = turb.Simulator(pp, (24, 40), blur="random", blur_model="field", seed=1, context=ctx, geometry="spherical",
                         wind=(0.5, 0.0), frame_rate=30.0)
    f = sim.blur_info["field"]
    assert sim.blur_info["optics"]["d_over_r0"] < 1e-9
    assert 0 < f["corr_frame_theory"] < 1 and f["drift_fraction"] == 1
    assert "decorrelates faster" in sim.plan_report()
    assert np.isfinite(sim.render(np.random.default_rng(0).random((24, 40)).astype(np.float32), 3)).all()


def test_frozen_in_the_layers_frames(ctx):
    """One layer under 0.5 m/s: the correlation of c one frame apart at frame 1000 against the design
    (the exact Fourier shift of the periodic field: sum_k H^2 cos(2 pi k' drift / G) / sum_k H^2), within
    4 MC sigma of 3072 px (decorrelation ~10 px: sigma ~ 0.015); frames are pure functions of (seed, t)."""
    p = turb.preset("fig10")
    sim = turb.Simulator(p, (32, 96), blur="random", blur_model="field", seed=2, context=ctx,
                         geometry="spherical", wind=(0.5, 0.0), frame_rate=30.0, layers=1)
    a, b = sim.blur_field(1000), sim.blur_field(1001)
    assert np.array_equal(sim.blur_field(1000), a)
    # the design's corr_frame is the correlation one frame apart (drift along the layer)
    r = np.mean(a * b) / math.sqrt(np.mean(a * a) * np.mean(b * b))
    print("r", r, sim.blur_info["field"])
    assert abs(r - sim.blur_info["field"]["corr_frame"]) < 0.06


def test_no_part_of_the_field_recurs(ctx):
    """With wind the field is periodic on its grid G; a layer drifting by d px/frame came back onto itself
    after G / |d| frames (fig10 1024^2, 0.25 m/s: 840). Epochs of T frames, crossfaded, keyed by (seed,
    epoch): frames a multiple of G / |d| apart (here 433, a million frames on) are independent, a frame one epoch on is
    correlated by the design, and T is within the grid's room, 2 T |d| <= G - W - 2R - 1 (no wrap in time)."""
    p = turb.preset("fig10")
    sim = turb.Simulator(p, (32, 96), blur="random", seed=2, context=ctx, geometry="spherical", wind=(0.5, 0.0),
                         frame_rate=30.0, layers=1)
    f = sim.blur_info["field"]
    d = turb.layers(p, 1, (0.5, 0.0), 30.0, geometry="spherical")[0]["shift"][0] * f["drift_fraction"]
    G, T, R = f["grid"][1], f["epoch_frames"], f["radius"]
    assert 1 <= T and 2 * T * abs(d) <= G - 96 - 2 * R - 1
    # the shift after P frames (a multiple of the period G / |d|) is within 0.3 px of whole periods:
    # without epochs c(t + P) ~ c(t)
    P = min((int(round(k * G / abs(d))) for k in range(1, 9)), key=lambda q: abs(q * d - G * round(q * d / G)))
    assert abs(P * d - G * round(P * d / G)) < 0.3
    t0 = 10 ** 6
    a = sim.blur_field(t0).astype(np.float64)

    def r(b):
        return np.mean(a * b) / math.sqrt(np.mean(a * a) * np.mean(b * b))
    # 3072 px with ~10 px decorrelation: MC sigma ~ 0.06
    assert abs(r(sim.blur_field(t0 + P).astype(np.float64))) < 0.25
    assert abs(r(sim.blur_field(t0 + 1).astype(np.float64)) - f["corr_frame"]) < 0.06
    assert np.array_equal(sim.blur_field(t0), a)


def test_bits_order_stream_second_plan(ctx):
    img = np.random.default_rng(1).random(SHAPE + (3,)).astype(np.float32)
    sim = _sim(ctx, wind=(0.25, 0.0))
    f = [sim.render(img, t) for t in (3, 0, 1)]
    assert np.array_equal(sim.render(img, 0), f[1])
    s = [fr for _, fr in sim.frames(img, 4)]
    assert np.array_equal(s[0], f[1]) and np.array_equal(s[1], f[2]) and np.array_equal(s[3], f[0])
    assert np.array_equal(_sim(ctx, wind=(0.25, 0.0)).render(img, 3), f[0])
    assert not np.array_equal(f[0], f[1])
    assert np.isfinite(f[0]).all()


@pytest.mark.parametrize("name", ["fig10", "fig11", "fig12"])
def test_auto_picks_the_field_in_the_sub_pixel_regime(ctx, name):
    """blur="random" (blur_model "auto", the default) renders the field where the planner's pixel
    decorrelation length is <= 2 px (fig10/11/12: 1.21 / 1.72 / 1.10 px), and says why; a physical-only
    option, boiling or an explicit "physical" keep the patch PSFs."""
    p = turb.preset(name)
    sim = turb.Simulator(p, (24, 32), blur="random", seed=1, context=ctx, geometry="spherical")
    assert sim.blur_info["scales"]["pixel_decorrelation_px"] <= 2
    assert sim.blur_info["model"] == "field" and "model auto: pixel decorrelation" in sim.plan_report()
    assert "breathing field" in sim.plan_report()
    assert turb.Simulator(p, (24, 32), blur="auto_random", seed=1, context=ctx,
                          geometry="spherical").blur_info["model"] == "field"
    if name != "fig10":
        return
    # (blur_convolution, blur_phases, blur_basis_tolerance: tests/c/test_blur.c, by turb_blur_choose)
    for kw in (dict(blur_model="physical"), dict(wind=(0.25, 0.0), boiling=2.0)):
        s = turb.Simulator(p, (16, 16), blur="random", seed=1, context=ctx, geometry="spherical", **kw)
        assert s.blur_info["model"] == "physical" and "random" in s.blur_info, kw
    # the frames are the field's, and the explicit field the same bits
    img = np.random.default_rng(2).random((24, 32)).astype(np.float32)
    f = turb.Simulator(p, (24, 32), blur="random", blur_model="field", seed=1, context=ctx, geometry="spherical")
    assert np.array_equal(sim.render(img, 2), f.render(img, 2))


def test_auto_keeps_the_patch_psfs_where_psfs_span_pixels(ctx):
    """The long-focal scene (pixel decorrelation ~10 px, docs/blur.md "Spatial scales"): physical."""
    sc = lp.long_focal_scene()
    p = turb.Params(cn2=sc.cn2, distance=sc.distance, focal_length=sc.focal_length,
                    f_number=sc.focal_length / sc.aperture, wavelength=sc.wavelength, pixel_pitch=sc.pixel_pitch,
                    height=4)
    sim = turb.Simulator(p, (24, 32), blur="random", seed=1, context=ctx, geometry="spherical")
    assert sim.blur_info["scales"]["pixel_decorrelation_px"] > 2
    assert sim.blur_info["model"] == "physical" and "physical patch PSFs" in sim.plan_report()


def test_report_and_info(ctx):
    sim = _sim(ctx)
    assert sim.blur_info["model"] == "field" and "random" not in sim.blur_info
    assert "breathing field" in sim.plan_report()
    assert turb.Simulator(turb.preset("fig10"), SHAPE, blur="mean", context=ctx).blur_info["model"] == "physical"


def test_bad_input(ctx):
    p = turb.preset("fig10")
    with pytest.raises(ValueError, match="blur_model"):
        turb.Simulator(p, SHAPE, blur="random", blur_model="bogus", context=ctx)
    with pytest.raises(Exception, match="boiling"):
        turb.Simulator(p, SHAPE, blur="random", blur_model="field", context=ctx, wind=(0.25, 0.0), boiling=3.0)
    with pytest.raises(Exception, match="breathing field"):
        turb.Simulator(p, SHAPE, blur="random", blur_model="physical", context=ctx).blur_field(0)
    with pytest.raises(Exception, match="layers"):
        turb.Simulator(p, SHAPE, blur="random", blur_model="field", context=ctx, wind=(0.25, 0.0), layers=17)
    sim = _sim(ctx)
    with pytest.raises(Exception, match="index"):
        sim.blur_field(-1)


def test_constant_image_stays_constant(ctx):
    """Kbar sums to 1 and psi to 0 (its OTF T ln(T / diffraction) vanishes at nu = 0), so a constant
    image stays constant whatever c is (an identity); with wind, far along."""
    sim = _sim(ctx, wind=(0.25, 0.0))
    out = sim.render(np.full(SHAPE + (2,), 0.7, np.float32), 123456)
    assert np.abs(out - 0.7).max() < 1e-5


def test_dataset_psf_width_follows_the_field(ctx):
    """turb.dataset.psf.psf_width under the field: per pixel the rms radius of the explicit M x M PSF
    Kbar + c psi (built here from turb.mtf and the frame's c, second moment about its centre by direct
    sums), against the map's linear form m2(Kbar) + c m2(psi)."""
    from turb.dataset import psf as dpsf
    p = turb.preset("fig10")
    sim = _sim(ctx, shape=(16, 20), wind=(0.25, 0.0))
    w = dpsf.psf_width(sim, 7, (16, 20))
    assert w.shape == (16, 20, 1) and np.isfinite(w).all()
    c = sim.blur_field(7).astype(np.float64)
    M = 64
    Kb, Ps = _pixel_psfs(p, M)
    u = np.arange(M) - M // 2
    r2 = u[None, :] ** 2 + u[:, None] ** 2
    for y, x in ((0, 0), (5, 11), (15, 19)):
        K = Kb + c[y, x] * Ps
        want = math.sqrt((K * r2).sum() / K.sum())
        assert abs(w[y, x, 0] - want) < 1e-4 * want, (y, x, w[y, x, 0], want)
    assert np.ptp(w) > 0  # the map breathes with c
