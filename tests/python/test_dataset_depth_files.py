"""Per-image depth files in datasets (simulator_options.depth = {"model": "files"}): the
sibling NAME.depth.exr / NAME.depth.png of each source image.

References: each sample (with a sensor) equals ``turb.Simulator(depth=M, sensor=...)`` built directly, M the array
this test wrote, cut by the test to the manifest's source window; the manifest's sha256 is
hashlib's of the file's bytes. Bad depth files are refused before any work, naming the image
and the field, and nothing is written."""

import hashlib
import json

import numpy as np
import png
import pytest
from PIL import Image

import turb
import turb.dataset as td
from turb.dataset.config import DatasetConfigError

pytest.importorskip("pyarrow")

SRC = (30, 40)   # source images, cropped to SIZE
SIZE = [24, 32]
pytestmark = pytest.mark.filterwarnings("ignore:scene. sigma_px up to")  # small images: the size warning


def write_png16(path, a):
    a = np.asarray(a, np.uint16)
    with open(path, "wb") as f:
        png.Writer(a.shape[1], a.shape[0], greyscale=True, bitdepth=16).write(f, a.tolist())


def ramp(lo, hi, shape=SRC):
    """A depth map rising from lo at the top row to hi at the bottom (a near-to-far scene)."""
    return np.repeat(np.geomspace(lo, hi, shape[0])[:, None], shape[1], axis=1)


def images(tmp_path, n=2):
    rng = np.random.default_rng(1)
    paths = []
    for i in range(n):
        p = tmp_path / f"img{i}.png"
        Image.fromarray(rng.integers(0, 256, SRC + (3,), dtype=np.uint8)).save(p)
        paths.append(p)
    return paths


def config(tmp_path, **kw):
    cfg = {"images": [str(tmp_path / "img*.png")], "size": SIZE, "samples": 4, "frames_per_scene": 2,
           "seed": 5, "image_per": "scene", "fit": "crop", "scene": {"preset": "fig10"},
           "outputs": ["clean", "distorted", "field"], "format": "npy",
           # one shared plane: plans of ~1 s (the joint draw is tested in test_depth_joint.py)
           "simulator_options": {"depth": {"model": "files", "scale": 0.25}, "depth_planes": 1, "blur": "none",
                                 "depth_noise": "shared"}}
    cfg.update(kw)
    return cfg


def test_depth_files_dataset_reproduces(tmp_path):
    im0, im1 = images(tmp_path)
    p = turb.preset("fig10")
    d0 = ramp(300.0, 1.5 * p.distance).astype(np.float32)          # EXR, metres; scale 0.25 applies
    u1 = np.round(ramp(800.0, 6000.0)).astype(np.uint16)          # 16-bit PNG, 0.25 m per unit
    turb.write_exr(tmp_path / "img0.depth.exr", d0[:, :, None], channels=("Z",))
    write_png16(tmp_path / "img1.depth.png", u1)
    maps = {str(im0): d0.astype(np.float64) * 0.25, str(im1): u1.astype(np.float64) * 0.25}
    files = {str(im0): tmp_path / "img0.depth.exr", str(im1): tmp_path / "img1.depth.png"}
    out = tmp_path / "ds"
    cfg = config(tmp_path)
    cfg["simulator_options"]["sensor"] = {"read_noise": 2.0}  # a sensor after the warp (docs/depth.md)
    td.generate(cfg, str(out), workers=0, progress=False)
    ds = td.open(out)
    sims = {}
    ctx = turb.Context()
    for s in ds:
        m = s["meta"]
        src = m["source"]
        y0, x0, h, w = m["source_box"]
        assert (h, w) == tuple(SIZE)
        assert m["depth_file"] == str(files[src])
        assert m["depth_sha256"] == hashlib.sha256(files[src].read_bytes()).hexdigest()
        assert m["depth_scale"] == 0.25
        assert json.loads(m["simulator_options"])["depth"] == {"model": "files", "scale": 0.25}
        key = (src, tuple(m["source_box"]))
        if key not in sims:  # one scene per (image, window): both samples of a scene share it
            depth = maps[src][y0:y0 + h, x0:x0 + w]
            sims[key] = (turb.Simulator(p, tuple(SIZE), seed=m["seed"], tolerance=m["tolerance"], depth=depth,
                                        depth_planes=1, depth_noise="shared", blur="none", measure_error=False,
                                        context=ctx, sensor=turb.Sensor(read_noise=2.0)),
                         td.simulator_of(m, context=ctx))
        direct, via = sims[key]
        assert list(m["depth_planes"]) == list(direct.planes)
        assert np.array_equal(direct.field(m["index"]), s["field"])
        assert np.array_equal(direct.render(s["clean"], m["index"]), s["distorted"])
        assert np.array_equal(via.render(s["clean"], m["index"]), s["distorted"])
    assert {src for src, _ in sims} == set(maps)  # both images (and both file kinds) were drawn
    for direct, via in sims.values():
        direct.close(), via.close()
    # a depth file changed after the dataset was made: the row no longer reproduces, and says so
    write_png16(tmp_path / "img1.depth.png", u1 + 1)
    row = next(r for r in ds.manifest if r["source"] == str(im1))
    with pytest.raises(turb.TurbIOError, match="has changed"):
        td.simulator_of(row)


def test_fit_depth_nearest():
    from turb.dataset.depth import fit_depth
    d = np.arange(6 * 8, dtype=np.float64).reshape(6, 8)
    assert np.array_equal(fit_depth(d, (1, 2, 4, 4), (4, 4)), d[1:5, 2:6])    # a crop: the window itself
    assert np.array_equal(fit_depth(d, (0, 0, 6, 8), (3, 4)), d[1::2, 1::2])  # 2x down: the centre pixels
    assert np.array_equal(fit_depth(d, (0, 0, 2, 2), (4, 4)), np.repeat(np.repeat(d[:2, :2], 2, 0), 2, 1))


def _bad(tmp_path, kind):
    """Set up one bad case; returns (config, text the error must hold)."""
    images(tmp_path)
    ok = ramp(300.0, 3000.0)
    turb.write_exr(tmp_path / "img1.depth.exr", ok.astype(np.float32)[:, :, None], channels=("Z",))
    cfg = config(tmp_path)
    bad = tmp_path / "img0.depth.exr"
    if kind == "missing":
        return cfg, "img0.depth.exr"
    if kind == "both":
        turb.write_exr(bad, ok.astype(np.float32)[:, :, None], channels=("Z",))
        write_png16(tmp_path / "img0.depth.png", ok)
        return cfg, "two depth files"
    if kind == "size":
        turb.write_exr(bad, ramp(300.0, 3000.0, (SRC[0], SRC[1] - 1)).astype(np.float32)[:, :, None],
                       channels=("Z",))
        return cfg, "39x30 pixels"
    if kind == "nan":
        a = ok.astype(np.float32)
        a[3, 4] = np.nan
        turb.write_exr(bad, a[:, :, None], channels=("Z",))
        return cfg, "NaN"
    if kind == "negative":
        a = ok.astype(np.float32)
        a[3, 4] = -2.0
        turb.write_exr(bad, a[:, :, None], channels=("Z",))
        return cfg, "negative"
    if kind == "zeros":
        turb.write_exr(bad, np.zeros(SRC + (1,), np.float32), channels=("Z",))
        return cfg, "every range is 0"
    if kind == "png_no_scale":
        write_png16(tmp_path / "img0.depth.png", ok)
        cfg["simulator_options"]["depth"] = {"model": "files"}
        return cfg, "needs its scale"
    if kind == "png8":
        with open(tmp_path / "img0.depth.png", "wb") as f:
            png.Writer(SRC[1], SRC[0], greyscale=True, bitdepth=8).write(f, np.full(SRC, 9).tolist())
        return cfg, "16-bit grey"
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["missing", "both", "size", "nan", "negative", "zeros", "png_no_scale", "png8"])
def test_bad_depth_files_refused_before_work(tmp_path, kind):
    cfg, text = _bad(tmp_path, kind)
    out = tmp_path / "ds"
    with pytest.raises(DatasetConfigError, match=r"simulator_options\.depth \(images\[0\]\)") as e:
        td.generate(cfg, str(out), workers=0, progress=False)
    assert text in str(e.value)
    assert "img0" in str(e.value)
    assert not out.exists()  # nothing written, not even the folder


@pytest.mark.parametrize("change, key", [
    ({"images": ["chart"]}, "chart"),
    ({"clip": {"frames": 4, "fps": 30, "wind": [5.0, 0.0]}}, "clip"),
    ({"simulator_options": {"depth": {"model": "files", "scale": 0.25}, "wind": [5.0, 0.0]}}, "wind"),
    ({"simulator_options": {"depth": {"model": "files", "scale": 0.25}, "blur": "random"}}, "blur"),
    ({"simulator_options": {"depth": {"model": "files", "scale": -1}}}, "depth.scale"),
    ({"simulator_options": {"depth": {"model": "files", "camera_height": 1.6}}}, "depth.camera_height"),
    ({"method": "paper"}, "method"),
])
def test_bad_depth_configs(tmp_path, change, key):
    images(tmp_path)
    for i in range(2):
        turb.write_exr(tmp_path / f"img{i}.depth.exr", ramp(300.0, 3000.0).astype(np.float32)[:, :, None],
                       channels=("Z",))
    cfg = config(tmp_path, **change)
    out = tmp_path / "ds"
    with pytest.raises(DatasetConfigError, match=key):
        td.generate(cfg, str(out), workers=0, progress=False)
    assert not out.exists()


def test_globs_leave_the_depth_maps_out(tmp_path):
    images(tmp_path)
    for i in range(2):
        turb.write_exr(tmp_path / f"img{i}.depth.exr", ramp(300.0, 3000.0).astype(np.float32)[:, :, None],
                       channels=("Z",))
    cfg = td.validate_config(config(tmp_path, images=[str(tmp_path / "img*")]))
    assert cfg["images"] == [str(tmp_path / "img0.png"), str(tmp_path / "img1.png")]
    with pytest.raises(DatasetConfigError, match=r"images\[1\]: matches only depth maps"):
        td.validate_config(config(tmp_path, images=[str(tmp_path / "img0.png"), str(tmp_path / "*.depth.exr")]))
