"""A measured design for per-pixel random PSFs at the long-focal scene (docs/blur.md, "What the gap
is"): how much of a pixel's short-exposure PSF its low-order Zernike coefficients carry, and whether
a fixed PSF basis with coefficients polynomial in them can render it. Everything runs on the layered
reference's own phases (tests/reference/layered_pupil.py, 12 segments, pixel-wide sources of 2 x 2
directions); nothing calls the library.

1. Truncation: each direction's pupil phase is replaced by its least-squares fit on Zernike modes
   1..N (Noll's order; piston and tilt included, the centroid removes the tilt), and the sharpness
   statistics of the truncated PSFs are compared with the full phase's on the same draws.
2. Map: coefficients a_4..a_N of independent directions; PSF(a) exactly by FFT; a basis of the
   training PSFs' principal components; beta(a) by least squares on the monomials of a up to a
   degree; on held-out draws, the PSF's l1 error (the PSF sums to 1) and the sharpness error.

    python bench/blur_zernike_design.py [--realisations 40] [--draws 250]

Not a timing benchmark; nothing is asserted. About 2 min of one core."""

import argparse
import itertools
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
from reference import layered_pupil as lp  # noqa: E402

SEPS = [1, 2, 4, 8, 16, 24]


def noll_nm(j):
    """Radial order n and azimuthal m of Noll's index j >= 1 (Noll 1976: even j cos, odd j sin)."""
    n = 0
    while (n + 1) * (n + 2) // 2 < j:
        n += 1
    k = j - n * (n + 1) // 2 - 1  # position within order n: |m| ascending, each |m| > 0 twice
    m = 2 * ((k + 1) // 2) if n % 2 == 0 else 2 * (k // 2) + 1
    return n, (m if j % 2 == 0 or m == 0 else -m)


def zernike(n, m, r, t):
    R = sum((-1) ** s * math.factorial(n - s)
            / (math.factorial(s) * math.factorial((n + abs(m)) // 2 - s) * math.factorial((n - abs(m)) // 2 - s))
            * r ** (n - 2 * s) for s in range((n - abs(m)) // 2 + 1))
    return R * (np.cos(m * t) if m > 0 else np.sin(-m * t) if m < 0 else 1.0)


def modes(sc, N):
    """(pupil mask, (pupil samples, N) Zernike modes 1..N on the reference's pupil grid)."""
    X, Y = sc.xy
    r, t = np.hypot(X, Y) / (sc.aperture / 2), np.arctan2(Y, X)
    P = sc.pupil > 0
    return P, np.stack([zernike(*noll_nm(j), r, t)[P] for j in range(1, N + 1)], 1)


def fit(ph, P, Z):
    """Least-squares Zernike coefficients (directions, N) of phases (directions, B, B)."""
    return np.linalg.lstsq(Z, ph[:, P].T, rcond=None)[0].T


def pixel_psfs(sc, ph, sub):
    n = len(ph) // len(sub)
    return np.array([lp.pixel_psf_from_os(sc, sum(lp.os_psf(sc, ph[i * len(sub) + q], sub[q])
                                                  for q in range(len(sub))) / len(sub)) for i in range(n)])


def truncation(sc, realisations, Ns, n_px=49):
    s = lp.sub_offsets(2)
    sx, sy = np.meshgrid(s, s)
    sub = np.stack([sx.ravel(), sy.ravel()], 1)
    pix = np.stack([np.arange(n_px) - n_px // 2, np.zeros(n_px)], 1).astype(float)
    dirs = (pix[:, None] + sub[None]).reshape(-1, 2)
    rad = lp.sharpness_radius(sc)
    fits = {N: modes(sc, N) for N in Ns}
    S = {k: [] for k in ["full", *Ns]}
    for seed in range((realisations + 9) // 10):
        rng = np.random.default_rng(1 + seed)
        for _ in range(10):
            ph = lp.pupil_phases(sc, dirs, rng)[0]
            S["full"].append(lp.sharpness(pixel_psfs(sc, ph, sub), rad))
            for N, (P, Z) in fits.items():
                t = np.zeros_like(ph)
                t[:, P] = fit(ph, P, Z) @ Z.T
                S[N].append(lp.sharpness(pixel_psfs(sc, t, sub), rad))
    S = {k: np.array(v) for k, v in S.items()}
    print(f"1. truncation ({len(S['full'])} realisations x {n_px} px, pixel sources): correlation at "
          + " / ".join(map(str, SEPS)) + " px, CV, mean sharpness")
    for k, v in S.items():
        c, e = lp.jackknife(lambda x: lp.corr_vs_separation(x, SEPS), v)
        cv, cve = lp.jackknife(lambda x: np.array([x.std() / x.mean()]), v)
        name = "full phase" if k == "full" else f"Zernike 1..{k}"
        line = (f"  {name:16s} " + " / ".join(f"{x:.3f}" for x in c) + "  (+- " + " / ".join(f"{x:.3f}" for x in e)
                + f")  CV {cv[0]:.4f} +- {cve[0]:.4f}  mean {v.mean():.3f}")
        if k != "full":
            q = S["full"] / v
            line += f"  | full / truncated: CV {q.std() / q.mean():.4f}, its corr at 1 / 4 px " \
                    f"{lp.corr_vs_separation(q, [1])[0]:.2f} / {lp.corr_vs_separation(q, [4])[0]:.2f}"
        print(line)


def monomials(a, deg):
    cols = [np.ones(len(a))]
    for d in range(1, deg + 1):
        cols += [np.prod(a[:, i], 1) for i in itertools.combinations_with_replacement(range(a.shape[1]), d)]
    return np.stack(cols, 1)


def basis_map(sc, draws, N=15):
    rng = np.random.default_rng(5)
    P, Z = modes(sc, N)
    dirs = np.stack([np.arange(16) * 80.0 - 600, np.zeros(16)], 1)  # 80 px apart: independent
    A = np.concatenate([fit(lp.pupil_phases(sc, dirs, rng)[0], P, Z) for _ in range(draws)])[:, 3:]
    K = []
    for a in A:
        ph = np.zeros((sc.B, sc.B))
        ph[P] = Z[:, 3:] @ a
        K.append(lp.pixel_psf_from_os(sc, lp.os_psf(sc, ph)))
    K = np.array(K)
    M = K.shape[-1]
    n = int(0.8 * len(K))
    Ktr, Kte = K[:n].reshape(n, -1), K[n:].reshape(len(K) - n, -1)
    mean = Ktr.mean(0)
    Vt = np.linalg.svd(Ktr - mean, full_matrices=False)[2]
    rad = lp.sharpness_radius(sc)
    s_true = lp.sharpness(Kte.reshape(-1, M, M), rad)
    print(f"\n2. map ({len(A)} point-source draws of Zernike 4..{N}, {n} to fit, {len(A) - n} held out; "
          f"rms coefficients {A.std(0).min():.2f}..{A.std(0).max():.2f} rad; sharpness sd {s_true.std():.4f})")
    for deg in (2, 3):
        Ftr, Fte = monomials(A[:n], deg), monomials(A[n:], deg)
        for r in (16, 32, 64):
            B = Vt[:r]
            W = np.linalg.lstsq(Ftr, (Ktr - mean) @ B.T, rcond=None)[0]
            pred = mean + (Fte @ W) @ B
            proj = mean + ((Kte - mean) @ B.T) @ B
            err = lp.sharpness(pred.reshape(-1, M, M), rad) - s_true
            print(f"  degree {deg} ({Ftr.shape[1]} monomials), rank {r}: PSF l1 {np.abs(pred - Kte).sum(1).mean():.3f} "
                  f"(the basis alone {np.abs(proj - Kte).sum(1).mean():.3f}); sharpness error rms {err.std():.4f}, "
                  f"bias {err.mean():+.4f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--realisations", type=int, default=40)
    ap.add_argument("--draws", type=int, default=250)
    a = ap.parse_args()
    sc = lp.long_focal_scene()
    print("long focal (f = 1 m, f/8, 1 km, D/r0 3.07, f theta_D 25 px), the layered reference in numpy\n")
    truncation(sc, a.realisations, [6, 10, 15, 21])
    basis_map(sc, a.draws)


if __name__ == "__main__":
    main()
