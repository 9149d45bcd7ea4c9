"""8-bit PNG frames of `turb video`: the values are rint(255 x) clipped to 0..255 of
the float frame, whatever the zlib level the writer uses (turb.cli.video.VIDEO_PNG_LEVEL)."""

import numpy as np
from PIL import Image

import turb
from turb.chart import test_chart as make_chart
from turb.cli.video import run_video
from turb.io.images import to_uint8


def _reference_uint8(a):
    # float32 product = the exact product rounded once to float32 (IEEE 754), then
    # round half to even and clip, computed in float64 from there
    p = (a.astype(np.float64) * 255.0).astype(np.float32).astype(np.float64)
    return np.clip(np.rint(p), 0, 255).astype(np.uint8)


def test_to_uint8_rounds_and_clips():
    k = np.arange(-3, 260, dtype=np.float64)
    ties = ((k + 0.5) / 255.0).astype(np.float32)  # near the half-way points
    near = np.concatenate([ties, np.nextafter(ties, np.float32(2)), np.nextafter(ties, np.float32(-2)),
                           (k / 255.0).astype(np.float32), np.float32([-1e30, -0.0, 0.0, 1.0, 1e30])])
    rng = np.random.default_rng(0)
    a = np.concatenate([near, rng.uniform(-0.2, 1.2, 20000).astype(np.float32)])
    got = to_uint8(a)
    assert got.dtype == np.uint8 and np.array_equal(got, _reference_uint8(a))
    img = rng.random((5, 7, 1), dtype=np.float32)
    assert to_uint8(img).shape == (5, 7)


def test_video_png_frames_decode_to_the_rendered_frames(tmp_path, ctx):
    h, w = 64, 80
    img = make_chart(h, w)
    sim = turb.Simulator(turb.preset("fig10"), (h, w), seed=2, context=ctx, blur="none")
    _, paths = run_video(img, None, str(tmp_path), 3, start=4, fmt="png", progress=False, sim=sim)
    assert len(paths) == 3
    for i, path in zip(range(4, 7), paths):
        got = np.asarray(Image.open(path))
        assert np.array_equal(got, _reference_uint8(sim.render(img, i))), path
    sim.close()
