"""The layered reference's fig10 sharpness statistics that tests/python/test_blur_field.py holds the breathing
field to (docs/blur.md "The breathing field", "Checking the comparison first"), recomputed from their seeds.

Space: pixel-wide sources of 2 x 2 sub-pixel directions along a row, 20 realisations x 17 px (seed 11, the
earlier bench sample) and 30 x 25 px (seeds 101, 102); 4 x 4 directions, 24 x 15 px (seed 301). Printed: the
pooled-mean correlation (layered_pupil.corr_vs_separation) at 1 / 2 / 4 / 8 px and the CV, per sample, for all
80 2 x 2 realisations on 17 px rows, with a per-realisation mean removed (the estimator neither side uses),
the 2 x 2 average of the 4 x 4 run's directions 0.5 px apart, and the point sources' correlation.
Time: one frame later at 0.25 m/s, 30 frames/s, 9 sources 3 px apart, seeds 31 (6 realisations), 201 (16), 51
and 52 (30 each); under a profile reversing from 0.25 m/s at the camera to -0.25 m/s at the object (51, 52); and
1 to 4 frames later at 0.25 m/s, seeds 61..66 (30 each).

    OMP_NUM_THREADS=1 nice -n 10 python bench/blur_field_reference.py [--quick]

About 19 min of one core on the 2-core AMD EPYC (numpy; --quick: 2 realisations per sample, numbers
meaningless, to check that it runs). Monte Carlo errors are jackknife over realisations."""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
from reference import blur_layered_measure as bm  # noqa: E402
from reference import layered_pupil as lp  # noqa: E402

SEPS = [1, 2, 4, 8]


def row_sharpness(sc, n, realisations, seed, n_sub):
    """(pixel sharpness (R, n), point sharpness (R, n, n_sub^2)) along a row of n pixel-wide sources."""
    rng = np.random.default_rng(seed)
    rad = lp.sharpness_radius(sc)
    pix = np.stack([np.arange(n) - n // 2, np.zeros(n)], 1).astype(float)
    s = lp.sub_offsets(n_sub)
    sx, sy = np.meshgrid(s, s)
    sub = np.stack([sx.ravel(), sy.ravel()], 1)
    S, P = [], []
    for _ in range(realisations):
        ph = lp.pupil_phases(sc, (pix[:, None, :] + sub[None]).reshape(-1, 2), rng)[0]
        Ipx, pts = [], []
        for i in range(n):
            Is = [lp.os_psf(sc, ph[i * len(sub) + q], sub[q]) for q in range(len(sub))]
            pts.append([lp.pixel_psf_from_os(sc, I) for I in Is])
            Ipx.append(lp.pixel_psf_from_os(sc, sum(Is) / len(Is)))
        S.append(lp.sharpness(np.array(Ipx), rad))
        P.append(lp.sharpness(np.array(pts), rad))
    return np.array(S), np.array(P)


def show(name, S):
    c, e = lp.jackknife(lambda s: lp.corr_vs_separation(s, SEPS), S)
    cv, cve = lp.jackknife(lambda s: np.array([s.std() / s.mean()]), S.reshape(len(S), -1))
    print(f"{name:44s} " + " ".join(f"{x:.3f}+-{y:.3f}" for x, y in zip(c, e)) + f"   CV {cv[0]:.4f}+-{cve[0]:.4f}")


def per_realisation_mean(S):
    S = S - S.mean(1, keepdims=True)
    return np.array([np.mean(S[:, :-d] * S[:, d:]) for d in SEPS]) / S.var()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    q = (lambda r: 2) if a.quick else (lambda r: r)
    sc = lp.fig10_scene()
    t0 = time.time()
    print(f"fig10 reference ({sc.n_layers} layers, pupil {sc.B} samples); correlation at {SEPS} px")
    old = bm.reference_sharpness(sc, 17, q(20), seed=11)[:, 0]
    show("2x2, seed 11, 20 x 17 px", old)
    new = []
    for seed in (101, 102):
        S, P = row_sharpness(sc, 25, q(30), seed, 2)
        show(f"2x2, seed {seed}, 30 x 25 px", S)
        new.append((S, P))
    S60 = np.concatenate([s for s, _ in new])
    show("2x2, seeds 101 + 102, 60 x 25 px", S60)
    c, e = lp.jackknife(per_realisation_mean, S60)
    print(f"{'  the same, per-realisation mean removed':44s} " + " ".join(f"{x:.3f}+-{y:.3f}" for x, y in zip(c, e)))
    show("2x2, all 80 on 17 px rows", np.concatenate([old, S60[:, 4:21]]))
    P60 = np.concatenate([p for _, p in new])  # (R, n, 4): sub-directions (-1/4, -1/4), (1/4, -1/4), ...
    rows = np.stack([P60[:, :, 0:2].reshape(len(P60), -1), P60[:, :, 2:4].reshape(len(P60), -1)], 1)
    c, e = lp.jackknife(lambda s: lp.corr_vs_separation(s, [1, 2, 4, 8]), rows)
    print("point sources at 0.5 / 1 / 2 / 4 px: " + " ".join(f"{x:.3f}+-{y:.3f}" for x, y in zip(c, e)))
    S4, P4 = row_sharpness(sc, 15, q(24), 301, 4)
    show("4x4, seed 301, 24 x 15 px", S4)
    g = P4.reshape(len(P4), 15, 4, 4)
    show("  2x2 of its directions 0.5 px apart", g[:, :, [0, 2]][:, :, :, [0, 2]].mean((2, 3)))
    shifts = np.array([[0.0, 0.0], [0.25 / 30, 0.0]])
    samples = ((31, 6), (201, 16), (51, 30), (52, 30))
    T = [bm.reference_sharpness(sc, 9, q(r), seed=s, shifts_m=shifts, step=3) for s, r in samples]
    for (s, _), St in zip(samples, T):
        c, e = lp.jackknife(lp.corr_vs_frame, St)
        print(f"one frame later, 0.25 m/s, seed {s}: {c[1]:.3f}+-{e[1]:.3f}")
    c, e = lp.jackknife(lp.corr_vs_frame, np.concatenate(T))
    print(f"one frame later, all {sum(r for _, r in samples)}: {c[1]:.3f}+-{e[1]:.3f}")
    # the reversing profile of test_blur_field.py (0.25 m/s at the camera, -0.25 at the object)
    rev = lp.profile_shifts(sc, np.array([[0.0, 0.25, 0.0], [1.0, -0.25, 0.0]]), 1 / 30, [0, 1])
    R = np.concatenate([bm.reference_sharpness(sc, 9, q(30), seed=s, shifts_m=rev, step=3) for s in (51, 52)])
    c, e = lp.jackknife(lp.corr_vs_frame, R)
    print(f"one frame later, reversing profile, seeds 51 + 52: {c[1]:.3f}+-{e[1]:.3f}   ({time.time() - t0:.0f} s)")
    # 1..4 frames later at 0.25 m/s (REF_LAGS of test_blur_field.py): seeds 61..66, 30 realisations each
    lags = np.array([[k * 0.25 / 30, 0.0] for k in range(5)])
    L = np.concatenate([bm.reference_sharpness(sc, 9, q(30), seed=s, shifts_m=lags, step=3) for s in range(61, 67)])
    c, e = lp.jackknife(lp.corr_vs_frame, L)
    print("1 / 2 / 3 / 4 frames later, 0.25 m/s, seeds 61..66: "
          + " ".join(f"{x:.3f}+-{y:.3f}" for x, y in zip(c[1:], e[1:])) + f"   ({time.time() - t0:.0f} s)")


if __name__ == "__main__":
    main()
