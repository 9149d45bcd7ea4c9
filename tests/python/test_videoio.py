"""Video-container output (turb.io.video, `turb video -o clip.mkv|clip.mp4`): frames
decoded back by PyAV (FFmpeg's decoders, independent of the encoder settings
used here) against the rendered float frames quantised in the test itself
(round(clip(v, 0, 1) * (2^b - 1))): FFV1 and H.264 crf 0 exactly, H.264 crf 18
within a PSNR bound; the container's frame rate and scene metadata; SIGTERM
finalisation; bad codec / extension errors that write nothing."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import turb
from turb.io import video as videoio
from turb.chart import test_chart as make_chart

av = pytest.importorskip("av")

H, W = 64, 96


@pytest.fixture(scope="module")
def frames(ctx):
    sim = turb.Simulator(turb.preset("fig10"), (H, W), seed=9, context=ctx)
    img = make_chart(H, W)
    return sim, img, [f for _, f in sim.frames(img, 6)]


def expected(frame, bits):
    """The documented float -> integer rule, written out here: the product in float32,
    rounded half to even."""
    return np.rint(np.clip(frame, 0, 1).astype(np.float32) * np.float32(2**bits - 1)).astype(np.int64)


def decode(path, fmt):
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        rate = s.average_rate
        meta = dict(c.metadata)
        out = [f.to_ndarray(format=fmt).astype(np.int64) for f in c.decode(video=0)]
        name = s.codec_context.name
    return out, rate, {k.lower(): v for k, v in meta.items()}, name


def leftovers(d):
    return [n for n in os.listdir(d) if n.startswith(".")]


@pytest.mark.parametrize("bits, fmt", [(8, "rgb24"), (16, "rgb48le")])
def test_ffv1_lossless(tmp_path, frames, bits, fmt):
    sim, img, fr = frames
    p = tmp_path / "clip.mkv"
    n = videoio.write_container(enumerate(fr), p, H, W, 3, fps=30, bit_depth=bits,
                                metadata={"comment": "x"})
    assert n == len(fr)
    got, rate, meta, name = decode(p, fmt)
    assert name == "ffv1" and rate == 30 and len(got) == len(fr)
    for g, f in zip(got, fr):
        assert np.array_equal(g, expected(f, bits))
    assert leftovers(tmp_path) == []


def test_ffv1_grey_and_rgba(tmp_path, frames):
    sim, img, fr = frames
    grey = [f[:, :, 1] for f in fr[:3]]
    p = tmp_path / "g.mkv"
    videoio.write_container(enumerate(grey), p, H, W, 1)
    got, *_ = decode(p, "gray16le")  # 8-bit grey widened by the decoder's scaler: v * 257
    for g, f in zip(got, grey):
        assert np.array_equal(g, expected(f, 8) * 257)
    rgba = [np.concatenate([f, f[:, :, :1] * 0.5], axis=2) for f in fr[:3]]
    p = tmp_path / "a.mkv"
    videoio.write_container(enumerate(rgba), p, H, W, 4, bit_depth=16)
    got, *_ = decode(p, "rgba64le")
    for g, f in zip(got, rgba):
        assert np.array_equal(g, expected(f, 16))


def test_h264_crf0_lossless_rgb(tmp_path, frames):
    sim, img, fr = frames
    p = tmp_path / "clip.mp4"
    videoio.write_container(enumerate(fr), p, H, W, 3, crf=0)
    got, rate, meta, name = decode(p, "rgb24")
    assert name == "h264" and len(got) == len(fr) and rate == 25
    for g, f in zip(got, fr):
        assert np.array_equal(g, expected(f, 8))


@pytest.mark.parametrize("shape", [(H, W), (H + 1, W + 1)])  # even sides: 4:2:0, an odd side: 4:4:4
def test_h264_lossy_psnr(tmp_path, ctx, shape):
    h, w = shape
    sim = turb.Simulator(turb.preset("fig10"), shape, seed=2, context=ctx)
    fr = [f for _, f in sim.frames(make_chart(h, w), 4)]
    p = tmp_path / "clip.mp4"
    videoio.write_container(enumerate(fr), p, h, w, 3)  # crf 18
    got, *_ = decode(p, "rgb24")
    assert len(got) == len(fr)
    for g, f in zip(got, fr):
        ref = expected(f, 8)
        mse = np.mean((g - ref) ** 2.0)
        psnr = 10 * np.log10(255.0**2 / mse)
        # the warped resolution chart is hard content (sharp edges everywhere): measured
        # 29.4 dB (64x96, 4:2:0) and 30.1 dB (512^2) at crf 18, 31 dB in 4:4:4; a frame
        # off by one index, or swapped channels, gives < 15 dB
        assert psnr > 27, psnr


def test_cli_metadata_and_rate(tmp_path):
    p = tmp_path / "c.mkv"
    r = subprocess.run([sys.executable, "-m", "turb", "video", "chart", "-o", str(p), "--frames", "3",
                        "--fps", "12.5", "--seed", "4", "--distance", "1500"], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    assert "3/3 frames" in r.stderr  # the progress bar
    got, rate, meta, name = decode(p, "rgb24")
    assert len(got) == 3 and float(rate) == 12.5 and name == "ffv1"
    info = json.loads(meta["comment"])
    want = turb.preset("fig10").replace(distance=1500.0).as_dict()
    assert info["params"] == json.loads(json.dumps(want))
    assert info["seed"] == 4 and info["fps"] == 12.5 and info["first_frame"] == 0 and info["method"] == "exact"
    sim = turb.Simulator(turb.preset("fig10").replace(distance=1500.0), (512, 512), seed=4)
    assert np.array_equal(got[2], expected(sim.render(make_chart(512, 512), 2), 8))


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_cli_signal_finalises_container(tmp_path, sig):
    """SIGTERM / SIGINT mid-run: exit 130 and a complete file whose frames are exactly
    frames 0..n-1 (n >= the frames the progress bar had counted)."""
    p = tmp_path / "clip.mkv"
    proc = subprocess.Popen([sys.executable, "-m", "turb", "video", "chart", "-o", str(p), "--frames", "400",
                             "--seed", "5"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while time.time() - t0 < 180:  # wait until the encoder has written a few frames
        tmp = [n for n in os.listdir(tmp_path) if n.startswith(".clip.mkv")]
        if tmp and os.path.getsize(tmp_path / tmp[0]) > 300_000:
            break
        time.sleep(0.05)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "finalised" in err
    assert leftovers(tmp_path) == []
    got, rate, meta, name = decode(p, "rgb24")
    counted = [int(s.split("/")[0]) for s in err.replace("\r", "\n").split("] ")[1:] if "/" in s]
    n = len(got)
    assert 1 <= n < 400 and n >= max(counted, default=0)
    sim = turb.Simulator(turb.preset("fig10"), (512, 512), seed=5)
    img = make_chart(512, 512)
    for i in (0, n - 1):
        assert np.array_equal(got[i], expected(sim.render(img, i), 8)), i


@pytest.mark.parametrize("extra, needle", [
    (["-o", "{d}/x.avi"], "supported are .mkv and .mp4"),
    (["-o", "{d}/x.mp4", "--codec", "ffv1"], "use .mkv for ffv1"),
    (["-o", "{d}/x.mkv", "--crf", "60", "--codec", "h264"], "crf = 60: must be an integer in 0..51"),
    (["-o", "{d}/x.mkv", "--crf", "10"], "crf = 10: only for codec h264"),
    (["-o", "{d}/x.mp4", "--bit-depth", "16"], "bit_depth = 16: only for codec ffv1"),
    (["-o", "{d}/x.mkv", "--fps", "0"], "fps = 0.0: must be in (0, 1000]"),
    (["-o", "{d}/frames", "--codec", "h264"], "are for .mkv/.mp4 outputs"),
])
def test_cli_bad_container_args(tmp_path, extra, needle):
    args = [a.format(d=tmp_path) for a in extra]
    r = subprocess.run([sys.executable, "-m", "turb", "video", "chart", "--frames", "2", *args],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 2 and needle in r.stderr, r.stderr
    assert os.listdir(tmp_path) == []


def test_writer_errors_leave_nothing(tmp_path, frames):
    sim, img, fr = frames
    p = tmp_path / "e.mkv"

    def broken():
        yield 0, fr[0]
        yield 1, fr[1]
        raise RuntimeError("device lost")

    with pytest.raises(RuntimeError, match="device lost"):
        videoio.write_container(broken(), p, H, W, 3)
    assert os.listdir(tmp_path) == []
    with pytest.raises(ValueError, match="frame shape"):
        videoio.write_container(enumerate([fr[0][:10]]), p, H, W, 3)
    assert os.listdir(tmp_path) == []
    with pytest.raises(ValueError, match="channels = 2"):
        videoio.VideoWriter(p, H, W, 2)
    with pytest.raises(ValueError, match="height and width"):
        videoio.VideoWriter(tmp_path / "e.mp4", 1, W, 3)
    assert os.listdir(tmp_path) == []


def test_quantize_rule():
    v = np.array([-1, 0, 0.5, 0.25, 1, 2, np.nan, -np.inf, np.inf], np.float32)
    # 0.5 * 255 = 127.5 rounds to even (128); NaN -> 0; clipping at both ends
    assert videoio.quantize(v, 8).tolist() == [0, 0, 128, 64, 255, 255, 0, 0, 255]
    assert videoio.quantize(np.float32([1, 0.5]), 16).tolist() == [65535, 32768]


def test_cli_folder_default_is_uncompressed_float_and_writers_agree(tmp_path):
    """The measured default of `turb video` folders (uncompressed float32 EXR) holds the
    rendered frames bit for bit, and more writer threads give the same files."""
    OpenEXR = pytest.importorskip("OpenEXR")
    a, b = tmp_path / "a", tmp_path / "b"
    for d, extra in ((a, []), (b, ["--writers", "4"])):
        r = subprocess.run([sys.executable, "-m", "turb", "video", "chart", "-o", str(d), "--frames", "3",
                            "--seed", "8", *extra], capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
    names = sorted(os.listdir(a))
    assert names == sorted(os.listdir(b)) == [f"frame_{i:06d}.exr" for i in range(3)] + ["turb_video.json"]
    names = names[:3]
    sim = turb.Simulator(turb.preset("fig10"), (512, 512), seed=8)
    img = make_chart(512, 512)
    for i, n in enumerate(names):
        assert (a / n).read_bytes() == (b / n).read_bytes()
        hdr = OpenEXR.File(str(a / n), header_only=True).header()
        assert hdr["compression"] == OpenEXR.NO_COMPRESSION
        ch = OpenEXR.File(str(a / n), separate_channels=True).channels()
        want = sim.render(img, i)
        for k, c in enumerate("RGB"):
            assert ch[c].pixels.dtype == np.float32
            assert np.array_equal(ch[c].pixels.view(np.uint32), want[:, :, k].view(np.uint32))
    r = subprocess.run([sys.executable, "-m", "turb", "video", "chart", "-o", str(tmp_path / "c"), "--frames",
                        "1", "--writers", "0"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 2 and "writers = 0: must be an integer in 1..64" in r.stderr, r.stderr
