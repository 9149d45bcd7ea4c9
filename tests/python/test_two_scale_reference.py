"""Internal consistency of the two-scale numpy reference (tests/reference/two_scale.py).

* the exact covariance (realised_cov: spectra + spline lag kernels, quadrant of
  lags, all sub-cell phases) equals the covariance of the sampler's own linear map
  for every pixel pair of a small image (dense brute force);
* a Monte Carlo of fields drawn by ``draw`` agrees with it within standard errors,
  including the cyclostationary (phase-dependent) variance of a deliberately coarse
  design;
* every per-cell / per-wave power is PSD and the designed method meets its
  tolerance on a small image.
"""

import numpy as np
import pytest

import turb
from reference import two_scale as ts

# slow (references, subprocesses, property runs): left out by scripts/test.sh --quick
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def fig10():
    return turb.preset("fig10")


def _dense_pixel_cov(b):
    """Covariance matrix (component c, pixel p; component d, pixel q) of the real part
    of draw's complex field, built from the same arrays draw uses: high grid cells,
    coarse grid cells cropped and interpolated, waves on the crop.  Returns
    cov[c, d, p, q] with p, q flattened (y, x) pixel indices."""
    H, W = b["H"], b["W"]
    cov = np.zeros((2, 2, H * W, H * W))
    py, px = np.divmod(np.arange(H * W), W)
    # high part: sum_k P(k) cos(k.(p - q))
    P = b["P_hi"]
    Mhy, Mhx = P.shape[:2]
    ky = ts.fft_freq(Mhy)
    kx = ts.fft_freq(Mhx)
    Ey = np.exp(1j * np.outer(py, ky))        # (HW, Mhy)
    Ex = np.exp(1j * np.outer(px, kx))        # (HW, Mhx)
    # Phi[p, (iy, ix)] = e^{i k.p}
    Phi = (Ey[:, :, None] * Ex[:, None, :]).reshape(H * W, -1)
    comp = {(0, 0): 0, (0, 1): 1, (1, 0): 1, (1, 1): 2}
    for (c, d), a in comp.items():
        cov[c, d] += ((Phi * P[..., a].ravel()[None, :]) @ Phi.conj().T).real
    # low part: node values e^{i k . n s} on the crop, then the spline matrices
    cr = b["crop"]
    s = cr["s"]
    ny_ = cr["n0"] + np.arange(cr["ny"])
    nx_ = cr["n0"] + np.arange(cr["nx"])
    Wy, Wx = b["Wy"], b["Wx"]
    sources = []
    PL = b["P_lo"]
    Nly, Nlx = PL.shape[:2]
    sources.append((ts.fft_freq(Nly, s), ts.fft_freq(Nlx, s), PL))
    if b["wave_P"].size:
        sources.append((b["wave_ky"], b["wave_kx"], b["wave_P"]))
    for (sky, skx, SP) in sources:
        Ay = Wy @ np.exp(1j * np.outer(ny_ * s, sky))   # (H, nky): interpolated y factor
        Ax = Wx @ np.exp(1j * np.outer(nx_ * s, skx))   # (W, nkx)
        Phi = (Ay[py][:, :, None] * Ax[px][:, None, :]).reshape(H * W, -1)
        for (c, d), a in comp.items():
            cov[c, d] += ((Phi * SP[..., a].ravel()[None, :]) @ Phi.conj().T).real
    return cov


def test_exact_covariance_equals_dense_linear_map(fig10):
    H, W = 13, 19
    d = ts.design(fig10, H, W, 1e-3, kc=0.2, s=5)
    b = ts.build(fig10, H, W, d)
    dense = _dense_pixel_cov(b)
    s = b["crop"]["s"]
    C = ts.realised_cov(b, "all")            # (s*s, H, W, 3): phases (b, a), lags vy, vx >= 0
    py, px = np.divmod(np.arange(H * W), W)
    worst = 0.0
    comp = [(0, 0, 0), (0, 1, 1), (1, 1, 2)]
    for p in range(H * W):
        ph = (py[p] % s) * s + (px[p] % s)
        for q in range(H * W):
            vy, vx = py[q] - py[p], px[q] - px[p]
            if vy >= 0 and vx >= 0:
                for (c, dd, a) in comp:
                    worst = max(worst, abs(dense[c, dd, p, q] - C[ph, vy, vx, a]))
    assert worst < 1e-12

    # error() looks at the quadrant only, over all phases: the dense maximum over every
    # pixel pair of the image (all four lag quadrants) must not exceed it.
    e = ts.error(b, keep_map=True)
    r, bp, bq = ts.target_cov(fig10, np.arange(-(H - 1), H), np.arange(-(W - 1), W))
    full = 0.0
    for p in range(H * W):
        for q in range(H * W):
            vy, vx = py[q] - py[p], px[q] - px[p]
            if vy == 0 and vx == 0:
                continue
            Cm = np.array([[dense[0, 0, p, q], dense[0, 1, p, q]], [dense[1, 0, p, q], dense[1, 1, p, q]]])
            u = np.array([vx, vy], float) / np.hypot(vx, vy)
            n = np.array([-u[1], u[0]])
            i, j = vy + H - 1, vx + W - 1
            full = max(full, abs(u @ Cm @ u - bp[i, j]), abs(n @ Cm @ n - bq[i, j]))
    assert full <= e["max_error"] + 1e-12
    assert full > 0.5 * e["max_error"]


def test_all_powers_psd_and_symmetric(fig10):
    d = ts.design(fig10, 40, 56, 1e-3)
    b = ts.build(fig10, 40, 56, d)
    for key in ("P_hi", "P_lo", "wave_P"):
        P = b[key]
        det = P[..., 0] * P[..., 2] - P[..., 1] ** 2
        scale = np.max(P[..., 0] + P[..., 2])
        assert np.all(P[..., 0] >= -1e-15 * scale) and np.all(P[..., 2] >= -1e-15 * scale), key
        assert np.all(det >= -1e-12 * scale**2), key
    # the wave lattice is symmetric under k -> -k (real and imaginary frames independent)
    Pw = b["wave_P"]
    assert np.allclose(Pw, Pw[::-1, ::-1], rtol=1e-12, atol=0)
    assert np.allclose(b["wave_kx"], -b["wave_kx"][::-1])


def _phase_avg_cov(b, Cph, vy, vx):
    """Expected empirical covariance at lag (vy >= 0, vx) averaged over every pixel
    pair in the image, from the per-phase exact covariance Cph[phase, vy, vx + W - 1]."""
    H, W = b["H"], b["W"]
    s = b["crop"]["s"]
    y0 = np.arange(0, H - vy)
    x0 = np.arange(max(0, -vx), min(W, W - vx))
    ph = (y0[:, None] % s) * s + (x0[None, :] % s)
    return Cph[ph.ravel(), vy, vx + W - 1].mean(0)


def test_monte_carlo_matches_exact_covariance(fig10):
    H, W = 24, 40
    d = ts.design(fig10, H, W, 1e-3)
    b = ts.build(fig10, H, W, d)
    rng = np.random.default_rng(1234)
    n = 800
    f = ts.draw(b, rng, n)
    lags = [(0, 0), (0, 1), (0, 3), (0, 11), (0, 29), (1, 0), (5, 0), (17, 0), (4, 7), (13, 21), (23, 2),
            (3, -5), (9, -30)]
    Cph = ts.realised_cov(b, "all", vy=np.arange(H), vx=np.arange(-(W - 1), W))
    z = []
    for (vy, vx) in lags:
        x1 = slice(max(0, -vx), min(W, W - vx))
        x2 = slice(max(0, vx), min(W, W + vx))
        a = f[:, : H - vy, x1, :]
        c = f[:, vy:, x2, :]
        est = np.stack([(a[..., 0] * c[..., 0]).mean((1, 2)),
                        0.5 * ((a[..., 0] * c[..., 1]).mean((1, 2)) + (a[..., 1] * c[..., 0]).mean((1, 2))),
                        (a[..., 1] * c[..., 1]).mean((1, 2))], -1)
        m, se = est.mean(0), est.std(0, ddof=1) / np.sqrt(n)
        ex = _phase_avg_cov(b, Cph, vy, vx)
        z.extend(((m - ex) / se).tolist())
    z = np.array(z)
    assert np.max(np.abs(z)) < 4.5, z
    assert abs(np.mean(z)) < 1.0 and np.mean(z**2) < 2.0, z    # no systematic offset

    # the two frames of one transform (real and imaginary parts) are uncorrelated
    A, B = f[0::2], f[1::2]
    zc = []
    for (vy, vx) in [(0, 0), (0, 7), (5, 0), (11, 19)]:
        for ca in range(2):
            for cb in range(2):
                est = (A[:, : H - vy, : W - vx, ca] * B[:, vy:, vx:, cb]).mean((1, 2))
                zc.append(est.mean() / (est.std(ddof=1) / np.sqrt(len(est))))
    assert np.max(np.abs(zc)) < 4.5, zc


def test_monte_carlo_sees_the_cyclostationary_variance(fig10):
    """A coarse design (kc = 1 rad/px, s = 4 px: kc s = 4, far beyond the usual 1.4)
    whose spline images make the variance vary by ~2 % with the pixel phase: the
    per-phase sample variance follows realised_cov."""
    H, W = 48, 48
    d = ts.design(fig10, H, W, 1e-3, kc=1.0, s=4, beta=0.7)
    b = ts.build(fig10, H, W, d)
    s = b["crop"]["s"]
    C0 = ts.realised_cov(b, "all", vy=[0], vx=[0])[:, 0, 0, :]      # (s*s, 3)
    pred = C0[:, 0].reshape(s, s).mean(0)                   # xx variance vs x phase
    assert pred.max() - pred.min() > 0.015
    rng = np.random.default_rng(99)
    n = 600
    f = ts.draw(b, rng, n)
    ph = np.arange(W) % s
    est = np.stack([(f[:, :, ph == a, 0] ** 2).mean((1, 2)) for a in range(s)], -1)   # (n, s)
    # the pattern (deviation from the mean over phases), per field: the long-range
    # part of the noise is common to all phases and cancels
    dev = est - est.mean(1, keepdims=True)
    dm, se = dev.mean(0), dev.std(0, ddof=1) / np.sqrt(n)
    dp = pred - pred.mean()
    assert np.max(np.abs(dm - dp) / se) < 4.5, (dm, dp, se)
    assert np.max(np.abs(dp)) > 4 * np.max(se)               # the test can see the pattern


def test_design_meets_tolerance_small_image(fig10):
    d = ts.design(fig10, 96, 96, 1e-3)
    b = ts.build(fig10, 96, 96, d)
    e = ts.error(b)
    assert e["max_error"] < 1e-3 and e["variance_error"] < 1e-3, e
    # the moment-corrected wave lattice carries the k -> 0 part: without it the error
    # at this size is an order of magnitude larger
    c = ts.cost(d, 96, 96)
    assert c["fft_points"] < 1.2


def test_high_part_wrap_is_the_only_high_error(fig10):
    """Centre-sampled high grid: its realised covariance is the periodised continuous
    one, so doubling M_hi leaves only the tiny far wrap."""
    d = ts.design(fig10, 64, 64, 1e-3, hi_margin=400)
    b = ts.build(fig10, 64, 64, d)
    q = ts.error_parts(b, fig10, offsets=[(0, 0)])
    assert q["hi"] < 2e-5
