"""The ``turb`` command line."""

import argparse
import json
import os
import sys

from . import _errors


def _params_from_args(args):
    from .params import preset
    return preset(args.preset)


def cmd_info(args):
    p = _params_from_args(args)
    rows = [
        ("Fresnel number q (Eq. 2)", p.fresnel_number, ""),
        ("gamma(q) (Eq. 3, corrected)", p.gamma, ""),
        ("sigma_AA (Eq. 1)", p.sigma_aa, "rad"),
        ("sigma (pixels)", p.sigma_px, "px"),
        ("theta_D = D/L (Eq. 9)", p.theta_d, "rad"),
        ("f theta_D", p.f_theta_d_px, "px"),
        ("rho = L0/D (Eq. 11)", p.rho, ""),
        ("aperture D", p.aperture_m, "m"),
        ("outer scale L0", p.outer_scale_m, "m"),
    ]
    if args.json:
        print(json.dumps(p.as_dict(), indent=2))
        return 0
    print(f"preset {args.preset}: {p!r}")
    for name, value, unit in rows:
        print(f"  {name:<30} {value:.6g} {unit}")
    return 0


def plot_correlation(path, rhos=(4, 10), eta_max=60.0):
    """The paper's Fig. 4: b∥ and b⊥ against η for the given ρ, written to a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from .physics import correlation_table

    eta = np.linspace(0, eta_max, 601)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for rho, color in zip(rhos, ("C0", "C1", "C2", "C3")):
        t = correlation_table(rho, eta_max)
        bp, bq = t.eval(eta)
        ax.plot(eta, bp, color=color, label=f"b∥, ρ = {rho:g}")
        ax.plot(eta, bq, color=color, ls="--", label=f"b⊥, ρ = {rho:g}")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("η = θ / θ_D")
    ax.set_ylabel("correlation")
    ax.set_title("Eq. (15): AA correlation functions (paper Fig. 4)")
    ax.legend()
    fig.tight_layout()
    tmp = path + ".tmp.png"
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)
    return path


def cmd_plot_correlation(args):
    rhos = [float(r) for r in args.rho.split(",")]
    print(plot_correlation(args.output, rhos, args.eta_max))
    return 0


def cmd_devices(args):
    from .device import devices
    for line in devices():
        print(line)
    return 0


def cmd_demo(args):
    os.makedirs(args.output, exist_ok=True)
    args.json = False
    cmd_info(args)
    path = plot_correlation(os.path.join(args.output, "fig4_correlation.png"))
    print(f"wrote {path}")
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(prog="turb", description=(
        "Turbulence-induced image distortion (Schwartzman et al., ICCP 2017) on OpenCL."))
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("info", help="print the physics of a scene (q, gamma, sigma, theta_D, rho)")
    p.add_argument("--preset", default="fig10", help="fig10 (Sec. 4.3), fig11 or fig12 (Table 1)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("plot-correlation", help="plot b_par, b_perp against eta (paper Fig. 4)")
    p.add_argument("-o", "--output", default="fig4_correlation.png", help="PNG path")
    p.add_argument("--rho", default="4,10", help="comma-separated rho values")
    p.add_argument("--eta-max", type=float, default=60.0)
    p.set_defaults(func=cmd_plot_correlation)

    p = sub.add_parser("devices", help="list OpenCL devices")
    p.set_defaults(func=cmd_devices)

    p = sub.add_parser("demo", help="the built-in example: physics of a preset and the Fig. 4 plot")
    p.add_argument("-o", "--output", default="demo-out", help="output folder")
    p.add_argument("--preset", default="fig10")
    p.set_defaults(func=cmd_demo)

    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except (_errors.TurbError, ValueError, TypeError, OSError) as e:
        print(f"turb: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
