"""Zero-copy frames (libturb/src/plan/render.c): on a CPU device with host-unified memory the
warp writes each frame straight into host memory (a CL_MEM_USE_HOST_PTR buffer over
the caller's array, or over the stream's host frames) instead of reading it back.

The frames must be the bytes of the copying path (a context with zero_copy=False;
TURB_ZERO_COPY=0 is that option's default, read once per process, checked in a
separate process below): single renders and streamed frames, scatter and gather,
1/3/4 channels, with and without blur, and an output that aliases nothing else. The
two paths alternate in one process. Where the device is not a CPU both runs take the
copying path and the test only checks that they agree."""

import os
import subprocess
import sys

import numpy as np
import pytest

import turb


@pytest.fixture(scope="module")
def contexts():
    return {"0": turb.Context(zero_copy=False), "1": turb.Context(zero_copy=True)}


def _runs(sims, img, method):
    out = {}
    for z in ("0", "1", "0", "1"):  # alternate: each path also after the other
        sim = sims[z]
        r = [sim.render(img, i, method=method) for i in (0, 5)]
        f = [fr for _, fr in sim.frames(img, 4, start=3, method=method)]
        out.setdefault(z, []).append((r, f))
    return out


@pytest.mark.parametrize("blur", ["none", "mean"])
@pytest.mark.parametrize("channels", [1, 3, 4])
def test_zero_copy_frames_are_the_copied_frames(contexts, blur, channels):
    shape = (70, 91)  # not a multiple of the warp's 16 x 16 tiles
    sims = {z: turb.Simulator(turb.preset("fig10"), shape, blur=blur, seed=3, measure_error=False, context=c, geometry="paper")
            for z, c in contexts.items()}
    sim = sims["1"]
    rng = np.random.default_rng(channels)
    img = rng.random(shape + (channels,), dtype=np.float32)
    for method in ("scatter", "gather"):
        runs = _runs(sims, img, method)
        ref_r, ref_f = runs["0"][0]
        assert all(np.all(np.isfinite(a)) for a in ref_r + ref_f)
        for z in ("0", "1"):
            for r, f in runs[z]:
                for a, b in zip(r + f, ref_r + ref_f):
                    assert a.shape == b.shape and a.tobytes() == b.tobytes(), (blur, channels, method, z)
        # a stream frame is the single render of the same index
        r3 = sim.render(img, 3, method=method)
        assert r3.tobytes() == runs["1"][0][1][0].tobytes()
    for s in sims.values():
        s.close()


def test_render_output_is_page_aligned():
    """The binding allocates render()'s output on a page, so that the zero-copy path
    applies (numpy's own allocation is 16-byte aligned, below PoCL's 128)."""
    sim = turb.Simulator(turb.preset("fig10"), (48, 64), blur="none", measure_error=False, geometry="paper")
    out = sim.render(np.ones((48, 64, 3), np.float32), 0)
    assert out.ctypes.data % 4096 == 0
    assert out.flags.c_contiguous and out.flags.writeable and out.flags.owndata is False
    out[...] = 2.0  # the array owns usable memory (freed with it)
    del out
    sim.close()


def test_warp_zero_copy_is_the_copied_warp(contexts):
    """turb.warp (host arrays): the output is rendered in place on CPU devices."""
    rng = np.random.default_rng(7)
    h, w = 53, 77
    field = (rng.standard_normal((h, w, 2)) * 2.5).astype(np.float32)
    for c in (1, 3):
        img = rng.random((h, w, c), dtype=np.float32)
        for method in ("scatter", "gather"):
            got = {}
            for z in ("0", "1", "0", "1"):
                got.setdefault(z, []).append(turb.warp(img, field, method=method, context=contexts[z]))
            ref = got["0"][0]
            assert np.all(np.isfinite(ref))
            for a in got["0"] + got["1"]:
                assert a.tobytes() == ref.tobytes(), (c, method)
            assert got["1"][0].ctypes.data % 4096 == 0


def test_zero_copy_environment_default_and_bad_option():
    """TURB_ZERO_COPY=0 is the default of zero_copy (read once, at the first context): the
    frames are the same bytes; a non-bool option is refused by name."""
    code = ("import numpy as np, sys, turb; s = turb.Simulator(turb.preset('fig10'), (40, 37), blur='none', "
            "seed=4, measure_error=False); sys.stdout.buffer.write(s.render(np.ones((40, 37, 3), np.float32) * "
            "np.arange(37, dtype=np.float32)[:, None] / 37, 2).tobytes())")
    outs = []
    for z in ("0", "1"):
        env = dict(os.environ, TURB_ZERO_COPY=z)
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, env=env, timeout=300)
        assert r.returncode == 0, r.stderr.decode()
        outs.append(r.stdout)
    assert len(outs[0]) == 40 * 37 * 3 * 4 and outs[0] == outs[1]
    with pytest.raises(TypeError, match="zero_copy"):
        turb.Context(zero_copy=1)
