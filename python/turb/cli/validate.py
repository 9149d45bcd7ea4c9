"""``turb validate``: the paper's Fig. 13 check of the correlation (with ``--wind``: the
space-time correlation of frozen flow, turb.cli.flow_check)."""

from __future__ import annotations

import argparse
import os

from ..io.atomic import write_json
from ._common import Progress, add_flow_args, add_scene_args, flow_options, save_fig, scene_params


#: the field sizes validate accepts: the 24 lags of Eq. 41 are spread over 1..N-1, and
#: below 16 pixels there are too few distinct lags for a curve
SIZE_MIN, SIZE_MAX = 16, 4096
#: the most fields in one estimate
FRAMES_MAX = 1000000


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``turb validate`` and its options to ``subparsers``; returns its parser."""
    p = subparsers.add_parser("validate", help="paper Fig. 13: empirical vs theoretical correlation "
                                                "(with --wind: the space-time correlation of frozen flow)")
    p.add_argument("--frames", type=int, default=None,
                   help="fields in the estimate (default 400); with --wind: Monte Carlo samples, each one seed "
                        "and a random start frame (default 48)")
    p.add_argument("--size", type=int, default=None, help="field size N (N x N; default 256, with --wind 128)")
    p.add_argument("-o", "--output", default="validate-out", help="output folder")
    p.add_argument("--plot", default=None, metavar="PNG",
                   help="with --wind: the plot's path (default OUTPUT/validate_flow.png)")
    add_flow_args(p)
    add_scene_args(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """The Fig. 13 check, or with ``--wind`` the frozen-flow check; writes the plot and the
    JSON file; returns the exit status."""
    flow = flow_options(args)
    if flow is None and args.plot is not None:
        raise ValueError("--plot is for validate --wind (the Fig. 13 check writes OUTPUT/validate.png)")
    if flow is not None:
        return _run_flow(args, flow)
    size = 256 if args.size is None else args.size
    frames = 400 if args.frames is None else args.frames
    if not SIZE_MIN <= size <= SIZE_MAX:
        raise ValueError(f"--size {size}: must be in {SIZE_MIN}..{SIZE_MAX}")
    if not 1 <= frames <= FRAMES_MAX:
        raise ValueError(f"--frames {frames}: the fields in the estimate must be in 1..{FRAMES_MAX}")
    p = scene_params(args)
    png, js, res = validate(p, (size, size), frames, args.seed, args.output, args.device)
    for m, r in res["methods"].items():
        print(f"{m}: realised covariance error {r['covariance_error']:.4g}, variance error {r['variance_error']:.3g}")
    print(f"wrote {png} and {js}")
    return 0


def _run_flow(args, flow):
    from .flow import layer_lines
    from .flow_check import agreement_line, validate_flow
    size = 128 if args.size is None else args.size
    samples = 48 if args.frames is None else args.frames
    if not SIZE_MIN <= size <= SIZE_MAX:
        raise ValueError(f"--size {size}: must be in {SIZE_MIN}..{SIZE_MAX} for validate --wind")
    if not 2 <= samples <= 100000:
        raise ValueError(f"--frames {samples}: the Monte Carlo samples must be in 2..100000")
    if args.plot is not None and not args.plot.lower().endswith(".png"):
        raise ValueError(f"--plot {args.plot!r}: must be a .png path")
    p = scene_params(args)
    bar = Progress(samples)
    try:
        png, js, res = validate_flow(p, (size, size), flow, samples=samples, seed=args.seed, out_dir=args.output,
                                     device=args.device, plot=args.plot, progress=lambda i, n: bar.step())
    finally:
        bar.close()
    f = res["flow"]
    print(f"frozen flow {size}x{size}, {f['n_layers']} layers at {f['frame_rate']:g} fps, "
          f"boiling {f['boiling']:g} 1/s:")
    for line in layer_lines(f["layers"]):
        print(line)
    a = res["agreement"]
    print(f"temporal error (max |realised - theory|) {res['temporal_error']:.3g}, "
          f"spatial covariance error {res['covariance_error']:.3g}")
    print(agreement_line(a, samples))
    print(f"wrote {png} and {js}")
    return 0


def validate(params, shape=(256, 256), frames=400, seed=0, out_dir=".", device=None, methods=("exact", "paper")):
    """Paper Fig. 13: the estimator of Eq. 41 over many fields against theory (Eq. 15)
    and the realised covariance, for each method. Writes validate.png and validate.json."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from ..device import Context
    from ..physics import correlation
    from ..simulator import Simulator

    H, W = (int(v) for v in shape)
    if not (SIZE_MIN <= H <= SIZE_MAX and SIZE_MIN <= W <= SIZE_MAX):
        raise ValueError(f"shape = {tuple(shape)}: both sides must be in {SIZE_MIN}..{SIZE_MAX}")
    if not 1 <= frames <= FRAMES_MAX:
        raise ValueError(f"frames = {frames}: the fields in the estimate must be in 1..{FRAMES_MAX}")
    ctx = Context(device)
    lags = np.unique(np.round(np.geomspace(1, W - 1, 24)).astype(int))
    eta = lags / params.f_theta_d_px
    bp, bq = correlation(eta, params.rho)
    result = {"params": params.as_dict(), "shape": list(shape), "frames": frames, "eta": eta.tolist(),
              "b_par": bp.tolist(), "b_perp": bq.tolist(), "methods": {}}
    fig, axes = plt.subplots(1, len(methods), figsize=(6 * len(methods), 4.2), dpi=110, squeeze=False)
    for ax, m in zip(axes[0], methods):
        sim = Simulator(params, shape, method=m, seed=seed, context=ctx)
        acc_p = np.zeros(len(lags))
        acc_q = np.zeros(len(lags))
        for i in range(frames):
            f = sim.field(i).astype(np.float64)
            for j, l in enumerate(lags):
                acc_p[j] += np.mean(f[:, : W - l, 0] * f[:, l:, 0])
                acc_q[j] += np.mean(f[:, : W - l, 1] * f[:, l:, 1])
        s2 = sim.sigma_px ** 2 if sim.sigma_px > 0 else 1.0
        ep, eq = acc_p / frames / s2, acc_q / frames / s2
        rp, rq = sim.realised_correlation(lags, "x")
        result["methods"][m] = {"empirical_par": ep.tolist(), "empirical_perp": eq.tolist(),
                                "realised_par": rp.tolist(), "realised_perp": rq.tolist(),
                                "covariance_error": sim.covariance_error,
                                "variance_error": sim.variance_error}
        ax.plot(eta, bp, "k-", label="b∥ theory (Eq. 15)")
        ax.plot(eta, bq, "k--", label="b⊥ theory")
        ax.plot(eta, rp, "C0-", lw=1, label="b∥ realised (exact)")
        ax.plot(eta, rq, "C1-", lw=1, label="b⊥ realised")
        ax.plot(eta, ep, "C0o", ms=4, label=f"b∥ empirical, {frames} fields (Eq. 41)")
        ax.plot(eta, eq, "C1s", ms=4, label="b⊥ empirical")
        ax.set_xscale("log")
        ax.set_xlabel("η = |v| / (f θ_D)")
        ax.set_title(f"{m}: covariance error {sim.covariance_error:.3g}")
        ax.legend(fontsize=7)
    fig.suptitle(f"Paper Fig. 13 check, {H}x{W}, σ = {params.sigma_px:.2f} px")
    fig.tight_layout()
    os.makedirs(out_dir, exist_ok=True)
    png = os.path.join(out_dir, "validate.png")
    save_fig(fig, png)
    js = os.path.join(out_dir, "validate.json")
    write_json(js, result, indent=1)
    return png, js, result
