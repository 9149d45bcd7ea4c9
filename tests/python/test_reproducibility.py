"""Frames are bit-identical for the same (seed, index) across processes, work-group
sizes, stream vs single calls, and Python vs C.

The C side is tests/consumer/frames.c, built against the installed library with
pkg-config and run as a separate process; TURB_WORK_GROUP (libturb/src/core/hooks.h)
forces the work-group size of every kernel launch that leaves it to the driver."""

import os
import subprocess

import numpy as np
import pytest

import turb

# slow (references, subprocesses, property runs): left out by scripts/test.sh --quick
pytestmark = pytest.mark.slow

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.join(HERE, "..", "consumer", "frames.c")
H, W, SEED = 48, 72, 77
INDICES = [0, 1, 5, 12]


@pytest.fixture(scope="module")
def frames_exe(tmp_path_factory):
    d = tmp_path_factory.mktemp("frames")
    exe = str(d / "frames")
    flags = subprocess.run(["pkg-config", "--cflags", "--libs", "turb"], capture_output=True, text=True)
    assert flags.returncode == 0, flags.stderr
    cc = subprocess.run(["cc", SRC, *flags.stdout.split(), "-o", exe], capture_output=True, text=True)
    assert cc.returncode == 0, cc.stderr
    return exe


def _image():
    y, x, c = np.meshgrid(np.arange(H), np.arange(W), np.arange(3), indexing="ij")
    return (((x // 5 + y // 3 + c) % 4) / np.float32(3.0)).astype(np.float32)


def _c_frames(exe, tmp_path, method, env_extra=None):
    out = tmp_path / f"c_{method}_{(env_extra or {}).get('TURB_WORK_GROUP', 'default')}.raw"
    env = dict(os.environ, **(env_extra or {}))
    r = subprocess.run([exe, str(out), str(H), str(W), str(SEED), str(method), *map(str, INDICES)],
                       capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    raw = np.fromfile(out, dtype=np.float32)
    per = H * W * 2 + 2 * H * W * 3
    assert raw.size == per * len(INDICES)
    res = []
    for k in range(len(INDICES)):
        b = raw[k * per:(k + 1) * per]
        res.append((b[:H * W * 2].reshape(H, W, 2), b[H * W * 2:H * W * 5].reshape(H, W, 3),
                    b[H * W * 5:].reshape(H, W, 3)))
    return res


def _py_frames(method):
    sim = turb.Simulator(turb.preset("fig10"), (H, W), method=method, seed=SEED, measure_error=False)
    img = _image()
    res = [(sim.field(i), sim.render(img, i, method="scatter"), sim.render(img, i, method="gather"))
           for i in INDICES]
    stream = {i: f for i, f in sim.frames(img, 13, start=0)}
    sim.close()
    return res, stream


@pytest.mark.parametrize("method", ["exact", "paper"])
def test_python_and_c_processes_and_work_group_sizes_agree_bitwise(frames_exe, tmp_path, method):
    mcode = {"exact": 0, "paper": 1}[method]
    py, stream = _py_frames(method)
    for env in (None, {"TURB_WORK_GROUP": "1"}, {"TURB_WORK_GROUP": "8x4"}, {"TURB_WORK_GROUP": "16x1"}):
        c = _c_frames(frames_exe, tmp_path, mcode, env)
        for k, i in enumerate(INDICES):
            for part, (a, b) in enumerate(zip(py[k], c[k])):
                assert np.array_equal(a, b), (method, env, i, ["field", "scatter", "gather"][part],
                                              float(np.max(np.abs(a - b))))
    # the stream (two frames in flight) gives the same bits as single renders
    for k, i in enumerate(INDICES):
        assert np.array_equal(stream[i], py[k][1])
