"""Depth benchmark: frame time of a scene with depth against the flat frame, in the same run.

The scene is fig10 (L = 2000 m) seen over a ground plane whose ranges span 10x
(turb.ground_plane_depth, the camera's height and tilt set so that the bottom row sees the
ground at 0.1 L and the top row just beyond L, where pixels take the field at L). The flat frame is the same
scene at one range L with the same geometry ("spherical") and tolerance: the fastest
sensible baseline, since depth is built from such plans. Both are tilt only (blur="none": a depth
scene's default "auto" adds each range's mean blur, docs/depth.md "Blur with depth", which
bench/bench_depth_blur.py measures). Both render RGB (host image in,
host frame out, scatter warp) after two warm-up frames; times are medians of --repeat
(frames 2p and 2p + 1 share one synthesis, in both), the depth frames rendered in turn
with flat frames so that both see the same load (the machine may be shared), and the
ratio is the median of the per-round ratios, and also the ratio of the total times over whole
frame pairs. The pair ratio is the one to read for "joint" and wind: a depth frame pair's work
(the planes' syntheses and the blend of both frames) all falls on frame 2m, frame 2m + 1 is
its warp alone, so a median per frame follows whichever kind of frame is in the majority
(--repeat is rounded up to an even count). "joint" renders on the device (the
planes' fields, one blend pass, the warp) with the weights of --weights ("blup", the default,
or "blup0", "linear"; docs/depth.md "Weights in range"); "shared" and "slabs" blend on the host.
Prints the device, the planes, the range errors (interpolation, and against the two-range
physics), plan times, memory (the process's peak resident set after each plan: on a CPU
device this holds the device buffers; and the planes' device-memory estimate plus the
depth buffers) and the ratio. Asserts nothing.

Usage: python bench/bench_depth.py [--size 1024] [--planes 3,auto] [--noise joint,shared,slabs]
       [--weights blup,blup0,linear] [--repeat 8] [--no-physics]
"""

import argparse
import math
import os
import platform
import resource
import statistics
import time

import numpy as np

import turb


def depth_map(p, n):
    """Ground-plane ranges over [~0.1 L, >= L] for an n x n image of scene p."""
    f, px = p.focal_length, p.pixel_pitch
    half = 0.5 * (n - 1) * px / f  # half field of view [rad] (small angles)
    # the bottom row sees the ground at 0.1 L and the top row just beyond L (small angles:
    # h / R_bottom - h / R_top = 2 half)
    h = 0.99 * 2 * half / (1 / (0.1 * p.distance) - 1 / p.distance)
    tilt = math.asin(h / (0.1 * p.distance)) - half
    return turb.ground_plane_depth((n, n), f, px, h, tilt, sky=1e9)


def interleaved_times(a, b, img, repeat):
    """Medians of a's and b's frame times and of their per-round ratio, the two rendered in
    turn (frames 2 + i of each) so that both see the same load, and the ratio of their
    total times over whole frame pairs (frame 2p synthesises the pair, 2p + 1 reuses it, so
    a median of per-frame ratios mixes the two kinds of frame; the pair total does not)."""
    for i in range(2):
        a.render(img, i), b.render(img, i)
    ta, tb = [], []
    for i in range(repeat):
        for sim, ts in ((a, ta), (b, tb)):
            t = time.perf_counter()
            sim.render(img, 2 + i)
            ts.append(time.perf_counter() - t)
    whole = repeat // 2 * 2
    return (statistics.median(ta), statistics.median(tb), statistics.median([y / x for x, y in zip(ta, tb)]),
            sum(tb[:whole]) / sum(ta[:whole]))


def median_time(sim, img, repeat):
    for i in range(2):
        sim.render(img, i)
    ts = []
    for i in range(repeat):
        t = time.perf_counter()
        sim.render(img, 2 + i)
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def peak_mib():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def depth_mib(sim, n):
    """Device memory of a depth scene [MiB]: its planes' plan estimates plus, for "joint", the
    depth plan's own buffers (the planes' fields and noises, weights, blended field)."""
    planes = sum(s.info["memory_device"] for s in sim._plane_sims)
    extra = 0
    if sim.depth_noise == "joint":
        P, i = len(sim.planes), sim._plane_sims[0].info
        cells = i["grid_height"] * i["grid_width"] + i["coarse_grid"] ** 2
        # the blend's two fields (frames 2m, 2m + 1) and the planes' spline rows (ncy x W float4,
        # ncy = n / coarse spacing + 3), the per-pixel weights and the per-cell mixing weights
        # (the planes' filters, spectra and fields are their plans' own)
        ncy = n // i["coarse_spacing"] + 3
        extra = 4 * (2 * n * n * 2 + P * ncy * n * 4 + P * n * n + P * (P + 1) // 2 * cells)
    return (planes + extra) / 2**20


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--planes", default="3,auto", help="comma list of plane counts, 'auto' = from depth_tolerance")
    ap.add_argument("--repeat", type=int, default=8)
    ap.add_argument("--noise", default="joint", help="comma list of depth_noise modes (joint, shared, slabs)")
    ap.add_argument("--weights", default="blup", help="comma list of depth_weights for joint (blup, blup0, linear)")
    ap.add_argument("--no-physics", action="store_true", help="skip the error against the two-range physics")
    a = ap.parse_args()
    a.repeat += a.repeat % 2  # whole frame pairs
    ctx = turb.Context()
    p = turb.preset("fig10")
    n = a.size
    d = depth_map(p, n)
    img = np.random.default_rng(0).random((n, n, 3)).astype(np.float32)
    print(f"device: {ctx.device_name}; host: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
          f"load average {os.getloadavg()[0]:.1f} at the start")
    print(f"scene fig10, {n}x{n} RGB, ground plane: ranges {d.min():.0f} m .. {min(d.max(), p.distance):.0f} m "
          f"(L = {p.distance:.0f} m; {np.mean(d >= p.distance):.0%} of pixels at or beyond L)")
    t = time.perf_counter()
    flat = turb.Simulator(p, (n, n), context=ctx, geometry="spherical", blur="none", seed=1)
    tc = time.perf_counter() - t
    t0 = median_time(flat, img, a.repeat)
    print(f"flat (spherical, one range): {t0 * 1e3:.1f} ms/frame, plan {tc:.1f} s, "
          f"covariance error {flat.covariance_error:.2g}, device memory {flat.info['memory_device'] / 2**20:.0f} MiB "
          f"(estimate), peak RSS {peak_mib():.0f} MiB")
    print("| noise | weights | planes | syntheses | interpolation error | error vs two-range physics | plan [s] | frame [ms] "
          "| flat frame, interleaved [ms] | ratio to flat (median per round) | ratio over whole pairs | device memory [MiB] "
          "| peak RSS [MiB] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    runs = [(noise, w, spec) for noise in a.noise.split(",")
            for w in (a.weights.split(",") if noise == "joint" else ["linear"]) for spec in a.planes.split(",")]
    for noise, weights, spec in runs:
        if True:
            kw = {} if spec == "auto" else {"depth_planes": int(spec)}
            t = time.perf_counter()
            sim = turb.Simulator(p, (n, n), depth=d, context=ctx, seed=1, measure_error=not a.no_physics, blur="none",
                                 depth_noise=noise, depth_weights=weights, **kw)
            tc = time.perf_counter() - t
            tf, t1, ratio, ratio_pairs = interleaved_times(flat, sim, img, a.repeat)
            print(f"| {noise} | {weights} | {len(sim.planes)}{' (auto, tol %.0e)' % sim.depth_tolerance if spec == 'auto' else ''} "
                  f"| {sim.info['depth_syntheses']} | {sim.depth_interpolation_error:.3g} | {sim.depth_error:.3g} | "
                  f"{tc:.1f} | {t1 * 1e3:.1f} | {tf * 1e3:.1f} | {ratio:.2f} | {ratio_pairs:.2f} | {depth_mib(sim, n):.0f} | "
                  f"{peak_mib():.0f} |")
            print(f"  planes {', '.join(f'{r:.0f}' for r in sim.planes)} m; weight power "
                  f"{getattr(sim._rp, 'weight_power', float('nan')):.3g}; tolerance met: {sim.depth_tolerance_met}")
            if not a.no_physics:
                print(f"  worst pair vs physics: {sim.depth_error_at}")
            sim.close()
    t0b = median_time(flat, img, a.repeat)
    print(f"flat alone again at the end: {t0b * 1e3:.1f} ms/frame (at the start {t0 * 1e3:.1f})")
    flat.close()


if __name__ == "__main__":
    main()
