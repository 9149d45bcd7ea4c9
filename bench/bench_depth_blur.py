"""Cost of the mean blur with depth, against the depth frame without blur and the flat frame
with the mean blur, in the same run (docs/depth.md, "Blur with depth").

The scene is bench_depth.py's: fig10 over a ground plane from 0.1 L to beyond L, joint range
planes (--planes), measure_error=False. Two simulators (flat and depth, blur "mean") render
RGB frames (host image in, host frame out, scatter warp) in turn, after a warm-up frame per
row, so that all see the
same load; times are medians of --repeat rounds, each row rendering its own frame pair
(2m, 2m + 1: the two share one synthesis, as in bench_depth.py) per round. Rows:

- flat, blur "none" and "mean" (the scene at L, spherical geometry): the fastest sensible
  baseline for one range (one DCT blur pass); "none" is ``stages=("warp",)``, the same field
  and warp as a blur "none" plan;
- depth, blur "none" (the joint planes' tilt, ``stages=("warp",)``) and "mean" (the tilt,
  then one blur pass per blur plane and the per-pixel blend on the host);
- the depth blur stage alone (``stages=("blur",)``) and the flat blur stage alone.

Prints the device, the planes, the OTF interpolation error the scene reports, the plan times
and the ratios. Asserts nothing.

Usage: python bench/bench_depth_blur.py [--size 1024] [--planes 3] [--repeat 3]
"""

import argparse
import os
import platform
import statistics
import sys
import time

import numpy as np

import turb

sys.path.insert(0, os.path.dirname(__file__))
from bench_depth import depth_map  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--planes", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    p = turb.preset("fig10")
    n = a.size
    ctx = turb.Context()
    print(f"device: {ctx.device_name}; host {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
          f"load average {os.getloadavg()[0]:.1f}")
    d = depth_map(p, n)
    img = np.random.default_rng(0).random((n, n, 3)).astype(np.float32)
    sims, plan_s = {}, {}
    for name, kw in (("flat mean", dict(blur="mean")),
                     ("depth mean", dict(blur="mean", depth=d, depth_planes=a.planes))):
        t = time.perf_counter()
        sims[name] = turb.Simulator(p, (n, n), context=ctx, geometry="spherical", measure_error=False, seed=1, **kw)
        plan_s[name] = time.perf_counter() - t
    dm = sims["depth mean"]
    print(f"{n}x{n} RGB, fig10, planes {', '.join(f'{r:.4g}' for r in dm.planes)} m; blur planes "
          f"{', '.join(f'{r:.4g}' for r in dm.blur_info['blur_planes'])} m; OTF interpolation error "
          f"{dm.blur_info['otf_interpolation_error']:.3g}; the blur's share of the depth plan "
          f"{dm.blur_info['blur_seconds']:.1f} s")
    fm = sims["flat mean"]
    # blur "none" is the warp stage alone (turb_plan_render_stages: the same field and warp)
    rows = [("flat none", fm, ("warp",)), ("flat mean", fm, None), ("depth none", dm, ("warp",)),
            ("depth mean", dm, None), ("depth blur stage", dm, ("blur",)), ("flat blur stage", fm, ("blur",))]
    # frames 2m and 2m + 1 share one synthesis: each row renders its own pair per round (the
    # time per frame is half the pair's), so that no row reuses another's synthesis
    for j, (_, sim, st) in enumerate(rows):
        sim.render(img, 2 * j, stages=st)
    times = {k: [] for k, _, _ in rows}
    for i in range(a.repeat):
        for j, (k, sim, st) in enumerate(rows):
            m = len(rows) * (i + 1) + j
            t = time.perf_counter()
            sim.render(img, 2 * m, stages=st)
            sim.render(img, 2 * m + 1, stages=st)
            times[k].append(0.5 * (time.perf_counter() - t))
    med = {k: statistics.median(v) * 1e3 for k, v in times.items()}
    print("| frame | plan [s] | frame [ms] | / flat mean | / depth none |")
    print("|---|---|---|---|---|")
    for k, _, _ in rows:
        plan = plan_s[k.split(" ")[0] + " mean"]
        print(f"| {k} | {plan:.1f} | {med[k]:.0f} | {med[k] / med['flat mean']:.2f} | "
              f"{med[k] / med['depth none']:.2f} |")
    for s in sims.values():
        s.close()


if __name__ == "__main__":
    main()
