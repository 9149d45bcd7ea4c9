"""Draws docs/depth_flow.gif: a short clip with wind over the depth figure's ground plane.

The scene of docs/depth_figure.py (scikit-image's ``data.rocket()``, the DSCOVR launch by
SpaceX, public domain; the lower half of the photograph on a modelled ground plane from
0.1 L at the bottom row to the horizon, the sky beyond L): fig10, tilt only, one seed, a
crosswind of --wind m/s along x at --fps. Frozen flow with depth (docs/depth.md, "Frozen
flow with depth"): the layers are cut once from the path to L and move once; every range
plane reads them through its own footprints. Left: the photograph; right: the frames.
Printed: the planes, the layers' shifts and the cost per frame against the flat flow frame
of the same size in the same run.

Usage: python docs/depth_flow_figure.py [--width 240] [--frames 12] [--wind 0.3] [--fps 30]
(needs scikit-image and Pillow)
"""

import argparse
import math
import os
import sys
import time

import numpy as np

import turb

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from depth_figure import photograph  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=240)
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--wind", type=float, default=0.3, help="crosswind along x [m/s]")
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--top", type=float, default=0.5)
    ap.add_argument("--horizon", type=float, default=0.88)
    a = ap.parse_args()
    from PIL import Image
    img = photograph(a.width, a.top)
    n, m = img.shape[:2]
    horizon = (a.horizon - a.top) / (1 - a.top)
    p = turb.preset("fig10")
    ang = lambda row: math.atan((row - 0.5 * (n - 1)) * p.pixel_pitch / p.focal_length)
    tilt = -ang(horizon * (n - 1))
    h = 0.1 * p.distance * math.sin(tilt + ang(n - 1))
    depth = turb.ground_plane_depth((n, m), p.focal_length, p.pixel_pitch, h, tilt, sky=1e9)
    ctx = turb.Context()
    kw = dict(context=ctx, seed=4, wind=(a.wind, 0.0), frame_rate=a.fps, layers=4, measure_error=False)
    flat = turb.Simulator(p, (n, m), geometry="spherical", blur="none", **kw)
    sim = turb.Simulator(p, (n, m), depth=depth, depth_planes=3, **kw)
    shifts = ", ".join(f"{l['shift'][0]:.2f}" for l in sim.layers)
    print(f"{m}x{n} px; {len(sim.planes)} planes at {', '.join(f'{r:.0f}' for r in sim.planes)} m; layers at "
          f"{shifts} px/frame")
    frames, t_depth, t_flat = [], [], []
    for t in range(a.frames):
        t0 = time.perf_counter()
        f = sim.render(img, t)
        t1 = time.perf_counter()
        flat.render(img, t)
        t_flat.append(time.perf_counter() - t1)
        t_depth.append(t1 - t0)
        frames.append(f)
    print(f"frame {np.median(t_depth) * 1e3:.1f} ms with depth, {np.median(t_flat) * 1e3:.1f} ms flat "
          f"(medians, interleaved): {np.median(t_depth) / np.median(t_flat):.2f}x")
    gap = np.ones((n, 4, 3), np.float32)
    pics = [Image.fromarray((np.clip(np.concatenate([img, gap, f], axis=1), 0, 1) * 255).astype(np.uint8))
            for f in frames]
    out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "depth_flow.gif")
    pics[0].save(out, save_all=True, append_images=pics[1:], duration=int(1000 / a.fps * 2), loop=0, optimize=True)
    print("wrote", out, os.path.getsize(out) // 1024, "kB")
    flat.close(), sim.close()


if __name__ == "__main__":
    main()
