"""blur="random" (physical patch PSFs) at the long-focal scene against the layered reference
(tests/reference/layered_pupil.py) at real image sizes: the sharpness correlation against
separation along one row, where the library's patch grid (at most 17 x 17) is 4.85 px apart
(64 x 96) or 16 / 64 px apart (256^2, 1024^2 with wind), or pooled (no wind at 256^2 and up).
The reference row is 1 px apart; its sharpness sampled at the library's spacing and linearly
interpolated (the blend's effect on the physics) is printed too, and the second-order theory's
correlation (no Monte Carlo). docs/blur.md, "What the gap is".

    python bench/blur_layered_sizes.py [--frames 40] [--realisations 200]

Not a timing benchmark; nothing is asserted. Library frames with wind are 16 frames apart
(their sharpness correlation one frame later is ~0.6)."""

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
from reference import blur_layered_measure as bm  # noqa: E402
from reference import layered_pupil as lp  # noqa: E402
from reference import sharpness_theory as st  # noqa: E402

SEPS = [1, 2, 4, 8, 16, 32]


def fmt(c, e):
    return " / ".join(f"{v:.3f}" for v in c) + "  (+- " + " / ".join(f"{v:.3f}" for v in e) + ")"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--realisations", type=int, default=200)
    a = ap.parse_args()
    import turb
    ctx = turb.Context()
    lf = lp.long_focal_scene()
    print(f"library device: {ctx.device_name}; the reference runs in numpy on the host")
    print("long focal (f = 1 m, f/8, 1 km, D/r0 3.07, f theta_D 25 px): sharpness correlation at "
          + " / ".join(map(str, SEPS)) + " px\n")
    ref = np.concatenate([bm.reference_sharpness(lf, 97, 40, seed=100 + c)[:, 0]
                          for c in range((a.realisations + 39) // 40)])
    print(f"reference ({len(ref)} realisations x 97 px): {fmt(*lp.jackknife(lambda s: lp.corr_vs_separation(s, SEPS), ref))}"
          f"; CV {ref.std() / ref.mean():.4f}")
    th = st.sharpness_correlation(lf, SEPS)
    print("second-order theory (tests/reference/sharpness_theory.py, point sources): "
          + " / ".join(f"{v:.3f}" for v in th))
    for sp in (4.85, 16, 64):
        x = np.arange(ref.shape[1])
        nodes = np.unique(np.append(np.round(np.arange(0, x[-1] + 1e-9, sp)).astype(int), x[-1]))
        blended = np.array([np.interp(x, nodes, s[nodes]) for s in ref])
        print(f"  the reference blended at {sp:g} px: {fmt(*lp.jackknife(lambda s: lp.corr_vs_separation(s, SEPS), blended))}")
    for shape, wind in [((64, 96), None), ((256, 256), (0.5, 0.0)), ((1024, 1024), (0.5, 0.0)),
                        ((256, 256), None), ((1024, 1024), None)]:
        n_pix = min(97, shape[1] - 16)
        step = 16 if wind else 1
        S, _, sim = bm.library_sharpness(lf, shape, n_pix, range(0, a.frames * step, step), seed=5, wind=wind,
                                         context=ctx, with_psfs=True)
        r = sim.blur_info["random"]
        layout = r["layout"] + (f", cells {r['cell_spacing']:.1f} px" if r["layout"] == "pooled"
                                else f" {r['patches'][0]}x{r['patches'][1]}, {r['spacing'][1]:.2f} px apart")
        seps = [s for s in SEPS if s < n_pix - 4]
        print(f"library {shape[0]}x{shape[1]}, wind {wind}, {layout} ({len(S)} frames x {n_pix} px): "
              f"{fmt(*lp.jackknife(lambda s: lp.corr_vs_separation(s, seps), S))}; CV {S.std() / S.mean():.4f}")


if __name__ == "__main__":
    main()
