"""The README's headline figures in one run (the release targets of docs/performance.md): 1024^2 RGB fig10,
tolerance 1e-3, on this machine's OpenCL device.

Rows (each against its baseline measured in this run, as ratios; nothing asserted):
  - whole tilt-only frame in memory (frames(): the C stream) with the FFTW and the
    clFFT backend, and the sensible numpy recipe (bench/numpy_frame.py: filter reused,
    complex64, np.bincount splat) -> frames/s and the speed-up;
  - the FFT stage (TURB_PROFILE) against scipy.fft (pocketfft, 2 workers) and numpy.fft
    of the same grids;
  - scatter against gather warp;
  - blur='mean' against tilt only;
  - frozen flow (wind, 4 layers) against independent frames, with its temporal error;
  - a cold unseen size in a new process (plan + first frame);
  - the realised covariance error of every configuration.

    python3 bench/bench_headline.py [--size 1024] [--frames 20] [-o bench/results_headline.md]
"""
import argparse
import os
import platform
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "tests"))

import turb  # noqa: E402


def frames_rate(sim, img, n):
    sim.render(img, 0)
    best = None
    for _ in range(2):
        t0 = time.perf_counter()
        for _i, _f in sim.frames(img, n, start=1000):
            pass
        t = (time.perf_counter() - t0) / n
        best = t if best is None else min(best, t)
    return best


def profile_fft(size, fft, n=8):
    code = (f"import numpy as np, turb; c = turb.Context(fft={fft!r}); "
            f"s = turb.Simulator(turb.preset('fig10'), ({size}, {size}), context=c, blur='none', measure_error=False, profile=True);"
            f"img = np.zeros(({size}, {size}, 3), np.float32); [s.render(img, i) for i in range({n})]; s.close()")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    line = [ln for ln in r.stderr.splitlines() if "ms/frame" in ln]
    stages = {}
    if line:
        for part in line[-1].split(":", 1)[1].split(","):
            part = part.strip()
            if part.startswith("ms/frame"):
                part = part[len("ms/frame"):].strip()
            if " " in part:
                k, v = part.rsplit(" ", 1)
                try:
                    stages[k.strip()] = float(v)
                except ValueError:
                    pass
    return stages


def host_fft_floor(grids, reps=7):
    import scipy.fft as sf
    out = {}
    for (ny, nx) in grids:
        a = (np.random.default_rng(0).standard_normal((ny, nx)) + 1j).astype(np.complex64)
        ts, tn = [], []
        for _ in range(reps):
            t0 = time.perf_counter(); sf.ifft2(a, workers=2, overwrite_x=False); ts.append(time.perf_counter() - t0)
            t0 = time.perf_counter(); np.fft.ifft2(a); tn.append(time.perf_counter() - t0)
        out[(ny, nx)] = (float(np.median(ts)), float(np.median(tn)))
    return out


def cold_size(h, w):
    code = ("import time, numpy as np; t0 = time.perf_counter(); import turb; "
            f"s = turb.Simulator(turb.preset('fig10'), ({h}, {w}), blur='none'); t1 = time.perf_counter(); "
            f"s.render(np.zeros(({h}, {w}, 3), np.float32), 0); t2 = time.perf_counter(); "
            "print(t1 - t0, t2 - t1)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900)
    a, b = (float(x) for x in r.stdout.split())
    return a, b


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("-o", "--out", default=os.path.join(HERE, "results_headline.md"))
    a = ap.parse_args()
    n = a.size
    rows = []
    p = turb.preset("fig10")
    from turb.chart import test_chart
    img = test_chart(n, n)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    img = np.ascontiguousarray(img, dtype=np.float32)
    ctx = turb.Context()
    sim = turb.Simulator(p, (n, n), context=ctx, blur="none")
    t_fftw = frames_rate(sim, img, a.frames)
    grids = [(sim.info["grid_height"], sim.info["grid_width"]), (sim.info["coarse_grid"],) * 2]
    err = sim.covariance_error
    c2 = turb.Context(fft="clfft")
    sim2 = turb.Simulator(p, (n, n), context=c2, blur="none")
    t_clfft = frames_rate(sim2, img, max(4, a.frames // 2))
    grids2 = [(sim2.info["grid_height"], sim2.info["grid_width"]), (sim2.info["coarse_grid"],) * 2]
    # numpy baseline on the paper recipe's grid (what the paper's method needs)
    from numpy_frame import NumpyFrame
    from bench_field import correlation_fn
    paper = turb.Simulator(p, (n, n), method="paper", context=ctx, measure_error=False, blur="none")
    np_grid = (paper.info["grid_height"], paper.info["grid_width"])
    paper.close()
    nf = NumpyFrame(p, np_grid, n, n, correlation_fn)
    nf.frame(img)
    t0 = time.perf_counter()
    k = 2
    for _ in range(k):
        nf.frame(img)
    t_np = (time.perf_counter() - t0) / k
    rows.append(("whole tilt-only frame, frames() (FFTW backend)", f"{1e3 * t_fftw:.1f} ms = {1 / t_fftw:.1f} frames/s",
                 f"{t_np / t_fftw:.0f}x the sensible numpy recipe ({1e3 * t_np:.0f} ms)", f"{err:.2e}"))
    rows.append(("whole tilt-only frame, frames() (clFFT backend)", f"{1e3 * t_clfft:.1f} ms = {1 / t_clfft:.1f} frames/s",
                 f"{t_np / t_clfft:.0f}x numpy; clFFT frame / FFTW frame {t_clfft / t_fftw:.2f}", f"{sim2.covariance_error:.2e}"))
    # FFT stage vs the host floor of the same grids
    st_fftw = profile_fft(n, "fftw")
    st_cl = profile_fft(n, "clfft")
    floor = host_fft_floor(sorted(set(grids + grids2)))
    # per frame: one pair of complex transforms (x, y) of each grid serves two frames -> 1 transform per grid
    fl = sum(floor[g][0] for g in grids)
    fl2 = sum(floor[g][0] for g in grids2)
    nfl = sum(floor[g][1] for g in grids)
    if "inverse FFT" in st_fftw:
        rows.append((f"FFT stage, FFTW ({grids[0][0]}^2 + {grids[1][0]}^2)", f"{st_fftw['inverse FFT']:.1f} ms",
                     f"{st_fftw['inverse FFT'] / (1e3 * fl):.2f}x scipy.fft 2 workers ({1e3 * fl:.1f} ms), "
                     f"numpy.fft {1e3 * nfl:.1f} ms", ""))
    if "inverse FFT" in st_cl:
        rows.append((f"FFT stage, clFFT ({grids2[0][0]}^2 + {grids2[1][0]}^2)", f"{st_cl['inverse FFT']:.1f} ms",
                     f"{st_cl['inverse FFT'] / (1e3 * fl2):.2f}x scipy.fft 2 workers ({1e3 * fl2:.1f} ms)", ""))
    if "warp" in st_fftw:
        stages = ", ".join(f"{k} {v:.1f}" for k, v in st_fftw.items())
        rows.append(("where the time goes (TURB_PROFILE, FFTW, ms/frame)", stages, "", ""))
    # scatter vs gather
    field = sim.field(3)
    ts, tg = [], []
    for _ in range(5):
        t0 = time.perf_counter(); turb.warp(img, field, method="scatter", context=ctx); ts.append(time.perf_counter() - t0)
        t0 = time.perf_counter(); turb.warp(img, field, method="gather", context=ctx); tg.append(time.perf_counter() - t0)
    rows.append(("warp scatter / gather (host arrays in and out)", f"{1e3 * np.median(ts):.1f} / {1e3 * np.median(tg):.1f} ms",
                 f"scatter {np.median(ts) / np.median(tg):.2f}x gather", ""))
    # blur mean vs tilt only
    simb = turb.Simulator(p, (n, n), context=ctx, blur="mean")
    t_b = frames_rate(simb, img, max(4, a.frames // 2))
    rows.append(("frame with blur='mean'", f"{1e3 * t_b:.1f} ms", f"{t_b / t_fftw:.2f}x the tilt-only frame", f"{simb.covariance_error:.2e}"))
    # frozen flow (docs/frozen_flow.md) vs independent frames: 4 layers, a 1 m/s crosswind at 30 fps
    # (fig10: the near layer moves 27 px/frame, so the grids' extra wrap margin is at its cap)
    simf = turb.Simulator(p, (n, n), context=ctx, blur="none", wind=(1.0, 0.0), frame_rate=30.0, layers=4)
    t_f = frames_rate(simf, img, a.frames)
    shifts = ", ".join(f"{l['shift_px_per_frame'][0]:.1f}" for l in simf.layers)
    rows.append((f"frame with frozen flow (wind 1 m/s, 4 layers at {shifts} px/frame, grids "
                 f"{simf.info['grid_height']}^2 + {simf.info['coarse_grid']}^2)", f"{1e3 * t_f:.1f} ms",
                 f"{t_f / t_fftw:.2f}x the independent frame (target <= 1.3x)",
                 f"{simf.covariance_error:.2e}; temporal {simf.temporal_error:.1e}"))
    simf.close()
    # cold unseen size (new process; PoCL's cache holds the library's kernels from the runs above)
    pl, ff = cold_size(n - 37, n + 53)
    rows.append((f"unseen size {n - 37}x{n + 53} in a new process", f"plan {pl:.2f} s + first frame {ff:.2f} s",
                 f"{pl + ff:.2f} s to the first frame (target <= 2 s)", ""))
    dev = ctx.device_name
    head = (f"# Headline figures (bench/bench_headline.py)\n\n{n}^2 RGB fig10, tolerance 1e-3, tilt only unless noted. "
            f"Device: {dev}; host: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
            f"load average {os.getloadavg()[0]:.1f} at the end; libturb {turb.__version__}; "
            f"{time.strftime('%Y-%m-%d %H:%M')}.\n\n| what | measured | against the baseline, same run | error |\n|---|---|---|---|\n")
    text = head + "".join(f"| {a_} | {b} | {c} | {d} |\n" for a_, b, c, d in rows)
    print(text)
    with open(a.out, "w") as f:
        f.write(text)


if __name__ == "__main__":
    main()
