"""The camera sensor after the blur (docs/sensor.md; libturb/src/sensor.c, kernels/sensor.cl).

References, independent of the code under test:
- exact distributions: scipy.stats.poisson for the shot noise (both sampler branches:
  inversion below a mean of 10, transformed rejection above), scipy.stats.norm binned on the
  DN grid for read noise through the uniform quantiser with its clipping at 0 and 2^bits - 1;
  compared by a chi-square test (seeded, so deterministic);
- the photon-transfer curve of EMVA 1288 (variance = signal / gain + (read / gain)^2 + 1/12 in
  DN^2, the 1/12 being Sheppard's correction of a uniform quantiser, exact up to
  O(exp(-2 pi^2 sigma^2)) for sigma >= 1 DN);
- the sRGB transfer function of IEC 61966-2-1 and y^(1/gamma), written out here;
- the sensorless frame of the same (seed, index) as the input v of the stage.
"""

import numpy as np
import pytest
from scipy import stats

import turb

SHAPE = (256, 256)


@pytest.fixture(scope="module")
def params():
    # a weak scene: its tilt is tiny, so a flat image stays flat (checked per test on the
    # sensorless frame, which is the stage's input)
    return turb.preset("fig10").replace(cn2=1e-17)


def make(ctx, params, sensor, shape=SHAPE, **kw):
    kw.setdefault("geometry", "paper")
    return turb.Simulator(params, shape, context=ctx, blur="none", seed=11, sensor=sensor, **kw)


def flat(level, shape=SHAPE, channels=3):
    return np.full(shape + (channels,), level, np.float32)


def input_values(ctx, params, level, index=0, shape=SHAPE):
    """The stage's input: the sensorless frame of the same (seed, index)."""
    with make(ctx, params, None, shape) as sim:
        v = sim.render(flat(level, shape), index)
    return v


def chi2_pvalue(counts, probs, min_expected=20):
    """Pearson's chi-square of observed counts against exact cell probabilities, cells with
    fewer than min_expected expected counts pooled into their neighbours."""
    n = counts.sum()
    exp = probs * n
    obs_p, exp_p, acc_o, acc_e = [], [], 0.0, 0.0
    for o, e in zip(counts, exp):
        acc_o += o
        acc_e += e
        if acc_e >= min_expected:
            obs_p.append(acc_o), exp_p.append(acc_e)
            acc_o = acc_e = 0.0
    obs_p[-1] += acc_o
    exp_p[-1] += acc_e
    obs_p, exp_p = np.array(obs_p), np.array(exp_p)
    stat = ((obs_p - exp_p) ** 2 / exp_p).sum()
    return stats.chi2.sf(stat, len(obs_p) - 1), len(obs_p)


def to_dn(y, s):
    return y.astype(np.float64) * s.electrons_per_unit / s.gain + s.black_level


@pytest.mark.parametrize("lam", [0.0, 3.7, 9.5, 10.5, 57.3, 2500.0])
def test_shot_noise_is_exact_poisson(ctx, params, lam):
    """read noise 0, gain 1 e-/DN: DN = the electrons; their histogram against Poisson(lambda)."""
    epu = 1000.0
    level = lam / epu
    v = input_values(ctx, params, level)
    assert np.all(np.abs(v - np.float32(level)) <= 1e-6 * max(level, 1e-30))
    s = turb.Sensor(electrons_per_unit=epu, full_well=1e5, gain=1.0, read_noise=0.0, adc_bits=20)
    with make(ctx, params, s) as sim:
        dn = to_dn(sim.render(flat(level), 0), s)
    k = np.rint(dn).astype(np.int64)
    assert np.allclose(dn, k, atol=1e-3)
    if lam == 0:
        assert np.all(k == 0)
        return
    top = int(lam + 12 * np.sqrt(lam) + 20)
    counts = np.bincount(k.ravel(), minlength=top + 1)[: top + 1].astype(float)
    assert counts.sum() == k.size
    probs = stats.poisson.pmf(np.arange(top + 1), lam)
    probs[-1] += stats.poisson.sf(top, lam)
    p, cells = chi2_pvalue(counts, probs)
    assert cells > 3
    assert p > 1e-4, (lam, p)
    # and the moments within 5 standard errors
    n = k.size
    assert abs(k.mean() - lam) < 5 * np.sqrt(lam / n)
    assert abs(k.var() - lam) < 5 * lam * np.sqrt(2 / n)


def test_read_noise_through_the_quantiser_and_its_clipping(ctx, params):
    """v = 0, no dark current: DN = clip(round(black + read z / gain), 0, 2^bits - 1). Exact
    cell probabilities of the binned normal, with the mass below 0.5 and above max - 0.5 in
    the end cells; black 1.3 DN and sigma 2 DN put 34 % of the pixels in the low clip."""
    s = turb.Sensor(electrons_per_unit=1000.0, gain=1.5, read_noise=3.0, black_level=1.3, adc_bits=3)
    with make(ctx, params, s) as sim:
        dn = to_dn(sim.render(flat(0.0), 0), s)
    k = np.rint(dn).astype(np.int64)
    assert np.allclose(dn, k, atol=1e-4)
    top = 2 ** 3 - 1
    assert k.min() >= 0 and k.max() <= top
    mu, sigma = 1.3, 3.0 / 1.5
    edges = np.concatenate([[-np.inf], np.arange(top) + 0.5, [np.inf]])
    probs = np.diff(stats.norm.cdf(edges, mu, sigma))
    counts = np.bincount(k.ravel(), minlength=top + 1).astype(float)
    p, _ = chi2_pvalue(counts, probs)
    assert p > 1e-4, p
    assert counts[0] / k.size == pytest.approx(probs[0], abs=5 * np.sqrt(probs[0] / k.size))


def test_uniform_quantiser_adds_one_twelfth(ctx, params):
    """sigma = 2 DN of read noise: var(DN) = sigma^2 + 1/12 (Sheppard; the 1/12 is 2 % of the
    variance, 6 standard errors at 196608 samples), and the mean stays black."""
    s = turb.Sensor(electrons_per_unit=1000.0, gain=1.0, read_noise=2.0, black_level=100.3, adc_bits=12)
    with make(ctx, params, s) as sim:
        dn = to_dn(sim.render(flat(0.0), 0), s)
    n = dn.size
    want = 4.0 + 1.0 / 12
    se = want * np.sqrt(2.0 / n)
    assert abs(dn.var() - want) < 4 * se, (dn.var(), want, se)
    assert abs(dn.var() - 4.0) > 4 * se  # without the quantiser's term it would fail
    assert abs(dn.mean() - 100.3) < 5 * np.sqrt(want / n)


def test_photon_transfer_curve(ctx, params):
    """Flat fields at five levels: mean and variance in DN against the EMVA 1288 model
    mu = black + (v epu + dark t) / g, var = (v epu + dark t) / g^2 + (read / g)^2 + 1/12,
    and the slope of var against mean (1 / g) from a least-squares fit."""
    s = turb.Sensor(electrons_per_unit=5000.0, full_well=10000.0, gain=2.0, read_noise=5.0, dark_current=100.0,
                    exposure_time=0.1, adc_bits=14, black_level=64.0)
    dark = 100.0 * 0.1
    means, variances = [], []
    with make(ctx, params, s) as sim:
        for i, level in enumerate([0.01, 0.05, 0.2, 0.5, 0.8]):
            v = input_values(ctx, params, level, index=i).astype(np.float64)
            dn = to_dn(sim.render(flat(level), i), s)
            electrons = v * 5000.0 + dark
            mu = 64.0 + electrons.mean() / 2.0
            var = electrons.mean() / 4.0 + (5.0 / 2.0) ** 2 + 1.0 / 12
            n = dn.size
            assert abs(dn.mean() - mu) < 5 * np.sqrt(var / n), (level, dn.mean(), mu)
            assert abs(dn.var() - var) < 5 * var * np.sqrt(2.0 / n), (level, dn.var(), var)
            means.append(dn.mean() - 64.0)
            variances.append(dn.var())
    slope, intercept = np.polyfit(means, variances, 1)
    assert slope == pytest.approx(1 / 2.0, rel=0.02)
    # intercept: read^2/g^2 + 1/12 - dark/g^2 * (1 - 1) ... the dark electrons are signal here:
    # var = (mean - black)/g + (read/g)^2 + 1/12, so the intercept is (read/g)^2 + 1/12
    assert intercept == pytest.approx(6.25 + 1 / 12, abs=3.0)


def test_full_well_and_adc_clip(ctx, params):
    """lambda = 1000 e- against a well of 800 e-: every pixel saturates (P(Poisson(1000) < 800)
    ~ 1e-10). With 12 bits DN = 800; with 8 bits the ADC clips at 255."""
    for bits, want_dn in [(12, 800), (8, 255)]:
        s = turb.Sensor(electrons_per_unit=1000.0, full_well=800.0, gain=1.0, read_noise=0.0, adc_bits=bits)
        with make(ctx, params, s) as sim:
            y = sim.render(flat(1.0), 0)
        # y = (DN - black) * float32(gain / electrons_per_unit), as the kernel computes it
        assert np.all(y == np.float32(want_dn) * np.float32(1.0 / 1000.0)), bits


def test_tone_curves_against_their_formulas(ctx, params):
    """Same seed and frame: the sRGB and gamma frames are the formulas applied to the clipped
    linear frame (the draws do not depend on the tone)."""
    base = dict(electrons_per_unit=200.0, full_well=300.0, gain=0.3, read_noise=3.0, adc_bits=12, black_level=20.0)
    rng = np.random.default_rng(4)
    img = rng.uniform(0, 1.3, SHAPE + (3,)).astype(np.float32)
    with make(ctx, params, turb.Sensor(**base)) as sim:
        lin = sim.render(img, 2).astype(np.float64)
    assert lin.min() < 0 and lin.max() > 1  # both clips are exercised
    c = np.clip(lin, 0, 1)
    srgb = np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)
    with make(ctx, params, turb.Sensor(**base, tone="srgb")) as sim:
        got = sim.render(img, 2)
    np.testing.assert_allclose(got, srgb, rtol=2e-6, atol=2e-7)
    with make(ctx, params, turb.Sensor(**base, tone="gamma", gamma=1.8)) as sim:
        got = sim.render(img, 2)
    np.testing.assert_allclose(got, c ** (1 / 1.8), rtol=2e-6, atol=2e-7)


def test_frames_are_pure_functions_of_seed_and_index(ctx, params):
    s = {"read_noise": 3.0, "dark_current": 50.0}
    img = np.random.default_rng(1).uniform(0, 1, (64, 48, 3)).astype(np.float32)
    with make(ctx, params, s, shape=(64, 48)) as sim:
        a = sim.render(img, 5)
        b = sim.render(img, 4)
        c = sim.render(img, 5)
        streamed = dict(sim.frames(img, 3, start=3))
    np.testing.assert_array_equal(a, c)
    assert not np.array_equal(a, b)
    np.testing.assert_array_equal(streamed[5], a)
    np.testing.assert_array_equal(streamed[4], b)
    with make(ctx, params, s, shape=(64, 48)) as sim:
        np.testing.assert_array_equal(sim.render(img, 5), a)  # a fresh plan, any order
    # channels draw independently: corr of the noise between R and G is ~0
    flat_img = flat(0.3, (64, 48))
    with make(ctx, params, s, shape=(64, 48)) as sim:
        f = sim.render(flat_img, 0).astype(np.float64)
    r, g = f[..., 0].ravel() - f[..., 0].mean(), f[..., 1].ravel() - f[..., 1].mean()
    assert abs((r @ g) / np.sqrt((r @ r) * (g @ g))) < 5 / np.sqrt(r.size)


def test_sensor_off_is_bit_for_bit(ctx, params):
    img = np.random.default_rng(2).uniform(0, 1, (48, 40, 3)).astype(np.float32)
    with turb.Simulator(params, (48, 40), context=ctx, seed=3, geometry="paper") as sim:
        assert sim.sensor is None
        ref = sim.render(img, 1)
        assert "sensor" not in sim.plan_report()
    with turb.Simulator(params, (48, 40), context=ctx, seed=3, sensor=None, geometry="paper") as sim:
        np.testing.assert_array_equal(sim.render(img, 1), ref)
    with turb.Simulator(params, (48, 40), context=ctx, seed=3, sensor={}, geometry="paper") as sim:
        assert "sensor:" in sim.plan_report()
        assert not np.array_equal(sim.render(img, 1), ref)


def test_defaults_come_from_c():
    s = turb.Sensor()
    d = turb._turb.sensor_defaults()
    assert s.full_well == d["full_well"] == 10000.0
    assert s.adc_bits == 10 and s.tone == "linear"
    assert s.gain == pytest.approx(10000 / 1023)


@pytest.mark.parametrize("field,value,match", [
    ("read_noise", -1.0, r"sensor\.read_noise = -1 e-: must be finite, in \[0, 1e9\]"),
    ("adc_bits", 0, r"sensor\.adc_bits = 0: must be in 1\.\.24"),
    ("adc_bits", 25, r"sensor\.adc_bits = 25"),
    ("gain", 0.0, r"sensor\.gain"),
    ("full_well", 0.5, r"sensor\.full_well"),
    ("full_well", 1e7, r"sensor\.full_well"),
    ("electrons_per_unit", float("nan"), r"sensor\.electrons_per_unit"),
    ("dark_current", -2.0, r"sensor\.dark_current"),
    ("exposure_time", float("inf"), r"sensor\.exposure_time"),
    ("black_level", 1023.0, r"sensor\.black_level = 1023 DN: must be in \[0, 1023\)"),
    ("black_level", -1.0, r"sensor\.black_level"),
])
def test_bad_values_name_the_field(field, value, match):
    with pytest.raises(turb.InvalidArgumentError, match=match):
        turb.Sensor(**{field: value})


def test_bad_gamma_tone_and_types(ctx, params):
    with pytest.raises(turb.InvalidArgumentError, match=r"sensor\.gamma"):
        turb.Sensor(tone="gamma", gamma=0.0)
    turb.Sensor(tone="srgb", gamma=0.0)  # gamma is unused without the gamma curve
    with pytest.raises(ValueError, match=r"sensor\.tone = 'log'"):
        turb.Sensor(tone="log")
    with pytest.raises(TypeError, match=r"sensor\.tone"):
        turb.Sensor(tone=1)
    with pytest.raises(TypeError, match=r"sensor\.adc_bits"):
        turb.Sensor(adc_bits=10.0)
    with pytest.raises(TypeError, match=r"sensor\.read_noise"):
        turb.Sensor(read_noise="2")
    with pytest.raises(TypeError, match=r"sensor\.gain"):
        turb.Sensor(gain=True)
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['bits'\]"):
        make(ctx, params, {"bits": 8})
    with pytest.raises(TypeError, match=r"sensor must be None, turb.Sensor or a dict"):
        make(ctx, params, 12)
    with pytest.raises(turb.InvalidArgumentError, match=r"sensor\.read_noise"):
        make(ctx, params, {"read_noise": -3})


def test_render_stages_share_one_realisation(ctx, params):
    """stages: all = the default frame; warp + blur = the plan without the sensor; warp alone
    = turb.warp of the frame's own field; bad stage lists refused before any device work."""
    p = turb.preset("fig10")
    img = np.random.default_rng(6).uniform(0, 1, (40, 36, 3)).astype(np.float32)
    s = {"read_noise": 3.0}
    with turb.Simulator(p, (40, 36), context=ctx, blur="mean", seed=2, sensor=s, geometry="paper") as sim, \
            turb.Simulator(p, (40, 36), context=ctx, blur="mean", seed=2, geometry="paper") as plain:
        full = sim.render(img, 3)
        np.testing.assert_array_equal(sim.render(img, 3, stages=("warp", "blur", "sensor")), full)
        np.testing.assert_array_equal(sim.render(img, 3, stages=["sensor", "blur", "warp"]), full)
        np.testing.assert_array_equal(sim.render(img, 3, stages=("warp", "blur")), plain.render(img, 3))
        tilt = sim.render(img, 3, method="gather", stages=("warp",))
        np.testing.assert_array_equal(tilt, turb.warp(img, sim.field(3), method="gather"))
        with pytest.raises(ValueError, match=r"stages = \(\): must be a non-empty list"):
            sim.render(img, 3, stages=())
        with pytest.raises(ValueError, match=r"stages = \('warp', 'warp'\)"):
            sim.render(img, 3, stages=("warp", "warp"))
        with pytest.raises(ValueError, match=r"stages = \('psf',\)"):
            sim.render(img, 3, stages=("psf",))
        with pytest.raises(TypeError, match=r"stages must be a list or tuple"):
            sim.render(img, 3, stages="warp")


def test_draws_are_per_element_whatever_the_frame_size(ctx):
    """The kernel groups eight elements per work-item, with a partial group at the end; the
    draws are keyed by the element index alone, so a 1 x 429 frame (a partial last group) is
    the first 429 elements of a 1 x 440 frame of the same values (no tilt: Cn^2 = 0)."""
    p = turb.preset("fig10").replace(cn2=0.0)
    s = {"electrons_per_unit": 500.0, "read_noise": 2.0, "dark_current": 30.0}
    vals = np.random.default_rng(9).uniform(0, 1, 440).astype(np.float32)
    out = []
    for w in (429, 440):
        with turb.Simulator(p, (1, w), context=ctx, blur="none", seed=4, sensor=s, geometry="paper") as sim:
            out.append(sim.render(vals[:w].reshape(1, w), 6))
    np.testing.assert_array_equal(out[0][0], out[1][0, :429])
    # the noise is there: shot noise alone gives sqrt(v / 500) ~ 0.03 rms at v ~ 0.5
    assert np.std(out[1][0] - vals) > 0.015


def test_cli_render_sensor_and_wavelengths(tmp_path):
    """turb render --sensor / --wavelengths: the file equals the Simulator's frame (16-bit PNG
    of it), and bad values fail before anything is written, naming the option."""
    import subprocess
    import sys

    def run(*a):
        return subprocess.run([sys.executable, "-m", "turb", "render", "chart", *a], capture_output=True, text=True,
                              timeout=600)

    out = tmp_path / "r.exr"
    r = run("-o", str(out), "--index", "2", "--sensor", '{"read_noise": 3, "tone": "srgb"}',
            "--wavelengths", "610e-9,550e-9,465e-9")
    assert r.returncode == 0, r.stderr
    got = turb.read_exr(str(out))[0]
    from turb.chart import test_chart as make_chart
    chart = make_chart()
    sim = turb.Simulator(turb.preset("fig10"), chart.shape[:2], sensor={"read_noise": 3, "tone": "srgb"},
                         wavelengths=(610e-9, 550e-9, 465e-9))  # the CLI's default geometry
    np.testing.assert_array_equal(got, sim.render(chart, 2))
    for args, msg in [(("--sensor", "{read_noise: 3}"), "--sensor: not JSON"),
                      (("--sensor", "[3]"), "--sensor: must be a JSON object"),
                      (("--sensor", '{"adc_bits": 0}'), "--sensor: sensor.adc_bits = 0"),
                      (("--sensor", '{"bits": 8}'), "--sensor: sensor: unknown field"),
                      (("--wavelengths", "red,green,blue"), "--wavelengths: must be comma-separated"),
                      (("--wavelengths", "550e-9,600e-9"), "the simulator's wavelengths give 2")]:
        bad = tmp_path / "bad.png"
        r = run("-o", str(bad), *args)
        assert r.returncode == 2 and msg in r.stderr, (args, r.stderr)
        assert not bad.exists()
