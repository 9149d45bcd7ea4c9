"""turb video --sensor / --wavelengths: every frame file equals the frame of a Simulator built
with the same sensor and wavelengths (turb.Simulator.render, an independent entry point), the
settings are recorded in the folder's sidecar and the container's tags, and bad values fail
before any frame or folder is written, naming the option."""

import json
import os

import numpy as np
import pytest

import turb
from turb.chart import test_chart as make_chart
from turb.cli import main
from turb.io.images import write_image

SENSOR = {"read_noise": 3.0, "adc_bits": 12, "tone": "srgb"}
WAVES = "610e-9,550e-9,465e-9"


@pytest.fixture(scope="module")
def image(tmp_path_factory):
    p = str(tmp_path_factory.mktemp("img") / "chart.png")
    write_image(p, make_chart(64, 64)[:24, :32])
    return p


def test_frames_equal_the_simulator_and_sidecar_records(image, tmp_path):
    out = str(tmp_path / "v")
    rc = main(["video", image, "-o", out, "--frames", "2", "--start", "3", "--blur", "mean",
               "--sensor", json.dumps(SENSOR), "--wavelengths", WAVES])
    assert rc == 0
    img = turb.io.images.read_image(image)
    sim = turb.Simulator(turb.preset("fig10"), img.shape[:2], blur="mean", sensor=SENSOR,
                         wavelengths=[float(x) for x in WAVES.split(",")])
    for i in (3, 4):
        got = turb.read_exr(os.path.join(out, f"frame_{i:06d}.exr"))[0]
        np.testing.assert_array_equal(got, sim.render(img, i))
    side = json.load(open(os.path.join(out, "turb_video.json")))["settings"]
    assert side["wavelengths"] == [610e-9, 550e-9, 465e-9]
    assert side["sensor"]["read_noise"] == 3.0 and side["sensor"]["adc_bits"] == 12 and side["sensor"]["tone"] == "srgb"
    # a resume with another sensor would splice two cameras: refused, naming the setting
    with pytest.raises(ValueError, match="differing: sensor"):
        from turb.cli.video import run_video
        run_video(img, turb.preset("fig10"), out, 1, start=5, blur="mean", progress=False,
                  camera={"sensor": {"read_noise": 4.0, "adc_bits": 12, "tone": "srgb"},
                          "wavelengths": [610e-9, 550e-9, 465e-9]})


def test_container_tags(image, tmp_path):
    av = pytest.importorskip("av")
    out = str(tmp_path / "v.mkv")
    assert main(["video", image, "-o", out, "--frames", "2", "--blur", "mean", "--sensor", '{"read_noise": 2}',
                 "--wavelengths", WAVES]) == 0
    with av.open(out) as c:
        tags = json.loads(c.metadata.get("comment") or c.metadata.get("COMMENT"))
    assert tags["sensor"]["read_noise"] == 2.0 and tags["wavelengths"] == [610e-9, 550e-9, 465e-9]


@pytest.mark.parametrize("args, msg", [
    (["--sensor", '{"bits": 8}'], "--sensor: sensor: unknown field"),
    (["--sensor", "[1]"], "--sensor: must be a JSON object"),
    (["--wavelengths", "550e-9,600e-9"], "--wavelengths: 2 wavelengths for an image of 3 channel(s)"),
    (["--wavelengths", "5e-2,5e-7,5e-7"], "--wavelengths: wavelengths[0]"),
    (["--wavelengths", WAVES, "--blur", "random"], "--wavelengths: not with --blur random"),
])
@pytest.mark.parametrize("ext", ["", ".mkv"])
def test_bad_camera_refused_before_writing(image, tmp_path, capsys, args, msg, ext):
    out = str(tmp_path / ("v" + ext))
    assert main(["video", image, "-o", out, "--frames", "1", *args]) == 2
    assert msg in capsys.readouterr().err
    assert os.listdir(tmp_path) == []
