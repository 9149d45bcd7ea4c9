"""The breathing field in time (docs/blur.md "The breathing field", "Time"): the correlation of c at the same
pixel 1 to 4 frames later over the frames of one plan (fig10, 32 x 64 px, 0.25 m/s crosswind at 30 frames/s,
the plan of test_blur_field.py), against the plan's design (the drift and the epoch length chosen together),
the second-order theory the design matches, and the layered Monte Carlo (180 realisations, seeds 61..66 of
bench/blur_field_reference.py). A pixel's sharpness is affine in c (s = s(Kbar) + c s'(psi)), so its
correlation is c's. Errors: jackknife over 4 blocks of 8 rows. Nothing is asserted.

    python bench/blur_field_time.py [--frames 96] [--wind 0.25]

Run it against another install (PYTHONPATH=/path/to/install) to compare designs on the same frames' seed."""

import argparse
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
from reference import layered_pupil as lp  # noqa: E402

import turb  # noqa: E402

# the layered reference 1 / 2 / 3 / 4 frames later at 0.25 m/s (REF_LAGS of tests/python/test_blur_field.py)
REF_LAGS = ((0.742, 0.011), (0.412, 0.023), (0.206, 0.026), (0.106, 0.026))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=96)
    ap.add_argument("--wind", type=float, default=0.25)
    a = ap.parse_args()
    ctx = turb.Context()
    p = turb.preset("fig10")
    t0 = time.perf_counter()
    sim = turb.Simulator(p, (32, 64), blur="random", blur_model="field", seed=4, context=ctx, geometry="spherical",
                         wind=(a.wind, 0.0), frame_rate=30.0)
    plan_s = time.perf_counter() - t0
    f = sim.blur_info["field"]
    t0 = time.perf_counter()
    C = np.array([sim.blur_field(t) for t in range(a.frames)], np.float64)
    field_ms = 1e3 * (time.perf_counter() - t0) / a.frames
    blocks = C.reshape(a.frames, 4, 8 * 64).transpose(1, 0, 2)
    c, ce = lp.jackknife(lambda s: lp.corr_vs_lag(s, [1, 2, 3, 4]), blocks)
    print(f"device: {ctx.device_name}; fig10 32x64, wind ({a.wind}, 0) m/s at 30 frames/s, {a.frames} frames; "
          f"plan {plan_s:.2f} s, c {field_ms:.1f} ms a frame; epochs of {f['epoch_frames']} frames, drift at "
          f"{f['drift_fraction']:.3f} of the layers' shifts; load average {os.getloadavg()[0]:.1f}")
    design = f.get("corr_lags", (f["corr_frame"], math.nan, math.nan, math.nan))
    theory = f.get("corr_lags_theory", (f.get("corr_frame_theory", math.nan),) + (math.nan,) * 3)
    print("| frames later | field | design | theory | reference (180) | z field vs reference |\n|---|---|---|---|---|---|")
    for k in range(4):
        r, re = REF_LAGS[k] if a.wind == 0.25 else (math.nan, math.nan)
        print(f"| {k + 1} | {c[k]:.3f} +- {ce[k]:.3f} | {design[k]:.3f} | {theory[k]:.3f} | {r:.3f} +- {re:.3f} | "
              f"{(c[k] - r) / math.hypot(ce[k], re):+.1f} |")


if __name__ == "__main__":
    main()
