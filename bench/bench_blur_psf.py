"""blur="random": the PSF stage per frame, host (double: blur_random_psf.c, blur_random_keyed.c)
against the device (float32: the phases by kernels/blur_phase.cl where the model allows, the PSFs
by kernels/blur_psf.cl, through the FFT layer's batched plans), in the same run.

The stage is what each frame needs before the convolution: the patches' pupil phases, then the
PSFs. Rows give the medians of `--repeat` frames (after one warm-up) of
  - host phases alone (the reference phases of the frame, Plan.blur_random_sample(..., reference=True)
    without PSFs): the host pass that the device path ran every frame before the phases moved there,
  - the host path: phases + double-precision PSFs (Simulator.blur_psfs(t, reference=True)),
  - the device path: phases and PSFs made there and the PSFs read back (Simulator.blur_psfs(t);
    the render does the same without the read back),
  - before: blur_phases="host" (the host's phases written to the device, the PSFs there: what
    blur_phases="auto" ran on a CPU device before the normals were drawn as vectors),
  - after: blur_phases="device" (phases and PSFs on the device; what "auto" runs now),
their ratio, and the device's errors against the host: max |dphi| / the frame's rms raw phase,
max |dPSF| / the patch's peak. Scenes: fig10, and the
long-focal scene (f = 1 m, f/8, 1 km, D/r0 3.07; at 1024^2 independent patch screens). Prints a
table; asserts nothing.

Usage: python bench/bench_blur_psf.py [--sizes 1024] [--repeat 2] [--fft auto|clfft] [--scenes fig10,long_focal]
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


def long_focal():
    """f = 1 m, f/8, 5 um pixels, L = 1 km, Cn^2 = 1e-14 (bench_blur.py's)."""
    return turb.Params(cn2=1e-14, distance=1000.0, focal_length=1.0, f_number=8.0, wavelength=550e-9,
                       pixel_pitch=5e-6, height=4)


def phases_of(sim, t, reference):
    return sim.blur_psfs(t, phases=True, raw_phase=True, reference=reference)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="1024")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--fft", default="auto")
    ap.add_argument("--scenes", default="fig10,long_focal")
    a = ap.parse_args()
    ctx = turb.Context(fft=a.fft)
    print(f"device: {ctx.device_name}, FFT {ctx.fft}; host: {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cpus, load {os.getloadavg()[0]:.1f}")
    print("| scene | size (RGB) | wind | patches | pupil B | phases (device run) | host phases alone [ms] | "
          "host path [ms] | before: host phases + device PSFs [ms] | after: device phases + PSFs [ms] | "
          "before / after | max abs dphi / rms | max abs dPSF / peak |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    scenes = {"fig10": turb.preset("fig10"), "long_focal": long_focal()}
    frames = list(range(a.repeat + 1))
    for name in a.scenes.split(","):
        p = scenes[name]
        for size in a.sizes.split(","):
            w, h = (int(v) for v in size.split("x")) if "x" in size else (int(size), int(size))
            for wind in (None, (0.5, 0.0)):
                kw = dict(wind=wind, frame_rate=30.0) if wind else {}
                sim = turb.Simulator(p, (h, w), context=ctx, blur="random", blur_model="physical", seed=1, measure_error=False,
                                     blur_phases="device", **kw)
                hph = turb.Simulator(p, (h, w), context=ctx, blur="random", blur_model="physical", seed=1, measure_error=False,
                                     blur_phases="host", **kw)
                ri = sim.blur_info["random"]
                rep = sim.plan_report()
                where = "device" if "phases on the device" in rep else "host"
                live = sim._live()
                tp = median_time(lambda t: live.blur_random_sample(1, t, True, False, True, True), frames)
                th = median_time(lambda t: sim.blur_psfs(t, reference=True), frames)
                tb = median_time(lambda t: hph.blur_psfs(t), frames)
                td = median_time(lambda t: sim.blur_psfs(t), frames)
                t = frames[-1]
                d, r = phases_of(sim, t, False), phases_of(sim, t, True)
                pupil = d["pupil"] > 0
                dp = d["phases"].reshape(-1, *pupil.shape).astype(np.float64)[:, pupil]
                hp = r["phases"].reshape(-1, *pupil.shape).astype(np.float64)[:, pupil]
                rms = float(np.sqrt((hp ** 2).mean()))
                eph = float(np.abs(dp - hp).max() / rms) if rms > 0 else 0.0
                dps, rps = d["psfs"].astype(np.float64), r["psfs"].astype(np.float64)
                err = float((np.abs(dps - rps).max((2, 3)) / rps.max((2, 3))).max())
                print(f"| {name} | {w}x{h} | {wind or 'none'} | {ri['patches'][0]}x{ri['patches'][1]} | "
                      f"{ri['pupil_grid']} | {where} | {1e3 * tp:.0f} | {1e3 * th:.0f} | {1e3 * tb:.0f} | "
                      f"{1e3 * td:.0f} | {tb / td:.2f} | {eph:.2g} | {err:.2g} |", flush=True)
                print("   ", rep.split("PSFs made on the ")[-1], flush=True)
                sim.close(), hph.close()


if __name__ == "__main__":
    main()
