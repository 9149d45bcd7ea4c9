"""Rendering, frame streams and the command line: frames are addressable and
bit-identical however they are produced; bad input fails clearly and writes
nothing."""

import os
import subprocess
import sys

import numpy as np
import pytest

import turb
from turb.cli.validate import validate
from turb.chart import test_chart as make_chart

# slow (references, subprocesses, property runs): left out by scripts/test.sh --quick
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def sim(ctx):
    # tilt only: these tests compare render with the warp of the field (blur: test_blur.py)
    return turb.Simulator(turb.preset("fig10"), (96, 128), seed=3, context=ctx, blur="none")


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
    assert sorted(os.listdir(d1)) == [f"frame_{i:06d}.exr" for i in range(4)] + ["turb_video.json"]
    assert sorted(os.listdir(d2)) == ["frame_000002.exr", "frame_000003.exr", "turb_video.json"]
    for f in sorted(os.listdir(d2))[:2]:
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
    png, js, res = validate(turb.preset("fig10"), (48, 64), frames=60, out_dir=str(tmp_path))
    assert os.path.getsize(png) > 1000
    import json
    data = json.load(open(js))
    assert set(data["methods"]) == {"exact", "paper"}
    for m, r in data["methods"].items():
        emp = np.array(r["empirical_par"])
        real = np.array(r["realised_par"])
        assert np.all(np.abs(emp - real) < 0.25)  # 60 fields: loose Monte Carlo bound


def test_cli_help_and_devices():
    r = _turb("--help")
    assert r.returncode == 0 and "render" in r.stdout and "video" in r.stdout
    r = _turb("devices")
    assert r.returncode == 0 and "0:0" in r.stdout


def _complete_frames(d, shape):
    """Every frame file in d reads back completely with the right shape; no temporary files."""
    names = sorted(os.listdir(d))
    assert not [n for n in names if n.startswith(".") or "turbtmp" in n], names
    names = [n for n in names if n.startswith("frame_")]  # beside them: the sidecar turb_video.json
    for n in names:
        img = turb.read_exr(str(d / n))[0]
        assert img.shape[:2] == shape, (n, img.shape)
    return names


def test_cli_video_sigterm_leaves_complete_files_and_resumes(tmp_path):
    """SIGTERM mid-run: exit 130, only complete frames on disk, and --start resumes
    with frames bit-identical to an uninterrupted run."""
    import signal
    import time
    d = tmp_path / "v"
    args = [sys.executable, "-m", "turb", "video", "chart", "-o", str(d), "--frames", "400", "--seed", "5"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while time.time() - t0 < 120:
        if d.exists() and len([n for n in os.listdir(d) if n.startswith("frame_")]) >= 3:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "resume with --start" in err
    names = _complete_frames(d, (512, 512))
    assert 3 <= len(names) < 400
    # the files are a prefix 0..n-1 (frames are written in order, two at a time)
    idx = sorted(int(n[6:12]) for n in names)
    n = idx[-1] + 1
    assert idx == list(range(n)) or idx == list(range(n - 1)) + [n - 1]
    r = _turb("video", "chart", "-o", str(d), "--frames", "2", "--start", str(n), "--seed", "5")
    assert r.returncode == 0, r.stderr
    ref = tmp_path / "ref"
    r = _turb("video", "chart", "-o", str(ref), "--frames", "2", "--start", str(n), "--seed", "5")
    for i in (n, n + 1):
        f = f"frame_{i:06d}.exr"
        assert np.array_equal(turb.read_exr(str(d / f))[0], turb.read_exr(str(ref / f))[0])


def test_cli_video_full_disk_fails_clearly_and_leaves_no_partial_file(tmp_path):
    """A disk that fills up mid-run (RLIMIT_FSIZE makes writes past 1.5 MB fail with
    EFBIG, as ENOSPC would): a clear error, exit 2, and every file left is complete."""
    import resource
    import signal
    d = tmp_path / "full"

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # EFBIG instead of being killed
        resource.setrlimit(resource.RLIMIT_FSIZE, (1_500_000, 1_500_000))

    # float EXR without compression: 512 x 512 x 3 x 4 B = 3 MB per frame > the limit
    r = subprocess.run([sys.executable, "-m", "turb", "video", "chart", "-o", str(d), "--frames", "3",
                        "--compression", "none"], capture_output=True, text=True, timeout=600,
                       preexec_fn=limit)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "turb: error" in r.stderr and ("large" in r.stderr or "space" in r.stderr or "write" in r.stderr), r.stderr
    _complete_frames(d, (512, 512))
    assert [n for n in os.listdir(d) if n.startswith("frame_")] == []


def test_cli_video_unwritable_folder(tmp_path):
    """An output folder that cannot be created or written (here: below a regular file,
    which even root cannot write into; and /proc): a clear error, nothing written."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for out in (blocker / "sub", "/proc/turb-test-video"):
        r = _turb("video", "chart", "-o", str(out), "--frames", "2")
        assert r.returncode == 2 and "turb: error" in r.stderr and "output" in r.stderr.lower(), r.stderr
    assert os.listdir(tmp_path) == ["file"]
