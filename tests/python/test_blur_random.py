"""blur="random", blur_model="physical" (blur_random.c, kernels/blur.cl blur_random; docs/blur.md), each against
an independent reference:
- the tilt-removed residual phase variance against Noll's 0.134 (D/r0)^(5/3);
- the frame average of the PSFs against the consistent mean short-exposure OTF x diffraction
  (turb.mtf "short", what blur="mean" uses; test_optics.py checks it against quadrature);
- the raw point-phase difference between patches against (theta/theta0)^(5/3), and the PSF
  correlation falling off on the scale of theta0;
- the device convolution against a direct numpy sum (tests/reference/blur_random_reference.py);
- PSF sums, constant images, reproducibility, hard cases and bad input."""

import numpy as np
import pytest

import turb
from reference import blur_random_reference as rref
from reference import blur_pooled_reference as pref

NOLL_3 = 0.134  # Noll (1976), Table IV: Delta_3 = 0.134 (D/r0)^(5/3), piston and tilt removed


def _scene(d_over_r0, L):
    """A constant-Cn^2 scene of the given D/r0 at f = 0.3 m, f/5.6, 4 um pixels."""
    base = turb.Params(cn2=1e-12, distance=L, focal_length=0.3, f_number=5.6, pixel_pitch=4e-6, height=4)
    return base.replace(cn2=1e-12 * (d_over_r0 / base.d_over_r0) ** (5 / 3))


@pytest.fixture(scope="module")
def short():
    """D/r0 = 5, theta0 = 12.7 px: layered screens shared by the patches."""
    return _scene(5.0, 20.0)


@pytest.fixture(scope="module")
def fig10():
    return turb.preset("fig10")


def _residual_variances(sim, frames):
    v = []
    for f in range(frames):
        d = sim.blur_psfs(f, phases=True)
        P = d["pupil"] > 0
        ph = d["phases"].reshape(-1, *P.shape).astype(np.float64)
        assert np.all(ph[:, ~P] == 0)
        # piston and tilt are removed: the mean and the first moments vanish
        assert np.max(np.abs(ph[:, P].mean(1))) < 1e-4 * (1 + np.abs(ph).max())
        v.append(ph[:, P].var(1))
    return np.array(v)  # frames x patches


# the layered case takes ~17 s of each of these two tests: marked slow (test.sh --quick leaves it out)
@pytest.mark.parametrize("which", [pytest.param("short", marks=pytest.mark.slow), "fig10"])
def test_residual_variance_is_nolls(ctx, which, short, fig10):
    p = short if which == "short" else fig10
    # short: a wide strip, so that its 2 x 17 patches span 20 theta0 (nearly independent draws)
    sim = turb.Simulator(p, (17, 256) if which == "short" else (64, 64), context=ctx, blur="random", blur_model="physical", geometry="paper")
    ri = sim.blur_info["random"]
    v = _residual_variances(sim, 60)
    want = NOLL_3 * p.d_over_r0 ** (5 / 3)
    # frames are independent; patches of one frame may be correlated (shared screens)
    per_frame = v.mean(1)
    err = per_frame.std(ddof=1) / np.sqrt(len(per_frame)) / want
    rel = per_frame.mean() / want - 1
    print(which, ri["layers"], "rel", rel, "mc", err)
    # 3 MC sigma + 3 % for the finite FFT screens (3-4 D across, 3 subharmonic levels)
    assert abs(rel) < 3 * err + 0.03


def _otf(psfs):
    """OTF of M x M PSFs centred at M/2 (tap index v = offset + M/2) on the k/M grid."""
    M = psfs.shape[-1]
    return np.real(np.fft.fft2(np.fft.ifftshift(psfs, axes=(-2, -1))))


def _band(M):
    k = np.fft.fftfreq(M)
    nx, ny = np.meshgrid(k, k)
    return nx, ny


@pytest.mark.parametrize("which", [pytest.param("short", marks=pytest.mark.slow), "fig10"])
def test_frame_average_is_the_mean_psf(ctx, which, short, fig10):
    p = short if which == "short" else fig10
    sim = turb.Simulator(p, (64, 64), context=ctx, blur="random", blur_model="physical", geometry="paper")
    M = sim.blur_info["random"]["support"]
    otfs = []
    for f in range(120 if which == "short" else 60):
        ps = sim.blur_psfs(f)["psfs"].astype(np.float64)
        assert np.allclose(ps.sum((2, 3)), 1, atol=1e-5)
        otfs.append(_otf(ps).mean((0, 1)))  # patch average per frame: frames are the independent samples
    otfs = np.array(otfs)
    nx, ny = _band(M)
    want = turb.mtf(np.stack([nx, ny], -1), p, "short")
    mean, se = otfs.mean(0), otfs.std(0, ddof=1) / np.sqrt(len(otfs))
    sel = (np.hypot(nx, ny) > 0) & (se > 0)
    z = (mean - want)[sel] / se[sel]
    print(which, "chi2/dof", np.mean(z ** 2), "max |z|", np.abs(z).max(), "max abs", np.abs(mean - want).max())
    # the frequencies share the frames' few screens, so z is correlated across them: chi^2/dof
    # scatters more than for independent z
    assert np.mean(z ** 2) < 1.6
    assert np.abs(z).max() < 5
    # the mean PSF of blur="mean", folded onto the M x M support: the inverse DFT of the same OTF
    mean_psf = np.fft.fftshift(np.real(np.fft.ifft2(want)))
    got = np.fft.fftshift(np.real(np.fft.ifft2(mean)))
    assert np.abs(got - mean_psf).max() < 0.1 * mean_psf.max()


def test_phase_structure_between_patches_is_theta0s(ctx):
    """Raw (tilt included) point phase at the pupil centre: D(theta) = (theta/theta0)^(5/3)
    (the isoplanatic angle's definition; optics.c's theta0 is checked against mpmath in
    test_optics.py). The layers' t_j make it exact; the screens' finite size and the rounding
    of footprint offsets to whole samples are the error."""
    p = _scene(5.0, 4.0)  # theta0 = 63 px
    sim = turb.Simulator(p, (17, 512), context=ctx, blur="random", blur_model="physical", geometry="paper")
    ri = sim.blur_info["random"]
    assert ri["layers"] == 4 and ri["patches"][0] == 2
    S, t0 = ri["spacing"][1], p.isoplanatic_angle_px
    npx = ri["patches"][1]
    d2 = np.zeros(npx)
    corr = np.zeros(npx)
    frames = 40
    psf_all = []
    for f in range(frames):
        d = sim.blur_psfs(f, phases=True, raw_phase=True)
        P = d["pupil"] > 0
        ph = d["phases"][0].astype(np.float64)[:, P]  # patches x pupil samples
        d2 += np.mean((ph - ph[0]) ** 2, axis=1)  # D(theta) at every pupil point, averaged over the pupil
        psf_all.append(d["psfs"][0].astype(np.float64))
    d2 /= frames
    sep = np.arange(npx) * S
    want = (sep / t0) ** (5 / 3)
    sel = (sep > 0) & (sep <= 2 * t0)
    print("D(theta)", d2[sel], want[sel])
    assert np.all(np.abs(d2[sel] / want[sel] - 1) < 0.2)
    # PSF correlation (over frames and taps) against patch 0
    ps = np.array(psf_all)  # frames x npx x M x M
    dev = ps - ps.mean(0)
    for k in range(npx):
        corr[k] = np.sum(dev[:, 0] * dev[:, k]) / np.sqrt(np.sum(dev[:, 0] ** 2) * np.sum(dev[:, k] ** 2))
    print("corr", corr)
    # Falls off on the scale of theta0: corr = 0.75 between 0.5 and 2 theta0 (D(theta) = 0.3-3.2
    # rad^2 there). It does not fall to 0 within a few theta0: the turbulence next to the camera
    # (the first layer, xi < 0.10, t = 0.06) is seen by all patches through nearly one footprint,
    # as by a real camera; it decorrelates at ~16 theta0.
    k = np.argmax(corr < 0.75)
    theta_75 = sep[k - 1] + (corr[k - 1] - 0.75) / (corr[k - 1] - corr[k]) * S
    print("theta_0.75 / theta0", theta_75 / t0, "corr at >= 6 theta0", corr[sep >= 6 * t0])
    assert 0.5 * t0 <= theta_75 <= 2 * t0
    assert np.all(corr[sep >= 6 * t0] < 0.5)
    assert np.all(corr[(sep > 0) & (sep <= 0.3 * t0)] > 0.9)
    assert np.all(np.diff(corr[sep <= 3 * t0]) < 0.05)  # monotone within the MC noise


def test_device_blur_against_numpy_and_constant_images(ctx, short):
    for shape in [(40, 52), (9, 7)]:  # (9, 7): the 64 px PSF support far wider than the image
        sim = turb.Simulator(short, shape, context=ctx, blur="random", blur_model="physical", seed=5, geometry="paper")
        none = turb.Simulator(short, shape, context=ctx, blur="none", seed=5, geometry="paper")
        ri = sim.blur_info["random"]
        rng = np.random.default_rng(1)
        for c in (1, 3):
            img = rng.random(shape + (c,)).astype(np.float32)
            got = sim.render(img, 2)
            if ri["layout"] == "pooled":
                want = pref.blur(none.render(img, 2), sim.blur_psfs(2)["psfs"], pref.mean_psf(short, ri["support"]),
                                 ri, 5, 2)
            else:
                want = rref.blur(none.render(img, 2), sim.blur_psfs(2)["psfs"], ri["spacing"])
            assert np.abs(got - want).max() < 2e-5
            const = np.full(shape + (c,), 0.37, np.float32)
            assert np.abs(sim.render(const, 4) - 0.37).max() < 2e-6


def test_reproducible_and_frames_differ(ctx, short):
    sim = turb.Simulator(short, (32, 40), context=ctx, blur="random", blur_model="physical", seed=9, geometry="paper")
    img = np.random.default_rng(2).random((32, 40, 3)).astype(np.float32)
    a5 = sim.render(img, 5)
    a2 = sim.render(img, 2)
    assert np.array_equal(sim.render(img, 5), a5)  # any order
    streamed = [f for _, f in sim.frames(img, 4, start=2)]
    assert np.array_equal(streamed[0], a2)
    assert np.array_equal(streamed[3], a5)
    assert not np.array_equal(a2, a5)
    p1, p2 = sim.blur_psfs(1)["psfs"], sim.blur_psfs(2)["psfs"]
    assert np.array_equal(p1, sim.blur_psfs(1)["psfs"])
    assert np.abs(p1 - p2).max() > 1e-3
    assert np.abs(sim.blur_psfs(1, seed=10)["psfs"] - p1).max() > 1e-3
    other = turb.Simulator(short, (32, 40), context=ctx, blur="random", blur_model="physical", seed=9, geometry="paper")
    assert np.array_equal(other.render(img, 5), a5)
    # the host PSFs are split over threads; the bits do not depend on how many (layered screens
    # here, independent per-pair screens at fig10)
    f10 = turb.preset("fig10")
    q1 = turb.Simulator(f10, (17, 70), context=ctx, blur="random", blur_model="physical", seed=9, geometry="paper").blur_psfs(2)["psfs"]
    for n in (1, 3):
        tctx = turb.Context(blur_threads=n)
        assert np.array_equal(turb.Simulator(f10, (17, 70), context=tctx, blur="random", blur_model="physical", seed=9, geometry="paper").blur_psfs(2)["psfs"], q1)
        one = turb.Simulator(short, (32, 40), context=tctx, blur="random", blur_model="physical", seed=9, geometry="paper")
        assert np.array_equal(one.render(img, 5), a5)
        assert np.array_equal(one.blur_psfs(1)["psfs"], p1)


def test_hard_cases(ctx, short, fig10):
    nx = ny = None
    # Cn^2 = 0 and D/r0 -> 0: every PSF is the diffraction PSF (on the band), every frame
    for p in (short.replace(cn2=0.0), short.replace(cn2=1e-22)):
        sim = turb.Simulator(p, (24, 24), context=ctx, blur="random", blur_model="physical", geometry="paper")
        M = sim.blur_info["random"]["support"]
        nx, ny = _band(M)
        want = turb.mtf(np.stack([nx, ny], -1), p, "diffraction")
        for f in (0, 3):
            o = _otf(sim.blur_psfs(f)["psfs"].astype(np.float64))
            assert np.abs(o - want).max() < 2e-4
    # theta0 << 1 px (fig10, 0.037 px): independent screens per patch, neighbours uncorrelated
    sim = turb.Simulator(fig10, (17, 128), context=ctx, blur="random", blur_model="physical", geometry="paper")
    ri = sim.blur_info["random"]
    assert ri["layers"] == 0
    ps = np.array([sim.blur_psfs(f)["psfs"][0].astype(np.float64) for f in range(30)])
    dev = ps - ps.mean(0)
    c01 = np.sum(dev[:, 0] * dev[:, 1]) / np.sqrt(np.sum(dev[:, 0] ** 2) * np.sum(dev[:, 1] ** 2))
    assert abs(c01) < 0.15
    # theta0 larger than the image (theta0 = 63 px, 24 x 24 image): 2 x 2 patches, nearly one PSF
    p = _scene(5.0, 4.0)
    sim = turb.Simulator(p, (24, 24), context=ctx, blur="random", blur_model="physical", geometry="paper")
    ri = sim.blur_info["random"]
    assert ri["patches"] == (2, 2) and ri["layers"] == 4
    ps = sim.blur_psfs(0)["psfs"].astype(np.float64)
    assert np.abs(ps[0, 0] - ps[1, 1]).sum() < 0.5 * np.abs(ps[0, 0] - ps.mean((0, 1))).sum() + 0.2
    # D/r0 = 50: finite, sums to 1, the residual variance still Noll's within 10 %
    p = _scene(50.0, 2000.0)
    sim = turb.Simulator(p, (16, 16), context=ctx, blur="random", blur_model="physical", geometry="paper")
    try:  # 512^2 screens: blur_phases auto keeps the host's threads on a CPU device (faster there)
        import pyopencl as cl
        cpu = bool(ctx.to_pyopencl()[1].device.type & cl.device_type.CPU)
    except ImportError:
        cpu = None
    if cpu is not None:
        assert ("phases on the host: a CPU device with 512^2 screens" in sim.plan_report()) == cpu
    ps = sim.blur_psfs(0)["psfs"]
    assert np.all(np.isfinite(ps)) and np.allclose(ps.sum((2, 3)), 1, atol=1e-5)
    v = _residual_variances(sim, 20).mean(1) / (NOLL_3 * 50 ** (5 / 3))
    assert abs(v.mean() - 1) < 3 * v.std(ddof=1) / np.sqrt(len(v)) + 0.03
    img = np.full((16, 16, 1), 2.0, np.float32)
    assert np.abs(sim.render(img, 1) - 2).max() < 1e-5


def test_auto_never_picks_random_and_report(ctx, short, fig10):
    for name in ("fig10", "fig11", "fig12"):
        assert turb.Simulator(turb.preset(name), (16, 16), context=ctx, geometry="paper").blur == "mean"
    sim = turb.Simulator(short, (32, 32), context=ctx, geometry="paper")
    assert sim.blur == "mean" and "blur random" in sim.plan_report()
    sim = turb.Simulator(short, (32, 32), context=ctx, blur="random", blur_model="physical", geometry="paper")
    assert sim.blur == "random"
    rep = sim.plan_report()
    assert "per-frame random PSFs" in rep and "patches" in rep and "pupil" in rep
    ri = sim.blur_info["random"]
    for key in ("patches", "spacing", "support", "pupil_grid", "pupil_samples", "pupil_dx", "layers"):
        assert key in ri


def test_bad_input(ctx, short):
    sim = turb.Simulator(short, (16, 16), context=ctx, blur="mean", geometry="paper")
    with pytest.raises(turb.InvalidArgumentError, match="TURB_BLUR_RANDOM"):
        sim.blur_psfs(0)
    sim = turb.Simulator(short, (16, 16), context=ctx, blur="random", blur_model="physical", geometry="paper")
    with pytest.raises((ValueError, turb.InvalidArgumentError), match="index"):
        sim.blur_psfs(-1)
    with pytest.raises((ValueError, turb.InvalidArgumentError), match="blur"):
        turb.Simulator(short, (16, 16), context=ctx, blur="randomly", geometry="paper")
    # a pupil that cannot be sampled: 1 mm pixels put the diffraction cut-off at 325 cycles/px
    p = short.replace(pixel_pitch=1e-3)
    with pytest.raises(turb.TooLargeError, match="pupil"):
        turb.Simulator(p, (16, 16), context=ctx, blur="random", blur_model="physical", geometry="paper")


def test_cli_info_and_render_random(capsys, tmp_path):
    from turb import cli
    assert cli.main(["info", "--preset", "fig10", "--blur", "random"]) == 0
    assert capsys.readouterr().out.rstrip().endswith("random")
    out = tmp_path / "r.exr"
    assert cli.main(["render", "chart", "-o", str(out), "--preset", "fig10", "--blur", "random"]) == 0
    assert "blur random" in capsys.readouterr().out and out.stat().st_size > 0
