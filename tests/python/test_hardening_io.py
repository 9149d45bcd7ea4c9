"""Findings of the second adversarial pass on the image formats, output folders,
interrupts and the command line (issue "Hardening, round 2"). Each test reproduces
the finding as it was reported, then checks the fix."""

import os

import numpy as np
import pytest

import turb  # noqa: F401  (the package under test; imported first for its error types)
from turb import cli


def _run(capsys, *args):
    rc = cli.main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


# ---- item 10: validate's counts ---------------------------------------------------------
@pytest.mark.parametrize("args, needle", [
    (["--frames", "-3"], r"--frames -3: the fields in the estimate must be in 1\.\.1000000"),
    (["--frames", "0"], r"--frames 0: the fields in the estimate must be in 1\.\.1000000"),
    (["--size", "1"], r"--size 1: must be in 16\.\.4096"),
    (["--size", "0"], r"--size 0: must be in 16\.\.4096"),
])
def test_validate_bad_counts_exit_2_and_write_nothing(tmp_path, capsys, args, needle):
    # --frames -3 and 0 exited 0 with a validate.json of -0.0; --size 1 said
    # "Geometric sequence cannot include zero"
    import re
    out = tmp_path / "v"
    rc, _, err = _run(capsys, "validate", "-o", out, *args)
    assert rc == 2
    assert re.search(needle, err), err
    assert err.count("\n") == 1  # one line, no traceback
    assert not out.exists()


def test_validate_function_refuses_bad_counts(tmp_path):
    from turb.cli.validate import validate
    with pytest.raises(ValueError, match=r"frames = 0: .* 1\.\.1000000"):
        validate(turb.preset("fig10"), (32, 32), frames=0, out_dir=str(tmp_path / "v"))
    with pytest.raises(ValueError, match=r"shape = \(1, 32\): .* 16\.\.4096"):
        validate(turb.preset("fig10"), (1, 32), frames=4, out_dir=str(tmp_path / "v"))
    assert not (tmp_path / "v").exists()


# ---- item 4: EXR channels by name --------------------------------------------------------
def _exr_with(path, names, values, shape=(24, 32)):
    """An EXR whose channel ``names[k]`` holds the constant ``values[k]``, written by
    OpenEXR's own Python binding (an independent writer, not libturb's)."""
    import OpenEXR
    chans = {n: np.full(shape, v, np.float32) for n, v in zip(names, values)}
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, chans) as f:
        f.write(str(path))
    return str(path)


def _exr_channels(path):
    """{name: 2-D array} of an EXR, read by OpenEXR's Python binding."""
    import OpenEXR
    with OpenEXR.File(str(path), separate_channels=True) as f:
        return {n: np.asarray(c.pixels) for n, c in f.channels().items()}


SCENE = ["--preset", "fig10", "--cn2", "0", "--blur", "none"]


@pytest.mark.parametrize("names, values", [
    (("R", "G", "B", "Z"), (0.9, 0.5, 0.1, 7.0)),
    (("B", "G", "R", "Y"), (0.1, 0.5, 0.9, 0.3)),
    (("A", "Z", "zz"), (0.25, 7.0, -2.0)),
    (("R", "G", "B", "A", "Z"), (0.9, 0.5, 0.1, 0.75, 7.0)),
])
def test_render_keeps_exr_channels_by_name(tmp_path, capsys, names, values):
    # R=0.9, G=0.5, B=0.1, Z=7 came out R=0.1, G=0.5, B=0.9, A=7; a 5-channel EXR
    # failed after rendering. With Cn2 = 0 and no blur the frame is the input.
    src = _exr_with(tmp_path / "in.exr", names, values)
    out = tmp_path / "out.exr"
    rc, _, err = _run(capsys, "render", src, "-o", out, *SCENE)
    assert rc == 0, err
    got = _exr_channels(out)
    assert sorted(got) == sorted(names)
    for n, v in zip(names, values):
        np.testing.assert_array_equal(got[n], np.float32(v), err_msg=n)


@pytest.mark.parametrize("names", [("R", "G", "B", "Z"), ("A", "Z", "zz"), ("R", "G", "B", "A", "Z")])
def test_png_output_of_non_colour_channels_is_refused_before_work(tmp_path, capsys, names):
    src = _exr_with(tmp_path / "in.exr", names, range(len(names)))
    rc, _, err = _run(capsys, "render", src, "-o", tmp_path / "out.png", *SCENE)
    assert rc == 2
    assert "holds the channels Y, RGB or RGBA" in err and ", ".join(names) in err, err
    assert os.listdir(tmp_path) == ["in.exr"]


def test_video_frames_keep_exr_channels_by_name(tmp_path, capsys):
    src = _exr_with(tmp_path / "in.exr", ("B", "G", "R", "Z"), (0.1, 0.5, 0.9, 7.0))
    rc, _, err = _run(capsys, "video", src, "-o", tmp_path / "v", "--frames", 2, *SCENE)
    assert rc == 0, err
    for i in range(2):
        got = _exr_channels(tmp_path / "v" / f"frame_{i:06d}.exr")
        assert sorted(got) == ["B", "G", "R", "Z"]
        for n, v in {"R": 0.9, "G": 0.5, "B": 0.1, "Z": 7.0}.items():
            np.testing.assert_array_equal(got[n], np.float32(v), err_msg=n)
    rc, _, err = _run(capsys, "video", src, "-o", tmp_path / "p", "--frames", 2, "--format", "png", *SCENE)
    assert rc == 2 and "holds the channels Y, RGB or RGBA" in err
    assert not (tmp_path / "p").exists()
    rc, _, err = _run(capsys, "video", src, "-o", tmp_path / "c.mkv", "--frames", 2, *SCENE)
    assert rc == 2 and "holds the channels Y, RGB or RGBA" in err
    assert not (tmp_path / "c.mkv").exists()


# ---- item 5: precision of the readers; every accepted format round-tripped ---------------
def _ramp(h, w, c, seed=0):
    return np.random.default_rng(seed).random((h, w, c))


@pytest.mark.parametrize("c", [1, 3, 4])
def test_float_tiff_keeps_its_values(tmp_path, c):
    # a 32-bit float TIFF read as all zeros; written here by tifffile (independent writer)
    import tifffile
    from turb.io.images import read_image
    want = _ramp(20, 30, c).astype(np.float32) * 3 - 1  # outside [0, 1] too: as stored
    p = tmp_path / "f.tif"
    tifffile.imwrite(p, want[:, :, 0] if c == 1 else want, photometric="minisblack" if c == 1 else "rgb")
    np.testing.assert_array_equal(read_image(p), want)


@pytest.mark.parametrize("c", [1, 3, 4])
@pytest.mark.parametrize("bits", [8, 16])
def test_integer_tiff_keeps_its_bits(tmp_path, c, bits):
    import tifffile
    from turb.io.images import read_image
    top = 2**bits - 1
    q = np.rint(_ramp(20, 30, c) * top).astype(np.uint8 if bits == 8 else np.uint16)
    p = tmp_path / "i.tif"
    tifffile.imwrite(p, q[:, :, 0] if c == 1 else q, photometric="minisblack" if c == 1 else "rgb")
    np.testing.assert_array_equal(read_image(p), q.astype(np.float32) / np.float32(top))


@pytest.mark.parametrize("c", [1, 2, 3, 4])
@pytest.mark.parametrize("bits", [8, 16])
def test_png_keeps_its_bits(tmp_path, c, bits):
    # 16-bit RGB and RGBA PNGs were cut to 8 bits; written here by pypng (independent writer)
    import png
    from turb.io.images import read_image
    top = 2**bits - 1
    q = np.rint(_ramp(20, 30, c, seed=bits + c) * top).astype(np.uint16)
    p = tmp_path / "i.png"
    with open(p, "wb") as f:
        png.Writer(30, 20, greyscale=c <= 2, alpha=c in (2, 4), bitdepth=bits).write(f, q.reshape(20, 30 * c).tolist())
    want = q.astype(np.float32) / np.float32(top)
    if c == 2:  # grey + alpha is read as RGBA
        want = np.concatenate([want[:, :, :1]] * 3 + [want[:, :, 1:]], axis=2)
    np.testing.assert_array_equal(read_image(p), want)


@pytest.mark.parametrize("ext", [".png", ".tif", ".bmp", ".jpg", ".exr"])
@pytest.mark.parametrize("c", [1, 3, 4])
def test_write_read_round_trip(tmp_path, ext, c):
    """write_image then read_image: EXR exact, PNG/TIFF/BMP the 8-bit quantisation
    rint(255 v) / 255, JPEG (lossy, no alpha) within its quality-75 error."""
    from turb.io.images import read_image, write_image
    if ext in (".jpg", ".bmp") and c == 4:
        pytest.skip("JPEG and BMP hold no alpha")
    v = _ramp(24, 32, c, seed=c).astype(np.float32)
    if ext == ".jpg":
        # a smooth ramp: JPEG's DCT and chroma subsampling leave it nearly intact
        x = np.linspace(0.2, 0.8, 32, dtype=np.float32)
        v = np.broadcast_to(x[None, :, None] * np.linspace(1, 0.5, c, dtype=np.float32), v.shape).copy()
    p = tmp_path / f"x{ext}"
    write_image(p, v)
    got = read_image(p)
    assert got.shape == v.shape and got.dtype == np.float32
    if ext == ".exr":
        np.testing.assert_array_equal(got, v)
    elif ext == ".jpg":
        assert np.abs(got - v).max() < 0.03
    else:
        np.testing.assert_array_equal(got, np.rint(v * 255).astype(np.float32) / np.float32(255))


def test_render_of_a_float_tiff_is_not_black(tmp_path, capsys):
    import tifffile
    from turb.io.images import read_image
    want = np.full((32, 40, 3), [0.9, 0.5, 0.1], np.float32)
    tifffile.imwrite(tmp_path / "f.tif", want, photometric="rgb")
    rc, _, err = _run(capsys, "render", tmp_path / "f.tif", "-o", tmp_path / "o.exr", *SCENE)
    assert rc == 0, err
    np.testing.assert_array_equal(read_image(tmp_path / "o.exr"), want)


# ---- item 7: one folder, one video -------------------------------------------------------
@pytest.fixture()
def small_chart(tmp_path):
    from turb.chart import test_chart
    from turb.io.images import write_image
    p = str(tmp_path / "chart.exr")
    write_image(p, test_chart(64, 64))
    return p


def _frame_files(d):
    return sorted(f for f in os.listdir(d) if f.startswith("frame_"))


def test_video_sidecar_records_the_full_settings(tmp_path, capsys, small_chart):
    import json
    d = tmp_path / "v"
    rc, _, err = _run(capsys, "video", small_chart, "-o", d, "--frames", 2, "--seed", 4, "--blur", "none",
                      "--format", "png")
    assert rc == 0, err
    side = json.load(open(d / "turb_video.json"))
    s = side["settings"]
    assert (s["seed"], s["blur"], s["format"], s["method"], s["size"], s["wind"]) == (4, "none", "png", "exact",
                                                                                     "64x64", None)
    assert s["params"] == turb.preset("fig10").as_dict() and s["channels"] == ["R", "G", "B"]
    assert side["runs"] == [{"first_frame": 0, "frames": 2}]
    assert side["flow"] is None


@pytest.mark.parametrize("other", [["--seed", 5], ["--cn2", "1e-14"], ["--blur", "mean"], ["--format", "png"],
                                   ["--wind", "0.1,0", "--fps", 30], ["--method", "paper"]])
@pytest.mark.parametrize("start", [0, 2])
def test_video_into_a_folder_of_other_settings_is_refused(tmp_path, capsys, small_chart, other, start):
    # two runs into one folder (other seeds or winds) both exited 0 and lost frames; a
    # --start resume accepted another --seed or --cn2
    d = tmp_path / "v"
    assert _run(capsys, "video", small_chart, "-o", d, "--frames", 2, "--seed", 4)[0] == 0
    before = {f: os.path.getmtime(d / f) for f in os.listdir(d)}
    rc, _, err = _run(capsys, "video", small_chart, "-o", d, "--frames", 2, "--start", start, "--seed", 4, *other)
    assert rc == 2, err
    assert "other settings" in err and "turb_video.json" in err and err.count("\n") == 1, err
    assert {f: os.path.getmtime(d / f) for f in os.listdir(d)} == before  # nothing written
    # the same settings resume, and the sidecar lists both runs
    assert _run(capsys, "video", small_chart, "-o", d, "--frames", 1, "--start", 2, "--seed", 4)[0] == 0
    assert _frame_files(d) == [f"frame_{i:06d}.exr" for i in range(3)]


def test_video_folder_is_locked_while_a_run_writes(tmp_path, capsys, small_chart):
    import fcntl
    d = tmp_path / "v"
    d.mkdir()
    fd = os.open(d, os.O_RDONLY | os.O_DIRECTORY)  # stands for a run in progress
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        rc, _, err = _run(capsys, "video", small_chart, "-o", d, "--frames", 1)
        assert rc == 2 and "another turb video run is writing it" in err, err
        assert os.listdir(d) == []
    finally:
        os.close(fd)
    assert _run(capsys, "video", small_chart, "-o", d, "--frames", 1)[0] == 0
    assert os.listdir(d) and not [f for f in os.listdir(d) if "lock" in f]  # no lock file left


# ---- item 12: leftovers ------------------------------------------------------------------
def test_a_resume_removes_the_temporaries_of_a_killed_run(tmp_path, capsys, small_chart):
    # a SIGKILLed video left .frame_NNNNNN.exr.turbtmp.* that a resume did not remove; the
    # names are those of the C EXR writer and of turb.io.atomic
    d = tmp_path / "v"
    assert _run(capsys, "video", small_chart, "-o", d, "--frames", 2)[0] == 0
    stale = [".frame_000002.exr.turbtmp.0123456789ab", ".frame_000003.exr.k2j4h5.tmp",
             ".field_000002.exr.turbtmp.00000000beef"]
    for n in stale:
        (d / n).write_bytes(b"half a frame")
    (d / ".keep").write_bytes(b"")  # not a temporary of turb video: left alone
    assert _run(capsys, "video", small_chart, "-o", d, "--frames", 2, "--start", 2)[0] == 0
    assert sorted(os.listdir(d)) == [".keep"] + [f"frame_{i:06d}.exr" for i in range(4)] + ["turb_video.json"]


def test_plot_correlation_into_a_folder_is_a_clear_error(tmp_path, capsys):
    # -o DIR failed naming the temporary file
    d = tmp_path / "D"
    d.mkdir()
    rc, _, err = _run(capsys, "plot-correlation", "-o", d)
    assert rc == 2 and f"output {str(d)!r} is a folder" in err and ".tmp" not in err, err
    assert sorted(os.listdir(tmp_path)) == ["D"] and os.listdir(d) == []


def test_dataset_run_leaves_no_temporary_folder(tmp_path, monkeypatch):
    # every dataset run left an empty /tmp/turb-dataset-*
    import tempfile
    pytest.importorskip("pyarrow")
    import turb.dataset as td
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    cfg = {"images": ["chart"], "size": [32, 32], "samples": 2, "frames_per_scene": 2, "seed": 1,
           "scene": {"preset": "fig10"}, "outputs": ["distorted", "field"], "format": "exr"}
    td.generate(cfg, str(tmp_path / "ds"), workers=0, progress=False)
    assert os.listdir(tmp) == []


# ---- item 9: metadata of an interrupted container ----------------------------------------
def _cut_after(monkeypatch, n):
    """Simulator.frames yields n frames, then the user presses Ctrl-C."""
    import turb.simulator
    real = turb.simulator.Simulator.frames

    def frames(self, *a, **k):
        gen = real(self, *a, **k)
        for _ in range(n):
            yield next(gen)
        gen.close()
        raise KeyboardInterrupt

    monkeypatch.setattr(turb.simulator.Simulator, "frames", frames)


@pytest.mark.parametrize("ext", [".mkv", ".mp4"])
def test_interrupted_container_says_the_frames_it_holds(tmp_path, capsys, monkeypatch, small_chart, ext):
    # an interrupted mp4/mkv said "frames": 400 while it held 47/55
    import json
    av = pytest.importorskip("av")
    _cut_after(monkeypatch, 3)
    out = tmp_path / f"clip{ext}"
    rc, _, err = _run(capsys, "video", small_chart, "-o", out, "--frames", 40, "--seed", 3)
    assert rc == 130 and f"{out} is finalised with the 3 frames" in err, err
    with av.open(str(out)) as c:
        meta = {k.lower(): v for k, v in c.metadata.items()}
        n = sum(1 for _ in c.decode(video=0))
    assert n == 3
    info = json.loads(meta["comment"])
    assert info["frames"] == 3 and info["seed"] == 3 and info["first_frame"] == 0
    if ext == ".mkv":  # the mp4 muxer drops tags it does not know
        assert "frames=3" in meta["encoder_settings"]
    assert sorted(os.listdir(tmp_path)) == ["chart.exr", f"clip{ext}"]  # no temporaries


def test_interrupt_during_plan_creation_claims_no_file(tmp_path, capsys, monkeypatch, small_chart):
    # a SIGINT during plan creation printed "early.mkv is finalised" though no file existed
    import turb.simulator

    def interrupted(self, *a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(turb.simulator.Simulator, "__init__", interrupted)
    out = tmp_path / "early.mkv"
    rc, _, err = _run(capsys, "video", small_chart, "-o", out, "--frames", 4)
    assert rc == 130 and "finalised" not in err and f"{out} was not written" in err, err
    assert sorted(os.listdir(tmp_path)) == ["chart.exr"]


# ---- item 11: clear one-line errors ------------------------------------------------------
def _png_header_only(path, w, h, bit_depth=8, colour=2):
    """A PNG whose header claims w x h pixels, with one empty IDAT chunk: Pillow reads
    the size from the header (a 40000^2 image without 4.8 GB of pixels)."""
    import struct
    import zlib

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    ihdr = struct.pack(">IIBBBBB", w, h, bit_depth, colour, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"")) +
                     chunk(b"IEND", b""))
    return str(path)


@pytest.mark.parametrize("w, h, bits", [(40000, 40000, 8), (20000, 100, 8), (100, 17000, 16)])
def test_too_large_png_is_a_clear_error(tmp_path, capsys, w, h, bits):
    # a 40000^2 PNG gave Pillow's DecompressionBombError traceback (exit 1)
    src = _png_header_only(tmp_path / "big.png", w, h, bits)
    rc, _, err = _run(capsys, "render", src, "-o", tmp_path / "o.exr")
    assert rc == 2, err
    assert f"{w} x {h} pixels: turb renders images of at most 16384 x 16384" in err and err.count("\n") == 1, err
    assert os.listdir(tmp_path) == ["big.png"]


def test_too_large_tiff_is_a_clear_error(tmp_path, capsys):
    import tifffile
    p = tmp_path / "big.tif"
    tifffile.imwrite(p, np.zeros((1, 16385), np.uint8))
    rc, _, err = _run(capsys, "render", p, "-o", tmp_path / "o.exr")
    assert rc == 2 and "16385 x 1 pixels: turb renders images of at most 16384 x 16384" in err, err


def test_full_disk_names_the_path(tmp_path):
    # a full disk gave "[Errno 28]" without the path; RLIMIT_FSIZE makes the write fail
    # with EFBIG as ENOSPC would
    import resource
    import signal
    import subprocess
    import sys

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (1_500_000, 1_500_000))  # above PoCL's cache files

    from turb.io.images import write_image
    src = tmp_path / "in" / "flat.exr"
    src.parent.mkdir()
    write_image(src, np.full((768, 768, 3), 0.5, np.float32), compression="zip")
    out = tmp_path / "out.tif"  # Pillow's uncompressed TIFF: 768^2 x 3 B = 1.7 MB
    r = subprocess.run([sys.executable, "-m", "turb", "render", str(src), "-o", str(out), "--blur", "none"],
                       capture_output=True, text=True, timeout=300, preexec_fn=limit)
    assert r.returncode == 2, r.stderr
    assert f"writing {str(out)!r}: File too large" in r.stderr, r.stderr
    assert os.listdir(tmp_path) == ["in"]


def test_low_address_space_limit_says_memory_not_missing_driver():
    # under a low ulimit -v the error was "no OpenCL platform... install an ICD"
    import resource
    import subprocess
    import sys
    limit = 250 << 20  # Python and numpy load; PoCL (LLVM) does not

    def low():
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    r = subprocess.run([sys.executable, "-m", "turb", "devices"], capture_output=True, text=True, timeout=120,
                       preexec_fn=low)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "under the address-space limit (ulimit -v) of 250 MiB" in r.stderr, r.stderr
    assert "needs more memory" in r.stderr and r.stderr.count("\n") == 1, r.stderr


# ---- item 13: --save-field, dataset checksums ------------------------------------------
def test_save_field_onto_the_image_is_refused(tmp_path, capsys, small_chart):
    # -o x.exr --save-field x.exr replaced the image with the field
    x = tmp_path / "x.exr"
    rc, _, err = _run(capsys, "render", small_chart, "-o", x, "--save-field", x)
    assert rc == 2 and "the same file as -o" in err, err
    assert not x.exists()
    rc, _, err = _run(capsys, "render", small_chart, "-o", tmp_path / "y.exr", "--save-field", tmp_path / "f.png")
    assert rc == 2 and "must be an .exr path" in err
    assert sorted(os.listdir(tmp_path)) == ["chart.exr"]


def test_failing_field_write_after_render_leaves_no_image(tmp_path, capsys, small_chart, monkeypatch):
    # when --save-field failed the image was already written (and the exit code 2); here
    # the field's write fails (a full disk, say) after the frame was rendered
    import turb.io.exr
    real = turb.io.exr.write_exr

    def write_exr(path, a, channels=None, **kw):
        if channels == ("dx", "dy"):
            raise OSError(28, f"writing {str(path)!r}: No space left on device")
        return real(path, a, channels=channels, **kw)

    monkeypatch.setattr(turb.io.exr, "write_exr", write_exr)
    out = tmp_path / "out.exr"
    rc, _, err = _run(capsys, "render", small_chart, "-o", out, "--save-field", tmp_path / "f.exr")
    assert rc == 2 and "No space left" in err, err
    assert sorted(os.listdir(tmp_path)) == ["chart.exr"]  # neither file
    monkeypatch.setattr(turb.io.exr, "write_exr", real)
    rc, _, err = _run(capsys, "render", small_chart, "-o", out, "--save-field", tmp_path / "f.exr")
    assert rc == 0, err
    assert sorted(os.listdir(tmp_path)) == ["chart.exr", "f.exr", "out.exr"]


@pytest.fixture()
def small_dataset(tmp_path):
    pytest.importorskip("pyarrow")
    import turb.dataset as td
    d = tmp_path / "ds"
    cfg = {"images": ["chart"], "size": [32, 32], "samples": 2, "frames_per_scene": 2, "seed": 1,
           "scene": {"preset": "fig10"}, "outputs": ["distorted", "field"], "format": "exr", "layout": "folder"}
    td.generate(cfg, str(d), workers=0, progress=False)
    return d


def _flip_a_byte(path, at=-20):
    b = bytearray(path.read_bytes())
    b[at] ^= 0x40
    path.write_bytes(bytes(b))


def test_dataset_open_checks_member_checksums(small_dataset):
    # a flipped byte in a member came back silently; a corrupt EXR member's error named
    # a temporary file
    import turb.dataset as td
    assert len(list(td.open(small_dataset))) == 2  # intact: reads
    shard = sorted((small_dataset / "shards").iterdir())[0]
    member = sorted(p for p in shard.iterdir() if p.name.endswith("distorted.exr"))[0]
    _flip_a_byte(member)
    with pytest.raises(turb.TurbIOError, match=rf"shard {shard.name}, member {member.name}: corrupt") as e:
        list(td.open(small_dataset))
    assert "/tmp" not in str(e.value).replace(str(small_dataset), "")  # no temporary file named


def test_decode_exr_error_names_no_temporary_file():
    # a corrupt EXR member's error named a temporary file (the webdataset decoder)
    import turb.dataset as td
    from turb.io.exr import write_exr
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        p = os.path.join(d, "x.exr")
        write_exr(p, np.zeros((8, 8, 3), np.float32))
        data = bytearray(open(p, "rb").read())
    data[:4] = b"junk"
    with pytest.raises(turb.TurbIOError) as e:
        td.decode_exr(bytes(data))
    assert "EXR bytes" in str(e.value) and tempfile.gettempdir() not in str(e.value), str(e.value)
