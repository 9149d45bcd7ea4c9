"""Frames with an exposure time (docs/exposure.md).

References, each independent of the code under test:
- limits: exposure 0 and a still atmosphere give the instantaneous frames bit for bit;
- a slow direct implementation of the definition: the mean of turb.warp of the fields at
  the sub-frame times t + (k + 1/2) E / K, each field drawn alone (Simulator.field_at);
- the centroid jitter of a point source, Var[(1/E) int u dt] = (sigma^2 / E^2) int int
  B(0, t - t') dt dt' = (2 sigma^2 / E^2) int_0^E (E - tau) B(0, tau) dtau, by
  Gauss-Legendre quadrature of the library's theoretical space-time correlation
  (turb.space_time_correlation, a closed-form function of the layers), against Monte
  Carlo over realisations; the plan's departure from pure frozen flow (its screens'
  crossfade) is bounded from its exact realised space-time covariance;
- the long-exposure MTF of tilt, E[exp(-i k.u)] = exp(-sigma^2 |k|^2 / 2) (u Gaussian).
"""
import numpy as np
import pytest

import turb

P = turb.preset("fig10")
FR = 30.0


def unit_shift(n_layers=1):
    """Shift [px/frame] of each layer for 1 m/s along x at FR."""
    return [l["shift"][0] for l in turb.layers(P, n_layers, (1.0, 0.0), FR, geometry="paper")]


def sim_with(shape=(48, 64), **kw):
    kw.setdefault("blur", "none")
    kw.setdefault("geometry", "paper")
    return turb.Simulator(P, shape, frame_rate=FR, **kw)


def subframe_times(sim, t):
    """The sub-frame times docs/exposure.md defines: t + (k + 1/2) E / K."""
    K, E = sim.exposure_subframes, sim.info["exposure_frames"]
    return t + (np.arange(K) + 0.5) * E / K


def test_exposure_zero_is_the_instantaneous_frame():
    img = np.random.default_rng(0).random((48, 64, 3)).astype(np.float32)
    a, b = sim_with(seed=3, wind=(1.0, 0.2), layers=2), sim_with(seed=3, wind=(1.0, 0.2), layers=2, exposure=0.0)
    assert b.exposure_subframes == 0 and "exposure" not in b.plan_report()
    for t in (0, 1, 6):
        assert np.array_equal(a.render(img, t).view(np.uint32), b.render(img, t).view(np.uint32))
    fa = [f for _, f in a.frames(img, 3, start=4)]
    fb = [f for _, f in b.frames(img, 3, start=4)]
    assert all(np.array_equal(x.view(np.uint32), y.view(np.uint32)) for x, y in zip(fa, fb))


def test_still_atmosphere_is_its_instantaneous_frame():
    """Wind 0, no boiling: nothing moves during the exposure, so the frame is the
    instantaneous one -- bit for bit and with one sub-frame (no extra cost)."""
    img = np.random.default_rng(1).random((48, 64, 3)).astype(np.float32)
    a = sim_with(seed=5, wind=(0.0, 0.0), layers=3)
    b = sim_with(seed=5, wind=(0.0, 0.0), layers=3, exposure=0.04)
    assert b.exposure_subframes == 1 and "still atmosphere" in b.plan_report()
    for t in (0, 3):
        assert np.array_equal(a.render(img, t).view(np.uint32), b.render(img, t).view(np.uint32))
    # boiling alone changes the atmosphere in time: then the exposure integrates it
    c = sim_with(seed=5, wind=(0.0, 0.0), layers=3, boiling=30.0, exposure=0.04)
    assert c.exposure_subframes > 1
    assert not np.array_equal(c.render(img, 3), a.render(img, 3))


@pytest.mark.parametrize("method", ["scatter", "gather"])
def test_frame_is_the_mean_of_its_subframe_warps(method):
    """The definition, directly: each sub-frame's field drawn alone at its time
    (field_at), warped by turb.warp, averaged in float64. The exposure (0.1 s = 3 frame
    intervals) is longer than the frame interval: consecutive frames integrate
    overlapping windows, which the definition includes."""
    s = sim_with(seed=9, wind=(0.35, 0.1), layers=2, exposure=0.1)
    assert s.info["exposure_frames"] == pytest.approx(3.0)
    assert s.exposure_subframes >= 4
    img = np.random.default_rng(2).random((48, 64, 2)).astype(np.float32)
    for t in (0, 7):
        ref = np.mean([turb.warp(img, s.field_at(tk), method=method).astype(np.float64)
                       for tk in subframe_times(s, t)], axis=0)
        got = s.render(img, t, method=method)
        assert np.abs(got - ref).max() < 5e-5
    # frames() streams the same frames
    (_, f7), = list(s.frames(img, 1, start=7, method=method))
    assert np.array_equal(f7, s.render(img, 7, method=method))


@pytest.mark.parametrize("channels, shape", [(1, (37, 53)), (3, (33, 45))])
def test_scatter_adds_subframes_into_the_frame(channels, shape):
    """The scatter adds each sub-frame into the frame as it warps it (no scratch frame):
    against the definition (field_at, turb.warp, float64 mean) for the interleaved RGB
    stores of whole tiles, the per-pixel stores of partial tiles (widths not a multiple
    of the tile's) and one channel, under the default geometry's planner."""
    s = sim_with(shape, seed=4, wind=(1.0, 0.3), layers=3, exposure=0.02, geometry="spherical")
    assert s.exposure_subframes >= 3
    img = np.random.default_rng(7).random(shape + (channels,)).astype(np.float32)
    for t in (0, 5):
        ref = np.mean([turb.warp(img, s.field_at(tk)).astype(np.float64) for tk in subframe_times(s, t)], axis=0)
        assert np.abs(s.render(img, t) - ref).max() < 5e-5


def test_one_subframe_frames_share_transforms():
    """K = 1 (a slow wind, a short exposure): the sub-frame at t + E/2, frames 2m and
    2m + 1 in one transform as instantaneous frames are; any order gives the same frames."""
    s = sim_with(seed=6, wind=(0.02, 0.0), layers=2, exposure=0.004)
    assert s.exposure_subframes == 1 and "still" not in s.plan_report()
    img = np.random.default_rng(5).random((48, 64, 1)).astype(np.float32)
    E = s.info["exposure_frames"]
    later = [s.render(img, t) for t in (5, 4, 9)]
    for t, f in zip((5, 4, 9), later):
        ref = turb.warp(img, s.field_at(t + 0.5 * E))
        assert np.abs(f - ref).max() < 5e-5
    streamed = dict(s.frames(img, 3, start=3))
    assert np.array_equal(streamed[4], later[1]) and np.array_equal(streamed[5], later[0])
    s.field(4)  # an instantaneous pair in the buffers in between
    assert np.array_equal(s.render(img, 5), later[0])


def test_field_at_integral_times_is_the_frame():
    s = sim_with(seed=2, wind=(1.0, 0.0), layers=2)
    for t in (0, 1, 10):
        assert np.abs(s.field_at(float(t)) - s.field(t)).max() < 1e-5 * s.sigma_px
    # between frames it moves: one layer at d px/frame moved by d / 2 after half a frame
    one = sim_with((64, 96), seed=2, wind=(1.0 / unit_shift(1)[0], 0.0), layers=1)
    a, b = one.field_at(4.0)[..., 0], one.field_at(6.0)[..., 0]  # 2 px apart
    h = one.field_at(5.0)[..., 0]
    # frame 5 lies between: its best integer overlap with frame 4 is at +1 px
    c = [np.mean((a[:, 8:-8] - h[:, 8 + s:96 - 8 + s]) ** 2) for s in range(-2, 3)]
    assert int(np.argmin(c)) == 2 + 1
    assert np.mean((a[:, 8:-8] - b[:, 10:96 - 6]) ** 2) < 0.05 * np.var(a)


def jitter_theory(E, n_layers, wind, boiling=0.0):
    """(2 / E^2) int_0^E (E - tau) B(0, tau) dtau per component (Gauss-Legendre, 400
    nodes), and the same K-point midpoint sum (1/K^2) sum_kl B(0, s_k - s_l)."""
    if E == 0:
        return np.ones(2)
    x, w = np.polynomial.legendre.leggauss(400)
    tau = 0.5 * E * (x + 1)
    B = turb.space_time_correlation(P, np.zeros((len(tau), 2)), tau, n_layers, wind, FR, boiling, geometry="paper")
    return np.array([np.sum(0.5 * E * w * (E - tau) * B[:, c, c]) * 2 / E ** 2 for c in (0, 1)])


def jitter_discrete(E, K, n_layers, wind, boiling=0.0):
    s = (np.arange(K) + 0.5) * E / K
    d = np.abs(s[:, None] - s[None, :]).ravel()
    B = turb.space_time_correlation(P, np.zeros((len(d), 2)), d, n_layers, wind, FR, boiling, geometry="paper")
    return np.array([B[:, c, c].mean() for c in (0, 1)])


def crossfade_bound(sim, E):
    """Largest |realised - pure frozen flow| of B(0, dt) over the integral lags an
    exposure of E frames spans (the plan's exact realised covariance against the
    closed form): a bound on what the screens' crossfade moves the jitter."""
    dt = np.arange(0, int(np.ceil(E)) + 2)
    z = np.zeros_like(dt)
    real, _ = sim.space_time_correlation(z, z, dt, theory=False)
    wind = tuple(sim.wind[0, 1:]) if sim.wind.shape[0] == 1 else sim.wind
    pure = turb.space_time_correlation(P, np.zeros((len(dt), 2)), dt.astype(float), len(sim.layers), wind, FR, geometry="paper")
    return float(np.max(np.abs(real[:, [0, 1], [0, 1]] - pure[:, [0, 1], [0, 1]])))


def mean_B(E, K, n_layers, wind):
    """(1/K) sum_k B(0, s_k - t) per component: the covariance of the exposure's mean
    with the frame at its start."""
    s = (np.arange(K) + 0.5) * E / K
    B = turb.space_time_correlation(P, np.zeros((K, 2)), s, n_layers, wind, FR, geometry="paper")
    return np.array([B[:, c, c].mean() for c in (0, 1)])


@pytest.mark.parametrize("n_layers, d, exposures", [
    (1, 2.0, (0.5, 2.0, 8.0, 32.0)),   # B_xx(0, tau) falls to 1/e at ~6 frames
    (4, 1.5, (2.0, 12.0)),             # the fastest of 4 layers at 1.5 px/frame
])
def test_centroid_jitter_against_space_time_covariance(n_layers, d, exposures):
    """The point source's centroid over the exposure is ubar = (1/K) sum_k u(s_k) at its
    pixel. Over realisations far apart (10^6 frames: independent screens):
    - Var[ubar] / sigma^2 against V(E) = (2/E^2) int_0^E (E - tau) B(0, tau) dtau;
    - E|ubar - u(t)|^2 / sigma^2 = V + 1 - 2 (1/E) int_0^E B(0, tau) dtau, whose estimate
      is far less noisy (the large scales that do not move within the exposure cancel):
      it checks the realised space-time covariance at the sub-frames' fractional lags."""
    v = d / max(unit_shift(n_layers))
    wind = (v, 0.0)
    starts = [int(1e6) * r + 3 for r in range(12)]
    x, w = np.polynomial.legendre.leggauss(400)
    for E in exposures:
        s = sim_with((64, 64), seed=21, wind=wind, layers=n_layers, exposure=E / FR, measure_error=False)
        sig, K = s.sigma_px, s.exposure_subframes
        var, dif = [], []
        for t in starts:
            u0 = s.field_at(float(t)) / sig
            ub = np.mean([s.field_at(tk) for tk in subframe_times(s, t)], axis=0) / sig
            var.append(np.mean(ub ** 2, axis=(0, 1)))
            dif.append(np.mean((ub - u0) ** 2, axis=(0, 1)))
        var, dif = np.array(var), np.array(dif)
        n = len(starts)
        mv, sv = var.mean(axis=0), var.std(axis=0, ddof=1) / np.sqrt(n)
        md, sd = dif.mean(axis=0), dif.std(axis=0, ddof=1) / np.sqrt(n)
        th = jitter_theory(E, n_layers, wind)
        disc = jitter_discrete(E, K, n_layers, wind)
        tau = 0.5 * E * (x + 1)
        B = turb.space_time_correlation(P, np.zeros((len(tau), 2)), tau, n_layers, wind, FR, geometry="paper")
        mean_cont = np.array([np.sum(0.5 * w * B[:, c, c]) for c in (0, 1)])
        th_d = th + 1 - 2 * mean_cont
        disc_d = disc + 1 - 2 * mean_B(E, K, n_layers, wind)
        bound = crossfade_bound(s, E)
        # the planner's midpoint sums against the continuous exposure
        assert np.all(np.abs(disc - th) <= 0.02 * th + 1e-3), (E, K, disc, th)
        assert np.all(np.abs(disc_d - th_d) <= 0.1 * th_d + 2e-3), (E, K, disc_d, th_d)
        # Monte Carlo against the continuous theory: 4 standard errors, the crossfade's
        # bound (x 4 for the difference: four covariance terms), the midpoint gap and the
        # plan's spatial error (1e-3)
        assert np.all(np.abs(mv - th) <= 4 * sv + bound + np.abs(disc - th) + 2e-3), (E, K, mv, th, sv, bound)
        assert np.all(np.abs(md - th_d) <= 4 * sd + 4 * bound + np.abs(disc_d - th_d) + 4e-3), (E, K, md, th_d, sd)
        print(f"E {E:g} frames, K {K}: Var[ubar] {mv.round(4)} +- {sv.round(4)} vs {th.round(4)}; "
              f"E|ubar - u|^2 {md.round(4)} +- {sd.round(4)} vs {th_d.round(4)} (midpoint {disc_d.round(4)}); "
              f"crossfade bound {bound:.4f}")


def test_jitter_falls_with_exposure():
    """Monotone in E (B >= 0 decreasing in tau for one layer): the frames' jitter too."""
    v = 2.0 / unit_shift(1)[0]
    th = [jitter_theory(E, 1, (v, 0.0))[0] for E in (0.0, 1.0, 4.0, 16.0, 64.0)]
    assert all(a > b for a, b in zip(th, th[1:]))
    assert th[-1] < 0.35


def test_long_exposure_mtf():
    """A single frame's point-source OTF, mean over pixels of (1/K) sum_k exp(-i k.u_k),
    approaches the long-exposure MTF exp(-sigma^2 k^2 / 2) as the exposure grows; the
    mean over frames has it for any exposure. Under rigid frozen flow only the motion
    decorrelates the tilt (the crossfade of the fine screens used to help), and on a 64^2
    image its large scales decorrelate slowly: so a layer at 12 px/frame (48 frames move
    it nine image widths) and 16 realisations; E = 8 (1.5 widths) against E = 0 is within
    the realisations' spread (measured 0.208 against 0.200 and 0.124 against 0.141 for two
    seeds), so only E = 48 is asserted below both."""
    v = 12.0 / unit_shift(1)[0]
    kx = np.array([0.1, 0.2, 0.3, 0.45])
    dep, means = {}, {}
    for E in (0.0, 8.0, 48.0):
        s = sim_with((64, 64), seed=4, wind=(v, 0.0), layers=1, exposure=E / FR, measure_error=False)
        target = np.exp(-0.5 * (s.sigma_px * kx) ** 2)
        otf = []
        for r in range(16):
            t = int(1e6) * r + 1
            times = subframe_times(s, t) if E > 0 else [float(t)]
            ux = np.stack([s.field_at(tk)[..., 0] for tk in times])  # (K, H, W)
            otf.append([np.mean(np.exp(-1j * k * ux)).real for k in kx])
        otf = np.array(otf)
        dep[E] = np.sqrt(np.mean((otf - target) ** 2))
        means[E] = np.abs(otf.mean(axis=0) - target).max()
    assert dep[48.0] < dep[8.0] and dep[48.0] < 0.5 * dep[0.0], dep


@pytest.mark.parametrize("blur", ["none", "mean", "random"])
def test_blur_modes_and_boiling(blur):
    img = np.random.default_rng(3).random((48, 64, 3)).astype(np.float32)
    s = sim_with(seed=1, wind=(0.5, 0.0), layers=2, boiling=5.0, blur=blur, exposure=0.02)
    i = sim_with(seed=1, wind=(0.5, 0.0), layers=2, boiling=5.0, blur=blur)
    a, b = s.render(img, 4), i.render(img, 4)
    assert np.isfinite(a).all() and a.shape == img.shape and not np.array_equal(a, b)
    assert s.exposure_subframes > 1 and s.blur == i.blur
    # the exposure smooths the frame: less high-frequency energy than the instantaneous one
    hf = lambda x: np.mean(np.diff(x, axis=1) ** 2)
    assert hf(a) < hf(b)


def test_planner_and_report():
    d = unit_shift(4)
    s = sim_with(seed=1, wind=(1.0, 0.0), layers=4, exposure=0.01)
    # the displacement's rms change between sub-frames is within the step, from the
    # closed-form B at the sub-frame spacing (independent of the planner's search)
    E, K = s.info["exposure_frames"], s.exposure_subframes
    B = turb.space_time_correlation(P, [[0, 0]], [E / K], 4, (1.0, 0.0), FR, geometry="paper")[0]
    change = s.sigma_px * np.sqrt(2 * (2 - B[0, 0] - B[1, 1]))
    assert change <= 0.5 + 1e-9 and change == pytest.approx(s.info["exposure_change_px"], rel=1e-6)
    assert s.info["exposure_step_px"] == pytest.approx(max(d) * E / K, rel=1e-9)
    if K > 1:  # one sub-frame fewer would break the step
        B1 = turb.space_time_correlation(P, [[0, 0]], [E / (K - 1)], 4, (1.0, 0.0), FR, geometry="paper")[0]
        assert s.sigma_px * np.sqrt(2 * (2 - B1[0, 0] - B1[1, 1])) > 0.5 or "screen lives" in s.plan_report()
    assert "exposure 0.01 s" in s.plan_report() and f"{K} sub-frames" in s.plan_report()
    finer = sim_with(seed=1, wind=(1.0, 0.0), layers=4, exposure=0.01, exposure_step=0.1)
    assert finer.exposure_subframes > K and finer.info["exposure_change_px"] <= 0.1


def test_huge_wind_caps_the_subframes():
    img = np.random.default_rng(4).random((32, 40, 1)).astype(np.float32)
    s = sim_with((32, 40), seed=1, wind=(5000.0, 0.0), layers=1, exposure=0.5)
    assert s.exposure_subframes == 512 and "capped" in s.plan_report()
    f = s.render(img, 2)
    assert np.isfinite(f).all()


def test_bad_input():
    for bad in (-0.01, float("nan"), float("inf"), 2e6):
        with pytest.raises(ValueError, match="exposure"):
            sim_with(wind=(1.0, 0.0), exposure=bad)
    for bad in ("0.1", True, None):
        with pytest.raises(TypeError, match="exposure"):
            sim_with(wind=(1.0, 0.0), exposure=bad)
    with pytest.raises(ValueError, match="exposure.*needs wind"):
        sim_with(exposure=0.01)
    for bad in (-1.0, 0.001, 1e4, float("nan")):
        with pytest.raises(ValueError, match="exposure_step"):
            sim_with(wind=(1.0, 0.0), exposure=0.01, exposure_step=bad)
    s = sim_with(wind=(1.0, 0.0), exposure=0.01)
    for bad in (-1.0, float("nan"), 2.0 ** 52):
        with pytest.raises(ValueError, match="time"):
            s.field_at(bad)
    with pytest.raises(TypeError, match="time"):
        s.field_at("1")
    with pytest.raises(ValueError, match="needs wind"):
        sim_with().field_at(1.0)
    with pytest.raises(ValueError, match="2\\^40"):
        s.render(np.zeros((48, 64, 1), np.float32), 2 ** 40)
    # nothing was lost: the simulator still renders
    assert np.isfinite(s.render(np.zeros((48, 64, 1), np.float32), 1)).all()
