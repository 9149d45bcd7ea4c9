"""Speed against error: time per field against the realised covariance error, log-log,
one marker per configuration (numpy recipe, paper, exact at each tolerance,
single_grid), one panel per preset, one colour per image size. Writes
bench/speed_vs_error.png and prints which configurations are on the speed/error
Pareto front; asserts nothing.

The points are bench_field.py's rows (the same measurements as the results table):
pass its JSON with --json, or let this script run bench_field.py first.

Usage: python bench/speed_vs_error.py --json rows.json [-o bench/speed_vs_error.png]
       python bench/speed_vs_error.py [--presets fig10] [--sizes 256,512]   (measures first)
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap

HERE = os.path.dirname(os.path.abspath(__file__))

# marker per configuration label (bench_field.CONFIGS + the baseline)
MARKERS = {
    "numpy recipe (baseline)": ("X", "numpy recipe (baseline)"),
    "paper": ("s", "paper (OpenCL)"),
    "exact, tol 1e-2": ("v", "exact, tol 1e-2"),
    "exact, tol 1e-3 (default)": ("o", "exact, tol 1e-3 (default)"),
    "exact, tol 1e-4": ("^", "exact, tol 1e-4"),
    "single_grid": ("D", "single_grid"),
}


def pareto(rows):
    """Labels of rows no other row beats on both time and error."""
    return [r["label"] for r in rows
            if not any(o["field"] <= r["field"] and o["cov_err"] <= r["cov_err"] and
                       (o["field"] < r["field"] or o["cov_err"] < r["cov_err"]) for o in rows)]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", help="rows written by bench_field.py --json")
    ap.add_argument("--presets", default="fig10,fig11,fig12", help="when measuring first")
    ap.add_argument("--sizes", default="256,512,1024,1920x1080", help="when measuring first")
    ap.add_argument("-o", "--output", default=os.path.join(HERE, "speed_vs_error.png"))
    args = ap.parse_args()
    path = args.json
    if path is None:
        path = os.path.join(tempfile.mkdtemp(), "rows.json")
        subprocess.run([sys.executable, os.path.join(HERE, "bench_field.py"), "--presets", args.presets,
                        "--sizes", args.sizes, "--json", path], check=True, stdout=sys.stderr)
    with open(path) as fh:
        data = json.load(fh)
    rows = [r for r in data["rows"] if "failed" not in r and r.get("field") and r.get("cov_err")]
    presets = list(dict.fromkeys(r["preset"] for r in rows))
    sizes = list(dict.fromkeys(r["size"] for r in rows))

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.ticker import FuncFormatter, LogLocator

    colours = plt.get_cmap("viridis")([0.1 + 0.8 * i / max(1, len(sizes) - 1) for i in range(len(sizes))])
    fig, axes = plt.subplots(1, len(presets), figsize=(4.2 * len(presets) + 1.8, 4.4), dpi=110, sharex=True,
                             sharey=True, squeeze=False)
    for ax, preset in zip(axes[0], presets):
        for size, colour in zip(sizes, colours):
            sel = [r for r in rows if r["preset"] == preset and r["size"] == size]
            exact = sorted((r for r in sel if r["method"] == "exact"), key=lambda r: r["tolerance"])
            ax.plot([1e3 * r["field"] for r in exact], [r["cov_err"] for r in exact], "-", color=colour, lw=0.8,
                    alpha=0.6)
            for r in sel:
                m = MARKERS.get(r["label"], ("o", r["label"]))[0]
                ax.plot(1e3 * r["field"], r["cov_err"], m, color=colour, ms=7, mec="k", mew=0.4, alpha=0.9)
        for tol in (1e-2, 1e-3, 1e-4):
            ax.axhline(tol, color="grey", ls=":", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_major_locator(LogLocator(subs=(1, 2, 5)))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(FuncFormatter(lambda v, _: ""))
        ax.set_title(preset)
        ax.set_xlabel("time per field [ms] (this machine, median)")
        ax.grid(True, which="major", lw=0.3, alpha=0.5)
    axes[0][0].set_ylabel("realised covariance error (max over lags, σ²)")
    handles = [Line2D([], [], ls="", marker=m, color="0.6", mec="k", label=lab) for m, lab in MARKERS.values()]
    handles += [Line2D([], [], ls="-", marker="o", color=c, label=f"{s}") for s, c in zip(sizes, colours)]
    fig.legend(handles=handles, loc="center right", fontsize=7, frameon=False)
    device = data.get("device", "?").split(" / ")[-1]
    fig.suptitle(textwrap.fill(f"Speed against error: libturb {data.get('version', '?')}, {device}", 60 * len(presets)),
                 fontsize=9)
    fig.tight_layout(rect=(0, 0, 1 - 1.7 / (4.2 * len(presets) + 1.8), 0.94))
    fig.savefig(args.output)

    print(f"Figure `{os.path.basename(args.output)}`: dotted lines are the tolerances 1e-2, 1e-3, 1e-4; lines "
          f"join the exact rows of one size.")
    print()
    print("On the speed/error Pareto front (no other configuration of that preset and size is both faster and "
          "more accurate):")
    print()
    for preset in presets:
        for size in sizes:
            sel = [r for r in rows if r["preset"] == preset and r["size"] == size]
            if sel:
                print(f"- {preset} {size}: " + ", ".join(pareto(sel)))


if __name__ == "__main__":
    main()
