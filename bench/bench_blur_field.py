"""blur="random", blur_model="field" (docs/blur.md "The breathing field") against the tilt-only
frame and blur="mean" in the same run: fig10 at 1024^2 RGB under a crosswind, frames/s, the
ratio to tilt only, the plan's time, the field's buffers, and the error reached (the realised sd
of c over the rendered frames against its design; the design one frame later against the
second-order theory that sets its drift).

    nice -n 10 python bench/bench_blur_field.py [--size 1024] [--repeat 24] [--wind 0.25] [--physical]

"random" is blur_model "auto", the planner's pick (the field at fig10); the consecutive frames 1..repeat
span two or more of the field's epochs (T frames each, blur_info["field"]["epoch_frames"]), whose noise is
drawn when a frame enters a new epoch, so the mean per frame is the amortised rate. --physical also times
blur_model="physical" (the patch PSFs; ~1 min a frame at 1024^2 on a 2-core CPU)."""

import argparse
import resource
import time

import numpy as np

import turb


def timed(sim, img, repeat):
    sim.render(img, 0)  # warm-up: kernels, plans, first-touch
    t = []
    for i in range(1, repeat + 1):
        t0 = time.perf_counter()
        sim.render(img, i)
        t.append(time.perf_counter() - t0)
    return min(t), float(np.median(t)), float(np.mean(t))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--repeat", type=int, default=24)
    ap.add_argument("--wind", type=float, default=0.25)
    ap.add_argument("--physical", action="store_true")
    a = ap.parse_args()
    p = turb.preset("fig10")
    n = a.size
    img = np.random.default_rng(0).random((n, n, 3)).astype(np.float32)
    ctx = turb.Context()
    kw = dict(context=ctx, geometry="spherical", wind=(a.wind, 0.0), frame_rate=30.0, seed=1)
    cases = [("tilt only", dict(blur="none")), ("blur mean", dict(blur="mean")),
             ("random (auto)", dict(blur="random"))]
    if a.physical:
        cases.append(("random, physical", dict(blur="random", blur_model="physical")))
    print(f"device: {ctx.device_name if hasattr(ctx, 'device_name') else ctx}; fig10 {n}x{n} RGB, wind "
          f"({a.wind}, 0) m/s at 30 frames/s, mean / best / median of frames 1..{a.repeat} after a warm-up")
    base = None
    for name, k in cases:
        t0 = time.perf_counter()
        sim = turb.Simulator(p, (n, n), **k, **kw)
        plan_s = time.perf_counter() - t0
        best, med, mean = timed(sim, img, a.repeat)
        base = (mean, best) if base is None else base
        extra = ""
        if sim.blur_info.get("model") == "field":
            f = sim.blur_info["field"]
            cells = f["grid"][0] * f["grid"][1]
            epochs = 2 if f["epoch_frames"] else 1
            mib = cells * (8 * ((f["layers"] + 1) // 2) * epochs + 8 + 4 * f["layers"]) / 2**20 + n * n * 3 * 4 / 2**20
            c = np.array([sim.blur_field(t) for t in range(1, a.repeat + 1)], np.float64)
            extra = (f"; model {sim.blur_info['model']}, epochs of {f['epoch_frames']} frames; "
                     f"field grid {f['grid'][0]}x{f['grid'][1]}, {f['layers']} layers, radius {f['radius']} px, "
                     f"{mib:.1f} MiB of field buffers and frame copy; sd of c {c.std():.4f} against the design "
                     f"{f['sigma']:.4f} ({c.std() / f['sigma'] - 1:+.2%}); design correlation {f['corr']} at "
                     f"1/2/4 px, {f['corr_frame']:.3f} one frame later (the second-order theory's "
                     f"{f.get('corr_frame_theory', float('nan')):.3f}; drift at {f.get('drift_fraction', float('nan')):.3f} of the "
                     f"layers' shifts)")
        print(f"{name:18s} {mean * 1e3:8.1f} ms mean (best {best * 1e3:.1f}, median {med * 1e3:.1f}) = "
              f"{1 / mean:6.2f} frames/s, {base[0] / mean:.3f} of the tilt-only rate (best: {base[1] / best:.3f}); "
              f"plan {plan_s:.2f} s{extra}")
        sim.close()
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")


if __name__ == "__main__":
    main()
