"""Field synthesis benchmark: time per field against the error reached.

For each size: libturb `paper` and `exact` on the OpenCL device, the paper's
recipe in numpy (tests/reference, the baseline a user would otherwise write),
and the FFT floor (scipy.fft, 2 workers, complex 2D transforms of the same grid,
two per frame pair like libturb). Prints a table; asserts nothing.

Usage: python bench/bench_field.py [--sizes 256,512,1024] [--frames N] [--preset fig10]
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
from reference import paper_recipe as ref  # noqa: E402


def timeit(fn, repeat):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="256,512,1024")
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--preset", default="fig10")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    p = turb.preset(args.preset)

    t0 = time.perf_counter()
    ctx = turb.Context()
    t_ctx = time.perf_counter() - t0
    print(f"# libturb {turb.__version__} field synthesis, preset {args.preset}: sigma = {p.sigma_px:.3f} px, "
          f"f theta_D = {p.f_theta_d_px:.3f} px, rho = {p.rho:.2f}")
    print(f"# device: {ctx.device_name}; host: {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores; numpy {np.__version__}; times are this machine's, medians")
    print(f"# context creation {t_ctx:.3f} s")
    import scipy.fft

    hdr = ("size", "method", "grid", "plan cold [s]", "plan warm [s]", "s/field", "x numpy", "x FFT floor",
           "cov. error", "var. error")
    print("| " + " | ".join(hdr) + " |")
    print("|" + "---|" * len(hdr))
    for U in sizes:
        # FFT floor: the two complex transforms of one frame pair, per field
        M = 2 * U
        a = (np.random.standard_normal((M, M)) + 1j * np.random.standard_normal((M, M))).astype(np.complex64)
        t_fft = timeit(lambda: scipy.fft.ifft2(a, workers=2, overwrite_x=False), 5)  # one transform
        t_floor = t_fft  # two transforms give two frames: one transform per field

        # numpy recipe: filter built once, then frames (2 per transform pair)
        b = lambda eta: turb.correlation_table(p.rho, float(np.max(eta)) + 1).eval(eta)  # noqa: E731
        t0 = time.perf_counter()
        P = ref.paper_power(M, M, p.f_theta_d_px, b)
        t_np_plan = time.perf_counter() - t0
        rng = np.random.default_rng(0)
        n_pairs = max(1, args.frames // 4)
        t_np = timeit(lambda: ref.draw_fields(*P[:3], U, U, p.sigma_px, rng, 1), n_pairs) / 2

        for method in ("paper", "exact"):
            t0 = time.perf_counter()
            sim = turb.Simulator(p, (U, U), method=method, context=ctx)
            t_cold = time.perf_counter() - t0
            t0 = time.perf_counter()
            turb.Simulator(p, (U, U), method=method, context=ctx, measure_error=False)
            t_warm = time.perf_counter() - t0
            sim.field(0)
            n = args.frames
            t0 = time.perf_counter()
            for i in range(n):
                sim.field(i)
            t_field = (time.perf_counter() - t0) / n
            g = f"{sim.info['grid_height']}x{sim.info['grid_width']}"
            print(f"| {U}x{U} | {method} | {g} | {t_cold:.2f} | {t_warm:.2f} | {t_field:.4f} | "
                  f"{t_np / t_field:.2f} | {t_floor / t_field:.2f} | {sim.covariance_error:.4f} | "
                  f"{sim.variance_error:.2e} |")
        print(f"| {U}x{U} | numpy recipe (baseline) | {M}x{M} | {t_np_plan:.2f} | - | {t_np:.4f} | 1.00 | "
              f"{t_floor / t_np:.2f} | {sim_error_numpy(P, U, p):.4f} | - |")
        print(f"| {U}x{U} | FFT floor: scipy.fft 2 workers, 1 complex {M}x{M} per field | - | - | - | "
              f"{t_floor:.4f} | {t_np / t_floor:.2f} | 1.00 | - | - |")


def sim_error_numpy(P, U, p):
    """Realised covariance error of the numpy recipe along the x axis (exact)."""
    Cxx, Cxy, Cyy = ref.realized_cov(*P[:3])
    lags = np.arange(1, U)
    bp, bq = turb.correlation(lags / p.f_theta_d_px, p.rho)
    return float(max(np.max(np.abs(Cxx[0, 1:U] - bp)), np.max(np.abs(Cyy[0, 1:U] - bq))))


if __name__ == "__main__":
    main()
