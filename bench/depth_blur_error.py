"""The error of blending the mean blur of range planes per pixel, against the exact OTF.

For a preset, ranges [lo, hi] and P geometric planes, a pixel at range R between planes a
and b gets the blend (1 - t) T(R_a) + t T(R_b) of the planes' mean short-exposure OTFs
(turb.mtf kind "short" of the scene moved to each range; docs/depth.md, "Blur with depth").
This prints max over the pixel band (|nu_x|, |nu_y| <= 1/2) and over 48 ranges inside each
interval of |T_blend(R) - T(R)| for three weightings:

- linear in log R (the tilt's interpolation variable, docs/depth.md "Rendering");
- linear in R (both exponents of T grow like R for a constant Cn^2);
- minimax over the band (turb.depth_blur.WeightTable: what the renderer uses, with its
  table of BLUR_NODES ranges per interval).

With --near, the interval [0, lo] to the diffraction-only plane R = 0 is included.

Run: python bench/depth_blur_error.py [--preset fig10] [--lo 200] [--hi 2000] [--planes 2 3 5]
"""

import argparse
import time

import numpy as np

import turb
from turb import depth_blur as db


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="fig10")
    ap.add_argument("--lo", type=float, default=200.0)
    ap.add_argument("--hi", type=float, default=None, help="default: the preset's distance L")
    ap.add_argument("--planes", type=int, nargs="+", default=[2, 3, 5])
    ap.add_argument("--near", action="store_true", help="add the plane R = 0 (diffraction only)")
    a = ap.parse_args()
    p = turb.preset(a.preset)
    hi = a.hi if a.hi is not None else p.distance
    print(f"{a.preset}: ranges {a.lo:g}-{hi:g} m (L = {p.distance:g} m){', with R = 0' if a.near else ''}; "
          f"max |T_blend - T| over the pixel band and 48 ranges per interval")
    print("| planes | linear in log R | linear in R | minimax (the renderer) | worst range [m] |")
    print("|---|---|---|---|---|")
    for P in a.planes:
        t0 = time.perf_counter()
        R = np.geomspace(a.lo, hi, P)
        ranges = np.concatenate([[0.0], R]) if a.near else R
        table = db.WeightTable(p, ranges)
        T = [db.otf(p, r) for r in ranges]
        worst = {"log": 0.0, "lin": 0.0}
        for i in range(len(ranges) - 1):
            ra, rb = ranges[i], ranges[i + 1]
            for r in np.linspace(ra, rb, 50)[1:-1]:
                exact = db.otf(p, r)
                s_lin = (r - ra) / (rb - ra)
                s_log = s_lin if ra == 0 else np.log(r / ra) / np.log(rb / ra)
                for k, s in (("log", s_log), ("lin", s_lin)):
                    worst[k] = max(worst[k], float(np.max(np.abs((1 - s) * T[i] + s * T[i + 1] - exact))))
        lsq, at = db.otf_interpolation_error(table)
        print(f"| {P} | {worst['log']:.3g} | {worst['lin']:.3g} | {lsq:.3g} | {at:.4g} |  "
              f"({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
