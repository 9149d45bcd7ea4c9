"""Where the spherical frozen-flow frame's time goes (docs/frozen_flow.md, "Cost per frame"):
the per-stage frame times (profile=True, printed by libturb to stderr when a plan is closed)
of three plans interleaved in one process, so that a shared machine's load hits them alike:

- independent frames (no wind);
- frozen flow, lumped: the wind 1e-7 m/s off the x axis, where every alias keeps its cell's
  phase (no alias phase groups; the same grids at 1024^2, not at every size);
- frozen flow with the alias phase groups (wind along x; 4 pairs on the far layer at 1024^2).

fig10, spherical geometry, RGB, tilt only, 1 m/s at 30 fps, 4 layers; frames() over --chunks
chunks of --frames frames from frame 1000: the first chunk opens every layer's window (and the
pairs'), the later ones reuse them or renew them at their own rate. Prints the pairs per layer,
each plan's ms/frame per chunk, then the stage profiles. Asserts nothing.

Usage: python bench/profile_flow.py [--size 1024] [--frames 8] [--chunks 2]
"""
import argparse
import os
import sys
import time

import numpy as np

import turb


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--chunks", type=int, default=2)
    a = ap.parse_args()
    n, P = a.size, turb.preset("fig10")
    img = np.random.default_rng(0).random((n, n, 3), dtype=np.float32)
    kw = dict(blur="none", geometry="spherical", measure_error=False, profile=True)
    fl = dict(frame_rate=30.0, layers=4, boiling=0.0)
    sims = {"independent": turb.Simulator(P, (n, n), **kw),
            "flow, lumped": turb.Simulator(P, (n, n), wind=(1.0, 1e-7), **fl, **kw),
            "flow, groups": turb.Simulator(P, (n, n), wind=(1.0, 0.0), **fl, **kw)}
    print(f"device: {turb.Context().device_name}; {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    print("alias pairs per layer:", {k: [L.get("alias_groups", 0) for L in s.layers]
                                     for k, s in sims.items() if k != "independent"}, flush=True)
    tt = {k: [] for k in sims}
    for c in range(a.chunks):
        for k, s in sims.items():
            t0 = time.perf_counter()
            for _i, _f in s.frames(img, a.frames, start=1000 + c * a.frames):
                pass
            tt[k].append((time.perf_counter() - t0) / a.frames * 1e3)
    for k, s in sims.items():
        first = 1000
        chunks = ", ".join(f"{first + c * a.frames}-{first + (c + 1) * a.frames - 1}: {x:.1f}"
                           for c, x in enumerate(tt[k]))
        print(f"{k}: ms/frame, frames {chunks}; ratio to independent "
              + ", ".join(f"{x / y:.2f}x" for x, y in zip(tt[k], tt["independent"])), flush=True)
        sys.stderr.write(f"{k}: ")
        s.close()
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
