"""Speed against error: time per field (on the device) against the realised
covariance error (exact, over every lag inside the image) for the paper's recipe,
its numpy version (the baseline), and the `exact` method's cost knobs (FFT grid
factor, low-frequency refinement). Writes bench/speed_vs_error.png and prints a
table; asserts nothing."""

import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests"))

import turb  # noqa: E402
from reference import paper_recipe as ref  # noqa: E402

CONFIGS = [  # label, method, grid_factor, refine_cells, refine_sub
    ("paper", "paper", 0, 1, 3),
    ("exact, no refinement", "exact", 2, -1, 0),
    ("exact (default: 2U grid, 3x3 refined)", "exact", 2, 1, 3),
    ("exact, 5x5 refined", "exact", 2, 2, 3),
    ("exact, 3U grid", "exact", 3, 1, 3),
    ("exact, 4U grid", "exact", 4, 1, 3),
]


def time_fields(sim, n):
    sim.field(0)
    t0 = time.perf_counter()
    for i in range(1, n + 1):
        sim.field(i)
    return (time.perf_counter() - t0) / n


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="256,1024")
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--preset", default="fig10")
    ap.add_argument("-o", "--output", default=os.path.join(HERE, "speed_vs_error.png"))
    args = ap.parse_args()
    p = turb.preset(args.preset)
    ctx = turb.Context()
    rows = []
    print(f"# speed vs error, preset {args.preset}, device {ctx.device_name}; times are this machine's")
    print("| size | configuration | grid | s/field | x numpy | covariance error | variance error |")
    print("|---|---|---|---|---|---|---|")
    for U in [int(s) for s in args.sizes.split(",")]:
        b = lambda eta: turb.correlation_table(p.rho, float(np.max(eta)) + 1).eval(eta)  # noqa: E731
        P = ref.paper_power(2 * U, 2 * U, p.f_theta_d_px, b)
        rng = np.random.default_rng(0)
        ref.draw_fields(*P[:3], U, U, p.sigma_px, rng, 1)
        t0 = time.perf_counter()
        for _ in range(max(1, args.frames // 4)):
            ref.draw_fields(*P[:3], U, U, p.sigma_px, rng, 1)
        t_np = (time.perf_counter() - t0) / (2 * max(1, args.frames // 4))
        sim = turb.Simulator(p, (U, U), method="paper", context=ctx)
        rows.append((U, "numpy recipe (baseline)", t_np, sim.covariance_error))
        print(f"| {U}^2 | numpy recipe (baseline) | {2*U}^2 | {t_np:.4f} | 1.00 | {sim.covariance_error:.4f} | - |")
        for label, method, gf, R, ns in CONFIGS:
            sim = turb.Simulator(p, (U, U), method=method, context=ctx, grid_factor=gf, refine_cells=R,
                                 refine_sub=ns)
            t = time_fields(sim, args.frames)
            g = f"{sim.info['grid_height']}x{sim.info['grid_width']}"
            rows.append((U, label, t, sim.covariance_error))
            print(f"| {U}^2 | {label} | {g} | {t:.4f} | {t_np / t:.2f} | {sim.covariance_error:.4f} | "
                  f"{sim.variance_error:.1e} |")
            sim.close()

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    markers = {"numpy recipe (baseline)": "kx", "paper": "rs"}
    for U, marker_size in zip(sorted({r[0] for r in rows}), (6, 9, 12)):
        for _, label, t, e in [r for r in rows if r[0] == U]:
            m = markers.get(label, "o")
            ax.plot(t * 1e3, e, m, ms=marker_size, label=f"{label}, {U}²", alpha=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.axhline(1e-3, color="grey", ls=":", lw=1)
    ax.set_xlabel("time per field [ms] (this machine)")
    ax.set_ylabel("realised covariance error (max over lags, units of σ²)")
    ax.set_title(f"Speed against error, {args.preset}")
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(args.output)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
