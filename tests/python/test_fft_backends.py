"""Each FFT backend (clFFT; FFTW when libturb is built with -DTURB_WITH_FFTW=ON)
against a float64 reference and against itself.

* the device field equals the sampler recomputed stage by stage in float64 with
  scipy.fft in double, from the same Philox noise and filters
  (test_two_scale._reference_pair), on the grids the backend's plan chose;
* the plan's exact covariance error (computed with the backend's plan-time
  double transforms) equals the numpy reference's and meets the tolerance;
* frames are bit-identical across processes, work-group sizes
  (TURB_WORK_GROUP) and stream vs single renders, per backend (the backends
  differ from each other in their low bits and may choose other grid sides);
* a failing FFTW planning (TURB_FAIL_INJECT=fft:1) falls back to clFFT with one
  notice on stderr and correct frames.
The backend is chosen through Context(fft=...) here, and through TURB_FFT (the option's
default, read once per process) in the child processes."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import turb
from test_two_scale import _ref, _reference_pair

H, W, SEED = 48, 72, 77
INDICES = [0, 1, 5]
NAME = {"clfft": "clFFT", "fftw": "FFTW"}


def _uses(sim):
    """The FFT library named by the plan report (two_scale.c prints it)."""
    rep = sim.plan_report()
    return "FFTW" if "FFTW" in rep else "clFFT" if "clFFT" in rep else rep


@pytest.fixture(params=["clfft", "fftw"])
def backend(request):
    try:
        ctx = turb.Context(fft=request.param)
    except turb.UnsupportedError:
        pytest.skip("libturb built without FFTW (-DTURB_WITH_FFTW=OFF)")
    probe = turb.Simulator(turb.preset("fig10"), (16, 16), context=ctx, measure_error=False, geometry="paper")
    got = _uses(probe)
    probe.close()
    if request.param == "fftw" and got != "FFTW":
        pytest.skip("libturb built without FFTW (-DTURB_WITH_FFTW=OFF)")
    assert got == NAME[request.param]
    return request.param, ctx


@pytest.mark.parametrize("name, shape", [("fig10", (40, 56)), ("fig12", (33, 20))])
def test_field_equals_float64_reference(backend, name, shape):
    b, ctx = backend
    p = turb.preset(name)
    sim = turb.Simulator(p, shape, context=ctx, seed=5, measure_error=False, geometry="paper")
    assert _uses(sim) == NAME[b]
    _, ref = _ref(p, shape, sim=sim)
    for pair in (0, 3):
        want = _reference_pair(ctx, ref, sim.sigma_px, 5, pair)
        for par in range(2):
            err = np.max(np.abs(sim.field(2 * pair + par).astype(np.float64) - want[par]))
            # test_two_scale's bound. Measured: ~7e-7 sigma for both backends,
            # except 6.9e-5 sigma for fig12 (33, 20) on the grids FFTW's costs
            # pick (80x72 + 48^2), where the numpy reference's exact error also
            # differs from the plan's by 7.6e-7: a design the reference does not
            # reproduce, not the FFT (tests/c/test_fft.c checks both sizes
            # against a direct DFT). A wrong transform is O(sigma).
            assert err < 2e-4 * sim.sigma_px, (b, pair, par, err)


def test_exact_error_matches_reference_and_tolerance(backend):
    b, ctx = backend
    from reference import two_scale as ts
    p, shape = turb.preset("fig10"), (40, 56)
    sim = turb.Simulator(p, shape, context=ctx, tolerance=1e-3, geometry="paper")
    _, ref = _ref(p, shape, sim=sim)
    e = ts.error(ref)
    assert sim.covariance_error == pytest.approx(max(e["max_error"], e["variance_error"]), abs=2e-7)
    assert sim.covariance_error < 1e-3


CHILD = r"""
import json, sys, numpy as np, turb
H, W, seed, out = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
idx = json.loads(sys.argv[5])
sim = turb.Simulator(turb.preset("fig10"), (H, W), seed=seed, measure_error=False)
y, x, c = np.meshgrid(np.arange(H), np.arange(W), np.arange(3), indexing="ij")
img = (((x // 5 + y // 3 + c) % 4) / np.float32(3.0)).astype(np.float32)
res = [np.concatenate([sim.field(i).ravel(), sim.render(img, i).ravel()]) for i in idx]
stream = dict(sim.frames(img, max(idx) + 1))
same = all(np.array_equal(stream[i], sim.render(img, i)) for i in idx)
np.save(out, np.stack(res))
print(json.dumps(dict(report=sim.plan_report(), stream_same=bool(same))))
"""


def _child(tmp_path, env_extra, tag):
    out = str(tmp_path / f"{tag}.npy")
    env = dict(os.environ, **env_extra)
    r = subprocess.run([sys.executable, "-c", CHILD, str(H), str(W), str(SEED), out, json.dumps(INDICES)],
                       env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1]), np.load(out), r.stderr


def test_bits_reproducible_per_backend(backend, tmp_path):
    b, _ = backend
    base = None
    for wg in (None, "1", "8x4"):
        env = {"TURB_FFT": b}
        if wg:
            env["TURB_WORK_GROUP"] = wg
        info, frames, _ = _child(tmp_path, env, f"{b}_{wg}")
        assert NAME[b] in info["report"], info["report"]
        assert info["stream_same"], (b, wg)
        assert np.all(np.isfinite(frames))
        if base is None:
            base = frames
        else:
            assert np.array_equal(frames, base), (b, wg, float(np.max(np.abs(frames - base))))


def test_fftw_planning_failure_falls_back_to_clfft(backend, tmp_path):
    b, _ = backend
    if b != "fftw":
        pytest.skip("the fallback is the host backend's")
    info, frames, err = _child(tmp_path, {"TURB_FFT": "fftw", "TURB_FAIL_INJECT": "fft:1"}, "fallback")
    notices = [l for l in err.splitlines() if "FFT backend failed" in l]
    assert len(notices) == 1 and "uses clFFT from now on" in notices[0], err
    # (the plan report still names FFTW: its cost table chose the grids)
    assert info["stream_same"] and np.all(np.isfinite(frames))
    # the exact error of the fallen-back plan still meets the tolerance
    env = dict(os.environ, TURB_FFT="fftw", TURB_FAIL_INJECT="fft:1")
    code = ("import turb; s = turb.Simulator(turb.preset('fig10'), (40, 56), tolerance=1e-3); "
            "print(s.covariance_error)")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert float(r.stdout.split()[-1]) < 1e-3


def test_context_options_and_thread_counts():
    """Context options: FFTW's thread count leaves the frames' bits alone; bad values are
    refused by name before any device work."""
    img = np.random.default_rng(5).random((40, 52, 3)).astype(np.float32)
    frames = []
    for n in (1, 3):
        try:
            c = turb.Context(fft="fftw", fftw_threads=n)
        except turb.UnsupportedError:
            pytest.skip("libturb built without FFTW (-DTURB_WITH_FFTW=OFF)")
        with turb.Simulator(turb.preset("fig10"), (40, 52), context=c, blur="none", measure_error=False, geometry="paper") as s:
            frames.append(s.render(img, 4))
    assert frames[0].tobytes() == frames[1].tobytes()
    for kw, exc in [({"fftw_threads": 0}, ValueError), ({"fftw_threads": 65}, ValueError),
                    ({"blur_threads": 2.0}, TypeError), ({"blur_threads": True}, TypeError),
                    ({"kernel_dir": 3}, TypeError)]:
        with pytest.raises(exc, match=next(iter(kw))):
            turb.Context(**kw)
    with pytest.raises(turb._errors.TurbIOError, match="kernel_dir"):
        c = turb.Context(kernel_dir="/nonexistent-turb-kernels")
        turb.Simulator(turb.preset("fig10"), (16, 16), context=c, measure_error=False, geometry="paper")
