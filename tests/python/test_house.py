"""The house rules that a user meets: names and codes come from the C library,
one version everywhere, no compiler chatter on a cold kernel cache, and the
plan's every choice readable as fields."""

import os
import re
import subprocess
import sys

import numpy as np
import pytest

import turb
from turb import _errors, _turb

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_one_version_source():
    cmake = open(os.path.join(ROOT, "CMakeLists.txt")).read()
    v = re.search(r"project\(turb VERSION ([0-9.]+)", cmake).group(1)
    assert turb.__version__ == v
    assert turb.version_info == tuple(int(x) for x in v.split("."))
    from importlib.metadata import version
    assert version("turb") == v


def test_status_codes_and_exceptions_come_from_the_c_enum():
    s = _turb.STATUS
    assert s["OK"] == 0 and _turb.STATUS_MAX == max(s.values())
    # every non-OK code has its own exception class whose status is that code
    for name, code in s.items():
        if name == "OK":
            continue
        cls = _errors._BY_STATUS[code]
        assert cls.status == code, name
        assert _turb.strerror(code) != "unknown status code"
    assert issubclass(_errors._BY_STATUS[s["ERR_NO_MEMORY"]], MemoryError)
    assert _errors._BY_STATUS[s["ERR_NO_MEMORY"]] is not turb.TooLargeError
    assert issubclass(_errors._BY_STATUS[s["ERR_INVALID_ARG"]], ValueError)


def test_param_names_come_from_the_c_list():
    p = turb.preset("fig10")
    d = p.as_dict()
    assert tuple(_turb.PARAM_INPUTS) == turb.params._INPUTS
    assert set(_turb.PARAM_INPUTS) | set(_turb.PARAM_DERIVED) == set(d)
    # round trip through the binding's dict conversion
    assert _turb.derive({k: d[k] for k in _turb.PARAM_INPUTS})["sigma_px"] == p.sigma_px


def test_plan_info_carries_every_choice(ctx):
    sim = turb.Simulator(turb.preset("fig10"), (64, 80), context=ctx)
    i = sim.info
    rep = sim.plan_report()
    # the report prints the same choices the fields hold
    assert f"kc = {i['kc']:.2f}" in rep
    assert f"high grid {i['grid_height']}x{i['grid_width']}" in rep
    assert f"coarse grid {i['coarse_grid']}x{i['coarse_grid']} every {i['coarse_spacing']} px" in rep
    assert f"wave lattice {i['wave_lattice_side']}x{i['wave_lattice_side']}, period {i['wave_lattice_period']} px" in rep
    assert i["grid_height"] == 64 + i["margin"] or i["grid_height"] > 64 + i["margin"]
    assert i["n_waves"] == i["wave_lattice_side"] ** 2
    assert i["alias_terms"] == (2 * i["alias_rings"] + 1) ** 2 - 1
    assert i["fft_backend"] in rep


def test_frames_run_on_the_c_stream_and_stop_early(ctx):
    sim = turb.Simulator(turb.preset("fig10"), (40, 30), context=ctx, seed=3)
    img = np.random.default_rng(2).random((40, 30, 3), dtype=np.float32)
    got = []
    for i, f in sim.frames(img, 50, start=5):
        got.append((i, f))
        if i == 8:
            break
    assert [i for i, _ in got] == [5, 6, 7, 8]
    for i, f in got:
        assert np.array_equal(f, sim.render(img, i))
    # the plan is free again after leaving the loop early
    assert np.array_equal(sim.render(img, 9), next(iter(sim.frames(img, 1, start=9)))[1])


def test_sink_errors_reach_the_caller(ctx):
    sim = turb.Simulator(turb.preset("fig10"), (16, 16), context=ctx)
    img = np.zeros((16, 16, 1), np.float32)

    def sink(i, frame):
        raise KeyError("from the sink")

    with pytest.raises(KeyError, match="from the sink"):
        sim._plan.stream(0, 0, 3, img, 0, sink)


@pytest.mark.slow
@pytest.mark.parametrize("fft", ["fftw", "clfft"])
def test_no_compiler_chatter_on_a_cold_kernel_cache(tmp_path, fft):
    """A first plan and render of every preset, every warp, the frozen-flow and both blur paths with an
    empty PoCL cache print nothing on stderr, and leave the process environment as it was. The kernels
    build without warnings on the CPU target of this machine (16-wide vectors only where the device
    has them: kernels/warp.cl); clFFT's generated kernels are quieted around its first bake only."""
    code = """
import ctypes, numpy as np, turb, sys
libc = ctypes.CDLL(None); libc.getenv.restype = ctypes.c_char_p
ctx = turb.Context(fft=sys.argv[1])
for c in (1, 3):
    img = np.zeros((37, 40, c) if c > 1 else (37, 40), np.float32)
    for pre in ("fig10", "fig11", "fig12"):
        with turb.Simulator(turb.preset(pre), (37, 40), context=ctx) as s:
            s.render(img, 0); s.render(img, 0, "gather")
    with turb.Simulator(turb.preset("fig10"), (37, 40), context=ctx, wind=(1.0, 0.0)) as s:
        s.render(img, 3)
    for blur in ("mean", "random"):
        with turb.Simulator(turb.preset("fig10"), (37, 40), context=ctx, blur=blur) as s:
            s.render(img, 0)
assert libc.getenv(b"POCL_EXTRA_BUILD_FLAGS") is None, "the process environment changed"
print("ok")
"""
    env = dict(os.environ, POCL_CACHE_DIR=str(tmp_path / "pocl"))
    env.pop("TURB_VERBOSE", None)
    env.pop("POCL_EXTRA_BUILD_FLAGS", None)
    env.pop("TURB_FFT", None)
    r = subprocess.run([sys.executable, "-c", code, fft], capture_output=True, text=True, env=env, timeout=900)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "ok\n"
    assert r.stderr == "", r.stderr


