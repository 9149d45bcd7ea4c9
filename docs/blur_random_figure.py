"""Draws docs/blur_random.png: point sources and a photograph under fig10, blur "mean" against
blur "random" over consecutive frames, without wind and under a 0.25 m/s crosswind at 30 frames/s.

Columns: mean (frame 0); random without wind, frames 0 and 1; random with wind, frames 0, 1, 2.
Top row: a lattice of one-pixel point sources 16 px apart, each panel scaled to its own maximum and
shown with gamma 1/2 so that the PSFs' wings show. Bottom row: a crop of scikit-image's ``data.rocket()``
(the launch tower's lattice, the rocket and the pad's lamps; the DSCOVR launch, SpaceX, public domain), linear.

Without wind the random PSFs of consecutive frames are independent draws; with wind the blur's layer
screens move with the tilt's frozen-flow layers (docs/blur.md, "With wind"), so the PSFs drift from
frame to frame instead of flickering. The mean blur is the frame average of the random one.

Usage: python docs/blur_random_figure.py [--size 160]   (needs scikit-image for the photograph)
"""

import argparse
import os

import numpy as np

import turb
from turb.io.images import write_image


def photograph(n):
    from skimage import data

    a = data.rocket().astype(np.float32) / 255.0
    y0, x0 = min(230, a.shape[0] - n), min(170, a.shape[1] - n)  # the tower's lattice, the rocket, the lamps
    return np.ascontiguousarray(a[y0:y0 + n, x0:x0 + n])


def points(n, step=16):
    img = np.zeros((n, n, 3), np.float32)
    img[step // 2::step, step // 2::step] = 1.0
    return img


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=160)
    a = ap.parse_args()
    n = a.size
    p = turb.preset("fig10")
    ctx = turb.Context()
    scenes = [points(n), photograph(n)]
    mean = turb.Simulator(p, (n, n), context=ctx, blur="mean", seed=7)
    still = turb.Simulator(p, (n, n), context=ctx, blur="random", seed=7)
    windy = turb.Simulator(p, (n, n), context=ctx, blur="random", seed=7, wind=(0.25, 0.0), frame_rate=30.0)
    print(f"fig10: D/r0 {p.d_over_r0:.3g}, sigma {p.sigma_px:.3g} px, theta0 {p.isoplanatic_angle_px:.3g} px; "
          f"random layout {still.blur_info['random']['layout']} / {windy.blur_info['random']['layout']}")
    rows = []
    for k, img in enumerate(scenes):
        panels = [mean.render(img, 0), still.render(img, 0), still.render(img, 1)]
        panels += [windy.render(img, t) for t in range(3)]
        if k == 0:
            panels = [np.sqrt(np.clip(q, 0, None) / max(float(q.max()), 1e-12)) for q in panels]
        gap = np.ones((n, 4, 3), np.float32)
        row = []
        for q in panels:
            row += [np.clip(q, 0, 1).astype(np.float32), gap]
        rows.append(np.concatenate(row[:-1], axis=1))
        rows.append(np.ones((4, rows[-1].shape[1], 3), np.float32))
    for s in (mean, still, windy):
        s.close()
    out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "blur_random.png")
    print("wrote", write_image(out, np.concatenate(rows[:-1], axis=0)))


if __name__ == "__main__":
    main()
