"""blur="random", blur_model="physical": the PSFs made on the device in float32 (kernels/blur_psf.cl through the FFT
layer's batched plans, libturb/src/imaging/blur_random_device.c), against the independent
reference of the host's double-precision path (blur_random_psf.c: its own radix-2 FFTs on the
power-of-two grid, no folding of the lags, the plane fitted in double) from the same phases,
on both FFT backends (FFTW on the CPU device; clFFT, the GPUs' path):
- per patch, max |dPSF| relative to the patch's peak, the sums to 1 and no new negative mass
  beyond float32 rounding, for the three phase models (layered screens with lag step 3, so the
  fold; independent per-patch screens in the pooled layout; screens moving with the wind);
- frame t a pure function of (seed, t): any order, streamed = rendered, the FFTW thread count;
- bad input of the reference entry point.
The frame-average (mean PSF / long-exposure MTF) tests of test_blur_random.py read the same
device PSFs (Simulator.blur_psfs' default)."""

import numpy as np
import pytest

import turb
from blur_scenes import short_path

# float32 with FFTs of up to 360^2: a few 1e-6 of the peak measured (2e-6 at fig10, 2e-7 at the
# short path); the bound leaves a factor of ~10 for other devices' rounding
REL_TOL = 2e-5


@pytest.fixture(scope="module", params=["fftw", "clfft"])
def fctx(request):
    return turb.Context(fft=request.param)


CASES = {
    "layered": (short_path, (40, 40), {}),
    "independent": (lambda: turb.preset("fig10"), (24, 24), {}),
    "wind": (lambda: turb.preset("fig10"), (40, 40), dict(wind=(0.5, 0.0), frame_rate=30.0)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_device_psfs_against_the_host_double_path(fctx, case):
    make, shape, kw = CASES[case]
    sim = turb.Simulator(make(), shape, context=fctx, blur="random", blur_model="physical", seed=4, geometry="paper", **kw)
    rep = sim.plan_report()
    assert "PSFs made on the device in float32" in rep
    if case == "layered":
        assert sim.blur_info["random"]["oversample"] == 3 and "lags folded to" in rep
    # the pooled layout always takes 17 x 17 patches: one frame there (~2 s of host phases each)
    for t in (0, 7) if case == "layered" else (7,):
        d = sim.blur_psfs(t)["psfs"].astype(np.float64)
        h = sim.blur_psfs(t, reference=True)["psfs"].astype(np.float64)
        assert d.shape == h.shape and np.all(np.isfinite(d))
        peak = h.max((2, 3))
        rel = np.abs(d - h).max((2, 3)) / peak
        print(case, fctx.fft, t, "max |dPSF| / peak", rel.max())
        assert rel.max() < REL_TOL
        # C(0) O(0) = 1: the sums are 1 to float32 rounding of M^2 taps
        assert np.abs(d.sum((2, 3)) - 1).max() < 1e-6
        # negative taps (the corrected OTF is not positive definite) no more than the host's
        neg_d, neg_h = np.minimum(d, 0).sum((2, 3)), np.minimum(h, 0).sum((2, 3))
        assert (neg_d - neg_h).min() > -1e-6
        # the frame is not a copy of another: the PSFs do move with t
        if t and case == "layered":
            assert np.abs(d - d0).max() > 1e-3
        d0 = d


def test_frame_is_a_pure_function_of_seed_and_index(fctx):
    p = short_path()
    img = np.random.default_rng(3).random((32, 36, 3)).astype(np.float32)
    sim = turb.Simulator(p, (32, 36), context=fctx, blur="random", blur_model="physical", seed=11, geometry="paper")
    a5, a2 = sim.render(img, 5), sim.render(img, 2)
    assert np.array_equal(sim.render(img, 5), a5)
    streamed = [f for _, f in sim.frames(img, 4, start=2)]
    assert np.array_equal(streamed[0], a2) and np.array_equal(streamed[3], a5)
    assert not np.array_equal(a2, a5)
    p5 = sim.blur_psfs(5)["psfs"]
    assert np.array_equal(sim.blur_psfs(2)["psfs"], sim.blur_psfs(2)["psfs"])
    assert np.array_equal(sim.blur_psfs(5)["psfs"], p5)
    if fctx.fft == "FFTW":
        # the batched transforms split the patches over FFTW's threads; the bits do not depend on it
        for n in (1, 3):
            other = turb.Simulator(p, (32, 36), context=turb.Context(fft="fftw", fftw_threads=n), blur="random", blur_model="physical",
                                   seed=11, geometry="paper")
            assert np.array_equal(other.render(img, 5), a5)


def test_reference_bad_input(ctx):
    p = short_path()
    sim = turb.Simulator(p, (16, 16), context=ctx, blur="mean", geometry="paper")
    with pytest.raises(turb.InvalidArgumentError, match="TURB_BLUR_RANDOM"):
        sim.blur_psfs(0, reference=True)
    sim = turb.Simulator(p, (16, 16), context=ctx, blur="random", blur_model="physical", geometry="paper")
    with pytest.raises((ValueError, turb.InvalidArgumentError), match="index"):
        sim.blur_psfs(-1, reference=True)
    sim.close()
    with pytest.raises(Exception):
        sim.blur_psfs(0, reference=True)
