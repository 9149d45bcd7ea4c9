"""Frozen flow (docs/frozen_flow.md): frames moved layer by layer by the wind.

References, each independent of the code under test:
- the frames themselves: a single layer moves by its shift (cross-correlation peak);
- the printed-order quadrature of each layer's part of Eq. (13) (tests/reference/geometry.py)
  times the crossfade envelope computed here from the screens' weights;
- Monte Carlo over frames and seeds against the plan's exact realised covariance;
- limits: wind 0 (identical frames), a huge wind (independent frames), boiling alone
  (the closed-form envelope of the crossfade).
"""
import os
import sys

import numpy as np
import pytest

import turb

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "reference"))
from reference import geometry as geo  # noqa: E402

P = turb.preset("fig10")


def sim_with(shape=(48, 64), **kw):
    kw.setdefault("blur", "none")
    kw.setdefault("geometry", "paper")
    return turb.Simulator(P, shape, **kw)


def shift_per_unit_wind(n_layers=1, **kw):
    """Shift [px/frame] of each layer for a 1 m/s wind along x."""
    return [l["shift"][0] for l in turb.layers(P, n_layers, (1.0, 0.0), kw.get("frame_rate", 30.0), geometry="paper")]


def envelope(T, tau):
    """Mean over t of sum_e w_e(t) w_e(t + tau), w_e(t) = cos(pi (t - e T) / (2T)) on
    |t - eT| < T: the covariance weight of the crossfaded screens (written out here
    from the definition in docs/frozen_flow.md)."""
    if T == 0:
        return 1.0
    def w(e, t):
        s = t - e * T
        return np.cos(np.pi * s / (2 * T)) if abs(s) < T else 0.0
    tot = 0.0
    for t in range(T):
        es = range(t // T - 1, (t + tau) // T + 2)
        tot += sum(w(e, t) * w(e, t + tau) for e in es)
    return tot / T


def test_independent_frames_unchanged_without_wind():
    a, b = sim_with(seed=3), sim_with(seed=3, wind=None)
    assert not b.layers and np.isnan(b.temporal_error)
    for t in (0, 1, 5):
        assert np.array_equal(a.field(t), b.field(t))


def test_a_single_layer_moves_by_its_shift():
    """One layer, no boiling: frame t+1 is frame t moved by the layer's shift. The
    sub-pixel peak of the cross-correlation (parabolic fit) finds it."""
    d_target = 1.3
    v = d_target / shift_per_unit_wind(1)[0]
    sim = sim_with((96, 128), wind=(v, 0.0), layers=1, seed=11)
    (L,) = sim.layers
    d = L["shift_px_per_frame"][0]
    assert abs(d - d_target) < 1e-9 and L["epoch_frames"] >= 8
    peaks = []
    for t in range(0, 6):
        a, b = sim.field(t)[..., 0], sim.field(t + 1)[..., 0]
        a, b = a - a.mean(), b - b.mean()
        # c(s) = sum_x a(x) b(x + s) over the overlap, s in -4..4 along x
        c = np.array([np.sum(a[:, max(0, -s):128 - max(0, s)] * b[:, max(0, s):128 - max(0, -s)])
                      / (128 - abs(s)) for s in range(-4, 5)])
        k = int(np.argmax(c))
        assert k == 4 + 1, c  # the integer peak at +1 (d = 1.3)
        y0, y1, y2 = c[k - 1], c[k], c[k + 1]
        peaks.append(k - 4 + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2))
    # the parabola is biased towards the integer grid for a smooth peak; 0.1 px
    assert abs(np.mean(peaks) - d) < 0.1, (peaks, d)
    # an integer shift: frame t+1 at x + 2 is frame t at x (up to the crossfade)
    v2 = 2.0 / shift_per_unit_wind(1)[0]
    sim2 = sim_with((96, 128), wind=(v2, 0.0), layers=1, seed=2)
    a, b = sim2.field(4), sim2.field(5)
    r = np.corrcoef(a[:, :-2, 0].ravel(), b[:, 2:, 0].ravel())[0, 1]
    r0 = np.corrcoef(a[..., 0].ravel(), b[..., 0].ravel())[0, 1]
    # what remains is the crossfade of the layer's screens over its life (E(1) < 1)
    real, _ = sim2.space_time_correlation(np.array([2, 0]), np.array([0, 0]), np.array([1, 0]))
    rho = real[0, 0, 0] / real[1, 0, 0]
    assert rho > 0.97 and abs(r - rho) < 0.01 and r0 < r - 0.02, (r, rho, r0)


@pytest.mark.parametrize("geometry", ["paper", "spherical"])
def test_same_pixel_temporal_correlation_against_quadrature(geometry):
    """B(0, dt) of the plan (theory and exact realised) against the printed-order
    quadrature of each layer's part of Eq. (13) at eta_j = |d_j dt| / f theta_D times the
    envelope of that layer's crossfade. Boiling sets both parts' screen lives alike, so
    one envelope per layer multiplies its whole b."""
    sim = sim_with((40, 56), wind=(0.02, 0.0), layers=2, geometry=geometry, boiling=1.5)
    for l in sim.layers:
        assert l["epoch_frames"] == l["epoch_frames_coarse"] == 20 and not l["wrap_limited"]
    dts = np.array([1, 3, 6])
    real, theory = sim.space_time_correlation(np.zeros(3, int), np.zeros(3, int), dts)
    for i, dt in enumerate(dts):
        ref = np.zeros(2)
        for l in sim.layers:
            eta = abs(l["shift_px_per_frame"][0] * dt) / P.f_theta_d_px
            bp, bq, _, _ = geo.layer_parts_printed_order(eta, P.rho, l["xi_a"], l["xi_b"], geometry)
            ref += np.array([bp, bq]) * envelope(l["epoch_frames"], int(dt))
        assert abs(theory[i, 0, 0] - ref[0]) < 1e-7 and abs(theory[i, 1, 1] - ref[1]) < 1e-7, (theory[i], ref)
        if geometry == "paper":
            assert abs(real[i, 0, 0] - ref[0]) < 1e-3 and abs(real[i, 1, 1] - ref[1]) < 1e-3, (real[i], ref)
    assert real[-1, 0, 0] < 0.99  # it decorrelated
    assert sim.covariance_error <= 1e-3
    if geometry == "paper":
        assert sim.temporal_error <= 1e-3
    else:
        # The spherical spectrum needs alias rings on the pixel grid (2-3 % of the
        # variance above Nyquist). A folded alias q = k + 2 pi n moves with its cell's
        # phase e^{-i k.d t}, not e^{-i q.d t}: exact for whole-pixel shifts, while for
        # sub-pixel ones the aliased part stays correlated too long (docs/frozen_flow.md).
        assert sim.info["alias_rings"] > 0
        excess = real[:, 0, 0] - theory[:, 0, 0]
        assert excess[2] > 1e-3 and excess[2] > 2 * abs(excess[0]) and sim.temporal_error < 0.05, excess


@pytest.mark.parametrize("boiling", [1e-3, 0.0])
def test_fine_and_coarse_screens_live_apart_and_the_theory_follows(boiling):
    """The pixel grid's part (fine scales) and the coarse part (the long-range tail)
    have their own lives. With boiling > 0 (here so slow that the wrap margins set both
    lives) the fine screens are crossfaded: where they have died (dt >= 2 T_fine) only
    the coarse part correlates, B = E_c (b - C_fine), with C_fine(0) the fine part's
    variance, here by an independent quadrature of (4 pi)^-1 int S (1 - w_hi) k dk with
    the plan's split w_hi (erf step, kc and beta from its report). Under boiling = 0 the
    fine part is rigid (never crossfaded): on the layer's track it keeps its whole
    variance, B = E_c (b - C_fine) + C_fine."""
    import re
    from scipy import integrate, special
    v = 6.3 / shift_per_unit_wind(1)[0]  # 6.3 px/frame
    sim = sim_with((96, 128), wind=(v, 0.0), layers=1, boiling=boiling)
    (L,) = sim.layers
    Tf, Tc = L["epoch_frames"], L["epoch_frames_coarse"]
    assert L["rigid"] == (boiling == 0)
    assert L["wrap_limited"] and L["wrap_limited_coarse"] and Tc > 4 * Tf, (Tf, Tc)
    alpha, beta = map(float, re.search(r"erf ([0-9.]+) step from ([0-9.]+) kc", sim.plan_report()).groups())
    kc = sim.info["kc"]

    def one_minus_w(k):
        t = np.clip((k - beta * kc) / ((1 - beta) * kc), 0, 1)
        return 0.5 + 0.5 * special.erf(alpha * (2 * t - 1)) / special.erf(alpha)

    f = lambda k: float(turb.spectrum(k, P, geometry="paper")) * float(one_minus_w(k)) * k / (4 * np.pi)
    c_fine = sum(integrate.quad(f, a, b, limit=400)[0] for a, b in ((beta * kc, kc), (kc, 5.0), (5.0, 300.0)))
    assert 0.05 < c_fine < 0.95
    d = L["shift_px_per_frame"][0]
    assert (boiling == 0 or 2 * Tf <= 20) and 20 < 2 * Tc
    for dt in (20,):  # 6.3 px x 20 frames = 126 px: the lag sits on the layer's track exactly
        lag = int(round(d * dt))
        assert abs(lag - d * dt) < 1e-9
        real, theory = sim.space_time_correlation(np.array([lag]), np.array([0]), np.array([dt]))
        b = turb.correlation(abs(lag - d * dt) / P.f_theta_d_px, P.rho, geometry="paper")[0]
        ref = envelope(Tc, dt) * (b - c_fine) + (c_fine if boiling == 0 else 0.0)
        assert abs(theory[0, 0, 0] - ref) < 2e-4 and abs(real[0, 0, 0] - ref) < 1e-3, (dt, theory, real, ref)
    assert sim.temporal_error <= 1e-3


def _mc(sim, lags, dts, n_seeds=48, rng=None):
    """Structure function: mean over pixels of (e(p, t) - e(p + v, t + dt))_i (..)_j / sigma^2
    per seed, from frames at random t (so the crossfade's phase is averaged, as in the
    realised covariance). Its expectation is 2 C(0, 0) - C(v, dt) - C(v, dt)^T; the large
    scales that dominate a single image's mean cancel in the difference."""
    rng = rng or np.random.default_rng(5)
    h, w = sim.shape
    out = np.zeros((n_seeds, len(lags), 2, 2))
    for s in range(n_seeds):
        t0 = int(rng.integers(0, 5000))
        cache = {}
        for i, ((vx, vy), dt) in enumerate(zip(lags, dts)):
            for t in (t0, t0 + dt):
                if t not in cache:
                    cache[t] = sim.field(t, seed=s) / sim.sigma_px
            a, b = cache[t0], cache[t0 + dt]
            ya, xa = slice(max(0, -vy), h - max(0, vy)), slice(max(0, -vx), w - max(0, vx))
            yb, xb = slice(max(0, vy), h - max(0, -vy)), slice(max(0, vx), w - max(0, -vx))
            diff = a[ya, xa] - b[yb, xb]
            out[s, i] = np.einsum("yxi,yxj->ij", diff, diff) / diff.shape[0] / diff.shape[1]
    return out.mean(0), out.std(0, ddof=1) / np.sqrt(n_seeds)


def structure(C, C0):
    """2 C(0, 0) - C(v, dt) - C(v, dt)^T from covariances (n, 2, 2)."""
    return 2 * C0[None] - C - np.swapaxes(C, 1, 2)


def test_monte_carlo_against_exact_realised_space_time_covariance():
    sim = sim_with((48, 64), wind=(0.03, 0.012), layers=3, seed=0)
    dts = [1, 1, 3, 3, 8]
    d0 = sim.layers[-1]["shift_px_per_frame"]
    lags = [(0, 0), (1, 0), (0, 0), (int(round(3 * d0[0])), int(round(3 * d0[1]))), (0, 0)]
    real, theory = sim.space_time_correlation(np.array([l[0] for l in lags]), np.array([l[1] for l in lags]),
                                              np.array(dts))
    assert np.max(np.abs(real - theory)) < 1e-3
    (C0,), _ = sim.space_time_correlation(np.array([0]), np.array([0]), np.array([0]))
    D = structure(real, C0)
    mean, se = _mc(sim, lags, dts)
    z = (mean - D) / se
    assert np.all(np.abs(z) < 4.5), (mean, D, se)
    # and the estimate is informative: relative errors of 1-12 %
    assert np.all(se[:, [0, 1], [0, 1]] < 0.15 * D[:, [0, 1], [0, 1]]), (se, D)


def test_wind_zero_gives_identical_frames_and_boiling_decorrelates():
    sim = sim_with(wind=(0.0, 0.0))
    assert all(l["epoch_frames"] == 0 for l in sim.layers)
    f0, f1 = sim.field(0), sim.field(1)
    for t in (2, 16, 10**6):  # even frames: the real parts of one transform
        assert np.array_equal(sim.field(t), f0)
    for t in (3, 17):  # odd frames: its imaginary parts, the same field to float rounding
        assert np.array_equal(sim.field(t), f1)
    assert np.max(np.abs(f1 - f0)) < 1e-5 * sim.sigma_px
    # boiling alone: B(0, dt) = E(dt), the crossfade envelope, for every layer alike
    fr, b = 30.0, 1.0
    sb = sim_with(wind=(0.0, 0.0), frame_rate=fr, boiling=b, seed=4)
    T = int(fr / b)
    assert all(l["epoch_frames"] == T and not l["wrap_limited"] for l in sb.layers)
    dts = np.array([0, 1, 15, 30, 45, 57, 60, 75])
    real, theory = sb.space_time_correlation(np.zeros(dts.size, int), np.zeros(dts.size, int), dts)
    x = dts / T
    closed = np.where(x < 2, (1 - x / 2) * np.cos(np.pi * x / 2) + np.sin(np.pi * x / 2) / np.pi, 0)
    # the discrete mean over t differs from the continuous envelope by O(1/T^2)
    assert np.max(np.abs(theory[:, 0, 0] - closed)) < 2e-3, (theory[:, 0, 0], closed)
    assert np.max(np.abs(real[:, 0, 0] - theory[:, 0, 0])) < 1e-3
    assert not np.array_equal(sb.field(0), sb.field(1))
    mean, se = _mc(sb, [(0, 0), (0, 0)], [15, 45], n_seeds=32)
    D = structure(real[[2, 4]], real[0])
    assert np.all(np.abs(mean - D) < 4.5 * se + 1e-12), (mean, D, se)


def test_huge_wind_gives_independent_frames():
    sim = sim_with(wind=(5e3, 0.0))
    assert all(l["epoch_frames"] == 1 for l in sim.layers)
    real, theory = sim.space_time_correlation(np.array([0, 3]), np.array([0, 0]), np.array([1, 1]))
    assert np.max(np.abs(real)) < 1e-3 and np.max(np.abs(theory)) < 1e-3
    a, b = sim.field(0)[..., 0], sim.field(1)[..., 0]
    assert abs(np.corrcoef(a.ravel(), b.ravel())[0, 1]) < 0.3  # one pair of fields


def test_layers_close_to_the_camera_and_a_reversing_profile():
    sim = sim_with((40, 50), wind=(0.02, 0.0), layers=16)
    L = sim.layers
    assert L[0]["xi"] < 0.02 and abs(L[0]["shift_px_per_frame"][0]) > 10 * abs(L[-1]["shift_px_per_frame"][0])
    f = sim.field(3)
    assert np.all(np.isfinite(f))
    assert sim.temporal_error <= 1e-3 and sim.covariance_error <= 1e-3
    rev = sim_with((40, 50), wind=[(0.0, 0.03, 0.0), (0.3, -0.1, 0.0)], layers=4)
    sx = [l["shift_px_per_frame"][0] for l in rev.layers]
    assert sx[0] > 0 > sx[-1]
    # downwind of each layer the correlation is higher than upwind
    d_far = int(round(8 * sx[-1]))
    assert d_far <= -1
    real, _ = rev.space_time_correlation(np.array([d_far, -d_far]), np.zeros(2, int), np.array([8, 8]))
    assert real[0, 0, 0] > real[1, 0, 0]
    assert rev.temporal_error <= 1e-3


def test_non_square_and_prime_sizes():
    for shape in ((37, 90), (61, 17)):
        sim = sim_with(shape, wind=(0.02, -0.01), layers=2)
        assert sim.covariance_error <= 1e-3 and sim.temporal_error <= 1e-3
        assert sim.field(7).shape == shape + (2,)


def test_frames_are_pure_functions_of_seed_and_index():
    a = sim_with(wind=(0.05, 0.02), seed=9)
    b = sim_with(wind=(0.05, 0.02), seed=9)
    order = [9, 2, 5, 0, 1, 40, 39, 3]
    seq = {t: a.field(t) for t in sorted(order)}
    for t in order:  # any order, another plan
        assert np.array_equal(b.field(t), seq[t])
    img = np.random.default_rng(1).random((48, 64, 3), dtype=np.float32)
    streamed = {i: f.copy() for i, f in a.frames(img, 4, start=38)}
    for i in range(38, 42):
        assert np.array_equal(streamed[i], b.render(img, i))
    # no wrap-around period: frames a million apart are different screens (E = 0)
    real, _ = a.space_time_correlation(np.array([0]), np.array([0]), np.array([10**6]))
    assert real[0, 0, 0] == 0.0
    assert not np.array_equal(a.field(10**6), a.field(0))


def test_realised_correlation_with_dt_matches_the_spatial_one_at_dt_0():
    sim = sim_with(wind=(0.02, 0.0), layers=2)
    lags = np.arange(1, 12)
    for direction in ("x", "y", "diag"):
        cp, cq = sim.realised_correlation(lags, direction)
        tp, tq = sim.realised_correlation(lags, direction, dt=0)
        # two computations: the plan's stored float32 covariance (max over positions
        # measured, mean reported) and the space-time sum
        assert np.max(np.abs(cp - tp)) < 1e-5 and np.max(np.abs(cq - tq)) < 1e-5, (cp - tp, cq - tq)


@pytest.mark.parametrize("kw, msg", [
    (dict(wind=(1.0, 2.0, 3.0, 4.0)), "wind"),
    (dict(wind=(np.nan, 0.0)), "wind"),
    (dict(wind=[(0.5, 1, 0), (0.2, 1, 0)]), "increase"),
    (dict(wind=(1.0, 0.0), frame_rate=0.0), "frame_rate"),
    (dict(wind=(1.0, 0.0), layers=17), "layers"),
    (dict(wind=(1.0, 0.0), layers=0), "layers"),
    (dict(wind=(1.0, 0.0), boiling=-1.0), "boiling"),
    (dict(wind=(1.0, 0.0), method="paper"), "exact"),
    (dict(layers=3), "need wind"),
    (dict(boiling=1.0), "need wind"),
    (dict(frame_rate="30"), "frame_rate"),
])
def test_bad_input_is_named(kw, msg):
    with pytest.raises((ValueError, TypeError, turb.TurbError), match=msg):
        sim_with(**kw)


def test_space_time_needs_wind_and_checks_lags():
    sim = sim_with()
    with pytest.raises(ValueError, match="wind"):
        sim.space_time_correlation([0], [0], [1])
    s = sim_with(wind=(0.01, 0.0))
    with pytest.raises(ValueError, match="inside the image"):
        s.space_time_correlation([64], [0], [1])
    with pytest.raises(ValueError, match="dt"):
        s.space_time_correlation([0], [0], [10**10])
    with pytest.raises(TypeError, match="integers"):
        s.space_time_correlation([0.5], [0], [1])


def test_temporal_spectrum_of_the_tilt_and_its_slopes():
    """Frozen flow maps the spatial spectrum to time: for one layer at u px/frame along x,
    P_xx(w) = Phi_xx(w / u) / u with Phi_xx(kx) = (2 pi)^-1 int S(|k|) kx^2 / |k|^2 dky
    (its zero-frequency limit against the space-time theory is in test_layers.py). The
    known slopes, from quadrature of S:
    - low frequencies: S ~ A / k (A = lim k S, the field's 1/r tail), so Phi_xx -> A / pi,
      flat (slope 0) for the component along the wind;
    - high frequencies (spherical geometry, G ~ s^-11/3 from the layers at the object):
      S ~ k^-14/3, so Phi_xx ~ kx^-11/3."""
    g = "spherical"

    def phi(kx):
        # ky = kx e^t, t in [-25, 12]: Simpson in t (the integrand is smooth in log ky,
        # ~ e^t below kx and ~ e^{-2t} S above); the part below ky = kx e^-25 is < 1e-10
        t = np.linspace(-25.0, 12.0, 6001)
        ky = kx * np.exp(t)
        f = turb.spectrum(np.hypot(kx, ky), P, geometry=g) * kx * kx / (kx * kx + ky * ky) * ky
        h = t[1] - t[0]
        return 2 * h / 3 * (f[0] + f[-1] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum()) / (2 * np.pi)

    fthd = P.f_theta_d_px
    k0 = 1e-6 / fthd
    A = k0 * float(turb.spectrum(k0, P, geometry=g))
    lo = np.array([phi(kx) for kx in (1e-6 / fthd, 1e-5 / fthd, 1e-4 / fthd)])
    # the plateau, approached from below as kx -> 0
    assert np.all(np.abs(lo / (A / np.pi) - 1) < 1e-2) and lo[0] >= lo[1] >= lo[2], (lo, A / np.pi)
    k1, k2 = 200 / fthd, 800 / fthd
    slope = np.log(phi(k2) / phi(k1)) / np.log(k2 / k1)
    assert abs(slope + 11 / 3) < 0.05, slope


def test_temporal_power_spectrum_of_rendered_frames_against_the_exact_one():
    """The same-pixel temporal periodogram of rendered fields (256 frames from a random
    start, averaged over the pixels, 12 seeds) against its exact expectation: the DFT of
    the realised B(0, tau) with the periodogram's triangular window,
    E I(w) = sum_{|tau| < N} (1 - |tau| / N) B(0, tau) e^{-i w tau}, in bands of 8 bins.
    Negative control: the expectation for twice the wind is rejected."""
    N, seeds = 256, 12
    tau = np.arange(N)
    w = 2 * np.pi * np.arange(N // 2) / N
    win = 1 - tau / N

    def expected(sim):
        real, _ = sim.space_time_correlation(np.zeros(N, int), np.zeros(N, int), tau, theory=False)
        return [real[0, c, c] + 2 * np.sum((win[1:] * real[1:, c, c])[None, :] * np.cos(np.outer(w, tau[1:])), axis=1)
                for c in range(2)]

    sim = sim_with((32, 32), wind=(0.05, 0.0), layers=2, seed=0)
    rng = np.random.default_rng(3)
    per_seed = np.zeros((seeds, N // 2, 2))
    for s in range(seeds):
        t0 = int(rng.integers(0, 10**6))
        x = np.stack([sim.field(t0 + t, seed=100 + s) for t in range(N)]) / sim.sigma_px  # (N, h, w, 2)
        X = np.fft.fft(x, axis=0)[: N // 2]
        per_seed[s] = (np.abs(X) ** 2).mean(axis=(1, 2)) / N
    band = slice(8, N // 2)  # the first band holds the DC bin, where the field's mean sits
    exp1, exp2 = expected(sim), expected(sim_with((32, 32), wind=(0.1, 0.0), layers=2))
    for c in range(2):
        m = per_seed[:, band, c].reshape(seeds, -1, 8).mean(axis=2)
        se = m.std(axis=0, ddof=1) / np.sqrt(seeds)
        e = exp1[c][band].reshape(-1, 8).mean(axis=1)
        z = (m.mean(axis=0) - e) / se
        assert np.all(np.abs(z) < 4.5), (c, z)
        assert e[0] / e[-1] > 30 and np.all(se < 0.35 * e), (e, se)  # the shape over 1.5 decades
        e2 = exp2[c][band].reshape(-1, 8).mean(axis=1)
        z2 = (m.mean(axis=0) - e2) / se
        assert np.sum(z2**2) > 4 * z2.size, (c, z2)
