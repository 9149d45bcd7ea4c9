"""blur="random"'s physical patch PSFs with an exposure (docs/exposure.md, "Blur"): cost per frame
and the error of the PSF times the planner places, in one run, against the instantaneous frame.

Long-focal scene (f = 1 m, f/8, 5 um, 1 km, Cn^2 = 1e-14: D/r0 3.07), wind 0.5 m/s at 30 frames/s,
blur="random", blur_model="physical" (position-keyed patch screens, PSFs on the device).

- Cost: render() of an RGB test chart (median of 5 frames after a warm-up), per exposure, and its
  ratio to the instantaneous frame of the same run (the baseline: exposure 0, the same plan).
- Error: the exposed plan's PSFs (Kx midpoint times) against the exposure's converged mean,
  the mean over every frame of an instantaneous plan at 96x the frame rate within the exposure
  (trapezoid over 1/96-frame steps: the same reads, the model's exact time integral to that
  resolution), at 64 x 96 (35 patches, the same PSFs as any size's patches), frames 3, 11, 20;
  as rms over the PSFs' own rms fluctuation about their mean (sigma_P) and over the exposure's
  effect (rms of instantaneous - converged). Nothing is asserted.

    python3 bench/bench_exposure_blur.py [--size 256] [--exposures 0.01 0.0333 0.0667]
"""
import argparse
import os
import platform
import time

import numpy as np

import turb


def params():
    return turb.Params(cn2=1e-14, distance=1000.0, focal_length=1.0, f_number=8, wavelength=550e-9,
                       pixel_pitch=5e-6, height=4)


def frame_time(sim, img, n=5):
    sim.render(img, 0)
    ts = []
    for t in range(1, n + 1):
        t0 = time.perf_counter()
        sim.render(img, t)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def psf_errors(ctx, E_frames, rate, wind, seed=5, fine_per_frame=96, probes=(3, 11, 20)):
    kw = dict(blur="random", blur_model="physical", wind=wind, seed=seed, context=ctx)
    shape = (64, 96)
    ex = turb.Simulator(params(), shape, frame_rate=rate, exposure=E_frames / rate, **kw)
    inst = turb.Simulator(params(), shape, frame_rate=rate, **kw)
    fine = turb.Simulator(params(), shape, frame_rate=rate * fine_per_frame, **kw)
    n = int(round(E_frames * fine_per_frame))
    many = np.array([inst.blur_psfs(t)["psfs"] for t in range(40, 60)], np.float64)
    sigma = np.sqrt(np.mean((many - many.mean(0).mean(0)) ** 2))
    e_sig, e_eff = [], []
    for t in probes:
        P = np.array([fine.blur_psfs(fine_per_frame * t + i)["psfs"] for i in range(n + 1)], np.float64)
        conv = (P[0] / 2 + P[1:n].sum(0) + P[n] / 2) / n
        got = ex.blur_psfs(t)["psfs"].astype(np.float64)
        one = inst.blur_psfs(t)["psfs"].astype(np.float64)
        e = np.sqrt(np.mean((got - conv) ** 2))
        e_sig.append(e / sigma)
        e_eff.append(e / np.sqrt(np.mean((one - conv) ** 2)))
    return float(np.mean(e_sig)), float(np.mean(e_eff))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--exposures", type=float, nargs="+", default=[0.01, 1 / 30, 2 / 30])
    a = ap.parse_args()
    rate, wind = 30.0, (0.5, 0.0)
    from turb.chart import test_chart
    img = test_chart(a.size, a.size)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    img = np.ascontiguousarray(img, dtype=np.float32)
    ctx = turb.Context()
    kw = dict(context=ctx, blur="random", blur_model="physical", wind=wind, frame_rate=rate, seed=3)
    inst = turb.Simulator(params(), img.shape[:2], **kw)
    t0 = frame_time(inst, img)
    rows = [("0 (instantaneous)", "0", "", f"{1e3 * t0:.0f}", "1.00 (baseline)", "", "")]
    for e in a.exposures:
        s = turb.Simulator(params(), img.shape[:2], exposure=e, **kw)
        ri = s.blur_info["random"]
        te = frame_time(s, img)
        es, ee = psf_errors(ctx, e * rate, rate, wind)
        rows.append((f"{1e3 * e:.3g} ms ({e * rate:.3g} frames)", f"{ri['exposure_times']}",
                     f"{ri['exposure_phase_step']:.2f} rad", f"{1e3 * te:.0f}", f"{te / t0:.2f}",
                     f"{es:.3f}", f"{ee:.3f}"))
        s.close()
    print(f"# Exposed patch PSFs (bench/bench_exposure_blur.py)\n\nLong focal (D/r0 3.07), {a.size}^2 RGB, "
          f"wind {wind[0]} m/s, 30 frames/s, blur random physical ({inst.blur_info['random']['patches']} "
          f"patches). Device: {ctx.device_name}; host: {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores; load average {os.getloadavg()[0]:.1f} at the end; "
          f"{time.strftime('%Y-%m-%d %H:%M')}.\n")
    print("| exposure | PSF times | point-phase change between them | ms/frame | / instantaneous, same run | "
          "PSF error / sigma_P | PSF error / exposure's effect |\n|---|---|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    inst.close()


if __name__ == "__main__":
    main()
