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
