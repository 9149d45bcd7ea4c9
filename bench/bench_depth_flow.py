"""Frozen flow with depth against the flat frozen-flow frame (docs/depth.md, "Frozen flow with depth").

fig10 over a ground plane from 0.1 L at the bottom row to beyond L at the top (10x in
range), a crosswind along x, the default 4 layers, P range planes (--planes), RGB frames
from frame 1000 on. Depth and flat frames are rendered in turn so that both see the same
load; printed: the device, both plans' creation times, the median frame times and their
ratio, the planes, the layers' shifts and the memory estimates. Flat: the spherical flat
flow scene at L (the fastest sensible baseline: what a depth-free clip costs).

Usage: python bench/bench_depth_flow.py [--size 512] [--planes 3] [--frames 6] [--wind 0.15]
"""
import argparse
import math
import time

import numpy as np

import turb


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--planes", type=int, default=3)
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--wind", type=float, default=0.15)
    a = ap.parse_args()
    n = a.size
    p = turb.preset("fig10")
    ang = lambda row: math.atan((row - 0.5 * (n - 1)) * p.pixel_pitch / p.focal_length)
    tilt = -ang(0)  # the top row looks at the horizon
    h = 0.1 * p.distance * math.sin(tilt + ang(n - 1))
    depth = turb.ground_plane_depth((n, n), p.focal_length, p.pixel_pitch, h, tilt, sky=1e9)
    ctx = turb.Context()
    kw = dict(context=ctx, seed=1, wind=(a.wind, 0.0), frame_rate=30.0, measure_error=False)
    t0 = time.perf_counter()
    flat = turb.Simulator(p, (n, n), geometry="spherical", blur="none", **kw)
    t1 = time.perf_counter()
    sim = turb.Simulator(p, (n, n), depth=depth, depth_planes=a.planes, **kw)
    t2 = time.perf_counter()
    img = np.random.default_rng(0).random((n, n, 3), dtype=np.float32)
    td, tf = [], []
    sim.render(img, 999), flat.render(img, 999)  # warm: first windows, kernels
    for t in range(1000, 1000 + a.frames):
        s = time.perf_counter()
        sim.render(img, t)
        m = time.perf_counter()
        flat.render(img, t)
        tf.append(time.perf_counter() - m)
        td.append(m - s)
    ratio = np.median(np.array(td) / np.array(tf))
    shifts = ", ".join(f"{l['shift'][0]:.2f}" for l in sim.layers)
    print(f"device: {ctx.device_name if hasattr(ctx, 'device_name') else ctx}")
    print(f"{n}x{n} RGB fig10, ground plane {np.min(depth):.0f} m to beyond L, wind {a.wind} m/s along x, 4 layers "
          f"at {shifts} px/frame")
    print(f"planes {', '.join(f'{r:.0f}' for r in sim.planes)} m (interpolation error of the joint model "
          f"{sim.depth_interpolation_error:.3g}); built layers per plane "
          f"{[len(s.layers) for s in sim._plane_sims]}; one grid design "
          f"{sim._plane_sims[0].info['grid_width']}x{sim._plane_sims[0].info['grid_height']}")
    print(f"plan: flat {t1 - t0:.1f} s, depth {t2 - t1:.1f} s")
    print(f"frame: depth {np.median(td) * 1e3:.1f} ms, flat flow {np.median(tf) * 1e3:.1f} ms; "
          f"ratio {ratio:.2f}x (median of per-round ratios over {a.frames} rounds)")
    print(f"memory device/host [MiB]: depth {sim.info['memory_device'] / 2**20:.0f}/{sim.info['memory_host'] / 2**20:.0f},"
          f" flat {flat.info['memory_device'] / 2**20:.0f}/{flat.info['memory_host'] / 2**20:.0f}")
    sim.close(), flat.close()


if __name__ == "__main__":
    main()
