"""turb.write_exr / turb.read_exr against the independent reader and writer of
the OpenEXR Python package (PyPI ``openexr``, its own bundled OpenEXR).

API under test:
    turb.write_exr(path, array, channels=None, half=False, compression="zip", threads=None)
    turb.read_exr(path) -> (float32 array of shape (H, W, C), list of channel names)
"""
import os
import subprocess
import sys
import threading

import numpy as np
import pytest

import turb

OpenEXR = pytest.importorskip("OpenEXR")

COMPRESSIONS = ["none", "zip", "piz", "zips", "rle"]
OEXR_COMPRESSION = {
    "none": OpenEXR.NO_COMPRESSION,
    "zip": OpenEXR.ZIP_COMPRESSION,
    "piz": OpenEXR.PIZ_COMPRESSION,
    "zips": OpenEXR.ZIPS_COMPRESSION,
    "rle": OpenEXR.RLE_COMPRESSION,
}


def bits(a):
    a = np.ascontiguousarray(a)
    return a.view(np.uint32 if a.dtype == np.float32 else np.uint16)


def image(h, w, c, seed=0):
    """Smooth values plus every kind of float32 bit pattern (NaN payloads, ±Inf, -0, subnormals)."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    a = np.stack([np.sin(0.05 * x + k) * 50 + 0.01 * y * k for k in range(c)], axis=-1).astype(np.float32)
    flat = a.reshape(-1)
    n = flat.size
    idx = rng.choice(n, size=max(1, n // 8), replace=False)
    special = rng.integers(0, 2**32, size=idx.size, dtype=np.uint64).astype(np.uint32).view(np.float32)
    flat[idx] = special
    if n >= 8:
        flat[:6] = [np.inf, -np.inf, -0.0, np.float32(1e-40), np.nan, np.float32(3.4028235e38)]
    return a


def oexr_channels(path):
    """{name: 2-D pixel array} of every channel, as the OpenEXR package reads them."""
    f = OpenEXR.File(str(path), separate_channels=True)
    return {name: ch.pixels for name, ch in f.channels().items()}


# ------------------------------------------------------------------ turb -> OpenEXR
@pytest.mark.parametrize("compression", COMPRESSIONS)
@pytest.mark.parametrize(
    "c, names, expect",
    [
        (1, None, ["Y"]),
        (2, ["dx", "dy"], ["dx", "dy"]),
        (3, None, ["R", "G", "B"]),
        (4, None, ["R", "G", "B", "A"]),
    ],
)
@pytest.mark.parametrize("shape", [(1, 1), (1, 777), (513, 3), (37, 23)])
def test_float_roundtrip_bit_exact(tmp_path, shape, c, names, expect, compression):
    h, w = shape
    a = image(h, w, c, seed=h * 1000 + w + c)
    p = tmp_path / "img.exr"
    turb.write_exr(p, a, channels=names, compression=compression)

    ch = oexr_channels(p)
    assert sorted(ch) == sorted(expect)
    for k, name in enumerate(expect):
        assert ch[name].dtype == np.float32 and ch[name].shape == (h, w)
        np.testing.assert_array_equal(bits(ch[name]), bits(a[:, :, k]), err_msg=name)
    hdr = OpenEXR.File(str(p), header_only=True).header()
    assert hdr["compression"] == OEXR_COMPRESSION[compression]
    assert hdr["type"] == OpenEXR.scanlineimage
    lo, hi = hdr["dataWindow"]
    assert list(lo) == [0, 0] and list(hi) == [w - 1, h - 1]

    got, got_names = turb.read_exr(p)
    assert got_names == expect
    assert got.dtype == np.float32 and got.shape == (h, w, c)
    np.testing.assert_array_equal(bits(got), bits(a))


def test_rgb_grouped_by_openexr(tmp_path):
    """The OpenEXR package groups R, G, B into one "RGB" array of shape (H, W, 3)."""
    a = image(20, 30, 3)
    p = tmp_path / "rgb.exr"
    turb.write_exr(p, a)
    ch = OpenEXR.File(str(p)).channels()
    assert list(ch) == ["RGB"]
    assert ch["RGB"].pixels.shape == (20, 30, 3)
    np.testing.assert_array_equal(bits(ch["RGB"].pixels), bits(a))


def test_distortion_field_dx_dy(tmp_path):
    rng = np.random.default_rng(1)
    field = rng.normal(0, 2.5, size=(241, 317, 2)).astype(np.float32)
    p = tmp_path / "field.exr"
    turb.write_exr(p, field, channels=("dx", "dy"), compression="piz")
    ch = oexr_channels(p)
    assert set(ch) == {"dx", "dy"}
    np.testing.assert_array_equal(ch["dx"], field[:, :, 0])
    np.testing.assert_array_equal(ch["dy"], field[:, :, 1])
    types = {n: c.type() for n, c in OpenEXR.File(str(p), separate_channels=True).channels().items()}
    assert types == {"dx": OpenEXR.FLOAT, "dy": OpenEXR.FLOAT}
    back, names = turb.read_exr(p)
    assert names == ["dx", "dy"]
    np.testing.assert_array_equal(back, field)


def test_channel_names_written_out_of_order(tmp_path):
    """EXR sorts channels by name; read_exr returns them sorted, data follows the names."""
    a = np.stack([np.full((4, 5), v, np.float32) for v in (1, 2, 3)], axis=-1)
    p = tmp_path / "order.exr"
    turb.write_exr(p, a, channels=["dy", "dx", "Z"])
    back, names = turb.read_exr(p)
    assert names == ["Z", "dx", "dy"]
    assert back[0, 0].tolist() == [3, 2, 1]
    turb.write_exr(p, a, channels=["B", "G", "R"])
    back, names = turb.read_exr(p)
    assert names == ["R", "G", "B"]
    assert back[0, 0].tolist() == [3, 2, 1]


def test_2d_array_is_one_channel(tmp_path):
    a = image(9, 11, 1)[:, :, 0]
    p = tmp_path / "y.exr"
    turb.write_exr(p, a)
    assert list(oexr_channels(p)) == ["Y"]
    back, names = turb.read_exr(p)
    assert names == ["Y"] and back.shape == (9, 11, 1)
    np.testing.assert_array_equal(bits(back[:, :, 0]), bits(a))


# ------------------------------------------------------------------ half
@pytest.mark.parametrize("compression", COMPRESSIONS)
def test_half_matches_numpy_rounding(tmp_path, compression):
    """Half output equals numpy's float32 -> float16 cast (round to nearest even),
    including overflow to Inf above 65504 and subnormals."""
    rng = np.random.default_rng(7)
    mag = np.exp2(rng.uniform(-30, 20, size=(64, 97, 3))).astype(np.float32)
    a = (mag * rng.choice([-1, 1], size=mag.shape)).astype(np.float32)
    a[0, :8, 0] = [65504, 65519.996, 65520, 1e6, -1e9, np.inf, -np.inf, 2.0**-25]
    a[1, :4, 0] = [2.0**-24, 3e-8, 2.0**-14, np.float32(2.0**-14) * np.float32(1 - 2.0**-12)]
    # exact ties between adjacent halves (must round to even)
    halves = np.arange(0x0400, 0x7BFF, 97, dtype=np.uint16).view(np.float16).astype(np.float64)
    nxt = (np.arange(0x0400, 0x7BFF, 97, dtype=np.uint16) + 1).view(np.float16).astype(np.float64)
    ties = ((halves + nxt) / 2).astype(np.float32)
    a[2, : ties.size, 1] = ties[: a.shape[1]]
    p = tmp_path / "half.exr"
    turb.write_exr(p, a, half=True, compression=compression)
    with np.errstate(over="ignore"):
        want16 = a.astype(np.float16)
    ch = OpenEXR.File(str(p), separate_channels=True).channels()
    for k, name in enumerate("RGB"):
        px = ch[name].pixels
        assert px.dtype == np.float16
        np.testing.assert_array_equal(bits(px), bits(want16[:, :, k]), err_msg=name)
    back, names = turb.read_exr(p)
    assert names == ["R", "G", "B"]
    np.testing.assert_array_equal(bits(back), bits(want16.astype(np.float32)))
    assert np.isinf(back[0, 2, 0]) and np.isinf(back[0, 3, 0]) and back[0, 1, 0] == 65504
    finite = np.abs(a) < 65504
    normal = finite & (np.abs(a) >= 2.0**-14)
    rel = np.abs(back[normal] - a[normal]) / np.abs(a[normal])
    assert rel.max() <= 2.0**-11


def test_half_nan_stays_nan(tmp_path):
    a = np.array([[np.nan, -np.nan, 1.0]], dtype=np.float32)[:, :, None]
    p = tmp_path / "nan.exr"
    turb.write_exr(p, a, half=True)
    back, _ = turb.read_exr(p)
    assert np.isnan(back[0, 0, 0]) and np.isnan(back[0, 1, 0]) and back[0, 2, 0] == 1


# ------------------------------------------------------------------ OpenEXR -> turb
@pytest.mark.parametrize(
    "compression",
    [OpenEXR.NO_COMPRESSION, OpenEXR.ZIP_COMPRESSION, OpenEXR.ZIPS_COMPRESSION, OpenEXR.PIZ_COMPRESSION,
     OpenEXR.RLE_COMPRESSION, OpenEXR.PXR24_COMPRESSION, OpenEXR.B44_COMPRESSION, OpenEXR.B44A_COMPRESSION,
     OpenEXR.DWAA_COMPRESSION, OpenEXR.DWAB_COMPRESSION],
)
def test_reads_openexr_written_files(tmp_path, compression):
    rng = np.random.default_rng(3)
    h, w = 67, 45
    dx = rng.normal(size=(h, w)).astype(np.float32)
    dy = rng.normal(size=(h, w)).astype(np.float32)
    rgb = rng.uniform(0, 4, size=(h, w, 3)).astype(np.float16)
    p = str(tmp_path / "theirs.exr")
    hdr = {"compression": compression, "type": OpenEXR.scanlineimage}
    OpenEXR.File(hdr, {"dx": dx, "dy": dy, "RGB": rgb}).write(p)
    # What OpenEXR itself reads back (lossy compressions change values).
    want = oexr_channels(p)
    try:
        got, names = turb.read_exr(p)
    except turb.TurbError as e:
        # OpenEXRCore 3.1 cannot decode DWAA/DWAB: reported as unsupported, not as corrupt.
        assert compression in (OpenEXR.DWAA_COMPRESSION, OpenEXR.DWAB_COMPRESSION), e
        assert e.status == 10 and "not supported" in str(e)
        return
    assert names == sorted(want)  # 5 channels: plain sorted order B, G, R, dx, dy
    assert got.shape == (h, w, 5) and got.dtype == np.float32
    for k, name in enumerate(names):
        np.testing.assert_array_equal(bits(got[:, :, k]), bits(want[name].astype(np.float32)), err_msg=name)
    if compression in (OpenEXR.NO_COMPRESSION, OpenEXR.ZIP_COMPRESSION, OpenEXR.PIZ_COMPRESSION):
        np.testing.assert_array_equal(got[:, :, names.index("dx")], dx)
        np.testing.assert_array_equal(got[:, :, names.index("R")], rgb[:, :, 0].astype(np.float32))


def test_reads_data_window_and_decreasing_y(tmp_path):
    h, w = 13, 17
    a = np.arange(h * w, dtype=np.float32).reshape(h, w)
    hdr = {
        "compression": OpenEXR.ZIP_COMPRESSION,
        "type": OpenEXR.scanlineimage,
        "dataWindow": (np.array([10, 20], np.int32), np.array([10 + w - 1, 20 + h - 1], np.int32)),
        "displayWindow": (np.array([0, 0], np.int32), np.array([99, 99], np.int32)),
        "lineOrder": OpenEXR.DECREASING_Y,
    }
    p = str(tmp_path / "window.exr")
    OpenEXR.File(hdr, {"dx": a, "dy": -a}).write(p)
    got, names = turb.read_exr(p)
    assert names == ["dx", "dy"] and got.shape == (h, w, 2)
    np.testing.assert_array_equal(got[:, :, 0], a)
    np.testing.assert_array_equal(got[:, :, 1], -a)


def test_unsupported_files(tmp_path):
    a = np.ones((8, 8), np.float32)
    td = OpenEXR.TileDescription()
    td.xSize, td.ySize = 4, 4
    tiled = str(tmp_path / "tiled.exr")
    OpenEXR.File({"type": OpenEXR.tiledimage, "tiles": td}, {"Y": a}).write(tiled)
    parts = str(tmp_path / "parts.exr")
    OpenEXR.File([OpenEXR.Part({"type": OpenEXR.scanlineimage}, {"Y": a}, "left"),
                  OpenEXR.Part({"type": OpenEXR.scanlineimage}, {"Y": a}, "right")]).write(parts)
    uint = str(tmp_path / "uint.exr")
    OpenEXR.File({"type": OpenEXR.scanlineimage}, {"id": np.ones((8, 8), np.uint32)}).write(uint)
    for p, what in ((tiled, "tiled"), (parts, "parts"), (uint, "HALF or FLOAT")):
        with pytest.raises(turb.TurbError, match=what) as e:
            turb.read_exr(p)
        assert e.value.status == 10  # TURB_ERR_UNSUPPORTED


# ------------------------------------------------------------------ errors, files
def test_argument_errors(tmp_path):
    p = tmp_path / "bad.exr"
    a = np.zeros((4, 5, 2), np.float32)
    with pytest.raises(ValueError):
        turb.write_exr(p, np.zeros(5, np.float32))
    with pytest.raises(ValueError):
        turb.write_exr(p, np.zeros((2, 2, 2, 2), np.float32), channels=list("ab"))
    with pytest.raises(ValueError):
        turb.write_exr(p, np.zeros((0, 5), np.float32))
    with pytest.raises(ValueError):
        turb.write_exr(p, np.zeros((2, 2, 65), np.float32), channels=[f"c{i}" for i in range(65)])
    with pytest.raises(TypeError):
        turb.write_exr(p, np.zeros((4, 5), np.complex64))
    with pytest.raises(TypeError):
        turb.write_exr(p, np.zeros((4, 5), bool))
    with pytest.raises(ValueError):
        turb.write_exr(p, a)  # 2 channels need names
    with pytest.raises(ValueError):
        turb.write_exr(p, a, channels=["dx"])
    with pytest.raises(TypeError):
        turb.write_exr(p, a, channels="dx")
    with pytest.raises(TypeError):
        turb.write_exr(p, a, channels=["dx", 3])
    with pytest.raises(ValueError):
        turb.write_exr(p, a, channels=["dx", "dy"], compression="dwaa")
    with pytest.raises(TypeError):
        turb.write_exr(p, a, channels=["dx", "dy"], half="yes")
    with pytest.raises(ValueError):
        turb.write_exr("", a, channels=["dx", "dy"])
    with pytest.raises(TypeError):
        turb.write_exr(3, a, channels=["dx", "dy"])
    # Rejected by the C library (InvalidArgumentError is a ValueError).
    with pytest.raises(turb.InvalidArgumentError, match="duplicate"):
        turb.write_exr(p, a, channels=["dx", "dx"])
    with pytest.raises(turb.InvalidArgumentError, match="channel_names"):
        turb.write_exr(p, a, channels=["dx", ""])
    with pytest.raises(turb.InvalidArgumentError, match="1..63"):
        turb.write_exr(p, a, channels=["dx", "x" * 64])
    assert not p.exists()
    assert os.listdir(tmp_path) == []


def test_io_errors_leave_nothing(tmp_path):
    a = np.zeros((3, 4, 3), np.float32)
    for p in (tmp_path / "missing_folder" / "x.exr", "/proc/turb_should_not_exist.exr"):
        with pytest.raises(turb.TurbIOError) as e:
            turb.write_exr(p, a)
        assert isinstance(e.value, OSError)
        assert str(p) in str(e.value)
        assert not os.path.exists(p)
    folder = tmp_path / "folder"
    folder.mkdir()
    with pytest.raises(turb.TurbIOError):
        turb.write_exr(folder, a)
    assert folder.is_dir()
    assert os.listdir(tmp_path) == ["folder"]  # no temporary files
    with pytest.raises(turb.TurbIOError, match="No such file"):
        turb.read_exr(tmp_path / "nope.exr")
    junk = tmp_path / "junk.exr"
    junk.write_bytes(b"not an exr file at all" * 10)
    with pytest.raises(turb.TurbIOError):
        turb.read_exr(junk)


def test_replaces_existing_file(tmp_path):
    p = tmp_path / "out.exr"
    p.write_text("old content")
    a = image(10, 10, 3)
    turb.write_exr(p, a)
    np.testing.assert_array_equal(bits(turb.read_exr(p)[0]), bits(a))
    b = np.ones((5, 6, 2), np.float32)
    turb.write_exr(p, b, channels=["dx", "dy"], half=True, compression="rle")
    back, names = turb.read_exr(p)
    assert names == ["dx", "dy"] and back.shape == (5, 6, 2)
    # A failed write keeps the previous file.
    with pytest.raises(turb.InvalidArgumentError):
        turb.write_exr(p, b, channels=["dx", "dx"])
    assert turb.read_exr(p)[1] == ["dx", "dy"]
    assert sorted(os.listdir(tmp_path)) == ["out.exr"]


def test_input_conversions(tmp_path):
    p = tmp_path / "conv.exr"
    base = np.arange(6 * 4 * 3, dtype=np.float64).reshape(6, 4, 3) / 7
    turb.write_exr(str(p), base)  # float64 -> float32
    np.testing.assert_array_equal(turb.read_exr(p)[0], base.astype(np.float32))
    t = np.ascontiguousarray(base.transpose(1, 0, 2))[:, ::-1]  # non-contiguous view
    turb.write_exr(p, t)
    np.testing.assert_array_equal(turb.read_exr(p)[0], t.astype(np.float32))
    turb.write_exr(p, np.arange(12, dtype=np.int32).reshape(3, 4))
    np.testing.assert_array_equal(turb.read_exr(p)[0][:, :, 0], np.arange(12).reshape(3, 4))
    turb.write_exr(p, base[:, :, :2].tolist(), channels=("u", "v"))  # nested lists
    assert turb.read_exr(p)[1] == ["u", "v"]


def test_concurrent_writes(tmp_path):
    """The binding releases the GIL; concurrent writes and reads are safe."""
    errors = []

    def work(i):
        try:
            a = np.full((50 + i, 40, 2), i, np.float32)
            for rep in range(5):
                p = tmp_path / f"t{i}.exr"
                turb.write_exr(p, a, channels=["dx", "dy"], compression=COMPRESSIONS[rep])
                turb.write_exr(tmp_path / "shared.exr", a, channels=["dx", "dy"])
                got, _ = turb.read_exr(p)
                assert np.array_equal(got, a)
                got, _ = turb.read_exr(tmp_path / "shared.exr")
                assert got.shape[1:] == (40, 2) and np.all(got == got[0, 0, 0])
        except Exception as e:  # pragma: no cover - reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert not [f for f in os.listdir(tmp_path) if ".turbtmp." in f]


# ------------------------------------------------------------------ parallel encoding
@pytest.mark.parametrize("compression", COMPRESSIONS)
@pytest.mark.parametrize("half", [False, True])
def test_parallel_encoding_equals_serial(tmp_path, compression, half):
    """Chunks compressed by 1, 2, 4 and 16 threads (and the default) give the same
    file byte for byte; the OpenEXR package reads the parallel file back exactly
    (float: bit for bit; half: numpy's float32 -> float16 rounding). 203 rows: a
    partial last chunk for every chunk height (1, 16, 32 rows)."""
    a = image(203, 301, 3, seed=11)
    files = {}
    for t in (1, 2, 4, 16, None):
        p = tmp_path / f"t{t}.exr"
        turb.write_exr(p, a, half=half, compression=compression, threads=t)
        files[t] = p.read_bytes()
    for t, data in files.items():
        assert data == files[1], f"threads={t}: file differs from the serial one"
    ch = OpenEXR.File(str(tmp_path / "t4.exr"), separate_channels=True).channels()
    with np.errstate(over="ignore"):
        want = a.astype(np.float16) if half else a
    for k, name in enumerate("RGB"):
        got, exp = ch[name].pixels, want[:, :, k]
        nan = np.isnan(exp)  # NaN payloads: numpy's cast keeps other bits than ours (both stay NaN)
        assert np.array_equal(np.isnan(got), nan), name
        np.testing.assert_array_equal(bits(got)[~nan], bits(exp)[~nan], err_msg=name)


def test_parallel_env_variable(tmp_path):
    """TURB_EXR_THREADS picks the default thread count (read once per process, so each
    value runs in its own process); bad values fall back to the number of CPUs; the file
    is the same either way."""
    a = image(64, 64, 3, seed=3)
    np.save(tmp_path / "a.npy", a)
    turb.write_exr(tmp_path / "ref.exr", a, threads=1)
    ref = (tmp_path / "ref.exr").read_bytes()
    code = "import numpy as np, sys, turb; turb.write_exr(sys.argv[2], np.load(sys.argv[1]))"
    for v in ("1", "3", "0", "abc", "999"):
        out = tmp_path / f"env_{v}.exr"
        r = subprocess.run([sys.executable, "-c", code, str(tmp_path / "a.npy"), str(out)], capture_output=True,
                           text=True, env=dict(os.environ, TURB_EXR_THREADS=v), timeout=120)
        assert r.returncode == 0, r.stderr
        assert out.read_bytes() == ref, v


@pytest.mark.parametrize("bad, exc", [(0, ValueError), (257, ValueError), (-1, ValueError),
                                      (2.0, TypeError), (True, TypeError), ("4", TypeError)])
def test_threads_argument_errors(tmp_path, bad, exc):
    with pytest.raises(exc, match="threads"):
        turb.write_exr(tmp_path / "x.exr", np.zeros((4, 4, 3), np.float32), threads=bad)
    assert not (tmp_path / "x.exr").exists()
