"""blur="random", blur_model="physical": the patches' pupil phases made on the device in float32
(libturb/src/imaging/blur_phase_device.c, kernels/blur_phase.cl; docs/blur.md "Phases on the
device"), against the independent reference of the host's double path (blur_random_psf.c's
make_screen and blur_random_keyed.c: its own sequential Philox stream, radix-2 double FFTs, the
subharmonics summed term by term), on both FFT backends (FFTW on the CPU device; clFFT, the
GPUs' path):
- raw and tilt-removed phases, max |dphi| over the pupil relative to the patch's rms phase, and
  the PSFs made from them against the host's PSFs of the host's phases, for the two models that
  run on the device: independent screens without wind (a screen per pair of patches) and
  position-keyed patch screens with wind (one epoch, and two crossfaded under boiling);
- frame t a pure function of (seed, t) on the device path: any order, streamed = rendered, a
  second plan, 1 and 3 FFTW threads;
- the layered screens stay on the host (the report says so).
blur_phases="auto" takes the kernels on every device (on a CPU device for screens up to 256^2,
faster there than the host's threads since the normals are drawn as vectors); the tests ask for
blur_phases="device" explicitly. The statistics checks of test_blur_random.py / test_blur_random_wind.py
(Noll's residual variance without and with wind, the keyed screens' frozen-flow identity at a
far frame) run here again on the device path; the agreement with the host above (1e-6 of the
phase) already carries them over, so the Monte Carlo ones are marked slow."""

import functools

import numpy as np
import pytest

import test_blur_random
import test_blur_random_wind
import turb
from test_blur_random import _scene

# float32 normals (the device's log / sincos against glibc's, a few ulp) through float32 FFTs of
# 256^2, max |dphi| relative to the frame's rms raw phase: 7e-7 measured (raw phases of ~185 rad
# rms at fig10 without wind, whose float32 spacing is 1.5e-5 rad); the bound leaves ~10x
PHASE_TOL = 1e-5
# the PSFs of the two phases (test_blur_psf_device.py: 2e-5 for the PSFs alone from one phase)
PSF_TOL = 5e-5


@pytest.fixture(scope="module", params=["fftw", "clfft"])
def fctx(request):
    return turb.Context(fft=request.param)


CASES = {
    "pairs": ((24, 24), {}),
    "keyed": ((40, 40), dict(wind=(0.5, 0.0), frame_rate=30.0)),
    "keyed_boiling": ((24, 40), dict(wind=(0.5, 0.2), frame_rate=30.0, boiling=30.0 / 8)),
}


def _per_patch(a):
    return a.reshape(-1, *a.shape[-2:])


@pytest.mark.parametrize("case", list(CASES))
def test_device_phases_against_the_host_double_path(fctx, case):
    shape, kw = CASES[case]
    sim = turb.Simulator(turb.preset("fig10"), shape, context=fctx, blur="random", blur_model="physical", seed=4, geometry="paper",
                         blur_phases="device", **kw)
    rep = sim.plan_report()
    assert "phases on the device" in rep
    assert ("position-keyed" in rep) == case.startswith("keyed")
    t = 11 if case == "keyed_boiling" else 7  # boiling: epoch 1, u = 3/8 (two screens crossfaded)
    for raw in (True, False):
        d = sim.blur_psfs(t, phases=True, raw_phase=raw)
        h = sim.blur_psfs(t, phases=True, raw_phase=raw, reference=True)
        pupil = d["pupil"] > 0
        dp, hp = _per_patch(d["phases"].astype(np.float64)), _per_patch(h["phases"].astype(np.float64))
        assert np.all(dp[:, ~pupil] == 0) and np.all(np.isfinite(dp))
        # float32 rounding scales with the raw screen's magnitude: the frame's rms raw phase over
        # every patch (raw comes first; piston and tilt removal subtract rounded values)
        if raw:
            rms = np.sqrt((hp[:, pupil] ** 2).mean())
        dmax = np.abs(dp - hp)[:, pupil].max()
        print(case, fctx.fft, "raw" if raw else "tilt-removed", "max |dphi|", dmax, "raw rms", rms, "ratio", dmax / rms)
        assert rms > 1 and dmax < PHASE_TOL * rms
    dpsf, hpsf = d["psfs"].astype(np.float64), h["psfs"].astype(np.float64)
    relp = np.abs(dpsf - hpsf).max((2, 3)) / hpsf.max((2, 3))
    print(case, fctx.fft, "max |dPSF| / peak", relp.max())
    assert relp.max() < PSF_TOL
    assert np.abs(dpsf.sum((2, 3)) - 1).max() < 1e-6
    # another frame is another draw
    assert np.abs(sim.blur_psfs(t + 1)["psfs"] - d["psfs"]).max() > 1e-4


def test_layered_screens_stay_on_the_host(ctx):
    sim = turb.Simulator(_scene(5.0, 20.0), (24, 24), context=ctx, blur="random", blur_model="physical", seed=1, geometry="paper",
                         blur_phases="device")
    assert sim.blur_info["random"]["layers"] == 4
    assert "phases on the host: layered screens" in sim.plan_report()


@pytest.mark.parametrize("case", ["pairs", "keyed"])
def test_device_phases_are_a_pure_function_of_seed_and_index(case):
    shape, kw = (17, 40), CASES[case][1]
    img = np.random.default_rng(3).random(shape + (3,)).astype(np.float32)
    p = turb.preset("fig10")
    args = dict(blur="random", blur_model="physical", seed=9, geometry="paper", blur_phases="device", **kw)
    sim = turb.Simulator(p, shape, context=turb.Context(fftw_threads=2), **args)
    assert "phases on the device" in sim.plan_report()
    a5 = sim.render(img, 5)
    a2 = sim.render(img, 2)
    assert np.array_equal(sim.render(img, 5), a5)
    streamed = [f for _, f in sim.frames(img, 4, start=2)]
    assert np.array_equal(streamed[0], a2) and np.array_equal(streamed[3], a5)
    assert not np.array_equal(a2, a5)
    ph = sim.blur_psfs(5, phases=True)["phases"]
    for n in (1, 3):
        other = turb.Simulator(p, shape, context=turb.Context(fftw_threads=n, blur_threads=n), **args)
        assert np.array_equal(other.blur_psfs(5, phases=True)["phases"], ph)
        assert np.array_equal(other.render(img, 5), a5)
    assert np.abs(sim.blur_psfs(5, seed=10, phases=True)["phases"] - ph).max() > 0.1


def test_auto_takes_the_device_phases_on_every_device(ctx):
    args = dict(context=ctx, blur="random", blur_model="physical", geometry="paper")
    sim = turb.Simulator(turb.preset("fig10"), (16, 16), **args)
    assert "phases on the device" in sim.plan_report()
    dev = turb.Simulator(turb.preset("fig10"), (16, 16), blur_phases="device", **args)
    assert np.array_equal(sim.blur_psfs(3)["psfs"], dev.blur_psfs(3)["psfs"])
    host = turb.Simulator(turb.preset("fig10"), (16, 16), blur_phases="host", **args)
    assert "phases on the host: opts.blur_phases host" in host.plan_report()
    assert not np.array_equal(sim.blur_psfs(3)["psfs"], host.blur_psfs(3)["psfs"])


@pytest.fixture
def device_phases(monkeypatch):
    """turb.Simulator with blur_phases="device", for the statistics tests of the host path."""
    monkeypatch.setattr(turb, "Simulator", functools.partial(turb.Simulator, blur_phases="device"))


def test_keyed_device_screens_translate_rigidly_at_a_far_frame(ctx, device_phases):
    test_blur_random_wind.test_keyed_patch_screens_translate_rigidly_at_any_frame(ctx, turb.preset("fig10"), 10 ** 6)


@pytest.mark.slow
def test_device_residual_variance_is_nolls(ctx, device_phases):
    test_blur_random.test_residual_variance_is_nolls(ctx, "fig10", None, turb.preset("fig10"))


@pytest.mark.slow
def test_device_residual_variance_with_wind_is_nolls(ctx, device_phases):
    test_blur_random_wind.test_residual_variance_with_wind_is_nolls(ctx, turb.preset("fig10"))


def test_reference_phases_bad_input(ctx):
    sim = turb.Simulator(turb.preset("fig10"), (16, 16), context=ctx, blur="random", blur_model="physical", geometry="paper")
    with pytest.raises(ValueError, match="blur_phases"):
        turb.Simulator(turb.preset("fig10"), (16, 16), context=ctx, blur="random", blur_model="physical", blur_phases="gpu")
    with pytest.raises(ValueError, match="index"):
        sim.blur_psfs(-1, phases=True, reference=True)
    mean = turb.Simulator(turb.preset("fig10"), (16, 16), context=ctx, blur="mean", geometry="paper")
    with pytest.raises(ValueError, match="random"):
        mean.blur_psfs(0, phases=True, reference=True)
