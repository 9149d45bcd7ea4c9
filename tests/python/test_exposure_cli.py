"""Exposure time on the command line : ``turb video --wind ... --exposure``.
Frames are checked against the Python API run independently; the sidecar and the
container tags record the exposure; bad options fail before any output."""

import json
import os

import numpy as np
import pytest

import turb
from turb import cli
from turb.chart import test_chart as make_chart
from turb.io.images import read_image, write_image

pytestmark = pytest.mark.slow

H, W = 64, 64
WIND = "0.3,0.1"


@pytest.fixture(scope="module")
def chart_path(tmp_path_factory):
    p = str(tmp_path_factory.mktemp("in") / "chart.exr")
    write_image(p, make_chart(H, W))
    return p


def _run(capsys, *args):
    rc = cli.main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_video_exposure_frames_sidecar_and_resume(tmp_path, capsys, chart_path):
    d = tmp_path / "v"
    common = ["--wind", WIND, "--fps", 30, "--layers", 2, "--seed", 4, "--blur", "none"]
    rc, _, err = _run(capsys, "video", chart_path, "-o", d, "--frames", 3, "--exposure", 0.02, *common)
    assert rc == 0, err
    img = read_image(chart_path)
    sim = turb.Simulator(turb.preset("fig10"), (H, W), seed=4, wind=(0.3, 0.1), frame_rate=30.0, layers=2,
                         blur="none", exposure=0.02)
    assert sim.exposure_subframes > 1
    for i in range(3):
        assert np.array_equal(read_image(os.path.join(d, f"frame_{i:06d}.exr")), sim.render(img, i))
    side = json.load(open(d / "turb_video.json"))
    assert side["settings"]["exposure"] == 0.02
    assert side["flow"]["exposure"] == 0.02 and side["flow"]["exposure_subframes"] == sim.exposure_subframes
    before = sorted(os.listdir(d))
    for extra in (["--exposure", 0.01], []):  # another exposure, or none, would splice two videos
        rc, _, err = _run(capsys, "video", chart_path, "-o", d, "--frames", 1, "--start", 3, *extra, *common)
        assert rc == 2 and "--start 3" in err, err
        assert sorted(os.listdir(d)) == before
    rc, _, err = _run(capsys, "video", chart_path, "-o", d, "--frames", 1, "--start", 3, "--exposure", 0.02, *common)
    assert rc == 0, err
    assert np.array_equal(read_image(os.path.join(d, "frame_000003.exr")), sim.render(img, 3))


def test_video_exposure_zero_is_the_instantaneous_run(tmp_path, capsys, chart_path):
    a, b = tmp_path / "a", tmp_path / "b"
    common = ["--wind", WIND, "--fps", 30, "--seed", 1, "--frames", 2]
    assert _run(capsys, "video", chart_path, "-o", a, *common)[0] == 0
    assert _run(capsys, "video", chart_path, "-o", b, "--exposure", 0, *common)[0] == 0
    for i in range(2):
        f = f"frame_{i:06d}.exr"
        assert np.array_equal(read_image(os.path.join(a, f)), read_image(os.path.join(b, f)))
    assert "exposure" not in json.load(open(b / "turb_video.json"))["settings"]


def test_container_records_the_exposure(tmp_path, capsys, chart_path):
    av = pytest.importorskip("av")
    out = tmp_path / "e.mkv"
    rc, _, err = _run(capsys, "video", chart_path, "-o", out, "--frames", 2, "--wind", WIND, "--fps", 30,
                      "--exposure", 0.01)
    assert rc == 0, err
    with av.open(str(out)) as c:
        meta = {k.lower(): v for k, v in c.metadata.items()}
    assert json.loads(meta["comment"])["exposure_s"] == 0.01
    assert json.loads(meta["frozen_flow"])["exposure"] == 0.01


@pytest.mark.parametrize("extra, needle", [
    (["--exposure", "0.01"], "--exposure needs a wind"),
    (["--wind", "1,0", "--exposure", "-1"], "--exposure -1.0: the exposure time must be in [0, 1e+06] s"),
    (["--wind", "1,0", "--exposure", "nan"], "--exposure nan"),
    (["--wind", "1,0", "--exposure", "1e7"], "must be in [0, 1e+06] s"),
])
@pytest.mark.parametrize("out", ["frames", "clip.mkv"])
def test_bad_exposure_fails_clearly_and_writes_nothing(tmp_path, capsys, chart_path, extra, needle, out):
    target = tmp_path / "o" / out
    rc, _, err = _run(capsys, "video", chart_path, "-o", target, "--frames", 2, *extra)
    assert rc == 2
    assert needle in err, err
    assert not (tmp_path / "o").exists()
