"""blur="mean" (blur.c, kernels/blur.cl): the device blur against a direct numpy blur
(tests/reference/blur_reference.py) with the OTFs of turb.mtf (test_optics.py checks them),
constant images, the frame average of point sources against the long exposure, the planner's
choice, and blur="none" as today's tilt-only frames."""

import numpy as np
import pytest

import turb
from reference import blur_reference as bref


def _short_otf(p):
    return lambda nx, ny: turb.mtf(np.stack([nx, ny], -1), p, "short")


def _diff_otf(p):
    return lambda nx, ny: turb.mtf(np.stack([nx, ny], -1), p, "diffraction")


@pytest.fixture(scope="module", params=["auto", "clfft"])
def bctx(request):
    """Both blur paths: "auto" on a CPU device with FFTW takes the full mirror by DCTs
    (fft_fftw_dct.c), clFFT the padded complex grid."""
    return turb.Context(fft=request.param)


@pytest.fixture(scope="module")
def fig10():
    return turb.preset("fig10")


def test_constant_image_stays_constant_and_psf_sums_to_one(bctx, fig10):
    ctx = bctx
    for shape in [(64, 48), (20, 24), (3, 4)]:  # the others: the PSF (lambda/r0 = 13 px, halo) wider than the image
        sim = turb.Simulator(fig10, shape, context=ctx, blur="mean", geometry="paper")
        assert sim.blur == "mean"
        for c in (1, 3, 4):
            img = np.full(shape + (c,), 0.37, np.float32)
            out = sim.render(img, 3)
            assert np.max(np.abs(out - 0.37)) < 2e-6
    assert turb.mtf([0.0], fig10, "short")[0] == 1  # the PSF sums to 1
    # a bright pixel keeps its total up to the PSF mass beyond the padding (what may wrap);
    # on the full mirror (the DCT path: 2H x 2W, tail_mass 0) the mirror folds the PSF back
    # into the image, so the total is kept exactly, up to float32 rounding
    p = fig10.replace(cn2=0.0)
    sim = turb.Simulator(p, (64, 48), context=ctx, blur="mean", geometry="paper")
    img = np.zeros((64, 48, 1), np.float32)
    img[32, 24] = 1
    out = sim.render(img, 0)
    info = sim.blur_info
    assert abs(out.sum() - 1) <= info["tail_mass"] + 1e-6
    assert 0 <= info["tail_mass"] <= 1e-2
    if info["tail_mass"] == 0:
        assert (info["grid_height"], info["grid_width"]) == (128, 96)
    else:
        assert info["tail_mass"] > 1e-6
    img[:] = 0
    img[0, 0] = 1  # at the corner the mirror folds most of the PSF back
    assert abs(sim.render(img, 0).sum() - 1) <= info["tail_mass"] + 1e-6


def test_diffraction_only_against_numpy(bctx, fig10):
    """Cn^2 = 0: no tilt (the warp is the identity), the frame is the image blurred by the
    aperture alone."""
    ctx = bctx
    p = fig10.replace(cn2=0.0)
    rng = np.random.default_rng(1)
    img = rng.random((64, 48, 3)).astype(np.float32)
    sim = turb.Simulator(p, (64, 48), context=ctx, geometry="paper")  # auto
    assert sim.blur == "mean"  # diffraction alone changes the Nyquist band by ~50 %
    info = sim.blur_info
    want = bref.blur(img, _diff_otf(p), info["grid_height"], info["grid_width"])
    got = sim.render(img, 0)
    assert np.max(np.abs(got - want)) < 2e-6
    assert np.array_equal(turb.Simulator(p, (64, 48), context=ctx, blur="none", geometry="paper").render(img, 0), img)


@pytest.mark.parametrize("shape,scale", [((64, 48), 1.0), ((20, 24), 1.0), ((20, 24), 50 / 17.106)])
def test_mean_blur_against_numpy(bctx, fig10, shape, scale):
    """The device's pad / FFT / multiply / crop against numpy on the warped frame, for
    1..4 channels (two channels share one complex FFT), PSFs narrower and wider than the
    image, and D/r0 = 50; on the DCT path (CPU device with FFTW) the numpy grid is the full
    mirror, 2H x 2W."""
    ctx = bctx
    p = fig10.replace(cn2=fig10.cn2 * scale ** (5 / 3))
    sim = turb.Simulator(p, shape, context=ctx, blur="mean", seed=5, geometry="paper")
    none = turb.Simulator(p, shape, context=ctx, blur="none", seed=5, geometry="paper")
    info = sim.blur_info
    rng = np.random.default_rng(2)
    for c in (1, 2, 3, 4):
        img = rng.random(shape + (c,)).astype(np.float32)
        warped = none.render(img, 7)
        want = bref.blur(warped, _short_otf(p), info["grid_height"], info["grid_width"])
        got = sim.render(img, 7)
        assert got.shape == img.shape
        assert np.max(np.abs(got - want)) < 3e-6
    if bctx.fft == "FFTW":
        assert (info["grid_height"], info["grid_width"]) == (2 * shape[0], 2 * shape[1])


def test_frame_average_of_points_is_the_long_exposure(ctx, fig10):
    """Tilt + mean blur averaged over frames gives the long-exposure OTF (Kolmogorov x
    diffraction), within Monte Carlo error. The scatter warp's bilinear splat, averaged over
    the tilt's random sub-pixel positions, is a tent filter: its MTF sinc^2(nu_x) sinc^2(nu_y)
    is part of the expectation (0.988 at 0.06 cycles/px)."""
    H = W = 128
    rng = np.random.default_rng(7)
    img = np.zeros((H, W), np.float32)
    ys, xs = rng.integers(40, 88, 24), rng.integers(40, 88, 24)
    img[ys, xs] = 1.0
    sim = turb.Simulator(fig10, (H, W), context=ctx, blur="mean", seed=11, geometry="paper")
    tilt = turb.Simulator(fig10, (H, W), context=ctx, blur="none", seed=11, geometry="paper")
    F0 = np.fft.fft2(img)
    fy, fx = np.fft.fftfreq(H), np.fft.fftfreq(W)
    NX, NY = np.meshgrid(fx, fy)
    nu = np.hypot(NX, NY)
    band = (nu > 0.012) & (nu < 0.07)
    strong = np.abs(F0[band]) > 0.5 * np.abs(F0[band]).max()
    n = 400
    R, Rt = [], []
    for i in range(n):
        R.append((np.fft.fft2(sim.render(img, i))[band] / F0[band]).real)
        Rt.append((np.fft.fft2(tilt.render(img, i))[band] / F0[band]).real)
    R, Rt = np.array(R), np.array(Rt)
    est, err = R.mean(0), R.std(0, ddof=1) / np.sqrt(n)
    tent = (np.sinc(NX) * np.sinc(NY))[band] ** 2
    le = turb.mtf(nu[band], fig10, "long") * tent
    z = (est - le) / err
    print(f"frame average vs long exposure over {band.sum()} frequencies in (0.012, 0.07) cycles/px: "
          f"|z| < 3 for {np.mean(np.abs(z) < 3):.3f}, max |diff| {np.max(np.abs(est - le)[strong]):.4f} where "
          f"|F0| > max/2 ({strong.sum()} frequencies), tilt only {np.max(np.abs(Rt.mean(0) - le)[strong]):.3f}")
    zt = (Rt.mean(0) - le) / (Rt.std(0, ddof=1) / np.sqrt(n))
    print(f"  chi2/dof {np.mean(z ** 2):.2f} (tilt only {np.mean(zt ** 2):.0f}), median MC error {np.median(err):.4f}")
    assert np.mean(np.abs(z) < 3) > 0.97, np.sort(np.abs(z))[-10:]
    assert np.mean(z ** 2) < 2.0  # frequencies are correlated; 1 for independent ones
    assert np.mean(zt ** 2) > 30
    # tilt alone is far from the long exposure (it misses the blur)
    assert np.max(np.abs(Rt.mean(0) - le)[strong]) > 0.2


def test_blur_none_is_todays_tilt_only_frame(ctx, fig10):
    """blur="none" renders exactly the warp of the field (the tilt-only path of today:
    tests/python/test_cli_video.py::test_render_is_warp_of_field), for render, frames and
    render-into-device paths alike."""
    sim = turb.Simulator(fig10, (64, 48), context=ctx, blur="none", seed=3, geometry="paper")
    img = np.random.default_rng(3).random((64, 48, 3)).astype(np.float32)
    for method in ("scatter", "gather"):
        assert np.array_equal(sim.render(img, 5, method=method),
                              turb.warp(img, sim.field(5), method=method, context=ctx))
    got = dict(sim.frames(img, 3, start=4))
    assert all(np.array_equal(got[i], turb.warp(img, sim.field(i), context=ctx)) for i in got)
    assert "blur none (requested)" in sim.plan_report()


def test_auto_choice_and_report(ctx, fig10):
    sim = turb.Simulator(fig10, (20, 24), context=ctx, geometry="paper")
    assert sim.blur == "mean" and sim.blur_info["requested"] == 3
    rep = sim.plan_report()
    assert "auto: the PSF changes sampled frequencies by up to" in rep and "blur auto_random picks it" in rep
    assert "D/r0 17.1" in rep
    # a scene whose PSF is far below a pixel: 1 mm pixels at f/1 (cut-off 1800 cycles/px)
    q = turb.Params(cn2=1e-16, distance=100, focal_length=0.05, f_number=1.0, pixel_pitch=1e-3, height=5)
    s2 = turb.Simulator(q, (20, 24), context=ctx, geometry="paper")
    assert s2.blur == "none" and s2.blur_info["max_deviation"] <= 1e-3
    assert "blur none (auto: the PSF changes no sampled frequency by more than" in s2.plan_report()
    img = np.random.default_rng(0).random((20, 24)).astype(np.float32)
    assert np.array_equal(s2.render(img, 1), turb.Simulator(q, (20, 24), context=ctx, blur="none", geometry="paper").render(img, 1))
    # the same scene at a tolerance it cannot meet without blur
    assert turb.Simulator(q, (20, 24), context=ctx, tolerance=1e-4, geometry="paper").blur == "mean"


def test_frames_stream_equals_render_with_blur(ctx, fig10):
    sim = turb.Simulator(fig10, (64, 48), context=ctx, blur="mean", seed=9, geometry="paper")
    img = np.random.default_rng(4).random((64, 48, 3)).astype(np.float32)
    got = dict(sim.frames(img, 4, start=1))
    for i in (4, 1, 3):
        assert np.array_equal(got[i], sim.render(img, i))


def test_bad_blur(ctx, fig10):
    # blur="random", blur_model="physical" is built (test_blur_random.py)
    assert turb.Simulator(fig10, (16, 16), context=ctx, blur="random", blur_model="physical", geometry="paper").blur == "random"
    with pytest.raises(ValueError, match="blur"):
        turb.Simulator(fig10, (16, 16), context=ctx, blur="fuzzy", geometry="paper")
    with pytest.raises(ValueError, match="blur"):
        turb.Simulator(fig10, (16, 16), context=ctx, blur=1, geometry="paper")


def test_cli_info_and_blur_flag(capsys, tmp_path):
    from turb import cli
    assert cli.main(["info", "--preset", "fig10"]) == 0
    out = capsys.readouterr().out
    for s in ("r0 (spherical wave)", "D/r0", "theta0 (isoplanatic angle)", "blur (--blur auto)"):
        assert s in out
    assert "17.1065" in out and out.rstrip().endswith("mean")
    assert cli.main(["info", "--preset", "fig10", "--blur", "none"]) == 0
    assert capsys.readouterr().out.rstrip().endswith("none")
    assert cli.main(["info", "--preset", "fig10", "--json"]) == 0
    import json
    d = json.loads(capsys.readouterr().out)
    assert d["blur"] == "mean" and abs(d["d_over_r0"] - turb.preset("fig10").d_over_r0) < 1e-12
    with pytest.raises(SystemExit):
        cli.main(["info", "--blur", "fuzzy"])


def test_dc_is_one_when_the_cutoff_underflows(ctx):
    """Fuzzing finding: a wavelength of 1e308 m makes the diffraction cut-off underflow to 0,
    and the OTF's DC term was 0/0 = NaN, so the blurred frame was NaN. DC is 1 for every kind
    by normalisation; the OTF elsewhere is 0 (the PSF is wider than any image)."""
    p = turb.preset("fig10").replace(wavelength=1e308)
    for kind in ("long", "short", "diffraction"):
        T = turb.mtf(np.array([0.0, 0.1, 0.5]), p, kind)
        assert T[0] == 1.0 and np.all(T[1:] == 0), (kind, T)
    sim = turb.Simulator(p, (1, 49), method="paper", context=ctx, blur="mean", measure_error=False, geometry="paper")
    img = (np.arange(49 * 14) % 7).astype(np.float32).reshape(1, 49, 14)
    out = sim.render(img, 2)
    assert np.all(np.isfinite(out))
    # the delta OTF keeps only the mean of the mirrored frame
    assert np.allclose(out, out.mean(axis=(0, 1), keepdims=True), atol=1e-4)


@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (9, 1), (2, 3), (33, 17)])
def test_mean_blur_odd_and_degenerate_sides_against_numpy(bctx, fig10, shape):
    """Sides of 1, 2 and odd lengths (Makhoul's reordering and the k = n/2 term differ for odd
    and even n) against the numpy blur, 1 and 3 channels."""
    sim = turb.Simulator(fig10, shape, context=bctx, blur="mean", seed=2, measure_error=False)
    info = sim.blur_info
    rng = np.random.default_rng(4)
    for c in (1, 3):
        img = rng.random(shape + (c,)).astype(np.float32)
        warped = sim.render(img, 1, stages=("warp",))
        want = bref.blur(warped, _short_otf(fig10), info["grid_height"], info["grid_width"])
        assert np.max(np.abs(sim.render(img, 1) - want)) < 3e-6


def test_dct_blur_bits_do_not_depend_on_threads(fig10):
    """Each row and column of the DCT blur goes through the same 1D plan whatever the thread
    count: frames are byte-identical for 1, 3 and 7 FFTW threads (7 > the rows of a 5-row
    frame: some threads get no rows)."""
    got = {}
    for n in (1, 3, 7):
        try:
            c = turb.Context(fft="fftw", fftw_threads=n)
        except turb.UnsupportedError:
            pytest.skip("libturb built without FFTW (-DTURB_WITH_FFTW=OFF)")
        for shape in [(40, 52), (5, 3)]:
            with turb.Simulator(fig10, shape, context=c, blur="mean", measure_error=False) as s:
                assert s.blur_info["tail_mass"] == 0  # the DCT path
                for ch in (1, 3, 4):
                    img = np.random.default_rng(ch).random(shape + (ch,)).astype(np.float32)
                    got.setdefault((shape, ch), []).append(s.render(img, 4).tobytes())
    assert all(v[0] == v[1] == v[2] for v in got.values())


@pytest.mark.parametrize("shape", [(67, 53), (37, 131)])
def test_dct_blur_column_blocks_and_band_limit_against_numpy(ctx, fig10, shape):
    """The DCT path's layout between its passes (column blocks of 16, the last one partial at
    these prime sides) and its band limit (the columns left out) against the numpy blur on the
    full mirror, for 1, 2, 3 and 5 channels (5: the generic reordering; odd counts pair a
    row's last channel with the next row's first)."""
    sim = turb.Simulator(fig10, shape, context=ctx, blur="mean", seed=3, geometry="paper", measure_error=False)
    info = sim.blur_info
    if info["tail_mass"] != 0:
        pytest.skip("not the DCT path (no FFTW)")
    assert "left out" in sim.plan_report() and 0 < info["dropped_otf"] < 1e-7
    rng = np.random.default_rng(6)
    for c in (1, 2, 3, 5):
        img = rng.random(shape + (c,)).astype(np.float32)
        warped = sim.render(img, 2, stages=("warp",))
        want = bref.blur(warped, _short_otf(fig10), info["grid_height"], info["grid_width"])
        assert np.max(np.abs(sim.render(img, 2) - want)) < 3e-6
