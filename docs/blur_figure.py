"""Draws docs/blur_before_after.png: the test chart, tilt only, and tilt + blur "auto",
for the fig10 scene and a weak-turbulence scene (Cn^2 = 1e-15, L = 500 m).

Usage: python docs/blur_figure.py [--size 320]
"""

import argparse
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
    img = test_chart(n, n)
    ctx = turb.Context()
    rows = []
    for p in (turb.preset("fig10"), turb.preset("fig10").replace(cn2=1e-15, distance=500)):
        tilt = turb.Simulator(p, (n, n), context=ctx, blur="none", seed=4, geometry="paper").render(img, 0)
        sim = turb.Simulator(p, (n, n), context=ctx, blur="auto", seed=4, geometry="paper")
        auto = sim.render(img, 0)
        print(f"D/r0 {p.d_over_r0:.3g}, lambda/r0 {p.lambda_over_r0_px:.3g} px, sigma {p.sigma_px:.3g} px, "
              f"theta0 {p.isoplanatic_angle_px:.3g} px: blur {sim.blur}")
        gap = np.ones((n, 6, 3), np.float32)
        rows.append(np.concatenate([img, gap, tilt, gap, auto], axis=1))
        rows.append(np.ones((6, rows[-1].shape[1], 3), np.float32))
    out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "blur_before_after.png")
    print("wrote", write_image(out, np.concatenate(rows[:-1], axis=0)))


if __name__ == "__main__":
    main()
