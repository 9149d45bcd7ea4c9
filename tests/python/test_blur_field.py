"""blur="random", blur_model="field": the breathing field (libturb/src/imaging/blur_field.c,
docs/blur.md "The breathing field").

- the frame against an independent numpy composition: the mean blur of the warped frame plus c
  times the breathing mode's convolution (tests/reference/blur_reference.py, psi's OTF from
  turb.mtf), so the frame average is the mean blur's wherever c averages to 0;
- c's realised mean, variance and correlation at 1 / 2 / 4 px against its design (Monte Carlo
  z-scores over independent frames), the design against an independent numpy evaluation of the
  planner's layer model (docs/blur.md "Spatial scales");
- pixel sharpness from the pixel PSFs Kbar + c psi (numpy, lp.sharpness) against the layered
  reference's stored statistics at fig10 (docs/blur.md "Reference"): CV, correlation at 1 / 2 / 4
  px, and with wind 0.25 m/s one frame later;
- bits: any frame order, stream vs render, a second plan; bad input."""

import math

import numpy as np
import pytest

import turb
from reference import blur_reference as bref
from reference import layered_pupil as lp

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


def test_field_realised_statistics_against_design(ctx):
    """Without wind c is redrawn per frame: over 40 independent frames its mean is 0, its variance
    sigma^2 and its correlation at 1 / 2 / 4 px (x and y) the design's, each within 4 MC sigma
    (jackknife over frames)."""
    sim = _sim(ctx, shape=(64, 64))
    f = sim.blur_info["field"]
    C = np.array([sim.blur_field(t) for t in range(40)], np.float64)  # (F, H, W)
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


def _pixel_sharpness(sim, p, C):
    """Sharpness of the pixel PSFs Kbar + c psi (M = 64: the random blur's pixel PSF convention,
    the inverse DFT of the OTF at k / M), linear in c: s = s(Kbar) + c s'(psi)."""
    M = 64
    k = np.fft.fftfreq(M)
    NX, NY = np.meshgrid(k, k)
    T, psi = _otfs(p)
    Kb = np.real(np.fft.fftshift(np.fft.ifft2(T(NX, NY))))
    Ps = np.real(np.fft.fftshift(np.fft.ifft2(psi(NX, NY))))
    R = p.wavelength / (2 * p.r0) * p.focal_length / p.pixel_pitch
    s0 = lp.sharpness(Kb[None], R)[0]
    s1 = lp.sharpness((Kb + 1e-3 * Ps)[None], R)[0]
    return s0 + (s1 - s0) / 1e-3 * C


# The layered reference's fig10 statistics (docs/blur.md "Reference", tests/reference/layered_pupil.py,
# pixel-wide sources): CV 0.0405 +- 0.0026 (20 x 17 px); correlation 0.54 +- 0.04 / 0.20 +- 0.05 /
# -0.01 +- 0.06 at 1 / 2 / 4 px (20 realisations); one frame later at 0.25 m/s, 30 frames/s,
# 0.81 +- 0.05 (6 realisations, test_blur_layered_reference.py) and 0.69 +- 0.05 (bench_blur_layered.py).
REF_CV = (0.0405, 0.0026)
REF_CORR = ((0.54, 0.04), (0.20, 0.05), (-0.01, 0.06))
REF_FRAME = ((0.81, 0.05), (0.69, 0.05))
MODEL_ERR = 0.05  # as the pooled layout's test: the stated error of the planner's model shape


def test_pixel_sharpness_against_layered_reference_fig10(ctx):
    p = turb.preset("fig10")
    sim = _sim(ctx, shape=(64, 64))
    C = np.array([sim.blur_field(t) for t in range(30)], np.float64)
    S = _pixel_sharpness(sim, p, C)  # (F, H, W)
    cv, cve = lp.jackknife(lambda s: np.array([s.std() / s.mean()]), S.reshape(len(S), -1))
    rows = S.reshape(-1, 64)  # every row one realisation of a row of pixels
    c, ce = lp.jackknife(lambda s: lp.corr_vs_separation(s, [1, 2, 4]), rows.reshape(len(S), -1, 64))
    print("cv", cv, cve, "corr", c, ce)
    assert abs(cv[0] - REF_CV[0]) < 3 * math.hypot(cve[0], REF_CV[1])
    for (r, re), x, xe in zip(REF_CORR, c, ce):
        assert abs(x - r) < 3 * math.hypot(xe, re) + MODEL_ERR


def test_pixel_sharpness_one_frame_later_fig10_wind(ctx):
    """0.25 m/s crosswind, 30 frames/s: the correlation of a pixel's sharpness one frame later over
    24 frames of 32 x 64 px (jackknife over 4 blocks of 8 rows), against its design within 4 MC
    sigma, and against the reference (both numbers) within 3 sigma + the model error."""
    p = turb.preset("fig10")
    sim = turb.Simulator(p, (32, 64), blur="random", blur_model="field", seed=4, context=ctx,
                         geometry="spherical", wind=(0.25, 0.0), frame_rate=30.0)
    C = np.array([sim.blur_field(t) for t in range(24)], np.float64)
    S = _pixel_sharpness(sim, p, C).reshape(24, 4, 8 * 64).transpose(1, 0, 2)  # (blocks, F, px)
    c, ce = lp.jackknife(lambda s: lp.corr_vs_lag(s, [1]), S)
    design = sim.blur_info["field"]["corr_frame"]
    print("one frame later", c, ce, "design", design)
    assert abs(c[0] - design) < 4 * ce[0] + 0.02
    for r, re in REF_FRAME:
        assert abs(c[0] - r) < 3 * math.hypot(ce[0], re) + MODEL_ERR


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
        turb.Simulator(p, SHAPE, blur="random", context=ctx).blur_field(0)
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
