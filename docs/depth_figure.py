"""Draws docs/depth.png: the test chart as a ground seen from a low camera, flat against depth.

Panels: the chart; frame 0 with every pixel at L (the flat scene, spherical geometry);
frame 0 with the ranges of a ground plane (the bottom row sees the ground at 0.1 L, the top
row lies just beyond L); the range map (log scale, dark =
near). fig10, tilt only, same seed: the flat and the depth frame share the noise, so the
far rows agree and the near rows shimmer less (sigma falls with range). There is no
photograph in the repository; the chart stands in for one.

Usage: python docs/depth_figure.py [--size 320]
"""

import argparse
import math
import os

import numpy as np

import turb
from turb.chart import test_chart
from turb.io.images import write_image


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=320)
    a = ap.parse_args()
    n = a.size
    p = turb.preset("fig10")
    img = test_chart(n, n)
    half = 0.5 * (n - 1) * p.pixel_pitch / p.focal_length
    h = 0.99 * 2 * half / (1 / (0.1 * p.distance) - 1 / p.distance)  # bottom row 0.1 L, top just beyond L
    tilt = math.asin(h / (0.1 * p.distance)) - half
    depth = turb.ground_plane_depth((n, n), p.focal_length, p.pixel_pitch, h, tilt, sky=1e9)
    ctx = turb.Context()
    flat = turb.Simulator(p, (n, n), context=ctx, geometry="spherical", blur="none", seed=4)
    sim = turb.Simulator(p, (n, n), context=ctx, depth=depth, seed=4)
    print(sim.plan_report()[:400])
    print(f"ranges {depth.min():.0f}..{min(depth.max(), p.distance):.0f} m; sigma {sim._model.sigma(depth.min()):.2f} "
          f"px nearest, {p.sigma_px:.2f} px at L; depth_error {sim.depth_error:.3g}")
    r = np.log(np.minimum(depth, p.distance))
    grey = ((r - r.min()) / (r.max() - r.min()))[:, :, None].repeat(3, axis=2).astype(np.float32)
    gap = np.ones((n, 6, 3), np.float32)
    row = np.concatenate([img, gap, flat.render(img, 0), gap, sim.render(img, 0), gap, grey], axis=1)
    out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "depth.png")
    print("wrote", write_image(out, row))


if __name__ == "__main__":
    main()
