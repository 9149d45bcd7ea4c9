"""docs/exposure.png: one scene at exposures 0, 5, 20 and 40 ms.

fig10, the test chart at 256^2, wind 1 m/s across the path (4 layers, 26.5 to 5.1 px per
frame at 30 frames/s), tilt only, the same seed and frame: the longer the exposure, the
more the moving tilt smears the frame towards the long exposure.

    python3 docs/exposure_figure.py [-o docs/exposure.png]
"""
import argparse
import os

import numpy as np

import turb
from turb.chart import test_chart
from turb.io.images import write_image

EXPOSURES = (0.0, 0.005, 0.02, 0.04)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "exposure.png"))
    ap.add_argument("--size", type=int, default=256)
    a = ap.parse_args()
    n = a.size
    img = np.ascontiguousarray(test_chart(n, n), dtype=np.float32)
    p = turb.preset("fig10")
    panels = []
    for e in EXPOSURES:
        with turb.Simulator(p, (n, n), seed=3, blur="none", wind=(1.0, 0.0), frame_rate=30.0, layers=4,
                            exposure=e, measure_error=False, geometry="paper") as s:
            panels.append(s.render(img, 10))
            print(f"exposure {1e3 * e:g} ms: {max(1, s.exposure_subframes)} sub-frames")
    gap = np.ones((n, 6, img.shape[2]), np.float32)
    row = np.concatenate([x for f in panels for x in (f, gap)][:-1], axis=1)
    print("wrote", write_image(a.out, np.clip(row, 0, 1)))


if __name__ == "__main__":
    main()
