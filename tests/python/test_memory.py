"""The planner's memory estimate (turb_opts.max_memory; issue "Hardening, round 2", item 3).

The estimate (info["memory_host"]) is compared with the kernel's own count, the peak
resident set (VmHWM, reset through /proc/self/clear_refs), of a fresh process that
creates the plan and renders one 4-channel frame. A plan larger than the limit is
refused before its large allocations: the refusing process stays small.
"""

import json
import subprocess
import sys
import textwrap

import pytest

import turb
from reference import layered_pupil as lp

MEASURE = """
import json, sys
import numpy as np
import turb
def hwm():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM"):
            return int(line.split()[1]) * 1024
n, blur = int(sys.argv[1]), sys.argv[2]
kw = json.loads(sys.argv[3]) if len(sys.argv) > 3 else {}
ctx = turb.Context()
img = np.random.default_rng(0).random((n, n, 4), dtype=np.float32)
out = np.empty_like(img)
open("/proc/self/clear_refs", "w").write("5")  # reset the peak to the current resident set
base = hwm()
params = turb.Params(**kw.pop("params")) if "params" in kw else turb.preset("fig10")
s = turb.Simulator(params, (n, n), context=ctx, blur=blur, **kw)
out[...] = s.render(img, 0)
print(json.dumps({"peak": hwm() - base, "host": s.info["memory_host"], "device": s.info["memory_device"]}))
"""

# The estimate counts what the plan holds and the program build that overlaps its
# creation (9 MB); the peak also holds the other transients of plan creation and a fixed
# overhead (the programs, the FFT library's plans; ~10 MB). Measured estimate / peak on
# the 2-core EPYC with PoCL: 0.68 at 256^2, 0.79 at 512^2 (blur mean), 0.88 at 1024^2
# (run with -s to see them), so the stated factor is 2.
FACTOR = 2.0


def _measure(n, blur, warm=False, **kw):
    """warm: run the same plan and frame once before in another process, so that the measured one
    reads its kernels from PoCL's program cache instead of compiling them (LLVM's working memory
    is not the plan's: a cold first random-blur frame peaked at 218 MB against 82 MB warm)."""
    for _ in range(2 if warm else 1):
        r = subprocess.run([sys.executable, "-c", MEASURE, str(n), blur, json.dumps(kw)], capture_output=True,
                           text=True, timeout=600)
        assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("n,blur", [(256, "none"), (512, "mean"), (1024, "none")])
def test_estimate_matches_the_peak_resident_memory(n, blur):
    m = _measure(n, blur)
    ratio = m["host"] / m["peak"]
    print(f"{n}x{n} blur={blur}: estimate {m['host'] / 2**20:.1f} MB, peak RSS {m['peak'] / 2**20:.1f} MB, "
          f"ratio {ratio:.2f}")
    assert 1 / FACTOR <= ratio <= FACTOR, m


def test_estimate_counts_the_exposure_scratch():
    """With an exposure of several sub-frames the render allocates a device sub-frame
    scratch of H W C floats (C = 4 channels here, exposure.c): the estimate grows by at
    least that, and still bounds the peak resident memory of a frame within FACTOR."""
    n = 256
    kw = dict(wind=[1.0, 0.0], frame_rate=30.0, layers=2)
    s0 = turb.Simulator(turb.preset("fig10"), (n, n), blur="none", measure_error=False, **kw)
    s1 = turb.Simulator(turb.preset("fig10"), (n, n), blur="none", measure_error=False, exposure=4 / 30.0, **kw)
    assert s1.info["exposure_subframes"] > 1
    assert s1.info["memory_device"] - s0.info["memory_device"] >= n * n * 4 * 4
    s0.close(), s1.close()
    m = _measure(n, "none", exposure=4 / 30.0, **kw)
    ratio = m["host"] / m["peak"]
    print(f"{n}x{n} with exposure: estimate {m['host'] / 2**20:.1f} MB, peak RSS {m['peak'] / 2**20:.1f} MB, "
          f"ratio {ratio:.2f}")
    assert 1 / FACTOR <= ratio <= FACTOR, m


def test_estimate_counts_the_alias_phase_groups():
    """Frozen flow under the derived geometry (boiling 0) takes the alias phase groups its
    tolerance needs (flow_alias.c): per pair and layer a filter (16 bytes per pixel-grid cell)
    and two slots of screens, each U and V of both components (32 bytes per cell) on half the
    rows (the other half are their conjugates), at least 48 bytes per cell. The device estimate holds at least those and
    the footprint's per-layer filters and screens (64 bytes per cell and layer), and the host
    estimate still bounds the peak resident memory of a frame within FACTOR."""
    n = 96
    kw = dict(geometry="spherical", wind=[1.0, 0.0], frame_rate=30.0, layers=2, blur="none", measure_error=False)
    s = turb.Simulator(turb.preset("fig10"), (n, n), **kw)
    pairs = sum(layer["alias_groups"] for layer in s.layers)
    cells = s.info["grid_height"] * s.info["grid_width"]
    assert pairs > 0
    assert s.info["memory_device"] >= 48 * pairs * cells + 64 * len(s.layers) * cells
    s.close()
    m = _measure(n, "none", **{k: v for k, v in kw.items() if k != "blur"})
    ratio = m["host"] / m["peak"]
    print(f"{n}x{n} with {pairs} alias pairs: estimate {m['host'] / 2**20:.1f} MB, peak RSS "
          f"{m['peak'] / 2**20:.1f} MB, ratio {ratio:.2f}")
    assert 1 / FACTOR <= ratio <= FACTOR, m


def test_huge_plan_is_refused_before_allocating():
    """12000 x 12000 (inside 1..16384) was OOM-killed at 23.7 GB; with max_memory it is
    refused with the estimate and the limit, and the process never grows."""
    code = textwrap.dedent("""
        import turb
        def hwm():
            for line in open("/proc/self/status"):
                if line.startswith("VmHWM"):
                    return int(line.split()[1]) * 1024
        try:
            turb.Simulator(turb.preset("fig10"), (12000, 12000), max_memory=2 * 2**30)
        except turb.TooLargeError as e:
            print(str(e))
        else:
            raise SystemExit("not refused")
        print(hwm())
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr + r.stdout
    msg, peak = r.stdout.strip().splitlines()
    assert "12000 x 12000" in msg and "opts.max_memory allows 2048.0 MB" in msg, msg
    estimate_mb = float(msg.split("estimated ")[1].split(" MB")[0])
    assert estimate_mb > 2048
    assert int(peak) < 1.5 * 2**30, f"the refusing process reached {int(peak) / 2**20:.0f} MB"


def test_max_memory_refuses_and_admits_by_the_estimate():
    p = turb.preset("fig10")
    s = turb.Simulator(p, (96, 128), blur="none", measure_error=False, geometry="paper")
    need = s.info["memory_host"]
    s.close()
    ok = turb.Simulator(p, (96, 128), blur="none", measure_error=False, max_memory=need, geometry="paper")
    assert ok.info["memory_host"] == need
    ok.close()
    with pytest.raises(turb.TooLargeError, match=r"opts.max_memory allows"):
        turb.Simulator(p, (96, 128), blur="none", measure_error=False, max_memory=need - 1, geometry="paper")


@pytest.mark.parametrize("bad,exc", [(0, ValueError), (-5, ValueError), (2**63, ValueError), (1.5e9, TypeError),
                                     (True, TypeError), ("1G", TypeError)])
def test_max_memory_bad_values(bad, exc):
    with pytest.raises(exc, match="max_memory"):
        turb.Simulator(turb.preset("fig10"), (8, 8), max_memory=bad, geometry="paper")


def _long_focal():
    """The Params inputs of the random blur's long-focal validation scene (tests/reference/
    layered_pupil.py): f = 1 m, f/8, 1 km, D/r0 3.07: the physical patch PSFs."""
    sc = lp.long_focal_scene()
    return dict(cn2=sc.cn2, distance=sc.distance, focal_length=sc.focal_length, f_number=sc.focal_length / sc.aperture,
                wavelength=sc.wavelength, pixel_pitch=sc.pixel_pitch, height=4)


@pytest.mark.parametrize("scene,n,kw", [
    ("long focal", 256, {}),                                      # pooled layout, PSFs and phases on the device
    ("long focal", 192, dict(wind=[0.5, 0.0], frame_rate=30.0)),  # patch layout, screens moving with the layers
    ("fig10", 256, {}),                                           # the breathing field (blur_model auto)
])
def test_estimate_counts_the_random_blur(scene, n, kw):
    """blur="random" holds its patch PSFs, pupil-field grids, screens and per-thread buffers, and its
    first frame adds a scratch frame and a padded input (blur_random_memory.c); the breathing field
    its noise grids and tables. The estimate grows over blur="none" by at least the PSFs
    (P M^2 floats) and the frame's two buffers (C = 4 channels) the blur's info implies, and bounds
    the peak resident memory of a warm frame within FACTOR (before these were counted: 0.33 at
    long focal 256^2)."""
    if scene == "fig10":
        params, kw_p = turb.preset("fig10"), {}
    else:
        pd = _long_focal()
        params, kw_p = turb.Params(**pd), dict(params=pd)
    s0 = turb.Simulator(params, (n, n), blur="none", **kw)
    s1 = turb.Simulator(params, (n, n), blur="random", **kw)
    bi = s1.blur_info
    if bi.get("model") == "field":
        f = bi["field"]
        floor = f["grid"][0] * f["grid"][1] * (8 + 4 * f["layers"])
    else:
        r = bi["random"]
        P, M = r["patches"][0] * r["patches"][1], r["support"]
        floor = 4 * P * M * M + 4 * 4 * (n * n + (n + M) ** 2)
    grew = s1.info["memory_device"] - s0.info["memory_device"]
    assert grew >= floor, (grew, floor)
    s0.close(), s1.close()
    m = _measure(n, "random", warm=True, **kw_p, **kw)
    ratio = m["host"] / m["peak"]
    print(f"{scene} {n}x{n} blur=random {kw}: estimate {m['host'] / 2**20:.1f} MB, peak RSS "
          f"{m['peak'] / 2**20:.1f} MB, ratio {ratio:.2f}")
    assert 1 / FACTOR <= ratio <= FACTOR, m


def test_estimate_counts_the_exposed_patch_psfs(ctx):
    """An exposed frame's patch PSFs are summed over the exposure (blur_random_exposure.c): a double
    and a float host copy and a float device sum of the P M^2 PSF samples. The exposure adds to a
    random-blur plan's estimate what it adds to a tilt-only plan's (the sub-frames' scratch) and
    those 16 P M^2 bytes (host-unified CPU device: the device's bytes are host memory too)."""
    import pyopencl as cl
    params = turb.Params(**_long_focal())
    kw = dict(wind=[0.5, 0.0], frame_rate=30.0, blur_model="physical", context=ctx)
    est = {}
    for blur in ("none", "random"):
        for E in (0.0, 1 / 30.0):
            s = turb.Simulator(params, (96, 128), blur=blur, exposure=E, **kw)
            est[blur, E] = s.info["memory_host"], s.info["memory_device"], s.blur_info
            s.close()
    r = est["random", 1 / 30.0][2]["random"]
    assert r["exposure_times"] >= 1
    P, M = r["patches"][0] * r["patches"][1], r["support"]
    d_none = est["none", 1 / 30.0][1] - est["none", 0.0][1]
    d_random = est["random", 1 / 30.0][1] - est["random", 0.0][1]
    assert d_random - d_none == 4 * P * M * M
    h_none = est["none", 1 / 30.0][0] - est["none", 0.0][0]
    h_random = est["random", 1 / 30.0][0] - est["random", 0.0][0]
    dev = ctx.to_pyopencl()[1].device  # as plan_memory.c's turb__device_is_host
    unified = bool(dev.type & cl.device_type.CPU) and bool(dev.host_unified_memory)
    assert h_random - h_none == (16 if unified else 12) * P * M * M
