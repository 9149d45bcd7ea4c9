"""Frames with an exposure time (docs/exposure.md) against the instantaneous
frozen-flow frame, in one run: fig10 RGB test chart, 4 layers, wind 1 m/s at 30 frames/s,
tilt only, on this machine's OpenCL device.

Per exposure it prints the sub-frames the planner placed, the rms change of the
displacement between them (its tolerance criterion), the time per frame of frames()
(the C stream), the time per sub-frame, the ratio to the instantaneous frame measured
in the same run (the target at 10 ms: <= 3x), and the error reached: the rms
difference of one frame against the same frame on a converged sub-frame sum
(exposure_step 0.05 px), over the rms difference between the instantaneous frame and
that reference (the size of the exposure's effect). Nothing is asserted.

    python3 bench/bench_exposure.py [--size 1024] [--frames 8] [--exposures 0.005 0.01 0.02 0.04]
"""
import argparse
import os
import platform
import time

import numpy as np

import turb


def frames_time(sim, img, n, start=1000):
    """Best of two runs of n frames of the stream, seconds per frame."""
    sim.render(img, 0)
    best = None
    for _ in range(2):
        t0 = time.perf_counter()
        for _i, _f in sim.frames(img, n, start=start):
            pass
        t = (time.perf_counter() - t0) / n
        best = t if best is None else min(best, t)
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--wind", type=float, default=1.0)
    ap.add_argument("--exposures", type=float, nargs="+", default=[0.005, 0.01, 0.02, 0.04])
    a = ap.parse_args()
    n = a.size
    p = turb.preset("fig10")
    from turb.chart import test_chart
    img = test_chart(n, n)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    img = np.ascontiguousarray(img, dtype=np.float32)
    ctx = turb.Context()
    kw = dict(context=ctx, blur="none", wind=(a.wind, 0.0), frame_rate=30.0, layers=4, measure_error=False)
    inst = turb.Simulator(p, (n, n), **kw)
    t0 = frames_time(inst, img, a.frames)
    shifts = ", ".join(f"{l['shift_px_per_frame'][0]:.1f}" for l in inst.layers)
    rows = [("0 (instantaneous)", "1", "", f"{1e3 * t0:.1f}", "", "1.00 (baseline)", "")]
    probe = 7
    inst_frame = inst.render(img, probe)
    for e in a.exposures:
        s = turb.Simulator(p, (n, n), exposure=e, **kw)
        k = s.exposure_subframes
        te = frames_time(s, img, a.frames)
        ref = turb.Simulator(p, (n, n), exposure=e, exposure_step=0.05, **kw)
        r = ref.render(img, probe)
        err = np.sqrt(np.mean((s.render(img, probe) - r) ** 2)) / np.sqrt(np.mean((inst_frame - r) ** 2))
        rows.append((f"{1e3 * e:g} ms", f"{k}", f"{s.info['exposure_change_px']:.3f} px rms "
                     f"({s.info['exposure_step_px']:.2f} px of the fastest layer)",
                     f"{1e3 * te:.1f}", f"{1e3 * te / k:.1f}", f"{te / t0:.2f}",
                     f"{err:.3f} ({ref.exposure_subframes} sub-frames)"))
        s.close()
        ref.close()
    inst.close()
    print(f"# Exposure time (bench/bench_exposure.py)\n\n{n}^2 RGB fig10, wind {a.wind} m/s, 4 layers at {shifts} "
          f"px/frame, 30 frames/s, tilt only. Device: {ctx.device_name}; host: "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores; load average "
          f"{os.getloadavg()[0]:.1f} at the end; {time.strftime('%Y-%m-%d %H:%M')}.\n")
    print("| exposure | sub-frames | displacement change between sub-frames | ms/frame | ms/sub-frame | "
          "/ instantaneous, same run | error vs converged sum / exposure's effect |\n|---|---|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")


if __name__ == "__main__":
    main()
