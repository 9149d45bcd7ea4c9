"""Two-scale synthesis of the curl-free distortion field, as a numpy reference.

The field has the spectral matrix S(|k|) k^k^T (``turb.spectrum``, rad/px, unit
variance per component, C(v) = (2 pi)^-2 int S k^k^T e^{ik.v} d^2k).  S ~ 1/k at
k -> 0, so C decays like 1/r and one periodic grid of side M misrepresents the
covariance at lags comparable to M.  The spectrum is split with two smooth
low-passes w (cut kc) and w2 (cut k2 << kc) into three pieces, each drawn on a
uniform periodic lattice whose realised covariance is the periodised continuous
one (Poisson), and added:

    S (1 - w)        "high": pixel grid M_hi = (H + m, W + m), centre samples,
                     2x2 alias fold.  Smooth and zero near k = 0, so its covariance
                     decays fast and only the wrap at distance m matters.
    S w (1 - w2)     "mid":  coarse FFT grid, spacing s px, N_lo cells per axis
                     (period F U px), centre samples.  Smooth, zero near k = 0.
    S w w2           "low":  lattice of period M2 = lo2 U px, |j| <= J2, drawn as
                     direct waves on the coarse crop; singular at k = 0, handled by
                     moment-corrected weights at the origin and its 8 neighbours.

The mid and low pieces are synthesised as coefficients on the coarse nodes (the
cubic B-spline prefilter is folded into their power) and interpolated to pixels
with a cubic B-spline; the result is cyclostationary with period s.

API:
    design(params, H, W, tolerance) -> dict of every parameter (TIERS, cost model)
    build(params, H, W, design)     -> arrays a sampler needs
    draw(built, rng, n)             -> n fields (n, H, W, 2), plain numpy sampler
    realised_cov(built, offsets)    -> EXACT realised covariance (no sampling)
    error(built)                    -> max error over lags and sub-cell positions
    cost(design, H, W)              -> FFT points and per-pixel work

``rule="integrated"`` reproduces the layout measured in NOTES.md (one coarse grid,
cell-integrated weights, 3x3 sub-cell waves for |j| <= 10) for comparison.
docs/two_scale.md gives the derivation, the choices and the measured errors.

Only numpy, scipy and turb (for S, b_par, b_perp) are used.
"""

import math
import time

import numpy as np
import scipy.fft
import scipy.special

import turb

#: Path geometry of the spectrum this reference builds on (docs/geometry.md); the
#: tests set it to match the plan they compare with.
GEOMETRY = "paper"

TWO_PI = 2.0 * np.pi
WORKERS = 2

# ------------------------------------------------------------------ helpers


def smooth_size(n):
    """Smallest n' >= n whose prime factors are 2, 3, 5, 7 (clFFT's sizes)."""
    m = max(int(n), 1)
    while True:
        r = m
        for p in (2, 3, 5, 7):
            while r % p == 0:
                r //= p
        if r == 1:
            return m
        m += 1


def fft_freq(M, d=1.0):
    """Signed angular frequencies of a periodic axis of M points, spacing d px:
    2 pi j / (M d), j = 0, 1, ..., -1 (numpy order; the Nyquist index is negative)."""
    return TWO_PI * np.fft.fftfreq(M) / d


def lag_index(v, M):
    """Index of signed lag v on a periodic axis of length M."""
    return np.mod(v, M)


def step(t, shape):
    """Smooth step 0 -> 1 on t in [0, 1] (0 below, 1 above)."""
    t = np.clip(np.asarray(t, dtype=float), 0.0, 1.0)
    if shape == "cos":                      # raised cosine, C1
        return 0.5 - 0.5 * np.cos(np.pi * t)
    if shape == "quint":                    # 6t^5 - 15t^4 + 10t^3, C2
        return t**3 * (10 - 15 * t + 6 * t * t)
    if shape == "sept":                     # C3 smoothstep
        return t**4 * (35 - 84 * t + 70 * t * t - 20 * t**3)
    if shape.startswith("erf"):             # erf step rescaled to hit 0 and 1 exactly
        a = float(shape[3:])
        return 0.5 + 0.5 * scipy.special.erf(a * (2 * t - 1)) / scipy.special.erf(a)
    if shape == "cinf":                     # exp(-1/t) / (exp(-1/t) + exp(-1/(1-t)))
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
            f = np.where(t > 0, np.exp(-1 / np.maximum(t, 1e-300)), 0.0)
            g = np.where(t < 1, np.exp(-1 / np.maximum(1 - t, 1e-300)), 0.0)
        return f / (f + g)
    raise ValueError(f"unknown step shape {shape!r}")


def lowpass(k, d):
    """w(k): 1 for k <= beta kc, smooth step down to 0 at kc."""
    kc, beta = d["kc"], d["beta"]
    return 1.0 - step((np.asarray(k) - beta * kc) / ((1 - beta) * kc), d["step"])


def spectrum(k, params):
    """S(k) for k >= 0 (k = 0 -> inf is never requested by the code below)."""
    k = np.asarray(k, dtype=float)
    out = np.zeros_like(k)
    m = k > 0
    if np.any(m):
        out[m] = turb.spectrum(k[m], params, geometry=GEOMETRY)
    return out


def bspline3(x):
    """Cubic B-spline beta3(x)."""
    x = np.abs(x)
    return np.where(x < 1, 2 / 3 - x * x + 0.5 * x**3, np.where(x < 2, (2 - x) ** 3 / 6, 0.0))


def spline_weights(t):
    """Cubic B-spline weights of the 4 nodes floor(t)-1 .. floor(t)+2 at coarse
    coordinate t: returns (i0 = floor(t) - 1, w[..., 4])."""
    t = np.asarray(t, dtype=float)
    i = np.floor(t)
    f = t - i
    w = np.stack([(1 - f) ** 3 / 6, (4 - 6 * f * f + 3 * f**3) / 6,
                  (1 + 3 * f + 3 * f * f - 3 * f**3) / 6, f**3 / 6], axis=-1)
    return i.astype(np.int64) - 1, w


def prefilter_gain(theta, kind):
    """Per-axis amplitude gain g(theta) (theta = k s) divided out of the coarse
    coefficients: 'bspline' = (2 + cos theta)/3, the interpolating prefilter (the
    field is exact at the nodes); 'compensated' = sinc^4(theta/2), the spline's own
    transfer (the q = 0 image of every coarse wave has exactly the wanted power)."""
    theta = np.asarray(theta, dtype=float)
    if kind == "bspline":
        return (2 + np.cos(theta)) / 3
    if kind == "compensated":
        return np.sinc(theta / (2 * np.pi)) ** 4
    raise ValueError(f"unknown prefilter {kind!r}")


def sqrt2x2(Pxx, Pxy, Pyy):
    """Symmetric square root of 2x2 PSD matrices (negative det clipped)."""
    s = np.sqrt(np.maximum(Pxx * Pyy - Pxy * Pxy, 0))
    t = np.sqrt(np.maximum(Pxx + Pyy + 2 * s, 0))
    with np.errstate(invalid="ignore", divide="ignore"):
        inv = np.where(t > 0, 1 / np.where(t > 0, t, 1), 0)
    return (Pxx + s) * inv, Pxy * inv, (Pyy + s) * inv


# ----------------------------------------------------- power over rectangles

_GL = {}


def _gl(n):
    if n not in _GL:
        _GL[n] = np.polynomial.legendre.leggauss(n)
    return _GL[n]


def _tensor(f_sk, kx, ky, wt):
    """sum wt * f(k) k^k^T, f_sk(k) = S(k) w(k); arrays (..., q)."""
    k2 = kx * kx + ky * ky
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.where(k2 > 0, wt * f_sk(np.sqrt(k2)) / np.where(k2 > 0, k2, 1), 0.0)
    return np.stack([(g * kx * kx).sum(-1), (g * kx * ky).sum(-1), (g * ky * ky).sum(-1)], -1)


def _rect_cartesian(f_sk, x0, x1, y0, y1, n, sub):
    x, w = _gl(n)
    u = (np.arange(sub)[:, None] + (x[None, :] + 1) / 2).ravel() / sub      # in [0, 1]
    wu = np.tile(w / 2, sub) / sub
    qx = x0[:, None] + (x1 - x0)[:, None] * u[None, :]
    qy = y0[:, None] + (y1 - y0)[:, None] * u[None, :]
    wx = (x1 - x0)[:, None] * wu[None, :]
    wy = (y1 - y0)[:, None] * wu[None, :]
    KX = np.repeat(qx[:, None, :], qy.shape[1], 1).reshape(len(x0), -1)
    KY = np.repeat(qy[:, :, None], qx.shape[1], 2).reshape(len(x0), -1)
    WT = (wy[:, :, None] * wx[:, None, :]).reshape(len(x0), -1)
    return _tensor(f_sk, KX, KY, WT)


def _rect_polar(f_sk, x0, x1, y0, y1, n):
    """Signed decomposition of each rectangle into the 4 triangles (0, c_i, c_i+1);
    in each, polar coordinates: int dphi n n^T int_0^r(phi) S w k dk.  Exact for
    the k = 0 singularity (S k is finite)."""
    x, w = _gl(n)
    cx = np.stack([x0, x1, x1, x0], -1)
    cy = np.stack([y0, y0, y1, y1], -1)
    out = np.zeros((len(x0), 3))
    for e in range(4):
        px, py = cx[:, e], cy[:, e]
        qx, qy = cx[:, (e + 1) % 4], cy[:, (e + 1) % 4]
        cr = px * qy - py * qx
        ok = np.abs(cr) > 1e-300
        phi0 = np.arctan2(py, px)
        dphi = np.arctan2(cr, px * qx + py * qy)
        phi = phi0[:, None] + dphi[:, None] * (x[None, :] + 1) / 2          # (N, n)
        wphi = dphi[:, None] * w[None, :] / 2
        ux, uy = np.cos(phi), np.sin(phi)
        den = ux * (qy - py)[:, None] - uy * (qx - px)[:, None]              # u x (Q - P)
        with np.errstate(invalid="ignore", divide="ignore"):
            r = np.where(ok[:, None], cr[:, None] / np.where(ok[:, None], den, 1), 0.0)
        kr = r[:, :, None] * (x[None, None, :] + 1) / 2                      # (N, n, n)
        G = (f_sk(kr) * kr * w[None, None, :]).sum(-1) * r / 2               # int_0^r S w k dk
        G = np.where(ok[:, None], G, 0.0)
        out[:, 0] += (wphi * G * ux * ux).sum(-1)
        out[:, 1] += (wphi * G * ux * uy).sum(-1)
        out[:, 2] += (wphi * G * uy * uy).sum(-1)
    return out


def rect_power(f_sk, x0, x1, y0, y1, n=8, sub=2, n_polar=24):
    """(2 pi)^-2 int over [x0,x1]x[y0,y1] of f(k) k^k^T d^2k, as (N, 3) = xx, xy, yy.
    Rectangles within one side of the origin use the polar form, others Gauss-
    Legendre n x n on sub x sub pieces."""
    x0, x1, y0, y1 = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (x0, x1, y0, y1))
    side = np.maximum(x1 - x0, y1 - y0)
    dx = np.maximum(0, np.maximum(x0, -x1))
    dy = np.maximum(0, np.maximum(y0, -y1))
    near = np.hypot(dx, dy) < 1.0 * side
    out = np.zeros((len(x0), 3))
    CH = 4096
    idx = np.nonzero(~near)[0]
    for i in range(0, len(idx), CH):
        j = idx[i:i + CH]
        out[j] = _rect_cartesian(f_sk, x0[j], x1[j], y0[j], y1[j], n, sub)
    j = np.nonzero(near)[0]
    if len(j):
        out[j] = _rect_polar(f_sk, x0[j], x1[j], y0[j], y1[j], n_polar)
    return out / TWO_PI**2


# ------------------------------------------------------------------- design

def cost(d, H, W):
    """Costs of a design: FFT grid points relative to one (2H x 2W) grid, and the
    per-frame direct synthesis / interpolation work."""
    Mhy, Mhx = d["M_hi"]
    Nly, Nlx = d["N_lo"]
    ref = 4.0 * H * W
    ny, nx = crop_shape(d, H, W)
    if d.get("rule") == "levels":
        wy, wx = 2 * d["J2"][0] + 1, 2 * d["J2"][1] + 1
    else:
        wy = wx = (2 * d["R_sub"] + 1) * d["ns"] if d["R_sub"] >= 0 else 0
    # separable wave synthesis per component (complex MACs): (wy x wx) -> (ny x wx) -> (ny x nx)
    waves_macs = wy * wx * ny + wx * ny * nx
    return {
        "fft_points_hi": Mhy * Mhx / ref,
        "fft_points_lo": Nly * Nlx / ref,
        "fft_points": (Mhy * Mhx + Nly * Nlx) / ref,
        "n_waves": wy * wx,
        "wave_cmacs_per_component": waves_macs,
        "wave_cmacs_per_pixel": 2 * waves_macs / (H * W),          # both components
        "spline_taps_per_pixel": 16,                               # direct; ~4 + 4 separably
        "crop": (ny, nx),
    }


def crop_shape(d, H, W):
    s = d["s"]
    return (H - 1) // s + 4, (W - 1) // s + 4


# Calibration of the error sources (docs/two_scale.md, "Choosing the parameters"),
# measured exactly on fig10/11/12 at 256^2 and 1024^2.  Per tolerance tier:
#   step, beta, mc : low-pass w (step shape, flat part beta kc) and the high grid's
#                    wrap margin M_hi - U >= mc / kc
#   theta          : kc * s, the coarse spacing in units of 1/kc (cubic B-spline)
#   F, k2c, lo2    : coarse domain F U, second split k2 = k2c / (F U - U), wave
#                    lattice period lo2 U
TIERS = [
    # tol   low-pass w, high margin       coarse / second split / wave lattice   measured, fig10-12
    #                                                                          at 256^2 and 1024^2
    (3e-3, dict(step="erf1.5", beta=0.35, mc=13.0, theta=1.8, F=3, k2c=40, lo2=8)),    # <= 1.4e-3 (cost 0.41 / 0.32 at 256 / 1024)
    (1e-3, dict(step="erf1.5", beta=0.35, mc=16.0, theta=1.4, F=4, k2c=45, lo2=12)),   # <= 5.3e-4 (0.51 / 0.36)
    (3e-4, dict(step="erf2", beta=0.25, mc=20.0, theta=1.25, F=4, k2c=45, lo2=14)),   # <= 1.9e-4 (0.60 / 0.39)
    (1e-4, dict(step="erf2", beta=0.25, mc=22.0, theta=1.1, F=4, k2c=50, lo2=16)),    # <= 8.5e-5 (0.66 / 0.40)
    (5e-5, dict(step="erf2", beta=0.25, mc=28.0, theta=0.9, F=5, k2c=55, lo2=24)),    # <= 3.3e-5 (0.92 / 0.49)
]


def design(params, H, W, tolerance=1e-3, **override):
    """Choose every parameter of the two-scale method for an H x W image.

    The tier whose tolerance is the largest one <= ``tolerance`` fixes the error
    knobs (TIERS); kc is then the value on a grid that minimises the FFT points
    (high grid (H + m)(W + m) with m = mc/kc, plus the coarse grid (F U / s)^2 with
    s = floor(theta / kc)).  ``error(build(...))`` measures what the design really
    reaches (measured worst over fig10/11/12 at 256^2 and 1024^2: 0.46-0.85 of the
    tier's tolerance).  Below 5e-5 the last tier is used and is not known to meet
    the request.  Keyword overrides replace any entry (e.g. kc=0.157, s=8,
    hi_margin=128, lo2_factor=16, rule="integrated") before the sizes are derived."""
    U = max(H, W)
    tol = float(tolerance)
    tier = TIERS[-1]
    for t in TIERS:
        if t[0] <= tol:
            tier = t
            break
    k = dict(tier[1])
    d = {
        "rule": "levels",
        "tolerance": tol,
        "tier": tier[0],
        "step": k["step"], "beta": k["beta"],
        "hi_mc": k["mc"],
        "theta": k["theta"],
        "lo_factor": k["F"],
        "k2_c": k["k2c"], "beta2": 0.5, "step2": "cos",
        "lo2_factor": k["lo2"],
        "corr_order": 1,
        "prefilter": "compensated",
        "interp": "cubic B-spline",
        "alias": None,
        "quad": 8,
        # for rule="integrated" (the NOTES.md layout), unused by "levels"
        "R_sub": 10, "ns": 3, "R_int": 32,
    }
    d.update({kk: v for kk, v in override.items() if kk not in ("kc", "s")})
    if "kc" in override:
        kcs = [override["kc"]]
    else:
        kcs = np.round(np.arange(0.10, 0.401, 0.01), 3)
    best = None
    for kc in kcs:
        s = override.get("s", int(math.floor(d["theta"] / kc + 1e-9)))
        if s < 2:
            continue
        m = int(math.ceil(d["hi_mc"] / kc))
        Mhy, Mhx = smooth_size(H + m), smooth_size(W + m)
        n_lo = smooth_size(int(math.ceil(d["lo_factor"] * U / s)))
        c = Mhy * Mhx + n_lo * n_lo
        if best is None or c < best[0]:
            best = (c, float(kc), s, m)
    _, d["kc"], d["s"], m = best
    if "hi_margin" not in override:
        d["hi_margin"] = m
    _finish(d, params, H, W)
    d["cost"] = cost(d, H, W)
    return d


def _finish(d, params, H, W):
    """Derived sizes: M_hi, N_lo from margins / factors; alias fold count."""
    U = max(H, W)
    s = d["s"]
    d["M_hi"] = (smooth_size(H + d["hi_margin"]), smooth_size(W + d["hi_margin"]))
    n_lo = int(math.ceil(d["lo_factor"] * U / s))
    d["N_lo"] = (smooth_size(n_lo), smooth_size(n_lo))
    # a planner may choose larger (faster to transform) sides than the smallest smooth ones
    if d.get("M_hi_override"):
        d["M_hi"] = tuple(d["M_hi_override"])
    if d.get("N_lo_override"):
        d["N_lo"] = tuple(d["N_lo_override"])
    if d.get("alias") is None:
        d["alias"] = alias_terms(params, d["tolerance"])
    if d.get("rule") == "levels":
        M_lo = np.array(d["N_lo"]) * s
        if d.get("k2") is None:
            d["k2"] = d["k2_c"] / (min(M_lo) - U)
        d.setdefault("beta2", 0.5)
        d.setdefault("step2", "cos")
        m2 = int(round(d["lo2_factor"] * U))
        d["M2"] = (m2, m2)
        d["J2"] = tuple(int(math.ceil(d["k2"] * m / TWO_PI)) + 1 for m in d["M2"])
        if d.get("J2_override"):   # a larger lattice adds only waves beyond k2 (zero power)
            d["J2"] = tuple(max(a, b) for a, b in zip(d["J2"], d["J2_override"]))
    return d


def alias_terms(params, tol):
    """Number n of alias rings folded on the pixel grid (|n_x|, |n_y| <= n): the
    first whose outside carries < tol / 100 of the variance."""
    for n in range(0, 64):
        K = np.pi * (2 * n + 1)
        k = np.geomspace(K, max(400.0 / params.f_theta_d_px, 4 * K), 4000)
        f = spectrum(k, params) * k
        tail = np.trapezoid(f, k) / (4 * np.pi)
        if tail < tol * 1e-2:
            return n
    return 64


# -------------------------------------------------------------------- build

def build(params, H, W, d):
    """All arrays a sampler needs (unit variance per component)."""
    t0 = time.perf_counter()
    out = {"H": H, "W": W, "design": dict(d), "rho": params.rho,
           "f_theta_d_px": params.f_theta_d_px, "sigma_px": params.sigma_px}
    f_lo = lambda k: spectrum(k, params) * lowpass(k, d)
    f_hi = lambda k: spectrum(k, params) * (1 - lowpass(k, d))

    # ---- high part: pixel grid, centre samples, 2x2 alias fold
    Mhy, Mhx = d["M_hi"]
    na = d["alias"]
    ky = fft_freq(Mhy)[:, None]
    kx = fft_freq(Mhx)[None, :]
    P = np.zeros((Mhy, Mhx, 3))

    def fold(kx, ky):
        acc = np.zeros(np.broadcast(kx, ky).shape + (3,))
        for ny in range(-na, na + 1):
            for nx in range(-na, na + 1):
                qx = kx + TWO_PI * nx
                qy = ky + TWO_PI * ny
                q2 = qx * qx + qy * qy
                with np.errstate(invalid="ignore", divide="ignore"):
                    g = np.where(q2 > 0, f_hi(np.sqrt(q2)) / np.where(q2 > 0, q2, 1), 0.0)
                acc[..., 0] += g * qx * qx
                acc[..., 1] += g * qx * qy
                acc[..., 2] += g * qy * qy
        return acc

    P[:] = fold(kx, ky)
    # Nyquist rows/columns: average the two representatives +-pi so that the grid
    # is symmetric under k -> -k per axis (the reflection symmetries used by
    # realised_cov, and an unbiased fold).
    if Mhx % 2 == 0:
        j = Mhx // 2
        P[:, j] = 0.5 * (fold(kx[:, j:j + 1], ky)[:, 0] + fold(-kx[:, j:j + 1], ky)[:, 0])
    if Mhy % 2 == 0:
        j = Mhy // 2
        P[j, :] = 0.5 * (fold(kx, ky[j:j + 1, :])[0] + fold(kx, -ky[j:j + 1, :])[0])
        if Mhx % 2 == 0:
            i = Mhx // 2
            acc = sum(fold(np.array([[sx * kx[0, i]]]), np.array([[sy * ky[j, 0]]]))[0, 0]
                      for sx in (1, -1) for sy in (1, -1)) / 4
            P[j, i] = acc
    P /= Mhx * Mhy
    out["P_hi"] = P

    # ---- low part
    if d.get("rule", "integrated") == "levels":
        _low_levels(out, params, d, f_lo)
    else:
        _low_integrated(out, params, d, f_lo)
    s = d["s"]
    wk = np.stack(np.broadcast_arrays(out["wave_kx"][None, :], out["wave_ky"][:, None]), -1).reshape(-1, 2)
    out["waves"] = (wk, out["wave_P"].reshape(-1, 3))          # flat list: (kx, ky), (xx, xy, yy)
    ny, nx = crop_shape(d, H, W)
    out["crop"] = {"n0": -1, "ny": ny, "nx": nx, "s": s}
    out["Wy"] = _interp_matrix(H, s, ny)
    out["Wx"] = _interp_matrix(W, s, nx)
    out["build_seconds"] = time.perf_counter() - t0
    return out


def _low_levels(out, params, d, f_lo):
    """Low part as two uniform lattices: S w (1 - w2) centre-sampled on the coarse
    FFT grid (smooth: vanishes near k = 0), and S w w2 (band-limited to k2, singular
    at 0) centre-sampled on a finer lattice of period M2 px drawn as waves on the
    coarse crop, with moment-corrected weights at the origin and its 8 neighbours."""
    s = d["s"]
    Nly, Nlx = d["N_lo"]
    dkx, dky = TWO_PI / (Nlx * s), TWO_PI / (Nly * s)
    w2d = {"kc": d["k2"], "beta": d["beta2"], "step": d["step2"]}
    f_mid = lambda k: f_lo(k) * (1 - lowpass(k, w2d))
    f_low = lambda k: f_lo(k) * lowpass(k, w2d)
    KX = fft_freq(Nlx, s)[None, :] + np.zeros((Nly, 1))
    KY = fft_freq(Nly, s)[:, None] + np.zeros((1, Nlx))
    PL = _centre_power(f_mid, KX, KY, dkx * dky)
    gx = prefilter_gain(KX * s, d["prefilter"])
    gy = prefilter_gain(KY * s, d["prefilter"])
    PL /= ((gx * gy) ** 2)[..., None]
    out["P_lo"] = PL
    M2y, M2x = d["M2"]
    hx, hy = TWO_PI / M2x, TWO_PI / M2y
    Jy, Jx = d["J2"]
    wkx = np.arange(-Jx, Jx + 1) * hx
    wky = np.arange(-Jy, Jy + 1) * hy
    WX = wkx[None, :] + np.zeros((2 * Jy + 1, 1))
    WY = wky[:, None] + np.zeros((1, 2 * Jx + 1))
    Pw = _centre_power(f_low, WX, WY, hx * hy)
    breaks = sorted({0.0, d["k2"]} | {x for x in (d["beta2"] * d["k2"], d["beta"] * d["kc"]) if x < d["k2"]})
    corr = moment_correction(f_low, breaks, Pw[..., 0] + Pw[..., 2], WX, WY,
                             hx, hy, d.get("corr_order", 1))
    for (jx, jy), val in corr.items():
        Pw[jy + Jy, jx + Jx] += val
    out["wave_corrections"] = corr
    gwx = prefilter_gain(wkx * s, d["prefilter"])
    gwy = prefilter_gain(wky * s, d["prefilter"])
    Pw /= ((gwy[:, None] * gwx[None, :]) ** 2)[..., None]
    out["wave_kx"], out["wave_ky"], out["wave_P"] = wkx, wky, Pw


def _centre_power(f_sk, KX, KY, area):
    """Centre-sampled power f(k) k^k^T area / (2 pi)^2 (0 at k = 0)."""
    k2 = KX * KX + KY * KY
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.where(k2 > 0, f_sk(np.sqrt(k2)) / np.where(k2 > 0, k2, 1), 0.0) * area / TWO_PI**2
    return np.stack([g * KX * KX, g * KX * KY, g * KY * KY], -1)


def _low_integrated(out, params, d, f_lo):
    """Low part as in NOTES.md: one coarse grid, cell-integrated weights for
    |j| <= R_int, the cells |j| <= R_sub replaced by ns x ns sub-cell waves."""
    s = d["s"]
    Nly, Nlx = d["N_lo"]
    dkx, dky = TWO_PI / (Nlx * s), TWO_PI / (Nly * s)
    jx = np.round(np.fft.fftfreq(Nlx) * Nlx).astype(int)
    jy = np.round(np.fft.fftfreq(Nly) * Nly).astype(int)
    KX = (jx * dkx)[None, :] + 0 * jy[:, None]
    KY = (jy * dky)[:, None] + 0 * jx[None, :]
    JX = jx[None, :] + 0 * jy[:, None]
    JY = jy[:, None] + 0 * jx[None, :]
    cheb = np.maximum(np.abs(JX), np.abs(JY))
    R, ns, Ri = d["R_sub"], d["ns"], d["R_int"]
    PL = np.zeros((Nly, Nlx, 3))
    # centre samples
    k = np.hypot(KX, KY)
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.where(k > 0, f_lo(k) / np.where(k > 0, k * k, 1), 0.0) * dkx * dky / TWO_PI**2
    PL[..., 0] = g * KX * KX
    PL[..., 1] = g * KX * KY
    PL[..., 2] = g * KY * KY
    # cell-integrated powers (only where the low pass is non-zero)
    m_int = (cheb <= Ri) & (k < d["kc"] + 2 * max(dkx, dky))
    if np.any(m_int):
        cxs, cys = KX[m_int], KY[m_int]
        PL[m_int] = rect_power(f_lo, cxs - dkx / 2, cxs + dkx / 2, cys - dky / 2, cys + dky / 2, n=d["quad"])
    # refined cells: removed from the grid, drawn as sub-cell waves
    if R >= 0:
        PL[cheb <= R] = 0.0
    elif d.get("rule", "integrated") == "corrected":
        # centre samples everywhere (the integrated cells undone) plus moment
        # corrections at the origin and its neighbours
        PL[..., 0], PL[..., 1], PL[..., 2] = g * KX * KX, g * KX * KY, g * KY * KY
        corr = moment_correction(f_lo, [0, d["beta"] * d["kc"], d["kc"]], PL[..., 0] + PL[..., 2], KX, KY,
                                 dkx, dky, d.get("corr_order", 1))
        for (ix, iy), val in corr.items():
            PL[iy % Nly, ix % Nlx] += val
    gx = prefilter_gain(KX * s, d["prefilter"])
    gy = prefilter_gain(KY * s, d["prefilter"])
    PL /= ((gx * gy) ** 2)[..., None]
    out["P_lo"] = PL

    # ---- waves: tensor grid of sub-cell centres, symmetric about 0
    if R >= 0 and ns > 0:
        per = (2 * R + 1) * ns
        hx, hy = dkx / ns, dky / ns
        wkx = (np.arange(per) - (per - 1) / 2) * hx
        wky = (np.arange(per) - (per - 1) / 2) * hy
        WX = np.broadcast_to(wkx[None, :], (per, per)).ravel()
        WY = np.broadcast_to(wky[:, None], (per, per)).ravel()
        Pw = rect_power(f_lo, WX - hx / 2, WX + hx / 2, WY - hy / 2, WY + hy / 2, n=d["quad"])
        Pw = Pw.reshape(per, per, 3)
        gwx = prefilter_gain(wkx * s, d["prefilter"])
        gwy = prefilter_gain(wky * s, d["prefilter"])
        Pw /= ((gwy[:, None] * gwx[None, :]) ** 2)[..., None]
    else:
        wkx = wky = np.zeros(0)
        Pw = np.zeros((0, 0, 3))
    out["wave_kx"], out["wave_ky"], out["wave_P"] = wkx, wky, Pw


def _sym_monomials(order):
    """Exponents (p, q), p + q = order, both even: the D2-invariant components of a
    fully symmetric tensor of that order."""
    return [(p, order - p) for p in range(0, order + 1, 2) if (order - p) % 2 == 0]


def moment_correction(f_sk, breaks, trace, KX, KY, hx, hy, order):
    """Corrections to a centre-sampled lattice rule (spacing hx, hy) for the
    spectrum f = f_sk(k) k^k^T, supported on [0, breaks[-1]] and smooth between the
    breaks, so that the rule's moments sum_j W_j (k_j . v)^(2n), n <= order, equal
    the continuous ones (the Taylor terms of its covariance error at v = 0).
    ``trace`` holds the centre-sampled weights' traces c_j (W_j = c_j k^k^T, radial);
    the corrections are radial too (c_j k^k^T at the stencil points: they keep W_j
    PSD as long as c_j + delta_j >= 0) and diagonal at the origin (a random constant
    vector).  Returns {(jx, jy): (xx, xy, yy)} to add."""
    x, wt = _gl(1000)
    ks, ws = [], []
    for a, b in zip(breaks[:-1], breaks[1:]):
        ks.append((x + 1) / 2 * (b - a) + a)
        ws.append(wt * (b - a) / 2)
    kk, ww = np.concatenate(ks), np.concatenate(ws)
    fk = f_sk(kk) * kk * ww                                   # S w k dk
    k2 = KX * KX + KY * KY
    c = trace
    # stencil orbits under the reflections kx -> -kx, ky -> -ky
    orbits = [(1, 0), (0, 1), (1, 1), (2, 0), (0, 2), (2, 1), (1, 2), (2, 2), (3, 0), (0, 3)]
    orbits = orbits[:{0: 0, 1: 3, 2: 7, 3: 10}[order]]
    eqs = [("M0", 2, 0), ("M0", 0, 2)]
    for n in range(1, order + 1):
        for (p, q) in _sym_monomials(2 * n + 2):
            eqs.append(("M", p, q))
    A = np.zeros((len(eqs), 2 + len(orbits)))
    b = np.zeros(len(eqs))
    with np.errstate(invalid="ignore", divide="ignore"):
        rad = np.where(k2 > 0, c / np.where(k2 > 0, k2, 1), 0.0)   # c_j / |k|^2
    for e, (kind, p, q) in enumerate(eqs):
        # continuous: (2 pi)^-2 int S w k^(p+q-2) k dk int nx^p ny^q dphi
        ang = 2 * scipy.special.beta((p + 1) / 2, (q + 1) / 2)      # int nx^p ny^q dphi
        m = p + q - 2
        cont = np.sum(fk * kk**m) * ang / TWO_PI**2
        latt = np.sum(rad * KX**p * KY**q)
        b[e] = cont - latt
        if kind == "M0":
            A[e, 0 if p == 2 else 1] = 1.0
        for o, (ja, jb) in enumerate(orbits):
            pts = {(sa * ja, sb * jb) for sa in (1, -1) for sb in (1, -1)}
            for (jx, jy) in pts:
                kx, ky = jx * hx, jy * hy
                A[e, 2 + o] += kx**p * ky**q / (kx * kx + ky * ky)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    out = {(0, 0): np.array([sol[0], 0.0, sol[1]])}
    for o, (ja, jb) in enumerate(orbits):
        for sa in (1, -1):
            for sb in (1, -1):
                jx, jy = sa * ja, sb * jb
                if (jx, jy) in out:
                    continue
                kx, ky = jx * hx, jy * hy
                q2 = kx * kx + ky * ky
                out[(jx, jy)] = sol[2 + o] * np.array([kx * kx, kx * ky, ky * ky]) / q2
    return out


def _interp_matrix(n_px, s, n_nodes):
    """Dense (n_px, n_nodes) cubic B-spline weights; column c is node c - 1."""
    i0, w = spline_weights(np.arange(n_px) / s)
    M = np.zeros((n_px, n_nodes))
    for t in range(4):
        M[np.arange(n_px), i0 + t + 1] = w[:, t]
    return M


# --------------------------------------------------------------------- draw

def _cnoise(rng, shape):
    return rng.standard_normal(shape) + 1j * rng.standard_normal(shape)


def draw(built, rng, n, sigma=1.0):
    """n fields (n, H, W, 2), float64, variance sigma^2 per component.

    One complex white noise pair (z1, z2) per cell / wave; one complex synthesis per
    component gives two independent frames (real and imaginary parts)."""
    H, W = built["H"], built["W"]
    out = np.empty((n, H, W, 2))
    Fh = sqrt2x2(*np.moveaxis(built["P_hi"], -1, 0))
    Fl = sqrt2x2(*np.moveaxis(built["P_lo"], -1, 0))
    Fw = sqrt2x2(*np.moveaxis(built["wave_P"], -1, 0)) if built["wave_P"].size else None
    Nly, Nlx = built["P_lo"].shape[:2]
    c = built["crop"]
    s = c["s"]
    iy = np.mod(c["n0"] + np.arange(c["ny"]), Nly)
    ix = np.mod(c["n0"] + np.arange(c["nx"]), Nlx)
    if Fw is not None:
        Ey = np.exp(1j * np.outer((c["n0"] + np.arange(c["ny"])) * s, built["wave_ky"]))
        Ex = np.exp(1j * np.outer((c["n0"] + np.arange(c["nx"])) * s, built["wave_kx"]))
    Wy, Wx = built["Wy"], built["Wx"]
    for m in range(0, n, 2):
        z1, z2 = _cnoise(rng, Fh[0].shape), _cnoise(rng, Fh[0].shape)
        hi = [scipy.fft.ifft2(Fa * z1 + Fb * z2, norm="forward", workers=WORKERS)[:H, :W]
              for Fa, Fb in ((Fh[0], Fh[1]), (Fh[1], Fh[2]))]
        z1, z2 = _cnoise(rng, Fl[0].shape), _cnoise(rng, Fl[0].shape)
        co = [scipy.fft.ifft2(Fa * z1 + Fb * z2, norm="forward", workers=WORKERS)[np.ix_(iy, ix)]
              for Fa, Fb in ((Fl[0], Fl[1]), (Fl[1], Fl[2]))]
        if Fw is not None:
            z1, z2 = _cnoise(rng, Fw[0].shape), _cnoise(rng, Fw[0].shape)
            for a, (Fa, Fb) in enumerate(((Fw[0], Fw[1]), (Fw[1], Fw[2]))):
                co[a] = co[a] + Ey @ (Fa * z1 + Fb * z2) @ Ex.T
        for a in range(2):
            f = hi[a] + Wy @ co[a] @ Wx.T
            out[m, ..., a] = sigma * f.real
            if m + 1 < n:
                out[m + 1, ..., a] = sigma * f.imag
    return out


# ------------------------------------------------- exact realised covariance

def coarse_cov(built, Ly, Lx):
    """Covariance of the coarse coefficients c(n) at coarse lags |m_y| <= Ly,
    |m_x| <= Lx: (2Ly+1, 2Lx+1, 3), exact (grid: inverse DFT of the power;
    waves: sum P_w cos(k_w . m s))."""
    P = built["P_lo"]
    Nly, Nlx = P.shape[:2]
    s = built["crop"]["s"]
    my = np.arange(-Ly, Ly + 1)
    mx = np.arange(-Lx, Lx + 1)
    G = scipy.fft.ifft2(np.moveaxis(P, -1, 0), norm="forward", workers=WORKERS).real
    C = np.moveaxis(G[:, lag_index(my, Nly)[:, None], lag_index(mx, Nlx)[None, :]], 0, -1).copy()
    if built["wave_P"].size:
        Ey = np.exp(1j * np.outer(my * s, built["wave_ky"]))
        Ex = np.exp(1j * np.outer(mx * s, built["wave_kx"]))
        for a in range(3):
            C[..., a] += (Ey @ built["wave_P"][..., a] @ Ex.T).real
    return C


def _lag_kernel(a, v, s):
    """7-tap kernel K[v, t] over coarse lags m = m0[v] + t, for a first point at pixel
    phase a (coarse coordinate a/s) and a second at a + v (pixel lags v)."""
    i1, w1 = spline_weights(np.array([a / s]))
    i2, w2 = spline_weights((a + np.asarray(v)) / s)
    K = np.zeros((len(v), 7))
    for al in range(4):
        for be in range(4):
            K[:, be - al + 3] += w1[0, al] * w2[:, be]
    m0 = i2 - i1[0] - 3
    return m0, K


def high_cov(built, vy, vx):
    """Realised covariance of the high part at lags (vy[:,None], vx[None,:]): (ny, nx, 3)."""
    P = built["P_hi"]
    Mhy, Mhx = P.shape[:2]
    G = scipy.fft.ifft2(np.moveaxis(P, -1, 0), norm="forward", workers=WORKERS).real
    return np.moveaxis(G[:, lag_index(vy, Mhy)[:, None], lag_index(vx, Mhx)[None, :]], 0, -1)


class _CovEngine:
    """Shared pieces of the exact covariance: high part on the lag grid, coarse
    coefficient covariance, and per-phase spline kernels."""

    def __init__(self, built, vy, vx):
        self.b = built
        self.vy, self.vx = np.asarray(vy), np.asarray(vx)
        s = built["crop"]["s"]
        self.s = s
        self.Ly = int(np.max(np.abs(self.vy))) // s + 5
        self.Lx = int(np.max(np.abs(self.vx))) // s + 5
        self.Chi = high_cov(built, self.vy, self.vx)
        self.Cc = coarse_cov(built, self.Ly, self.Lx)
        self._tx = {}

    def x_pass(self, a):
        if a not in self._tx:
            m0, K = _lag_kernel(a, self.vx, self.s)
            T = np.zeros((self.Cc.shape[0], len(self.vx), 3))
            for t in range(7):
                T += self.Cc[:, m0 + t + self.Lx, :] * K[None, :, t, None]
            self._tx[a] = T
        return self._tx[a]

    def cov(self, a, b):
        """Total realised covariance, first point at pixel phase (b: y, a: x)."""
        T = self.x_pass(a)
        m0, K = _lag_kernel(b, self.vy, self.s)
        C = self.Chi.copy()
        for t in range(7):
            C += T[m0 + t + self.Ly, :, :] * K[:, t, None, None]
        return C


def all_offsets(built):
    """Every sub-cell position (a_y, a_x), 0 <= a < s, of a pixel relative to the
    coarse nodes (pixel p sits at coarse coordinate p / s)."""
    s = built["crop"]["s"]
    return [(b, a) for b in range(s) for a in range(s)]


def realised_cov(built, offsets="worst", vy=None, vx=None):
    """EXACT covariance the sampler realises, shape (len(offsets), len(vy), len(vx), 3)
    = (xx, xy, yy) in units of the variance, computed from the spectra and the
    interpolation weights (no sampling).

    The high part is stationary; the interpolated low part is cyclostationary with
    period s: the covariance of u(x), u(x + v) depends on the sub-cell position
    (a_y, a_x) = x mod s of the first point.  ``offsets``: a list of (a_y, a_x);
    "all" (all s^2, every position that occurs in the image); or "worst" (default):
    the positions where ``error`` found the largest lag error and the largest
    variance error.  Default lags: the quadrant 0 <= vy < H, 0 <= vx < W, which with
    all offsets covers every lag inside the image (docs/two_scale.md, "Which
    positions and lags"); any signed lags may be given."""
    H, W = built["H"], built["W"]
    vy = np.arange(H) if vy is None else np.asarray(vy)
    vx = np.arange(W) if vx is None else np.asarray(vx)
    if isinstance(offsets, str):
        if offsets == "all":
            offsets = all_offsets(built)
        elif offsets == "worst":
            e = built.get("error") or error(built)
            offsets = list(dict.fromkeys([tuple(e["worst_phase"]), tuple(e["variance_phase"])]))
        else:
            raise ValueError(f"offsets = {offsets!r}")
    eng = _CovEngine(built, vy, vx)
    return np.stack([eng.cov(a, b) for (b, a) in offsets])


def target_cov(params_or_built, vy, vx):
    """b_par, b_perp (Eqs. 24-25) on the lag grid, via a correlation table."""
    rho = params_or_built["rho"] if isinstance(params_or_built, dict) else params_or_built.rho
    fthd = (params_or_built["f_theta_d_px"] if isinstance(params_or_built, dict)
            else params_or_built.f_theta_d_px)
    r = np.hypot(np.asarray(vy, float)[:, None], np.asarray(vx, float)[None, :])
    tab = turb.correlation_table(rho, max(r.max(), 1.0) / fthd * 1.01 + 1, 1e-9, geometry=GEOMETRY)
    bp, bq = tab.eval(r / fthd)
    return r, bp, bq


def _par_perp(C, vy, vx):
    vy = np.asarray(vy, float)[:, None]
    vx = np.asarray(vx, float)[None, :]
    r = np.hypot(vx, vy)
    with np.errstate(invalid="ignore", divide="ignore"):
        ux = np.where(r > 0, vx / np.where(r > 0, r, 1), 1.0)
        uy = np.where(r > 0, vy / np.where(r > 0, r, 1), 0.0)
    cxx, cxy, cyy = C[..., 0], C[..., 1], C[..., 2]
    par = ux * ux * cxx + 2 * ux * uy * cxy + uy * uy * cyy
    perp = uy * uy * cxx - 2 * ux * uy * cxy + ux * ux * cyy
    cross = (ux * uy) * (cyy - cxx) + (ux * ux - uy * uy) * cxy
    return par, perp, cross


def error(built, params=None, offsets=None, vy=None, vx=None, keep_map=False):
    """Max error of the realised covariance over the lags and phases.

    Returns a dict: max_error (max over lags v != 0 inside the image and all phases
    of max(|c_par - b_par|, |c_perp - b_perp|)), variance_error (max over phases of
    |C_xx(0) - 1|, |C_yy(0) - 1|), cross_max (largest |v^T C v_perp|), worst_lag,
    worst_phase, seconds; with keep_map, err_map = max over phases per lag."""
    t0 = time.perf_counter()
    H, W = built["H"], built["W"]
    full = offsets is None and vy is None and vx is None
    vy = np.arange(H) if vy is None else np.asarray(vy)
    vx = np.arange(W) if vx is None else np.asarray(vx)
    phases = all_offsets(built) if offsets is None else offsets
    src = built if params is None else params
    r, bp, bq = target_cov(src, vy, vx)
    zero = (r == 0)
    eng = _CovEngine(built, vy, vx)
    best = {"max_error": 0.0, "variance_error": 0.0, "cross_max": 0.0}
    emap = np.zeros(r.shape) if keep_map else None
    for (b, a) in phases:
        C = eng.cov(a, b)
        par, perp, cross = _par_perp(C, vy, vx)
        e = np.maximum(np.abs(par - bp), np.abs(perp - bq))
        e[zero] = 0
        i = np.unravel_index(np.argmax(e), e.shape)
        if e[i] > best["max_error"]:
            best.update(max_error=float(e[i]), worst_lag=(int(vy[i[0]]), int(vx[i[1]])), worst_phase=(b, a))
        cr = np.abs(cross)
        cr[zero] = 0
        best["cross_max"] = max(best["cross_max"], float(cr.max()))
        if np.any(zero):
            i0 = np.nonzero(zero)
            ve = max(abs(C[i0][0, 0] - 1), abs(C[i0][0, 2] - 1))
            if ve > best["variance_error"]:
                best.update(variance_error=float(ve), variance_phase=(b, a))
        if keep_map:
            np.maximum(emap, e, out=emap)
    best["seconds"] = time.perf_counter() - t0
    if keep_map:
        best["err_map"] = emap
    if full:                       # cached for realised_cov(offsets="worst")
        built["error"] = {k: v for k, v in best.items() if k != "err_map"}
    return best


# ------------------------------------------------------------- diagnostics

def low_radial(params, d, r, n=4000):
    """Continuous covariance of the low part S w along a lag of length r:
    (par, perp) = (4 pi)^-1 int_0^kc S w (J0(kr) -+ J2(kr)) k dk."""
    kc, beta = d["kc"], d["beta"]
    x, wt = _gl(n)
    ks, ws = [], []
    for a, b in ((0.0, beta * kc), (beta * kc, kc)):
        ks.append((x + 1) / 2 * (b - a) + a)
        ws.append(wt * (b - a) / 2)
    k = np.concatenate(ks)
    f = spectrum(k, params) * k * lowpass(k, d) * np.concatenate(ws) / (4 * np.pi)
    r = np.asarray(r, float)
    par = np.empty_like(r)
    perp = np.empty_like(r)
    for i in range(0, len(r), 256):
        kr = np.outer(r[i:i + 256], k)
        j0, j2 = scipy.special.j0(kr), scipy.special.jv(2, kr)
        par[i:i + 256] = (j0 - j2) @ f
        perp[i:i + 256] = (j0 + j2) @ f
    return par, perp


def error_parts(built, params, offsets=None, vy=None, vx=None):
    """Split of the error: high part against S(1-w), low part against S w (the
    continuous covariances), each max over lags; the low part over ``offsets``
    (default all)."""
    H, W = built["H"], built["W"]
    d = built["design"]
    vy = np.arange(H) if vy is None else np.asarray(vy)
    vx = np.arange(W) if vx is None else np.asarray(vx)
    r, bp, bq = target_cov(params, vy, vx)
    rr = np.linspace(0, r.max() + 1, int(r.max() * 8) + 16)
    lp, lq = low_radial(params, d, rr)
    lo_par, lo_perp = np.interp(r, rr, lp), np.interp(r, rr, lq)
    eng = _CovEngine(built, vy, vx)
    hp, hq, _ = _par_perp(eng.Chi, vy, vx)
    e_hi = np.maximum(np.abs(hp - (bp - lo_par)), np.abs(hq - (bq - lo_perp)))
    s = built["crop"]["s"]
    e_lo = 0.0
    for (b, a) in (all_offsets(built) if offsets is None else offsets):
        C = eng.cov(a, b) - eng.Chi
        lpar, lperp, _ = _par_perp(C, vy, vx)
        e_lo = max(e_lo, float(np.max(np.maximum(np.abs(lpar - lo_par), np.abs(lperp - lo_perp)))))
    return {"hi": float(e_hi.max()), "hi_worst": np.unravel_index(np.argmax(e_hi), e_hi.shape), "lo": e_lo}
