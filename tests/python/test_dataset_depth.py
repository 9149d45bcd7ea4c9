"""Depth in dataset configs (simulator_options.depth, a ground-plane model): the samples
reproduce bit for bit through a Simulator built directly from turb.ground_plane_depth and
the manifest row; bad depth options are refused before any work, naming the key."""

import numpy as np
import pytest

import turb
import turb.dataset as td
from turb.dataset.config import DatasetConfigError

pytest.importorskip("pyarrow")

GROUND = {"model": "ground_plane", "camera_height": 1.6, "tilt": 9e-4}
CFG = {"images": ["chart"], "size": [24, 32], "samples": 2, "frames_per_scene": 2, "seed": 3,
       "scene": {"preset": "fig10"}, "outputs": ["clean", "distorted", "field"], "format": "npy",
       "simulator_options": {"depth": GROUND, "depth_planes": 2, "blur": "none"}}


@pytest.mark.filterwarnings("ignore:scene. sigma_px up to")  # a 24 x 32 image: the size warning is expected
def test_ground_plane_depth_dataset_reproduces(tmp_path):
    d = str(tmp_path / "ds")
    td.generate(CFG, d, workers=0, progress=False)
    ds = td.open(d)
    assert len(ds) == 2
    p = turb.preset("fig10")
    depth = turb.ground_plane_depth((24, 32), p.focal_length, p.pixel_pitch, 1.6, 9e-4, sky=1e9)
    assert depth.min() < 0.8 * p.distance and depth.max() > p.distance  # ground up to beyond L
    samples = list(ds)
    meta0 = samples[0]["meta"]
    assert all(s["meta"]["scene"] == meta0["scene"] for s in samples)  # one scene: one plan for both
    direct = turb.Simulator(p, (24, 32), seed=meta0["seed"], tolerance=meta0["tolerance"], depth=depth,
                            depth_planes=2, blur="none", measure_error=False)
    via = td.simulator_of(meta0)
    for s in samples:
        k = s["meta"]["index"]
        assert np.array_equal(direct.field(k), s["field"])
        assert np.array_equal(direct.render(s["clean"], k), s["distorted"])
        assert np.array_equal(via.render(s["clean"], k), s["distorted"])
    direct.close(), via.close()

@pytest.mark.parametrize("depth, key", [
    ({"model": "sphere", "camera_height": 1.6, "tilt": 0.0}, "depth.model"),
    ({"model": "ground_plane", "tilt": 0.0}, "depth.camera_height"),
    ({"model": "ground_plane", "camera_height": -1, "tilt": 0.0}, "depth.camera_height"),
    ({"model": "ground_plane", "camera_height": 1.6, "tilt": 2.0}, "depth.tilt"),
    ({"model": "ground_plane", "camera_height": 1.6, "tilt": 0.0, "sky": 0}, "depth.sky"),
    ({"model": "ground_plane", "camera_height": 1.6, "tilt": 0.0, "colour": 1}, "depth.colour"),
    ("far", "simulator_options.depth"),
])
def test_bad_depth_options(tmp_path, depth, key):
    cfg = dict(CFG, simulator_options={"depth": depth})
    with pytest.raises(DatasetConfigError, match=key):
        td.generate(cfg, str(tmp_path / "ds"), workers=0, progress=False)
    assert not (tmp_path / "ds" / "manifest.parquet").exists()
