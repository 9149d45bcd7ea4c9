"""How fast the sharpness of short-exposure PSFs decorrelates, per scene, from the layered
reference (tests/reference/layered_pupil.py), next to libturb's blur="random" measured the
same way: the scale in space (px) and in time (frozen flow) that a random-blur planner must hit.

Sharpness: a pixel-wide source's PSF energy within exp(-|u - c|^2 / 2R^2), R = lambda/(2 r0),
of its centroid. Prints, per scene: the spread (coefficient of variation over the field and
the realisations), the correlation against separation 0-32 px, the separation where it falls
to 1/2, the correlation against the frozen-flow displacement v dt (every layer moving by the
same v), the displacement where it falls to 1/2 and the time that is at 0.5 m/s, and the
library's values (independent patch PSFs: correlation against frame lag with wind).

    nice -n 10 python bench/bench_blur_layered.py [--quick] [--scenes fig10,long_focal]

Monte Carlo errors are jackknife over independent realisations. Not a timing benchmark; the
wall time of the reference per PSF is printed for orientation."""

import argparse
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
from reference import blur_layered_measure as bm  # noqa: E402
from reference import layered_pupil as lp  # noqa: E402

SEPS = [0, 1, 2, 3, 4, 6, 8, 12, 16, 24, 32]


def scene_of(name):
    if name == "long_focal":
        return lp.long_focal_scene()
    import turb
    p = turb.preset(name)
    lam_r0_px = p.wavelength / p.r0 * p.focal_length / p.pixel_pitch
    M = 64 if lam_r0_px > 6 else 32
    nu_c = p.aperture * p.pixel_pitch / (p.wavelength * p.focal_length)
    os_ = max(2, math.ceil(2.05 * nu_c))
    return lp.Scene(wavelength=p.wavelength, aperture=p.aperture, focal_length=p.focal_length,
                    pixel_pitch=p.pixel_pitch, distance=p.distance, cn2=p.cn2, oversample=os_, fft=os_ * M)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", default="fig10,fig11,fig12,long_focal")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    import turb
    ctx = turb.Context()
    print(f"library device: {ctx.device_name}; the reference runs in numpy on the host")
    for name in a.scenes.split(","):
        sc = scene_of(name)
        px = sc.px_angle
        lam_r0 = sc.wavelength / sc.r0 / px
        f_theta_d = sc.aperture / sc.distance / px
        wide = f_theta_d > 8
        npix = 49 if wide else 17
        seps = [s for s in SEPS if s < npix - 4]
        R_sp = (12 if a.quick else 40) if wide else (6 if a.quick else 20)
        print(f"\n== {name}: D/r0 {sc.aperture / sc.r0:.2f}, lambda/r0 {lam_r0:.2f} px, f theta_D {f_theta_d:.2f} px,"
              f" theta0 {sc.theta0 / px:.3f} px, R {lp.sharpness_radius(sc):.2f} px, pupil {sc.B} samples,"
              f" dx {sc.dx * 1e3:.3f} mm, PSF {sc.M} px at 1/{sc.oversample} px, {sc.n_layers} layers")
        t0 = time.time()
        S = bm.reference_sharpness(sc, npix, R_sp, seed=11)[:, 0]  # (R, n)
        dt = time.time() - t0
        c, e = lp.jackknife(lambda s: lp.corr_vs_separation(s, seps), S)
        cv, cve = lp.jackknife(lambda s: s.std() / s.mean(), S)
        print(f"reference: {R_sp} realisations x {npix} px, {dt / (R_sp * npix * 4):.3f} s per sub-pixel PSF")
        within = np.mean(S.std(1)) / S.mean()
        print(f"  sharpness mean {S.mean():.4f}, CV {cv:.4f} +- {cve:.4f} (within a frame {within:.4f})")
        print("  corr vs separation [px]: " + ", ".join(f"{d}: {x:.3f}+-{y:.3f}" for d, x, y in zip(seps, c, e)))
        print(f"  half-correlation length {bm.half_length(c, np.array(seps, float)):.2f} px")
        shape = (64, max(96, npix + 40))
        Sl = bm.library_sharpness(sc, shape, npix, range(R_sp * 2), seed=5, context=ctx)
        cl, el = lp.jackknife(lambda s: lp.corr_vs_separation(s, seps), Sl)
        cvl, cvle = lp.jackknife(lambda s: s.std() / s.mean(), Sl)
        print(f"library blur=random: {R_sp * 2} frames, sharpness mean {Sl.mean():.4f}, CV {cvl:.4f} +- {cvle:.4f}")
        print("  corr vs separation [px]: " + ", ".join(f"{d}: {x:.3f}+-{y:.3f}" for d, x, y in zip(seps, cl, el)))
        print(f"  half-correlation length {bm.half_length(cl, np.array(seps, float)):.2f} px")
        # time: frozen flow, every layer moving by the same displacement
        frame = 0.5 / 30  # m per frame at 0.5 m/s, 30 frames/s
        disp = np.array([0, 1 / 16, 1 / 8, 1 / 4, 1 / 2, 1, 2, 3]) * frame
        shifts = np.stack([disp, np.zeros_like(disp)], 1)
        R_t = (6 if a.quick else 16) if wide else (4 if a.quick else 12)
        # sources 2 half-correlation lengths apart (nearly independent), so each adds information
        step = max(1, int(round(2 * bm.half_length(c, np.array(seps, float)))))
        St = bm.reference_sharpness(sc, 9, R_t, seed=23, shifts_m=shifts, step=step)  # (R, F, n)
        ct, et = lp.jackknife(lp.corr_vs_frame, St)
        d_half = bm.half_length(ct, disp)
        print(f"reference, frozen flow ({R_t} realisations x 9 px, {step} px apart): corr vs displacement [mm]: "
              + ", ".join(f"{d * 1e3:.2f}: {x:.3f}+-{y:.3f}" for d, x, y in zip(disp, ct, et)))
        print(f"  half-correlation displacement {d_half * 1e3:.2f} mm = {d_half / 0.5 * 1e3:.2f} ms at 0.5 m/s"
              f" = {d_half / frame:.3f} frames at 30 frames/s")
        cw, ew = bm.library_lag_correlation(sc, (0.5, 0.0), context=ctx)
        print("library, wind (0.5, 0) m/s, 30 frames/s: corr vs frame lag: "
              + ", ".join(f"{i}: {x:.3f}+-{y:.3f}" for i, x, y in zip([0, 1, 2], cw, ew)))


if __name__ == "__main__":
    main()
