"""Rendering, frame streams and the command line: frames are addressable and
bit-identical however they are produced; bad input fails clearly and writes
nothing."""

import os
import subprocess
import sys

import numpy as np
import pytest

import turb
from turb import cli
from turb.chart import test_chart as make_chart


@pytest.fixture(scope="module")
def sim(ctx):
    return turb.Simulator(turb.preset("fig10"), (96, 128), seed=3, context=ctx)


def test_render_is_warp_of_field(sim):
    img = make_chart(96, 128)
    for method in ("scatter", "gather"):
        a = sim.render(img, 5, method=method)
        b = turb.warp(img, sim.field(5), method=method, context=sim.context)
        assert np.array_equal(a, b)
        assert a.shape == img.shape and a.dtype == img.dtype


def test_frames_stream_equals_render_any_order(sim):
    img = make_chart(96, 128)
    got = dict(sim.frames(img, 5, start=2))
    assert sorted(got) == [2, 3, 4, 5, 6]
    for i in (6, 2, 4):
        assert np.array_equal(got[i], sim.render(img, i))


def test_render_dtypes(sim):
    img8 = (make_chart(96, 128) * 255).astype(np.uint8)
    out = sim.render(img8, 0)
    assert out.dtype == np.uint8 and out.shape == img8.shape
    grey = make_chart(96, 128)[..., 0].astype(np.float64)
    out = sim.render(grey, 0)
    assert out.dtype == np.float64 and out.shape == grey.shape


def test_render_bad_input(sim):
    img = make_chart(96, 128)
    with pytest.raises(ValueError, match="shape"):
        sim.render(img[:50], 0)
    with pytest.raises(TypeError, match="dtype"):
        sim.render(img.astype(np.int32), 0)
    bad = img.copy()
    bad[3, 3, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        sim.render(bad, 0)
    with pytest.raises(ValueError, match="method"):
        sim.render(img, 0, method="splat")
    with pytest.raises(ValueError, match="count"):
        list(sim.frames(img, 0))


def _turb(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "turb", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=600)


def test_cli_render_and_field(tmp_path):
    out = tmp_path / "r.png"
    field = tmp_path / "f.exr"
    r = _turb("render", "chart", "-o", str(out), "--index", "3", "--save-field", str(field))
    assert r.returncode == 0, r.stderr
    assert out.exists() and field.exists()
    a, names = turb.read_exr(str(field))
    assert names == ["dx", "dy"] and a.shape == (512, 512, 2)
    sim = turb.Simulator(turb.preset("fig10"), (512, 512))
    assert np.array_equal(a, sim.field(3))


def test_cli_video_resume_gives_same_frames(tmp_path):
    d1, d2 = tmp_path / "a", tmp_path / "b"
    r = _turb("video", "chart", "-o", str(d1), "--frames", "4", "--seed", "7")
    assert r.returncode == 0, r.stderr
    assert "frames/s" in r.stderr
    r = _turb("video", "chart", "-o", str(d2), "--frames", "2", "--start", "2", "--seed", "7")
    assert r.returncode == 0, r.stderr
    assert sorted(os.listdir(d1)) == [f"frame_{i:06d}.exr" for i in range(4)]
    assert sorted(os.listdir(d2)) == ["frame_000002.exr", "frame_000003.exr"]
    for f in os.listdir(d2):
        assert np.array_equal(turb.read_exr(str(d1 / f))[0], turb.read_exr(str(d2 / f))[0])


def test_cli_bad_input_writes_nothing(tmp_path):
    d = tmp_path / "out"
    r = _turb("video", "chart", "-o", str(d), "--frames", "0")
    assert r.returncode == 2 and "frames" in r.stderr
    assert not d.exists() or os.listdir(d) == []
    r = _turb("render", str(tmp_path / "missing.png"), "-o", str(tmp_path / "x.png"))
    assert r.returncode == 2 and "no such file" in r.stderr
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not an image at all")
    r = _turb("render", str(junk), "-o", str(tmp_path / "x.png"))
    assert r.returncode == 2 and "not a readable image" in r.stderr
    r = _turb("render", "chart", "-o", "/proc/turb-test/x.png")
    assert r.returncode == 2
    r = _turb("render", "chart", "-o", str(tmp_path / "x.png"), "--cn2", "-1")
    assert r.returncode == 2 and "cn2" in r.stderr
    assert not (tmp_path / "x.png").exists()
    leftovers = [f for f in os.listdir(tmp_path) if f.startswith(".")]
    assert leftovers == []


def test_cli_validate_writes_plot_and_json(tmp_path):
    png, js, res = cli.validate(turb.preset("fig10"), (48, 64), frames=60, out_dir=str(tmp_path))
    assert os.path.getsize(png) > 1000
    import json
    data = json.load(open(js))
    assert set(data["methods"]) == {"exact", "paper"}
    for m, r in data["methods"].items():
        emp = np.array(r["empirical_par"])
        real = np.array(r["realized_par"])
        assert np.all(np.abs(emp - real) < 0.25)  # 60 fields: loose Monte Carlo bound


def test_cli_help_and_devices():
    r = _turb("--help")
    assert r.returncode == 0 and "render" in r.stdout and "video" in r.stdout
    r = _turb("devices")
    assert r.returncode == 0 and "0:0" in r.stdout
