"""Sensor and colour with depth: Simulator(depth=..., sensor=..., wavelengths=...)
(docs/depth.md, "Sensor and colour with depth").

References: the photon-transfer model of docs/sensor.md (EMVA 1288) applied in numpy to the
depth scene's own tilt-only frame, pixel by pixel (mean and variance of the DN against
mu = black + v epu / g and sigma^2 = v epu / g^2 + (read / g)^2 + 1/12); the colour model's
shared tilt (docs/colour.md: one field for every channel, drawn at params.wavelength, so with
no blur the frame is the depth frame without wavelengths)."""

import numpy as np
import pytest

import turb

SHAPE = (32, 48)
SENSOR = {"electrons_per_unit": 2000.0, "full_well": 20000.0, "gain": 2.0, "read_noise": 3.0, "adc_bits": 14,
          "black_level": 40.0}


def depth_map(p):
    """A near object at 0.15 L against the far field (one plane, at L, keeps the plans ~4 s:
    the stages after the warp do not depend on how the field was drawn)."""
    d = np.empty(SHAPE)
    d[:, :20], d[:, 20:] = 0.15 * p.distance, np.inf
    return d


def scene(rng):
    """A textured image with values in [0.05, 0.8] (no clip at black or the well)."""
    base = rng.random((SHAPE[0] // 4, SHAPE[1] // 4, 3))
    return (0.05 + 0.75 * np.kron(base, np.ones((4, 4, 1)))).astype(np.float32)


def test_sensor_with_depth_is_the_photon_transfer_model_on_the_depth_frame(p, ctx):
    img = scene(np.random.default_rng(3))
    sim = turb.Simulator(p, SHAPE, depth=depth_map(p), depth_planes=1, blur="none", sensor=SENSOR, seed=4,
                         context=ctx, measure_error=False)
    assert sim.sensor == turb.Sensor(**SENSOR)
    s = turb.Sensor(**SENSOR)
    zs_warp, zs_clean = [], []
    for t in range(4):
        tilt = sim.render(img, t, stages=("warp",)).astype(np.float64)
        y = sim.render(img, t).astype(np.float64)
        assert np.array_equal(sim.render(img, t, stages=("warp", "blur", "sensor")), y.astype(np.float32))
        assert np.array_equal(sim.render(tilt.astype(np.float32), t, stages=("sensor",)), y.astype(np.float32))
        dn = np.round(y * s.electrons_per_unit / s.gain + s.black_level)
        assert np.allclose((dn - s.black_level) * s.gain / s.electrons_per_unit, y, rtol=0, atol=1e-5)
        for v, out in ((tilt, zs_warp), (img.astype(np.float64), zs_clean)):
            lam = v * s.electrons_per_unit
            mu = s.black_level + lam / s.gain
            var = lam / s.gain**2 + (s.read_noise / s.gain) ** 2 + 1 / 12
            out.append(((dn - mu) / np.sqrt(var)).ravel())
    z = np.concatenate(zs_warp)
    n = z.size  # 18432 pixel values: standard errors 0.0074 (mean) and 0.0104 (mean square)
    assert abs(z.mean()) < 5 / np.sqrt(n), z.mean()
    assert abs(np.mean(z * z) - 1) < 5 * np.sqrt(2 / n), np.mean(z * z)
    # the same model against the undistorted image is far off: the sensor saw the warped frame
    assert np.mean(np.concatenate(zs_clean) ** 2) > 3
    # frames are pure functions of (seed, t), and the seed moves the sensor's draws
    assert np.array_equal(sim.render(img, 2), sim.render(img, 2))
    assert not np.array_equal(sim.render(img, 2), sim.render(img, 2, seed=5))
    # integers are rounded once, after the sensor
    u8 = np.clip(np.round(img * 255), 0, 255).astype(np.uint8)
    f = sim.render(u8.astype(np.float32), 1)
    assert np.array_equal(sim.render(u8, 1), np.clip(np.round(f), 0, 255).astype(np.uint8))
    sim.close()


def test_wavelengths_with_depth_share_the_depth_field(p, ctx):
    img = scene(np.random.default_rng(5))
    d = depth_map(p)
    mono = turb.Simulator(p, SHAPE, depth=d, depth_planes=1, blur="none", seed=7, context=ctx, measure_error=False)
    rgb = turb.Simulator(p, SHAPE, depth=d, depth_planes=1, blur="none", seed=7, context=ctx, measure_error=False,
                         wavelengths=(610e-9, 550e-9, 465e-9))
    assert rgb.wavelengths == (610e-9, 550e-9, 465e-9)
    assert np.array_equal(rgb.field(3), mono.field(3))
    assert np.array_equal(rgb.render(img, 3), mono.render(img, 3))
    for c in range(3):  # each channel moved by the one field
        assert np.array_equal(rgb.render(img, 3)[..., c], mono.render(img[..., c], 3))
    with pytest.raises(ValueError, match="channel"):
        rgb.render(img[..., :2], 0)
    mono.close(), rgb.close()


@pytest.mark.parametrize("kw, exc, word", [
    (dict(sensor={"read_noise": -1.0}), ValueError, "read_noise"),
    (dict(sensor="on"), TypeError, "sensor"),
    (dict(wavelengths=(550.0,)), ValueError, "wavelengths"),
    (dict(wavelengths=()), ValueError, "wavelengths"),
    (dict(exposure=0.02), ValueError, "exposure"),
    (dict(exposure_step=0.5), ValueError, "exposure_step"),
    (dict(exposure=0.02, wind=(3.0, 0.0)), ValueError, "wind"),
])
def test_bad_camera_input_with_depth(p, ctx, kw, exc, word):
    with pytest.raises(exc, match=word):
        turb.Simulator(p, SHAPE, context=ctx, measure_error=False, depth=np.full(SHAPE, 500.0), **kw)
