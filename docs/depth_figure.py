"""Draws docs/depth.png: a photograph on a ground plane seen from a low camera, flat against depth.

The photograph is scikit-image's ``data.rocket()`` (the DSCOVR launch on Falcon 9 at Cape
Canaveral, taken by SpaceX and released into the public domain), downscaled to --width.
Its depth is a model, not measured: the ranges of a flat ground (turb.ground_plane_depth)
seen by a camera at height h, tilted so that the bottom row sees the ground at 0.1 L and the
horizon falls on the photograph's own horizon row (--horizon, a fraction of the height);
pixels above it get the sky's 1e9 m (beyond the turbulent path: the field at L).

The lower half of the photograph is kept (--top), where the ground is. Panels, 2 x 2: top
left the photograph; top right frame 0 with every pixel at L (the flat scene, spherical
geometry); bottom left the range map (log scale, dark = near, white = beyond L); bottom right
frame 0 with the ranges of the ground plane at the default depth settings (range planes drawn
jointly, their number from depth_tolerance). fig10, tilt only, one seed. The clip with wind over the
same scene: docs/depth_flow_figure.py.

Usage: python docs/depth_figure.py [--width 320] [--top 0.5] [--horizon 0.88]   (needs scikit-image)
"""

import argparse
import math
import os

import numpy as np

import turb
from turb.io.images import write_image


def photograph(width, top):
    """skimage.data.rocket() from row ``top`` (a fraction of its height) down, as float32 RGB
    in [0, 1], resized to ``width`` (Lanczos)."""
    from PIL import Image
    from skimage import data
    a = data.rocket()
    a = a[int(round(top * a.shape[0])):]
    h = round(a.shape[0] * width / a.shape[1])
    im = Image.fromarray(a).resize((width, h), Image.Resampling.LANCZOS)
    return np.asarray(im, dtype=np.float32) / 255.0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--top", type=float, default=0.5, help="first row kept / height of the photograph")
    ap.add_argument("--horizon", type=float, default=0.88, help="horizon row / height of the photograph")
    a = ap.parse_args()
    img = photograph(a.width, a.top)
    n, m = img.shape[:2]
    horizon = (a.horizon - a.top) / (1 - a.top)  # in the kept rows
    p = turb.preset("fig10")
    ang = lambda row: math.atan((row - 0.5 * (n - 1)) * p.pixel_pitch / p.focal_length)  # below the axis
    # tilt puts the horizon (zero depression) at the horizon row; h puts the bottom row at 0.1 L
    tilt = -ang(horizon * (n - 1))
    h = 0.1 * p.distance * math.sin(tilt + ang(n - 1))
    depth = turb.ground_plane_depth((n, m), p.focal_length, p.pixel_pitch, h, tilt, sky=1e9)
    ctx = turb.Context()
    flat = turb.Simulator(p, (n, m), context=ctx, geometry="spherical", blur="none", seed=4)
    sim = turb.Simulator(p, (n, m), context=ctx, depth=depth, seed=4)
    ground = depth[depth < 1e9]
    print(f"{m}x{n} px; camera height {h:.2f} m, tilt {tilt * 1e3:.3f} mrad; ground {ground.min():.0f} m at the "
          f"bottom row to {ground.max():.0f} m at the horizon; sky 1e9 m")
    print(f"{len(sim.planes)} planes at {', '.join(f'{r:.0f}' for r in sim.planes)} m ({sim.depth_noise}); "
          f"interpolation error {sim.depth_interpolation_error:.3g}, against the physics {sim.depth_error:.3g}; "
          f"sigma {sim._model.sigma(ground.min()):.2f} px at the bottom row, {p.sigma_px:.2f} px at L")
    r = np.log(np.minimum(depth, p.distance))
    grey = ((r - r.min()) / (r.max() - r.min()))[:, :, None].repeat(3, axis=2).astype(np.float32)
    gap = np.ones((n, 4, 3), np.float32)
    top = np.concatenate([img, gap, flat.render(img, 0)], axis=1)
    bottom = np.concatenate([grey, gap, sim.render(img, 0)], axis=1)
    row = np.concatenate([top, np.ones((4, top.shape[1], 3), np.float32), bottom], axis=0)
    out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "depth.png")
    print("wrote", write_image(out, np.clip(row, 0, 1)))
    flat.close(), sim.close()


if __name__ == "__main__":
    main()
