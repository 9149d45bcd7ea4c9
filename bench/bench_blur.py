"""Blur benchmark (docs/blur.md): frame time of tilt-only (blur="none") against the mean
short-exposure blur (blur="mean") for the fig10 scene, RGB, in the same run, as ratios.
Also the blur's own error: the device blur of one warped frame against the numpy
reference (tests/reference/blur_reference.py, float64) and the PSF mass beyond the
mirror padding. Prints a table; asserts nothing.

Times are medians of `--repeat` renders (turb_plan_render: field, warp, blur, read back;
host image in, host frame out) after two warm-up frames; TURB_PROFILE=1 splits them by stage.
"interleaved" renders tilt-only and mean-blur frames alternately (ABAB, `--repeat` pairs) and
gives the median of the pairs' ratios, wall and process CPU: both frames of a pair see the same
load, so on a shared machine it moves less than the ratio of separate medians.
Each row also gives the process CPU time per frame (all threads: PoCL's and FFTW's), whose
ratio moves less than wall time on a machine shared with other work.

The blur's path: on a CPU device with FFTW, the full half-sample mirror by DCTs (grid 2H x 2W,
nothing wraps: tail mass 0), leaving out the frequency columns whose OTF is below 1e-7 (the
"OTF left out" column: the frame's rms error from them is at most that times the image's rms);
with clFFT (--fft clfft) the padded complex grid. "blur alone" times the blur stage by itself
(render(stages=("blur",)): the image in, blurred, read back) against the warp stage by itself.

blur="random" rows (--random, default on): per-frame random PSFs at fig10 (theta0 0.04 px:
independent patches) and at a short path with theta0 = 13 px (D/r0 = 5, L = 20 m: layered
screens), against tilt-only in the same run; the error is the device's spatially varying sum
against the numpy reference (tests/reference/blur_random_reference.py, or
blur_pooled_reference.py for the pooled layout, docs/blur.md "Spatial scales") at 256^2.
--fig10-random-sizes 1024 --no-mean gives the pooled layout's row at 1024^2 RGB.

blur="random" with wind (--wind-sizes, default 256; "" for none): fig10 with a 0.5 m/s crosswind
at 30 frames/s, the blur's screens moving with the flow's layers, against tilt-only with the same
wind, in the same run (frames/s and ratio); also random without wind in the same run.

blur="random" by a PSF basis (--basis-sizes, default none; --basis-tolerance, default 1e-3;
docs/blur.md "Convolution by a PSF basis"): fig10 and the long-focal scene (f = 1 m, f/8, 1 km,
D/r0 3.07), tilt-only against random blur by the basis, without and with wind (0.5, 0) m/s, and
the direct sum once (--basis-direct) for the ratio and the basis's measured error against it,
all in the same run; frames/s, B (basis PSFs), the bound and the error.

Usage: python bench/bench_blur.py [--sizes 256,1024,1920x1080] [--repeat 10]
       [--random-sizes 256,1024] [--no-random] [--wind-sizes 256,1024]  (N = NxN, WxH)
       [--geometry paper|spherical]  (the mean rows; default the library's)
       [--basis-sizes 1024] [--basis-tolerance 1e-3] [--basis-direct]
The DCT blur's passes one by one, beside FFTW's own transforms: build/c/bench_dct.
"""

import argparse
import os
import platform
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests"))

import turb  # noqa: E402
from reference import blur_reference as bref  # noqa: E402
from reference import blur_pooled_reference as pref  # noqa: E402
from reference import blur_random_reference as rref  # noqa: E402


def median_time(sim, img, repeat, cpu=False, stages=None):
    """Median wall time of `repeat` renders; with cpu=True also the median process CPU time."""
    kw = {} if stages is None else {"stages": stages}
    for i in range(2):
        sim.render(img, 1000 + i, **kw)
    ts, cs = [], []
    for i in range(repeat):
        c, t = time.process_time(), time.perf_counter()
        sim.render(img, i, **kw)
        ts.append(time.perf_counter() - t)
        cs.append(time.process_time() - c)
    return (float(np.median(ts)), float(np.median(cs))) if cpu else float(np.median(ts))


def interleaved(a, b, img, repeat):
    """Median over `repeat` alternating pairs of (wall b / wall a, CPU b / CPU a)."""
    for i in range(2):
        a.render(img, 1000 + i), b.render(img, 1000 + i)
    rw, rc = [], []
    for i in range(repeat):
        t = []
        for sim in (a, b) if i % 2 == 0 else (b, a):
            c0, t0 = time.process_time(), time.perf_counter()
            sim.render(img, i)
            t.append((sim is a, time.perf_counter() - t0, time.process_time() - c0))
        (wa, ca), (wb, cb) = [(w, c) for first, w, c in sorted(t, key=lambda e: not e[0])]
        rw.append(wb / wa), rc.append(cb / ca)
    return float(np.median(rw)), float(np.median(rc))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="1024,1920x1080")
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--random-sizes", default="256,1024")
    ap.add_argument("--no-random", action="store_true")
    ap.add_argument("--fig10-random-sizes", default="256", help="fig10 sizes of the random rows (pooled layout)")
    ap.add_argument("--no-mean", action="store_true", help="only the random rows")
    ap.add_argument("--fft", default="auto", choices=["auto", "clfft", "fftw"])
    ap.add_argument("--error-max", type=int, default=1920, help="largest side with the numpy check")
    ap.add_argument("--wind-sizes", default="256", help="fig10 random blur with wind at these sizes ('' for none)")
    ap.add_argument("--geometry", default=None, choices=["paper", "spherical"],
                    help="the mean rows' geometry (default: the library's); the tilt-only frame's cost depends on it")
    ap.add_argument("--basis-sizes", default="", help="random blur by a PSF basis at these sizes")
    ap.add_argument("--basis-tolerance", type=float, default=1e-3)
    ap.add_argument("--basis-direct", action="store_true", help="also the direct sum (slow at 1024^2)")
    a = ap.parse_args()
    ctx = turb.Context(fft=a.fft)
    p = turb.preset("fig10")
    print(f"device: {ctx.device_name}; host: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus; "
          f"FFT backend {ctx.fft}; load average {os.getloadavg()[0]:.1f} at the start")
    print(f"scene fig10: D/r0 {p.d_over_r0:.3g}, lambda/r0 {p.lambda_over_r0_px:.3g} px, "
          f"theta0 {p.isoplanatic_angle_px:.3g} px, sigma {p.sigma_px:.3g} px; mean rows' geometry: "
          f"{a.geometry or 'the default'}")
    print("| size (RGB) | tilt only [ms] | mean blur [ms] | ratio | CPU tilt only / mean blur [ms] | CPU ratio | "
          "interleaved ratio, wall (CPU) | CPU warp alone / blur alone [ms] | blur grid | pad | "
          "PSF mass beyond pad | OTF left out | max abs err vs numpy |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rng = np.random.default_rng(0)
    for size in [] if a.no_mean else filter(None, a.sizes.split(",")):
        w, h = (int(v) for v in size.split("x")) if "x" in size else (int(size), int(size))
        n = max(w, h)
        img = rng.random((h, w, 3)).astype(np.float32)
        geo = {} if a.geometry is None else {"geometry": a.geometry}
        none = turb.Simulator(p, (h, w), context=ctx, blur="none", seed=1, measure_error=False, **geo)
        mean = turb.Simulator(p, (h, w), context=ctx, blur="mean", seed=1, measure_error=False, **geo)
        t0, c0 = median_time(none, img, a.repeat, cpu=True)
        t1, c1 = median_time(mean, img, a.repeat, cpu=True)
        t0b, c0b = median_time(none, img, a.repeat, cpu=True)  # the baseline again: drift of a shared machine
        iw, ic = interleaved(none, mean, img, 2 * a.repeat)
        _, cw = median_time(mean, img, a.repeat, cpu=True, stages=("warp",))
        _, cbl = median_time(mean, img, a.repeat, cpu=True, stages=("blur",))
        info = mean.blur_info
        err = float("nan")
        if n <= a.error_max:
            want = bref.blur(none.render(img, 3), lambda x, y: turb.mtf(np.stack([x, y], -1), p, "short"),
                             info["grid_height"], info["grid_width"])
            err = float(np.max(np.abs(mean.render(img, 3) - want)))
        tb, cb = min(t0, t0b), min(c0, c0b)
        print(f"| {w}x{h} | {1e3 * tb:.1f} (again {1e3 * max(t0, t0b):.1f}) | {1e3 * t1:.1f} | {t1 / tb:.2f} | "
              f"{1e3 * cb:.1f} / {1e3 * c1:.1f} | {c1 / cb:.2f} | **{iw:.2f}** ({ic:.2f}) | "
              f"{1e3 * cw:.1f} / {1e3 * cbl:.1f} | "
              f"{info['grid_height']}x{info['grid_width']} | {info['pad_y']} | {info['tail_mass']:.2g} | "
              f"{info.get('dropped_otf', 0):.2g} | {err:.2g} |",
              flush=True)
        none.close(), mean.close()
    if not a.no_random:
        bench_random(ctx, a)
    if a.wind_sizes:
        bench_random_wind(ctx, a)
    if a.basis_sizes:
        bench_basis(ctx, a)


def long_focal():
    """f = 1 m, f/8, 5 um pixels, L = 1 km, Cn^2 = 1e-14: D/r0 3.07, f theta_D = 25 px."""
    return turb.Params(cn2=1e-14, distance=1000.0, focal_length=1.0, f_number=8.0, wavelength=550e-9,
                       pixel_pitch=5e-6, height=4)


def timed(sim, img, repeat, warm=1):
    """Median wall time of `repeat` renders after `warm` warm-up frames (slow frames: one)."""
    for i in range(warm):
        sim.render(img, 1000 + i)
    ts = []
    for i in range(repeat):
        t = time.perf_counter()
        sim.render(img, i)
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def bench_basis(ctx, a):
    """Tilt-only against random blur by the PSF basis (no wind, wind) and the direct sum, same run."""
    print()
    print(f"random blur by a PSF basis, tolerance {a.basis_tolerance:g} (pixel PSF l1 error bound)")
    print("| scene | size (RGB) | tilt only [frames/s] | basis [frames/s] | ratio | basis, wind [frames/s] | ratio | "
          "tilt only, wind [frames/s] | direct [frames/s] | PSF generation (host) [ms] | M | patches | layout | "
          "B (of max) | bound | max abs err vs direct |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rng = np.random.default_rng(0)
    for name, p in [("fig10", turb.preset("fig10")), ("long focal", long_focal())]:
        for size in a.basis_sizes.split(","):
            w, h = (int(v) for v in size.split("x")) if "x" in size else (int(size), int(size))
            img = rng.random((h, w, 3)).astype(np.float32)
            kw = dict(context=ctx, seed=1, measure_error=False)
            wk = dict(wind=(0.5, 0.0), frame_rate=30.0)
            none = turb.Simulator(p, (h, w), blur="none", **kw)
            bas = turb.Simulator(p, (h, w), blur="random", blur_model="physical", blur_basis_tolerance=a.basis_tolerance, **kw)
            nonew = turb.Simulator(p, (h, w), blur="none", **kw, **wk)
            basw = turb.Simulator(p, (h, w), blur="random", blur_model="physical", blur_basis_tolerance=a.basis_tolerance, **kw, **wk)
            t0 = median_time(none, img, a.repeat)
            t1 = timed(bas, img, 2)
            t2 = timed(basw, img, 1)
            t0w = median_time(nonew, img, a.repeat)
            t0b = median_time(none, img, a.repeat)
            tg = time.perf_counter()
            bas.blur_psfs(3)
            tg = time.perf_counter() - tg
            td, err = float("nan"), float("nan")
            got = bas.render(img, 3)
            ri = dict(bas.blur_info["random"], **bas.last_blur_basis())
            if a.basis_direct:
                d = turb.Simulator(p, (h, w), blur="random", blur_model="physical", **kw)
                t = time.perf_counter()
                want = d.render(img, 3)
                td = time.perf_counter() - t
                err = float(np.abs(got - want).max())
                d.close()
            tb = min(t0, t0b)
            print(f"| {name} (D/r0 {p.d_over_r0:.3g}) | {w}x{h} | {1 / tb:.2f} (again {1 / max(t0, t0b):.2f}) | "
                  f"{1 / t1:.3f} | 1/{t1 / tb:.1f} | {1 / t2:.3f} | 1/{t2 / t0w:.1f} | {1 / t0w:.2f} | {1 / td:.3f} | "
                  f"{1e3 * tg:.0f} | {ri['support']} | {ri['patches'][0]}x{ri['patches'][1]} | {ri['layout']} | "
                  f"{ri['basis_functions']} ({ri['basis_max']}) | {ri['basis_error']:.2g} | {err:.2g} |", flush=True)
            none.close(), bas.close(), nonew.close(), basw.close()


def short_path():
    """D/r0 = 5, theta0 = 12.7 px: f = 0.3 m, f/5.6, 4 um pixels, L = 20 m."""
    b = turb.Params(cn2=1e-12, distance=20.0, focal_length=0.3, f_number=5.6, pixel_pitch=4e-6, height=4)
    return b.replace(cn2=1e-12 * (5.0 / b.d_over_r0) ** (5 / 3))


def bench_random(ctx, a):
    print()
    print("| scene | size (RGB) | tilt only [ms] | random blur [ms] | ratio | PSF generation (host) [ms] | patches | "
          "support | mean PSF mass beyond | layers | layout | max abs err vs numpy |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    rng = np.random.default_rng(0)
    for name, p, sizes in [("fig10", turb.preset("fig10"), a.fig10_random_sizes.split(",")), ("short path", short_path(),
                                                                     a.random_sizes.split(","))]:
        for size in sizes:
            w, h = (int(v) for v in size.split("x")) if "x" in size else (int(size), int(size))
            img = rng.random((h, w, 3)).astype(np.float32)
            none = turb.Simulator(p, (h, w), context=ctx, blur="none", seed=1)
            rnd = turb.Simulator(p, (h, w), context=ctx, blur="random", blur_model="physical", seed=1)
            t0 = median_time(none, img, a.repeat)
            t1 = median_time(rnd, img, 3)
            t0b = median_time(none, img, a.repeat)
            tg = time.perf_counter()
            psfs = rnd.blur_psfs(3)["psfs"]
            tg = time.perf_counter() - tg
            ri = rnd.blur_info["random"]
            err = float("nan")
            lay = ri["layout"]
            if lay == "pooled":
                lay = f"pooled, {ri['cell_spacing']:.3g} px cells, shrink {ri['pixel_shrink']:.3g}"
            if max(w, h) <= 256:
                want = (pref.blur(none.render(img, 3), psfs, pref.mean_psf(p, ri["support"]), ri, 1, 3)
                        if ri["layout"] == "pooled" else rref.blur(none.render(img, 3), psfs, ri["spacing"]))
                err = float(np.max(np.abs(rnd.render(img, 3) - want)))
            tb = min(t0, t0b)
            print(f"| {name} (theta0 {p.isoplanatic_angle_px:.3g} px, D/r0 {p.d_over_r0:.3g}) | {w}x{h} | "
                  f"{1e3 * tb:.1f} (again {1e3 * max(t0, t0b):.1f}) | {1e3 * t1:.0f} | {t1 / tb:.0f} | {1e3 * tg:.0f} | "
                  f"{ri['patches'][0]}x{ri['patches'][1]} at {ri['spacing'][1]:.3g} px | {ri['support']} | "
                  f"{ri['support_mass']:.2g} | {ri['layers']} | {lay} | {err:.2g} |")
            none.close(), rnd.close()


def bench_random_wind(ctx, a):
    """fig10, RGB, wind (0.5, 0) m/s at 30 frames/s: tilt-only vs random blur with wind (and without)."""
    print()
    print("| scene | size (RGB) | tilt only, wind [frames/s] | random, wind [frames/s] | ratio | random, no wind "
          "[frames/s] | PSF generation, wind (host) [ms] | patches | layers | screens (epochs) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    p = turb.preset("fig10")
    rng = np.random.default_rng(0)
    for size in a.wind_sizes.split(","):
        w, h = (int(v) for v in size.split("x")) if "x" in size else (int(size), int(size))
        img = rng.random((h, w, 3)).astype(np.float32)
        kw = dict(context=ctx, seed=1, wind=(0.5, 0.0), frame_rate=30.0, measure_error=False)
        none = turb.Simulator(p, (h, w), blur="none", **kw)
        rnd = turb.Simulator(p, (h, w), blur="random", blur_model="physical", **kw)
        still = turb.Simulator(p, (h, w), context=ctx, blur="random", blur_model="physical", seed=1, measure_error=False)
        t0 = median_time(none, img, a.repeat)
        t1 = median_time(rnd, img, 3)
        t2 = median_time(still, img, 3)
        t0b = median_time(none, img, a.repeat)
        tg = time.perf_counter()
        rnd.blur_psfs(3)
        tg = time.perf_counter() - tg
        ri = rnd.blur_info["random"]
        tail = rnd.plan_report().split("with wind: ")[-1]
        tb = min(t0, t0b)
        print(f"| fig10 (theta0 {p.isoplanatic_angle_px:.3g} px, D/r0 {p.d_over_r0:.3g}) | {w}x{h} | "
              f"{1 / tb:.2f} (again {1 / max(t0, t0b):.2f}) | {1 / t1:.3f} | 1/{t1 / tb:.0f} | {1 / t2:.3f} | "
              f"{1e3 * tg:.0f} | {ri['patches'][0]}x{ri['patches'][1]} | {ri['layers']} | {tail} |", flush=True)
        none.close(), rnd.close(), still.close()


if __name__ == "__main__":
    main()
