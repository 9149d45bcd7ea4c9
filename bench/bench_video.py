"""Video mode: sustained frames/s of the whole pipeline (field + warp + readback),
with and without EXR writing, RGB, against the numpy baseline of the same job
(the paper's recipe in numpy with its filter reused, plus the np.add.at splat).
Prints a table; asserts nothing."""

import argparse
import os
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests"))

import turb  # noqa: E402
from turb.chart import test_chart  # noqa: E402
from turb.cli import run_video  # noqa: E402
from reference import paper_recipe as ref  # noqa: E402
from reference import warp_reference as wref  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="512,1024")
    ap.add_argument("--frames", type=int, default=20)
    args = ap.parse_args()
    p = turb.preset("fig10")
    ctx = turb.Context()
    print(f"# video mode, fig10, RGB, device {ctx.device_name}; {args.frames} frames per row; this machine's times")
    print("| size | pipeline | frames/s | x numpy |")
    print("|---|---|---|---|")
    for U in [int(s) for s in args.sizes.split(",")]:
        img = test_chart(U, U)
        # numpy baseline: recipe with the filter built once, then the splat of Eq. 40
        b = lambda eta: turb.correlation_table(p.rho, float(np.max(eta)) + 1).eval(eta)  # noqa: E731
        P = ref.paper_power(2 * U, 2 * U, p.f_theta_d_px, b)
        rng = np.random.default_rng(0)
        n_np = max(2, args.frames // 10)
        t0 = time.perf_counter()
        for i in range(0, n_np, 2):
            for f in ref.draw_fields(*P[:3], U, U, p.sigma_px, rng, 1):
                wref.scatter(img, f)
        fps_np = n_np / (time.perf_counter() - t0)
        print(f"| {U}x{U} | numpy recipe + np.add.at splat (baseline) | {fps_np:.2f} | 1.00 |")
        for method in ("exact", "paper"):
            sim = turb.Simulator(p, (U, U), method=method, context=ctx, measure_error=False)
            sim.render(img, 0)
            t0 = time.perf_counter()
            for _ in sim.frames(img, args.frames, start=1):
                pass
            fps = args.frames / (time.perf_counter() - t0)
            print(f"| {U}x{U} | {method} field + scatter, frames() to memory | {fps:.2f} | {fps / fps_np:.1f} |")
            with tempfile.TemporaryDirectory() as d:
                t0 = time.perf_counter()
                run_video(img, p, d, args.frames, start=1, fmt="exr", progress=False, sim=sim)
                fps = args.frames / (time.perf_counter() - t0)
            print(f"| {U}x{U} | {method} field + scatter + float EXR (zip) | {fps:.2f} | {fps / fps_np:.1f} |")


if __name__ == "__main__":
    main()
