"""The previous release's tilt-only frames, bit for bit.

tests/data/previous_release_frames.npz holds fields, renders (1, 3 and 4 channels,
scatter and gather) and streamed frames that libturb 0.1.0 (commit 2296cc5) produced
on this project's reference device, PoCL's CPU device (pthread-skylake-avx512), for
the exact, paper and single_grid methods, a 1 x N image and a Cn^2 profile. With
the options that select the earlier model -- clFFT, no blur, the paper's geometry --
0.2 must reproduce every byte. Frames depend on the device's floating point, so on
another device this checks only that the run is possible (and says so)."""

import os

import numpy as np
import pytest

import turb

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "..", "data", "previous_release_frames.npz")
RECORDED_ON = "pthread-skylake-avx512"

# The recording's cases in its order (its image draws come from one generator in this order).
CASES = [("fig10", (64, 48), "exact", 1e-3), ("fig11", (97, 131), "exact", 1e-3), ("fig12", (256, 256), "exact", 1e-3),
         ("fig10", (128, 128), "exact", 1e-4), ("fig10", (61, 73), "paper", 1e-3), ("fig10", (64, 64), "single_grid", 1e-3),
         ("fig10", (1, 37), "exact", 1e-3), ("fig10", (200, 120), "exact", 3e-3)]


@pytest.mark.slow
def test_previous_release_frames_bit_for_bit():
    ref = np.load(DATA)
    ctx = turb.Context(fft="clfft")
    exact_device = RECORDED_ON in ctx.device_name
    opts = dict(context=ctx, blur="none", geometry="paper")
    rng = np.random.default_rng(1)
    checked = 0

    def same(key, got):
        nonlocal checked
        if exact_device:
            assert np.array_equal(got.view(np.uint8), ref[key].view(np.uint8)), key
        else:
            assert got.shape == ref[key].shape and np.all(np.isfinite(got)), key
        checked += 1

    for name, shape, method, tol in CASES:
        key = f"{name}_{shape[0]}x{shape[1]}_{method}_{tol}"
        recorded = key + "_field0" in ref.files
        sim = turb.Simulator(turb.preset(name), shape, method=method, tolerance=tol, seed=5, **opts) if recorded else None
        for i in (0, 1, 7):
            if recorded:
                same(key + f"_field{i}", sim.field(i))
        for ch in (1, 3, 4):
            img = rng.random(shape + (ch,), dtype=np.float32) if ch > 1 else rng.random(shape, dtype=np.float32)
            for wm in ("scatter", "gather"):
                if recorded:
                    same(key + f"_r{ch}{wm}", sim.render(img, 3, method=wm))
        img = rng.random(shape + (3,), dtype=np.float32)
        if recorded:
            same(key + "_frames", np.stack([f for _, f in sim.frames(img, 3, start=2)]))
            # the measured errors and realised correlations: to 1e-12 (single_grid's Gauss
            # nodes now come from the generator, which moves its error by 4e-16)
            lags = np.array([[0, 0], [1, 0], [3, 2], [shape[1] - 1, 0]])
            got = {"_info": np.array([sim.covariance_error, sim.variance_error]),
                   "_rc": np.array(sim.realised_correlation(lags, "x"))}
            for suffix, v in got.items():
                np.testing.assert_allclose(v, ref[key + suffix], rtol=0, atol=1e-12)
                checked += 1
            sim.close()
    p = turb.preset("fig10").replace(cn2=0, cn2_profile=[1e-13, 5e-13, 2e-13, 1e-14])
    same("profile_field", turb.Simulator(p, (80, 90), seed=2, **opts).field(4))
    assert checked == len(ref.files)
    if not exact_device:
        pytest.skip(f"frames recorded on {RECORDED_ON}; this device ({ctx.device_name}) only ran them")
