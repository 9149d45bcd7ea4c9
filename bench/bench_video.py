"""Per-stage and whole-frame benchmark of one configuration (default: fig10, RGB,
exact at tolerance 1e-3), against the numpy baseline and the floors measured in
the same run. Prints markdown; asserts nothing.

Per size, one table:
  - plan creation, cold (first plan in a new process) and warm (a second identical
    plan), with libturb's own breakdown (tables, spectra, exact error measurement,
    device upload);
  - the per-frame stages: noise+filter, waves (wave lattice + coarse nodes), inverse
    FFT, crop (two-scale assembly of the field), warp (scatter, gather), readback of
    the frame. These come from TURB_PROFILE=1 in a child process (libturb then calls
    clFinish between stages and prints ms/frame when a plan is closed): each number is
    the median over --repeat plans of the mean over --frames frames of a warm plan.
    The clFinish calls are a diagnostic: the stages add up to a little more than an
    unprofiled frame;
  - EXR write of the frame (float32, zip and uncompressed);
  - the whole frame without profiling: render() (field + warp + readback), frames()
    (the next frame is computed while the caller takes the current one) and the video
    mode to EXR files (turb.cli.video.run_video: frames() + two writer threads).

Columns:
  libturb        this machine's time (ms per field / frame unless the cell says s)
  numpy          the same stage of the slow reference: the paper's recipe in numpy on
                 the paper's grid (bench_field.NumpyRecipe, mean over its pairs) and the
                 numpy warps of tests/reference/warp_reference.py (scatter = Eq. 40
                 splat with np.add.at and hole filling; gather = bilinear backward map).
                 np.add.at is the slowest way to splat: the fair baseline (np.bincount,
                 filter reused) is bench/numpy_frame.py, in the --disk table
  x numpy        numpy / libturb (speed-up over the baseline)
  floor          the least the stage could cost, measured in this run on the same
                 device: clFFT of the plan's grids (scipy.fft with 2 workers in
                 brackets), a device-to-device copy of the frame's bytes, a
                 device-to-host read of them, a raw file write of them
  / floor        libturb / floor (1 = at the floor)
  error reached  the field's realised covariance / variance error (sim.covariance_error,
                 sim.variance_error); for the warps max and rms |libturb - numpy
                 reference warp| on this frame (image range 0..1; bench_warp.py
                 compares both with the griddata rendering of Eq. 40)

With --disk, instead (issue 13), per size one table of the whole frame in
memory and to disk, every row measured in this run:
  - in memory: Simulator.frames() (the rate every other row is divided by);
  - the numpy baseline, two ways: "sensible" (bench/numpy_frame.py: the filter
    reused across frames, complex64 transforms, np.bincount splat, the same hole
    filling) and the slow reference ("np.add.at", tests/reference: NumpyRecipe field
    + warp_reference.scatter), each with its error against warp_reference.scatter;
  - to disk: turb.cli.video.run_video with a warm Simulator (no plan creation), for every
    EXR compression (float and half), 8-bit PNG, and the .mkv (FFV1) / .mp4 (H.264)
    containers, with 2 and 4 writer threads where that matters; columns frames/s,
    x in-memory rate, x sensible numpy;
  - one EXR file write of the frame, zip float, serial (threads=1) against the
    parallel chunk encoder (default threads) -- the speed-up of issue 13's pool;
  - cold-size latency: a fresh process renders the first frame of a size no earlier
    process used, with a PoCL kernel cache (POCL_CACHE_DIR) that holds only what a
    render at another size compiled (libturb's own programs, and clFFT kernels of
    that size's grids, which the new size's grids do not share; the table says
    when they do). Import, context, plan creation (with its TURB_PROFILE breakdown)
    and the first two frames are timed separately; the same size is then run in a
    second fresh process with the cache the first one left.

Usage: python bench/bench_video.py [--sizes 256,1024,1920x1080] [--preset fig10] [--tolerance 1e-3]
                                    [--frames 6] [--repeat 3] [--numpy-pairs 2]
       python bench/bench_video.py --disk [--sizes 1024] [--frames 10] [--cold-size 800x600]
"""

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import turb  # noqa: E402
from turb.chart import test_chart  # noqa: E402
from turb.cli.video import run_video  # noqa: E402
from turb.io.images import write_image  # noqa: E402

from bench_field import (Floors, NumpyRecipe, fmt_err, fmt_ms, fmt_ratio, grids_text, median_time,  # noqa: E402
                         numpy_pairs, parse_sizes, plan_grids, size_label)
from reference import warp_reference as wref  # noqa: E402

# Child process run with TURB_PROFILE=1: a cold plan (rendered with both warps to
# compile everything, its profile discarded), then --repeat warm plans per warp
# method. "@@ tag" lines on stderr mark which plan the libturb lines that follow
# belong to (C stderr is unbuffered, so the order is kept).
PROFILE_CHILD = r"""
import json, sys, time
import numpy as np
import turb
from turb.chart import test_chart
a = json.loads(sys.argv[1])
h, w = a["shape"]
ctx = turb.Context()
p = turb.preset(a["preset"])
img = test_chart(h, w)
out = {}

def plan(tag, measure):
    print("@@", tag, file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    s = turb.Simulator(p, (h, w), tolerance=a["tolerance"], method=a["method"], context=ctx,
                       measure_error=measure, blur="none")  # the paper's tilt-only frame (blur: bench_blur.py)
    out.setdefault(tag, []).append(time.perf_counter() - t0)
    return s

s = plan("cold", True)
for m in ("scatter", "gather"):
    for i in range(2):
        s.render(img, i, method=m)
s.close()
for m in ("scatter", "gather"):
    for r in range(a["repeat"]):
        s = plan("warm" if (m, r) == ("scatter", 0) else m, (m, r) == ("scatter", 0))
        for i in range(a["frames"]):
            s.render(img, i, method=m)
        print("@@", m, file=sys.stderr, flush=True)
        s.close()
print(json.dumps(out))
"""

PLAN_RE = re.compile(r"libturb plan \d+x\d+: tables ([\d.]+) s, spectra ([\d.]+) s, exact error ([\d.]+) s, "
                     r"device upload ([\d.]+) s")
ERR_RE = re.compile(r"libturb exact error: covariances ([\d.]+) s, targets ([\d.]+) s, x pass ([\d.]+) s, "
                    r"(\d+) positions x lags ([\d.]+) s")
PROF_RE = re.compile(r"libturb profile, .*?, (\d+) frames: ms/frame (.*)$")


def profile_stages(preset, h, w, method, tolerance, frames, repeat):
    """Run PROFILE_CHILD; returns dict with plan times, plan breakdowns and the
    median per-stage seconds per frame of the scatter and gather plans (stage names
    as libturb prints them, plus "total", its sum)."""
    env = dict(os.environ, TURB_PROFILE="1")
    arg = json.dumps(dict(preset=preset, shape=[h, w], method=method, tolerance=tolerance, frames=frames,
                          repeat=repeat))
    res = subprocess.run([sys.executable, "-c", PROFILE_CHILD, arg], env=env, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"profile child failed: {res.stderr.strip()[-500:]}")
    times = json.loads(res.stdout.strip().splitlines()[-1])
    out = dict(plan_cold=times["cold"][0], plan_warm=times["warm"][0], breakdown={}, stages={})
    tag, profiles = None, {"scatter": [], "gather": []}
    for line in res.stderr.splitlines():
        if line.startswith("@@ "):
            tag = line[3:].strip()
            continue
        m = PLAN_RE.search(line)
        if m and tag in ("cold", "warm"):
            out["breakdown"].setdefault(tag, {}).update(
                zip(("tables", "spectra", "exact error", "device upload"), map(float, m.groups())))
        m = ERR_RE.search(line)
        if m and tag in ("cold", "warm"):
            g = m.groups()
            out["breakdown"].setdefault(tag, {}).update({"covariances": float(g[0]), "targets": float(g[1]),
                                                         "x pass": float(g[2]), "positions": int(g[3]),
                                                         "positions x lags": float(g[4])})
        m = PROF_RE.search(line)
        if m and tag in profiles:
            stages = {k.strip(): float(v) / 1e3 for k, v in re.findall(r"([A-Za-z+ ]+?) ([\d.]+)(?:,|$)", m.group(2))}
            profiles[tag].append(stages)
    for m, plist in profiles.items():
        if plist:
            out["stages"][m] = {k: float(np.median([s[k] for s in plist])) for k in plist[0]}
    return out


def time_pairs(fn, pairs):
    """Median seconds per frame of fn(i) over pairs (2k, 2k+1) after one warm-up pair:
    the first frame of a pair runs the FFTs, the second reuses them."""
    k = [0]

    def pair():
        fn(2 * k[0])
        fn(2 * k[0] + 1)
        k[0] += 1
    return median_time(pair, pairs) / 2


def bench_size(p, args, h, w, ctx, floors):
    """(rows, header notes) of one size's table."""
    prof = profile_stages(args.preset, h, w, args.method, args.tolerance, args.frames, args.repeat)
    sim = turb.Simulator(p, (h, w), tolerance=args.tolerance, method=args.method, context=ctx, blur="none")
    paper = turb.Simulator(p, (h, w), method="paper", context=ctx, measure_error=False, blur="none")
    np_grid = plan_grids(paper)[0]
    paper.close()
    img = test_chart(h, w)
    nbytes = img.nbytes
    grids = plan_grids(sim)

    # floors
    f_fft = floors.fft_sum(grids, "device")
    f_scipy = floors.fft_sum(grids, "scipy")
    f_copy = floors.device_copy(nbytes)
    f_read = floors.device_read(nbytes)
    with tempfile.TemporaryDirectory() as d:
        raw = os.path.join(d, "frame.raw")
        f_write = median_time(lambda: img.tofile(raw), args.repeat)

    # numpy baseline: the recipe's stages, and its warps on this plan's frame 0
    recipe = NumpyRecipe(p, np_grid, h, w)
    n_pairs = numpy_pairs(args.numpy_pairs, h, w)
    for _ in range(n_pairs):
        recipe.pair()
    np_st = recipe.stage_per_field()
    np_plan = recipe.plan_seconds
    del recipe
    field = sim.field(0)
    n_warp = 1 if h * w >= 1_000_000 else 2
    t0 = time.perf_counter()
    ref_scatter = wref.scatter(img, field)
    for _ in range(n_warp - 1):
        wref.scatter(img, field)
    np_scatter = (time.perf_counter() - t0) / n_warp
    t0 = time.perf_counter()
    ref_gather = wref.gather(img, field)
    np_gather = time.perf_counter() - t0

    # libturb without profiling: the whole frame
    pairs = args.frames // 2 or 1
    t_render = {m: time_pairs(lambda i, m=m: sim.render(img, i, method=m), pairs) for m in ("scatter", "gather")}
    n = max(2, args.frames)

    def stream():
        for _ in sim.frames(img, n, start=0):
            pass
    t_frames = median_time(stream, max(1, args.repeat - 1)) / n
    errs = {}
    for m, r in (("scatter", ref_scatter), ("gather", ref_gather)):
        d = np.abs(sim.render(img, 0, method=m).astype(np.float64) - r)
        errs[m] = (float(d.max()), float(np.sqrt(np.mean(d ** 2))))
    frame = sim.render(img, 0)
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "frame.exr")
        t_exr = {c: median_time(lambda c=c: write_image(path, frame, compression=c), args.repeat)
                 for c in ("zip", "none")}
        write_image(path, frame, compression="zip")
        back, _ = turb.read_exr(path)
        lossless = bool(np.array_equal(back, frame))
        t0 = time.perf_counter()
        run_video(img, p, d, n, start=0, fmt="exr", progress=False, sim=sim)
        t_video = (time.perf_counter() - t0) / n
    cov, var = sim.covariance_error, sim.variance_error
    sim.close()

    # the table
    st_sc, st_ga = prof["stages"].get("scatter", {}), prof["stages"].get("gather", {})
    field_err = f"cov. {fmt_err(cov)}, var. {fmt_err(var)}"
    warp_err = {m: f"max {e[0]:.2g}, rms {e[1]:.1g}" for m, e in errs.items()}
    exr_err = "lossless (read back bit-identical)" if lossless else "NOT bit-identical on read back"
    np_field = sum(np_st.values())
    fft_floor = f"clFFT {grids_text(grids)}: {fmt_ms(f_fft)} ms (scipy.fft {fmt_ms(f_scipy)} ms)"
    frame_floor = (None if None in (f_fft, f_copy, f_read) else f_fft + f_copy + f_read)
    frame_floor_text = f"FFT + copy + read floors: {fmt_ms(frame_floor)} ms"
    rows = []

    def row(stage, t, t_np=None, floor_text="-", floor=None, err="-", unit="ms"):
        cell = "-" if t is None else (f"{t:.3g} s" if unit == "s" else fmt_ms(t))
        np_cell = "-" if t_np is None else (f"{t_np:.3g} s" if unit == "s" else fmt_ms(t_np))
        rows.append([stage, cell, np_cell, fmt_ratio(None if t_np is None or not t else t_np / t), floor_text,
                     fmt_ratio(None if floor is None or t is None else t / floor), err])

    bd_c, bd_w = prof["breakdown"].get("cold", {}), prof["breakdown"].get("warm", {})
    row("plan creation, cold (first plan in a new process)", prof["plan_cold"], np_plan, err=field_err, unit="s")
    row("plan creation, warm (second identical plan)", prof["plan_warm"], np_plan, err=field_err, unit="s")
    for name in ("tables", "spectra", "exact error", "device upload"):
        if name in bd_w:
            extra = ""
            if name == "exact error" and "covariances" in bd_w:
                extra = (f" (covariances {bd_w['covariances']:.3f} s, targets {bd_w['targets']:.3f} s, x pass "
                         f"{bd_w['x pass']:.3f} s, {bd_w['positions']} positions x lags "
                         f"{bd_w['positions x lags']:.3f} s; cold: {bd_c.get(name, float('nan')):.3f} s)")
            elif name in bd_c:
                extra = f" (cold: {bd_c[name]:.3f} s)"
            row(f"&nbsp;&nbsp;warm plan: {name}{extra}", bd_w[name], unit="s")
    row("noise + filter, per field", st_sc.get("noise+filter"), np_st["noise"] + np_st["filter"], err=field_err)
    row("waves (wave lattice + coarse nodes), per field", st_sc.get("waves"), err=field_err)
    row(f"inverse FFT ({grids_text(grids)}), per field", st_sc.get("inverse FFT"), np_st["inverse FFT"], fft_floor,
        f_fft, field_err)
    row("crop / two-scale assembly of the field", st_sc.get("crop"), np_st["crop"], err=field_err)
    row("warp, scatter (Eq. 40 splat); numpy: the slow np.add.at reference", st_sc.get("warp"), np_scatter,
        f"device copy of the frame ({nbytes >> 10} KiB): {fmt_ms(f_copy)} ms", f_copy, warp_err["scatter"])
    row("warp, gather (backward bilinear)", st_ga.get("warp"), np_gather,
        f"device copy of the frame: {fmt_ms(f_copy)} ms", f_copy, warp_err["gather"])
    row("readback of the frame", st_sc.get("readback"), None, f"device-to-host read: {fmt_ms(f_read)} ms", f_read)
    row("profiled stages, scatter frame (libturb's total, clFinish between stages)", st_sc.get("total"),
        np_field + np_scatter, frame_floor_text, frame_floor)
    row("EXR write, float32 RGB, zip", t_exr["zip"], None, f"raw write of the bytes: {fmt_ms(f_write)} ms",
        f_write, exr_err)
    row("EXR write, float32 RGB, uncompressed", t_exr["none"], None, f"raw write: {fmt_ms(f_write)} ms", f_write)
    row("**whole frame, render() scatter** (field + warp + readback); numpy: np.add.at reference (for the "
        "sensible numpy baseline see --disk)", t_render["scatter"], np_field + np_scatter,
        frame_floor_text, frame_floor, f"{field_err}; warp {warp_err['scatter']}")
    row("whole frame, render() gather", t_render["gather"], np_field + np_gather, frame_floor_text,
        frame_floor, f"{field_err}; warp {warp_err['gather']}")
    row("whole frame, frames() (next frame computed meanwhile), scatter", t_frames, np_field + np_scatter,
        frame_floor_text, frame_floor, field_err)
    row("video to EXR files (run_video: frames() + 2 writer threads), zip", t_video,
        np_field + np_scatter + t_exr["zip"], frame_floor_text, frame_floor, field_err)
    note = (f"{args.preset}, {size_label(h, w)} RGB, method {args.method}, tolerance {args.tolerance:g}: FFT grids "
            f"{grids_text(grids)}; numpy recipe on {grids_text([np_grid])} ({2 * n_pairs} fields, its plan "
            f"includes no error measurement). Stages: medians of {args.repeat} profiled plans x {args.frames} "
            f"frames; whole frame: medians of {pairs} frame pairs (frames(), video: {n} frames).")
    return rows, note


HEADER = ("stage", "libturb", "numpy", "x numpy", "floor (same run, same device)", "/ floor", "error reached")

# ------------------------------------------------------------------ --disk (issue 13)
# (label, run_video keyword arguments, output name); containers are one file.
DISK_CONFIGS = [
    ("EXR float, zip", dict(fmt="exr", compression="zip"), "d"),
    ("EXR float, zip, 4 writer threads", dict(fmt="exr", compression="zip", writers=4), "d"),
    ("EXR float, zips", dict(fmt="exr", compression="zips"), "d"),
    ("EXR float, piz", dict(fmt="exr", compression="piz"), "d"),
    ("EXR float, rle", dict(fmt="exr", compression="rle"), "d"),
    ("EXR float, uncompressed", dict(fmt="exr", compression="none"), "d"),
    ("EXR half, zip", dict(fmt="exr", compression="zip", half=True), "d"),
    ("EXR half, uncompressed (turb video --half)", dict(fmt="exr", compression="none", half=True), "d"),
    ("EXR half, zips", dict(fmt="exr", compression="zips", half=True), "d"),
    ("EXR half, piz", dict(fmt="exr", compression="piz", half=True), "d"),
    ("PNG 8-bit", dict(fmt="png"), "d"),
    ("PNG 8-bit, 4 writer threads", dict(fmt="png", writers=4), "d"),
    (".mkv FFV1 8-bit (lossless)", dict(), "clip.mkv"),
    (".mkv FFV1 16-bit (lossless)", dict(bit_depth=16), "clip16.mkv"),
    (".mp4 H.264 crf 18", dict(), "clip.mp4"),
    (".mp4 H.264 crf 0 (lossless RGB)", dict(crf=0), "clip0.mp4"),
]

QUICK_SKIP = ("EXR float, rle", "EXR half, zips", "EXR half, piz")

COLD_CHILD = r"""
import json, os, sys, time
t0 = time.perf_counter()
import numpy as np
import turb
from turb.chart import test_chart
t1 = time.perf_counter()
a = json.loads(sys.argv[1])
h, w = a["shape"]
ctx = turb.Context()
t2 = time.perf_counter()
sim = turb.Simulator(turb.preset(a["preset"]), (h, w), tolerance=a["tolerance"], context=ctx, blur="none")
t3 = time.perf_counter()
img = test_chart(h, w)
sim.render(img, 0)
t4 = time.perf_counter()
sim.render(img, 1)
t5 = time.perf_counter()
info = sim.info
print(json.dumps(dict(imp=t1 - t0, context=t2 - t1, plan=t3 - t2, first=t4 - t3, second=t5 - t4,
                      grids=[[info["grid_height"], info["grid_width"]], [info.get("coarse_grid", 0)] * 2])))
"""


def cold_size(args, shape, warm_shape):
    """Cold-size latency rows (see the module docstring); returns (rows, note)."""
    import shutil
    env0 = dict(os.environ)
    base = tempfile.mkdtemp(prefix="turb-pocl-")
    try:
        libonly = os.path.join(base, "lib")
        os.makedirs(libonly)
        a = lambda sh: json.dumps(dict(shape=list(sh), preset=args.preset, tolerance=args.tolerance))  # noqa: E731

        def child(sh, cache):
            env = dict(env0, POCL_CACHE_DIR=cache, TURB_PROFILE="1")
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, "-c", COLD_CHILD, a(sh)], env=env, capture_output=True, text=True)
            wall = time.perf_counter() - t0
            if r.returncode != 0:
                raise RuntimeError(f"cold child failed: {r.stderr.strip()[-400:]}")
            out = json.loads(r.stdout.strip().splitlines()[-1])
            out["wall"] = wall
            m = PLAN_RE.search(r.stderr)
            out["breakdown"] = dict(zip(("tables", "spectra", "exact error", "device upload"),
                                        map(float, m.groups()))) if m else {}
            return out

        warm = child(warm_shape, libonly)  # fills the cache with libturb's programs (+ warm_shape's FFTs)
        fresh = os.path.join(base, "fresh")
        shutil.copytree(libonly, fresh)
        cold = child(shape, fresh)
        again = child(shape, fresh)
    finally:
        shutil.rmtree(base, ignore_errors=True)
    shared = {tuple(g) for g in warm["grids"] if g[0]} & {tuple(g) for g in cold["grids"] if g[0]}
    rows = []
    for label, r in (("new size, cache with libturb's kernels only", cold),
                     ("same size again, new process, cache now holds its kernels", again)):
        bd = ", ".join(f"{k} {v:.2f} s" for k, v in r["breakdown"].items())
        to_first = r["context"] + r["plan"] + r["first"]
        rows.append([label, f"{to_first:.2f} s", f"{r['imp']:.2f} s", f"{r['context']:.2f} s",
                     f"{r['plan']:.2f} s ({bd})", f"{r['first']:.2f} s", f"{r['second'] * 1e3:.0f} ms",
                     f"{r['wall']:.2f} s"])
    note = (f"{size_label(*shape)} ({args.preset}, tolerance {args.tolerance:g}; FFT grids "
            f"{grids_text([tuple(g) for g in cold['grids'] if g[0]])}); the cache was filled by a render at "
            f"{size_label(*warm_shape)} (grids {grids_text([tuple(g) for g in warm['grids'] if g[0]])}; "
            + (f"shared with the new size: {grids_text(sorted(shared))}" if shared else "none shared") + ").")
    return rows, note


COLD_HEADER = ("run", "context + plan + first frame", "import", "context", "plan (breakdown)", "first frame",
               "second frame", "process wall")


def bench_disk(p, args, h, w, ctx):
    """Rows of the --disk table of one size; returns (rows, note)."""
    from numpy_frame import NumpyFrame, scatter_bincount
    from bench_field import correlation_fn
    # tilt only: the frame the numpy recipe makes (blur has its own bench, bench_blur.py)
    sim = turb.Simulator(p, (h, w), tolerance=args.tolerance, method=args.method, context=ctx, blur="none")
    img = test_chart(h, w)
    n = max(2, args.frames)
    sim.render(img, 0)

    def stream():
        for _ in sim.frames(img, n, start=0):
            pass
    t_mem = median_time(stream, max(1, args.repeat - 1), warmup=0) / n

    # numpy baselines on the paper recipe's grid
    paper = turb.Simulator(p, (h, w), method="paper", context=ctx, measure_error=False)
    np_grid = plan_grids(paper)[0]
    paper.close()
    nf = NumpyFrame(p, np_grid, h, w, correlation_fn)
    k = 2 if h * w >= 1_000_000 else 4
    nf.frame(img)  # warm-up (first FFT plans)
    nf.seconds = {"field": 0.0, "warp": 0.0}
    nf.frames_done = 0
    t0 = time.perf_counter()
    for _ in range(k):
        out, fld = nf.frame(img)
    t_np = (time.perf_counter() - t0) / k
    parts = nf.per_frame()
    recipe = NumpyRecipe(p, np_grid, h, w)
    t0 = time.perf_counter()
    recipe.pair()
    t_np_field_ref = (time.perf_counter() - t0) / 2
    t0 = time.perf_counter()
    ref_out = wref.scatter(img, fld)
    t_np_addat = t_np_field_ref + (time.perf_counter() - t0)
    np_err = float(np.max(np.abs(scatter_bincount(img, fld) - ref_out)))
    lib_err = float(np.max(np.abs(sim.render(img, 0).astype(np.float64) - wref.scatter(img, sim.field(0)))))

    def rate_row(label, t, err="-", t_ref=None):
        t_ref = t_mem if t_ref is None else t_ref
        return [label, f"{1 / t:.2f}", fmt_ms(t), f"{t_ref / t:.2f}", f"{t_np / t:.1f}", err]

    rows = [rate_row("**in memory**: Simulator.frames(), scatter", t_mem,
                     f"warp vs warp_reference.scatter: max {lib_err:.2g}; cov. {fmt_err(sim.covariance_error)}"),
            rate_row(f"numpy, sensible: filter reused, complex64 FFT, np.bincount splat (field "
                     f"{fmt_ms(parts['field'])} + warp {fmt_ms(parts['warp'])} ms)", t_np,
                     f"vs warp_reference.scatter: max {np_err:.2g}"),
            rate_row("numpy, slow reference: tests/reference recipe (complex128) + np.add.at splat", t_np_addat,
                     "(the reference itself)")]
    sizes = {}
    with tempfile.TemporaryDirectory() as d:
        mems = []
        for label, kw, name in DISK_CONFIGS:
            if args.quick and label in QUICK_SKIP:
                continue
            out = os.path.join(d, name)
            kw = dict(kw)
            # the in-memory rate again right before each row: the ratio compares
            # neighbours in time on a machine whose load changes
            t_here = median_time(stream, 1, warmup=0) / n
            mems.append(t_here)
            try:
                t0 = time.perf_counter()
                run_video(img, p, out, n, start=0, progress=False, sim=sim, **kw)
                t = (time.perf_counter() - t0) / n
            except ImportError as e:
                rows.append([label, "-", "-", "-", "-", f"skipped: {e}"])
                continue
            if os.path.isdir(out):
                nbytes = sum(os.path.getsize(os.path.join(out, f)) for f in os.listdir(out)) / n
                shutil_rm(out)
            else:
                nbytes = os.path.getsize(out) / n
                os.unlink(out)
            sizes[label] = nbytes
            rows.append(rate_row(f"to disk: {label}", t, f"{nbytes / 2**20:.2f} MiB/frame; in memory just "
                                 f"before: {1 / t_here:.2f} frames/s", t_here))
        frame = sim.render(img, 0)
        path = os.path.join(d, "one.exr")
        t_ser = median_time(lambda: turb.write_exr(path, frame, threads=1), args.repeat)
        t_par = median_time(lambda: turb.write_exr(path, frame), args.repeat)
    rows.append([f"one EXR write, float zip: serial {fmt_ms(t_ser)} ms, parallel chunks "
                 f"({os.cpu_count()} threads) {fmt_ms(t_par)} ms", "-", "-", "-", "-",
                 f"speed-up {t_ser / t_par:.2f}x"])
    sim.close()
    note = (f"{args.preset}, {size_label(h, w)} RGB, method {args.method}, tolerance {args.tolerance:g}; "
            f"{n} frames per row (warm Simulator, start-up excluded); x in-memory rate: against frames() "
            f"timed right before the row (their median over the run: {1 / float(np.median(mems)):.2f} "
            f"frames/s); numpy on {grids_text([np_grid])}, {k} frames; load average at the end "
            f"{os.getloadavg()[0]:.1f}.")
    return rows, note


def shutil_rm(path):
    import shutil
    shutil.rmtree(path, ignore_errors=True)


DISK_HEADER = ("output", "frames/s", "ms/frame", "x in-memory rate", "x sensible numpy", "notes")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="256,1024,1920x1080")
    ap.add_argument("--preset", default="fig10")
    ap.add_argument("--method", default="exact")
    ap.add_argument("--tolerance", type=float, default=1e-3)
    ap.add_argument("--frames", type=int, default=6, help="frames per profiled plan / timed whole-frame run")
    ap.add_argument("--repeat", type=int, default=3, help="profiled plans per warp method; repeats of floors")
    ap.add_argument("--numpy-pairs", type=int, default=2, help="numpy recipe pairs (halved above 1.5 Mpixel)")
    ap.add_argument("--disk", action="store_true", help="in memory vs to disk per format, numpy baselines, "
                    "cold-size latency (issue 13) instead of the stage tables")
    ap.add_argument("--quick", action="store_true", help="--disk: skip " + ", ".join(QUICK_SKIP))
    ap.add_argument("--cold-size", default="800x600", help="--disk: the unseen size of the cold-latency rows "
                    "('' skips them)")
    args = ap.parse_args()
    p = turb.preset(args.preset)
    ctx = turb.Context()
    if args.disk:
        print(f"Device: {ctx.device_name}; {os.cpu_count()} CPUs; times are this machine's.")
        for h, w in parse_sizes(args.sizes):
            rows, note = bench_disk(p, args, h, w, ctx)
            print(f"\n### {size_label(h, w)}: in memory and to disk\n\n{note}\n")
            print("| " + " | ".join(DISK_HEADER) + " |")
            print("|" + "---|" * len(DISK_HEADER))
            for r in rows:
                print("| " + " | ".join(r) + " |", flush=True)
        if args.cold_size:
            (ch, cw), = parse_sizes(args.cold_size)
            rows, note = cold_size(args, (ch, cw), (64, 64))
            print(f"\n### Cold-size latency\n\n{note}\n")
            print("| " + " | ".join(COLD_HEADER) + " |")
            print("|" + "---|" * len(COLD_HEADER))
            for r in rows:
                print("| " + " | ".join(r) + " |", flush=True)
        return
    floors = Floors(ctx, max(3, args.repeat))
    print(f"Device: {ctx.device_name}; times are this machine's (ms unless marked s).")
    for h, w in parse_sizes(args.sizes):
        rows, note = bench_size(p, args, h, w, ctx, floors)
        print()
        print(f"### {size_label(h, w)}")
        print()
        print(note)
        print()
        print("| " + " | ".join(HEADER) + " |")
        print("|" + "---|" * len(HEADER))
        for r in rows:
            print("| " + " | ".join(r) + " |", flush=True)
    for n in floors.notes:
        print(f"\nNote: {n}")


if __name__ == "__main__":
    main()
