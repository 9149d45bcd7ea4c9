"""``turb plot-correlation``: the paper's Fig. 4, b_par and b_perp against eta."""

from __future__ import annotations

import argparse

from ._common import save_fig


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``turb plot-correlation`` and its options to ``subparsers``; returns its parser."""
    p = subparsers.add_parser("plot-correlation", help="plot b_par, b_perp against eta (paper Fig. 4)")
    p.add_argument("-o", "--output", default="fig4_correlation.png", help="PNG path")
    p.add_argument("--rho", default="4,10", help="comma-separated rho values")
    p.add_argument("--eta-max", type=float, default=60.0)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Write the Fig. 4 plot to ``args.output``; returns the exit status."""
    print(plot_correlation(args.output, [float(r) for r in args.rho.split(",")], args.eta_max))
    return 0


def plot_correlation(path, rhos=(4, 10), eta_max=60.0):
    """The paper's Fig. 4: b∥ and b⊥ against η for the given ρ, written to a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from ..physics import correlation_table

    eta = np.linspace(0, eta_max, 601)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for rho, color in zip(rhos, ("C0", "C1", "C2", "C3")):
        bp, bq = correlation_table(rho, eta_max).eval(eta)
        ax.plot(eta, bp, color=color, label=f"b∥, ρ = {rho:g}")
        ax.plot(eta, bq, color=color, ls="--", label=f"b⊥, ρ = {rho:g}")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("η = θ / θ_D")
    ax.set_ylabel("correlation")
    ax.set_title("Eq. (15): AA correlation functions (paper Fig. 4)")
    ax.legend()
    fig.tight_layout()
    save_fig(fig, path)
    return path
