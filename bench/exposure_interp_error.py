"""Could an exposure synthesise fewer fields and interpolate the rest in time? (docs/exposure.md,
"Cost": measured, not built.) A numpy prototype on the bench's scene: fig10 RGB test chart, 4 layers,
wind 1 m/s, 30 frames/s, 10 ms (0.3 frames), frame 7, default geometry. The reference is the mean of
M midpoint sub-frames, each drawn exactly (Simulator.field_at, warped by turb.warp). Against it:
the library's rule (K midpoint sub-frames, each drawn exactly), and fields drawn exactly at N nodes
spanning the exposure (its start and end included), interpolated linearly in time to the M times and
warped there (the warps as many as the reference's; only the syntheses are fewer). Printed: the rms
position error of the interpolated fields [px] and each frame's rms difference from the reference over
the exposure's effect (the rms difference between the instantaneous frame and the reference: the
bench's error column). Nothing is asserted.

    python3 bench/exposure_interp_error.py [--size 512] [--reference 64] [--nodes 2 3 4 5]
"""
import argparse
import os
import platform
import time

import numpy as np

import turb


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--reference", type=int, default=64, help="midpoint sub-frames of the reference")
    ap.add_argument("--subframes", type=int, nargs="+", default=[2, 3, 4, 6])
    ap.add_argument("--nodes", type=int, nargs="+", default=[2, 3, 4, 5])
    a = ap.parse_args()
    n, t, E, M = a.size, 7, 0.3, a.reference
    from turb.chart import test_chart
    img = test_chart(n, n)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    img = np.ascontiguousarray(img, dtype=np.float32)
    ctx = turb.Context()
    sim = turb.Simulator(turb.preset("fig10"), (n, n), context=ctx, blur="none", wind=(1.0, 0.0), frame_rate=30.0,
                         layers=4, measure_error=False)

    def frame(fields):
        return np.mean([turb.warp(img, f.astype(np.float32), context=ctx) for f in fields], 0, dtype=np.float64)

    t0 = time.perf_counter()
    ts = t + (np.arange(M) + 0.5) * E / M
    F = np.stack([sim.field_at(float(s)) for s in ts]).astype(np.float64)
    ref = frame(F)
    effect = np.sqrt(np.mean((turb.warp(img, sim.field_at(float(t)), context=ctx) - ref) ** 2))

    def err(x):
        return np.sqrt(np.mean((x - ref) ** 2)) / effect

    print(f"# Fewer syntheses, fields interpolated in time (bench/exposure_interp_error.py)\n\n{n}^2 RGB fig10, "
          f"wind 1 m/s, 4 layers, 30 frames/s, 10 ms, frame {t}; reference {M} midpoint sub-frames; exposure's "
          f"effect {effect:.4f} (rms); device {ctx.device_name}; host {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores\n")
    print("| frame | syntheses | warps | position error [px rms] | error / exposure's effect |\n|---|---|---|---|---|")
    for K in a.subframes:
        tk = t + (np.arange(K) + 0.5) * E / K
        print(f"| midpoint, K = {K} | {K} | {K} | | {err(frame([sim.field_at(float(s)) for s in tk])):.3f} |")
    for N in a.nodes:
        tn = t + np.linspace(0, E, N)
        Fn = np.stack([sim.field_at(float(s)) for s in tn]).astype(np.float64)
        j = np.minimum(((ts - t) / (E / (N - 1))).astype(int), N - 2)
        w = ((ts - tn[j]) / (tn[j + 1] - tn[j]))[:, None, None, None]
        Fi = (1 - w) * Fn[j] + w * Fn[j + 1]
        pos = np.sqrt(np.mean((Fi - F) ** 2))
        print(f"| {N} nodes, linear in time | {N} | {M} | {pos:.4f} | {err(frame(Fi)):.3f} |")
    print(f"\n{time.perf_counter() - t0:.0f} s; load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
