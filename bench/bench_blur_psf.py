"""blur="random": the PSF stage per frame, host (double, blur_random_psf.c) against the device
(float32, kernels/blur_psf.cl through the FFT layer's batched plans), in the same run.

The stage is what each frame needs before the convolution: the patches' pupil phases (host in
both: the layered or per-patch screens), then the PSFs. Rows give the medians of `--repeat`
frames (after one warm-up) of
  - phases alone (host, the part both paths share),
  - the host path: phases + double-precision PSFs (Simulator.blur_psfs(t, reference=True)),
  - the device path: phases written to the device, PSFs made there and read back
    (Simulator.blur_psfs(t); the render does the same without the read back),
and the PSF part of each (total - phases), their ratio, and the device's error against the host
PSFs (max |dPSF| / the patch's peak). Prints a table; asserts nothing.

Usage: python bench/bench_blur_psf.py [--sizes 1024] [--repeat 2] [--fft auto|clfft]
"""

import argparse
import os
import platform
import time

import numpy as np

import turb


def median_time(f, frames):
    f(frames[0])  # warm-up (the device's kernels and plans)
    ts = []
    for t in frames[1:]:
        t0 = time.perf_counter()
        f(t)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="1024")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--fft", default="auto")
    a = ap.parse_args()
    ctx = turb.Context(fft=a.fft)
    print(f"device: {ctx.device_name}, FFT {ctx.fft}; host: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus")
    print("| scene | size (RGB) | wind | patches | pupil B / field FFT | phases (host) [ms] | host PSF stage [ms] "
          "(PSFs) | device PSF stage [ms] (PSFs) | PSF part host / device | max abs dPSF / peak |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    p = turb.preset("fig10")
    frames = list(range(a.repeat + 1))
    for size in a.sizes.split(","):
        w, h = (int(v) for v in size.split("x")) if "x" in size else (int(size), int(size))
        for wind in (None, (0.5, 0.0)):
            kw = dict(wind=wind, frame_rate=30.0) if wind else {}
            sim = turb.Simulator(p, (h, w), context=ctx, blur="random", seed=1, measure_error=False, **kw)
            live = sim._live()
            ri = sim.blur_info["random"]
            tp = median_time(lambda t: live.blur_random_sample(1, t, True, False, True), frames)
            th = median_time(lambda t: sim.blur_psfs(t, reference=True), frames)
            td = median_time(lambda t: sim.blur_psfs(t), frames)
            d = sim.blur_psfs(frames[-1])["psfs"].astype(np.float64)
            ref = sim.blur_psfs(frames[-1], reference=True)["psfs"].astype(np.float64)
            err = float((np.abs(d - ref).max((2, 3)) / ref.max((2, 3))).max())
            grid = sim.plan_report().split("PSFs made on the ")[-1].split(")")[0].split("(")[-1]
            ph, pd = th - tp, td - tp
            print(f"| fig10 | {w}x{h} | {wind or 'none'} | {ri['patches'][0]}x{ri['patches'][1]} | {ri['pupil_grid']} / "
                  f"{grid} | {1e3 * tp:.0f} | {1e3 * th:.0f} ({1e3 * ph:.0f}) | {1e3 * td:.0f} ({1e3 * pd:.0f}) | "
                  f"{ph / pd:.1f} | {err:.2g} |", flush=True)
            sim.close()


if __name__ == "__main__":
    main()
