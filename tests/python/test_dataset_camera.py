"""The dataset engine's components and camera (turb/dataset/camera.py): ``tilt`` (warp only) and
``blur`` (blur only) come from the distorted frame's realisation, the sensor (with per-scene
distributions of its fields) and the wavelengths are recorded in the manifest and reproduce
bit for bit, and bad camera configs are refused before any work, naming the key.

References: the tilt component against turb.warp of the sample's own field (an independent
entry point, tests/python/test_warp.py), the blur component against the numpy blur of
tests/reference/blur_reference.py with turb.mtf's short exposure, and the distorted frame
without sensor against that numpy blur applied to the tilt component (the mean blur is
linear and shift-invariant)."""

import json

import numpy as np
import pytest

import turb
import turb.dataset as td
from reference import blur_reference as bref

pytest.importorskip("pyarrow")

BASE = {"images": ["chart"], "size": [48, 40], "samples": 4, "frames_per_scene": 2, "seed": 3,
        "scene": {"preset": "fig10", "cn2": {"loguniform": [2e-15, 8e-15]}}, "samples_per_shard": 4,
        "format": "npy", "simulator_options": {"blur": "mean"}}


def test_components_from_one_realisation(tmp_path):
    cfg = dict(BASE, outputs=["clean", "distorted", "field", "tilt", "blur"])
    d = str(tmp_path / "c")
    td.generate(cfg, d, workers=0, progress=False)
    ds = td.open(d)
    assert len(ds) == 4
    for s in ds:
        m = s["meta"]
        assert m["file_tilt"] and m["file_blur"] and m["sensor"] is None and m["wavelengths"] is None
        clean, field = s["clean"], s["field"]
        tilt = turb.warp(clean, field, method=m["warp"])
        assert np.array_equal(s["tilt"], tilt)
        p = td.params_of(m)
        otf = lambda nx, ny: turb.mtf(np.stack([nx, ny], -1), p, "short")  # noqa: E731
        sim = td.simulator_of(m)
        info = sim.blur_info
        want_blur = bref.blur(clean, otf, info["grid_height"], info["grid_width"])
        assert np.max(np.abs(s["blur"] - want_blur)) < 3e-6
        want = bref.blur(tilt, otf, info["grid_height"], info["grid_width"])
        assert np.max(np.abs(s["distorted"] - want)) < 3e-6
        assert np.array_equal(sim.render(clean, m["index"], method=m["warp"]), s["distorted"])
    # the default outputs are as before (no components)
    assert td.validate_config(BASE)["outputs"] == ["clean", "distorted", "field"]


def test_sensor_and_wavelengths_in_the_manifest_reproduce(tmp_path):
    cfg = dict(BASE, outputs=["clean", "distorted", "tilt"], simulator_options={
        "blur": "mean", "wavelengths": [610e-9, 550e-9, 465e-9],
        "sensor": {"read_noise": {"uniform": [1.0, 6.0]}, "adc_bits": {"choice": [8, 12]}, "tone": "srgb",
                   "electrons_per_unit": 3000.0}})
    d = str(tmp_path / "s")
    td.generate(cfg, d, workers=0, progress=False)
    seen = set()
    for s in td.open(d):
        m = s["meta"]
        sensor = json.loads(m["sensor"])
        assert 1.0 <= sensor["read_noise"] <= 6.0 and sensor["adc_bits"] in (8, 12)
        assert sensor["tone"] == "srgb" and sensor["electrons_per_unit"] == 3000.0
        assert m["wavelengths"] == [610e-9, 550e-9, 465e-9]
        assert json.loads(m["simulator_options"])["sensor"] == sensor
        seen.add((m["scene"], sensor["read_noise"]))
        sim = td.simulator_of(m)
        assert sim.sensor == turb.Sensor(**sensor) and sim.wavelengths == (610e-9, 550e-9, 465e-9)
        assert np.array_equal(sim.render(s["clean"], m["index"], method=m["warp"]), s["distorted"])
        # the tilt component has no sensor noise: it is the warp of the field
        assert np.array_equal(s["tilt"], sim.render(s["clean"], m["index"], method=m["warp"], stages=("warp",)))
        q = np.round(s["distorted"] * 1e4)  # sRGB of a quantised signal: few distinct values
        assert len(np.unique(q)) < s["distorted"].size
    assert len({r for _, r in seen}) == 2  # one draw per scene, two scenes


@pytest.mark.parametrize("opts, outputs, key", [
    ({"sensor": {"read_noise": -1.0}}, None, "simulator_options.sensor.read_noise"),
    ({"sensor": {"adc_bits": 0}}, None, "simulator_options.sensor.adc_bits"),
    ({"sensor": {"read_noise": {"uniform": [-2.0, 3.0]}}}, None, "simulator_options.sensor.read_noise"),
    ({"sensor": {"bits": 8}}, None, "simulator_options.sensor.bits"),
    ({"sensor": {"tone": "log"}}, None, "simulator_options.sensor.tone"),
    ({"sensor": 3}, None, "simulator_options.sensor"),
    ({"wavelengths": [550e-9, 600e-9]}, None, "simulator_options.wavelengths"),
    ({"wavelengths": [550.0, 600.0, 650.0]}, None, "simulator_options.wavelengths"),
    ({"wavelengths": [5e-7, 6e-7, 7e-7], "blur": "random"}, None, "simulator_options.wavelengths"),
    ({"blur": "none"}, ["clean", "blur"], "outputs"),
    ({}, ["clean", "psf"], "outputs"),
])
def test_bad_camera_config_names_the_key_before_any_work(tmp_path, opts, outputs, key):
    cfg = dict(BASE, simulator_options=opts)
    if outputs:
        cfg["outputs"] = outputs
    d = tmp_path / "bad"
    with pytest.raises(td.DatasetConfigError, match=key.replace(".", r"\.")):
        td.generate(cfg, str(d), workers=0, progress=False)
    assert not d.exists()
