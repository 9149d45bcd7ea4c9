"""Depth maps from files (turb.io.depth.read_depth) and `turb render --depth FILE`.

References: the arrays written (EXR through turb.write_exr, 16-bit PNG through pypng) and,
for the CLI, the same frame rendered through Simulator(..., depth=...) in Python.
"""

import numpy as np
import png
import pytest

import turb
from turb import cli
from turb.io.depth import read_depth

SHAPE = (24, 32)


def write_png16(path, a, planes=1, bitdepth=16):
    a = np.asarray(a)
    w = png.Writer(a.shape[1], a.shape[0], greyscale=planes == 1, alpha=False, bitdepth=bitdepth)
    with open(path, "wb") as f:
        w.write(f, a.reshape(a.shape[0], -1).tolist())


def test_exr_and_png16(tmp_path):
    rng = np.random.default_rng(0)
    d = rng.uniform(100, 3000, SHAPE).astype(np.float32)
    turb.write_exr(tmp_path / "d.exr", d[:, :, None], channels=("Z",))
    assert np.array_equal(read_depth(tmp_path / "d.exr"), d.astype(np.float64))
    assert np.array_equal(read_depth(tmp_path / "d.exr", 0.5), d.astype(np.float64) * 0.5)
    rgbz = np.concatenate([rng.random(SHAPE + (3,)).astype(np.float32), d[:, :, None]], axis=2)
    turb.write_exr(tmp_path / "m.exr", rgbz, channels=("R", "G", "B", "Z"))
    assert np.array_equal(read_depth(tmp_path / "m.exr"), d.astype(np.float64))
    u = rng.integers(0, 65536, SHAPE, dtype=np.uint16)
    write_png16(tmp_path / "d.png", u)
    assert np.array_equal(read_depth(tmp_path / "d.png", 0.1), u.astype(np.float64) * 0.1)


def test_bad_depth_files(tmp_path):
    u = np.full(SHAPE, 1000, np.uint16)
    write_png16(tmp_path / "d.png", u)
    with pytest.raises(ValueError, match="scale"):
        read_depth(tmp_path / "d.png")
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="scale"):
            read_depth(tmp_path / "d.png", bad)
    with pytest.raises(TypeError, match="scale"):
        read_depth(tmp_path / "d.png", "1")
    write_png16(tmp_path / "d8.png", np.full(SHAPE, 7, np.uint8), bitdepth=8)
    with pytest.raises(ValueError, match="16-bit grey"):
        read_depth(tmp_path / "d8.png", 1.0)
    with pytest.raises(FileNotFoundError):
        read_depth(tmp_path / "none.exr")
    (tmp_path / "d.jpg").write_bytes(b"x")
    with pytest.raises(ValueError, match=".exr or a 16-bit"):
        read_depth(tmp_path / "d.jpg")
    (tmp_path / "junk.png").write_bytes(b"not a png")
    with pytest.raises(ValueError, match="PNG"):
        read_depth(tmp_path / "junk.png", 1.0)
    two = np.ones(SHAPE + (2,), np.float32)
    turb.write_exr(tmp_path / "two.exr", two, channels=("U", "V"))
    with pytest.raises(ValueError, match="channel"):
        read_depth(tmp_path / "two.exr")
    for v, word in ((np.nan, "NaN"), (-5.0, "negative")):
        turb.write_exr(tmp_path / "v.exr", np.full(SHAPE + (1,), v, np.float32), channels=("Z",))
        with pytest.raises(ValueError, match=word):
            read_depth(tmp_path / "v.exr")


def test_cli_render_with_depth(tmp_path, capsys):
    p = turb.preset("fig10")
    img = np.random.default_rng(1).random(SHAPE + (3,)).astype(np.float32)
    turb.write_exr(tmp_path / "in.exr", img, channels=("R", "G", "B"))
    d = np.full(SHAPE, p.distance, np.float32)
    d[:, :16] = 0.25 * p.distance
    turb.write_exr(tmp_path / "d.exr", d[:, :, None], channels=("Z",))
    rc = cli.main(["render", str(tmp_path / "in.exr"), "-o", str(tmp_path / "out.exr"), "--depth",
                   str(tmp_path / "d.exr"), "--depth-planes", "2", "--index", "3", "--blur", "none"])
    assert rc == 0
    assert "2 range planes" in capsys.readouterr().out
    out, _ = turb.read_exr(tmp_path / "out.exr")
    sim = turb.Simulator(p, SHAPE, depth=d.astype(np.float64), depth_planes=2, measure_error=False, blur="none")
    assert np.array_equal(out, sim.render(img, 3))
    sim.close()
    # a depth map of another size, and depth options without --depth, are refused before any work
    turb.write_exr(tmp_path / "small.exr", np.ones((4, 4, 1), np.float32), channels=("Z",))
    for extra, word in ((["--depth", str(tmp_path / "small.exr")], "one range per image pixel"),
                        (["--depth-scale", "2"], "needs --depth")):
        rc = cli.main(["render", str(tmp_path / "in.exr"), "-o", str(tmp_path / "o2.exr")] + extra)
        assert rc == 2 and word in capsys.readouterr().err
        assert not (tmp_path / "o2.exr").exists()
