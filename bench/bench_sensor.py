"""Sensor benchmark: frame time of the fig10 scene, RGB, without the sensor and with
it (shot noise, read noise, dark current, 12-bit ADC, sRGB), for tilt only and the mean blur, in
the same run, as ratios. Also the sensor's error on the benchmark's own flat frame: the variance
of the DN against the photon-transfer model (docs/sensor.md) in standard errors, and the colour
frame (wavelengths=RGB) against one wavelength for all. Prints a table; asserts nothing.

Times are medians of `--repeat` renders (turb_plan_render: field, warp, blur, sensor, read
back; host image in, host frame out) after two warm-up frames, wall and process CPU time; the
sensor stage is also put against the tilt-only (blur="none") frame of the same run.

Usage: python bench/bench_sensor.py [--sizes 1024] [--repeat 10]
"""

import argparse
import os
import platform

import numpy as np

import turb
from bench_blur import median_time  # the same timing as the blur benchmark

SENSOR = dict(electrons_per_unit=8000.0, full_well=10000.0, gain=10000.0 / 4095, read_noise=3.0,
              dark_current=20.0, exposure_time=0.02, adc_bits=12, black_level=64.0, tone="srgb")




def ptc_error(ctx, p, n):
    """z of var(DN) against the model on a flat 0.4 field (linear tone, to read DN back)."""
    s = turb.Sensor(**dict(SENSOR, tone="linear"))
    level = 0.4
    img = np.full((n, n, 3), level, np.float32)
    with turb.Simulator(p, (n, n), context=ctx, blur="none", sensor=None) as sim:
        v = sim.render(img, 0).astype(np.float64)
    with turb.Simulator(p, (n, n), context=ctx, blur="none", sensor=s) as sim:
        dn = sim.render(img, 0).astype(np.float64) * s.electrons_per_unit / s.gain + s.black_level
    e = (v * s.electrons_per_unit + s.dark_current * s.exposure_time).mean()
    want = e / s.gain ** 2 + (s.read_noise / s.gain) ** 2 + 1 / 12
    return (dn.var() - want) / (want * np.sqrt(2 / dn.size)), dn.var(), want


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="1024")
    ap.add_argument("--repeat", type=int, default=10)
    a = ap.parse_args()
    ctx = turb.Context()
    p = turb.preset("fig10")
    print(f"device: {ctx.device_name}; host: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus; "
          f"load average {os.getloadavg()[0]:.1f} at the start")
    print(f"sensor: {SENSOR}")
    print("| size (RGB) | blur | without sensor [ms] | with sensor [ms] | sensor stage [ms] | ratio | "
          "stage / tilt-only frame | CPU: without / with [ms] | CPU stage / tilt-only frame |")
    print("|---|---|---|---|---|---|---|---|---|")
    rng = np.random.default_rng(0)
    for size in [int(s) for s in a.sizes.split(",")]:
        img = rng.random((size, size, 3)).astype(np.float32)
        tilt = None
        for blur in ["none", "mean"]:
            base = turb.Simulator(p, (size, size), context=ctx, blur=blur, seed=1, measure_error=False)
            with_s = turb.Simulator(p, (size, size), context=ctx, blur=blur, seed=1, sensor=SENSOR,
                                    measure_error=False)
            t0, c0 = median_time(base, img, a.repeat, cpu=True)
            t1, c1 = median_time(with_s, img, a.repeat, cpu=True)
            if tilt is None:
                tilt = (t0, c0)
            print(f"| {size}x{size} | {blur} | {1e3 * t0:.1f} | {1e3 * t1:.1f} | {1e3 * (t1 - t0):.1f} | "
                  f"{t1 / t0:.3f} | {(t1 - t0) / tilt[0]:.2f} | {1e3 * c0:.1f} / {1e3 * c1:.1f} | "
                  f"{(c1 - c0) / tilt[1]:.2f} |", flush=True)
            base.close(), with_s.close()
        col = turb.Simulator(p, (size, size), context=ctx, blur="mean", seed=1,
                             wavelengths=(610e-9, 550e-9, 465e-9), measure_error=False)
        mono = turb.Simulator(p, (size, size), context=ctx, blur="mean", seed=1, measure_error=False)
        tc, tm = median_time(col, img, a.repeat), median_time(mono, img, a.repeat)
        print(f"| {size}x{size} | mean, wavelengths RGB vs one | {1e3 * tm:.1f} | {1e3 * tc:.1f} (colour) | "
              f"{1e3 * (tc - tm):.1f} | {tc / tm:.3f} |")
        col.close(), mono.close()
    z, got, want = ptc_error(ctx, p, 512)
    print(f"sensor error at 512x512x3, flat 0.4: var(DN) {got:.3f} against the model {want:.3f} "
          f"({z:+.2f} standard errors)")


if __name__ == "__main__":
    main()
