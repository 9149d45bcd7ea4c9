"""Monte Carlo check of the space-time covariance of frozen flow (``turb validate --wind``,
docs/frozen_flow_figure.py): rendered fields against the exact realised covariance and
the theory."""

from __future__ import annotations

import os

import numpy as np

from ..io.atomic import write_json
from ._common import save_fig
from .flow import flow_metadata, jsonable, simulator_kwargs


def _lagged_mean(a, b, lx, ly):
    """mean over pixels p with p and p + (lx, ly) inside the image of a[p] * b[p + (lx, ly)]."""
    h, w = a.shape
    ya, yb = (slice(0, h - ly), slice(ly, h)) if ly >= 0 else (slice(-ly, h), slice(0, h + ly))
    xa, xb = (slice(0, w - lx), slice(lx, w)) if lx >= 0 else (slice(-lx, w), slice(0, w + lx))
    return float(np.mean(a[ya, xa] * b[yb, xb]))


def flow_monte_carlo(sim, dts, tracks, samples: int = 64, seed0: int = 1000, rng_seed: int = 0,
                     max_start: int = 10**6, progress=None) -> dict:
    """Monte Carlo estimate of the space-time covariance B_xx, B_yy (units of σ²).

    Each sample of each frame lag dt is its own seed (``seed0 + i·len(dts) + k``, so the
    samples, and the points at different dt, are independent) with its own uniformly
    random start frame t0 in [0, max_start) (so the average over samples is the average
    over frames that :meth:`Simulator.space_time_correlation` reports); its estimate at
    (Δ, dt) is the pixel mean of e_c(p, t0) e_c(p + Δ, t0 + dt) / σ² for c = x, y. The
    error bar is the standard error over the samples. The curves at one dt share their
    samples (they are correlated with each other).

    Parameters
    ----------
    sim : Simulator
        A frozen-flow simulator.
    dts : sequence of int
        Frame lags >= 0.
    tracks : dict of name -> callable dt -> (lx, ly)
        The pixel lag of each curve at each dt (e.g. 0 for the same pixel, or the
        lag nearest to a layer's shift d_j dt).
    samples : int
        Number of (seed, t0) samples, >= 2.

    Returns
    -------
    dict of name -> dict with ``dt``, ``lag`` (n, 2), ``mc`` (n, 2) (xx, yy), ``se``
    (n, 2), ``realised`` (n, 2), ``theory`` (n, 2).
    """
    if samples < 2:
        raise ValueError(f"samples = {samples}: the Monte Carlo needs at least 2")
    dts = [int(d) for d in dts]
    s2 = sim.sigma_px ** 2
    rng = np.random.default_rng(rng_seed)
    lags = {k: [tuple(int(c) for c in f(dt)) for dt in dts] for k, f in tracks.items()}
    acc = {k: np.zeros((samples, len(dts), 2)) for k in tracks}
    for i in range(samples):
        for j, dt in enumerate(dts):
            t0 = int(rng.integers(0, max_start))
            s = seed0 + i * len(dts) + j
            f0 = sim.field(t0, seed=s).astype(np.float64)
            f1 = f0 if dt == 0 else sim.field(t0 + dt, seed=s).astype(np.float64)
            for k in tracks:
                lx, ly = lags[k][j]
                for c in (0, 1):
                    acc[k][i, j, c] = _lagged_mean(f0[..., c], f1[..., c], lx, ly) / s2
        if progress:
            progress(i + 1, samples)
    out = {}
    for k in tracks:
        lg = np.array(lags[k], dtype=np.int64)
        r, th = sim.space_time_correlation(lg[:, 0], lg[:, 1], np.array(dts, dtype=np.int64))
        out[k] = {"dt": dts, "lag": lg.tolist(), "mc": acc[k].mean(0), "se": acc[k].std(0, ddof=1) / np.sqrt(samples),
                  "realised": np.stack([r[:, 0, 0], r[:, 1, 1]], 1), "theory": np.stack([th[:, 0, 0], th[:, 1, 1]], 1)}
    return out


def agreement(res: dict) -> dict:
    """The Monte Carlo against the exact realised covariance.

    ``max_abs_z``: the largest |MC − realised| / s.e. over every point with a positive
    error bar (``points`` of them). ``chi2_xx``, ``chi2_yy``: Σ z² over the first curve's
    (the same pixel's) frame lags, whose points are independent (their own samples), with
    ``dof`` = the number of lags, and the probability ``p_xx``, ``p_yy`` of a χ²(dof) at
    least that large.
    """
    from scipy.stats import chi2
    z = []
    for r in res.values():
        se = np.asarray(r["se"])
        ok = se > 0
        z.append(((np.asarray(r["mc"]) - np.asarray(r["realised"]))[ok] / se[ok]).ravel())
    z = np.concatenate(z) if z else np.zeros(0)
    out = {"max_abs_z": float(np.max(np.abs(z))) if z.size else float("nan"), "points": int(z.size)}
    first = next(iter(res.values()))
    zz = (np.asarray(first["mc"]) - np.asarray(first["realised"])) / np.asarray(first["se"])
    out["dof"] = int(zz.shape[0])
    for c, name in ((0, "xx"), (1, "yy")):
        x2 = float(np.sum(zz[:, c] ** 2))
        out[f"chi2_{name}"] = x2
        out[f"p_{name}"] = float(chi2.sf(x2, zz.shape[0]))
    return out


def agreement_line(a: dict, samples: int) -> str:
    """One line for the agreement of :func:`agreement`."""
    return (f"Monte Carlo ({samples} samples per frame lag) against the exact realised covariance: "
            f"max |z| {a['max_abs_z']:.2f} over {a['points']} points; same pixel chi^2 "
            f"xx {a['chi2_xx']:.1f}, yy {a['chi2_yy']:.1f} for {a['dof']} dof (p = {a['p_xx']:.2f}, {a['p_yy']:.2f})")


def default_tracks(sim, max_tracks: int = 4) -> dict:
    """The same pixel, plus for each layer (up to ``max_tracks``) the lag nearest its
    shift d_j·dt: the ridge of the covariance that layer carries along the wind."""
    tr = {"same pixel": lambda dt: (0, 0)}
    h, w = sim.shape
    for j, L in enumerate(sim.layers[:max_tracks]):
        sx, sy = L["shift_px_per_frame"]

        def f(dt, sx=sx, sy=sy):
            lx, ly = int(round(sx * dt)), int(round(sy * dt))
            return (int(np.clip(lx, -(w - 1), w - 1)), int(np.clip(ly, -(h - 1), h - 1)))
        tr[f"layer {j} track"] = f
    return tr


def plot_flow(res: dict, sim, path: str, title: str | None = None) -> str:
    """Draw the Monte Carlo, realised and theoretical B_xx, B_yy against dt: the same
    pixel on the left, each layer's track on the right. Written atomically to ``path``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(res)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.4), dpi=110)
    same = res[names[0]]
    dt = np.array(same["dt"])
    ax = axes[0]
    for c, lab, col in ((0, "B_xx", "C0"), (1, "B_yy", "C1")):
        ax.plot(dt, same["theory"][:, c], "-", color=col, lw=2, alpha=0.45, label=f"{lab} theory")
        ax.plot(dt, same["realised"][:, c], "--", color="k" if c == 0 else "0.4", lw=1, label=f"{lab} realised (exact)")
        ax.errorbar(dt, same["mc"][:, c], yerr=same["se"][:, c], fmt="o" if c == 0 else "s", color=col, ms=4,
                    capsize=2, label=f"{lab} Monte Carlo ± 1 s.e.")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("frame lag dt")
    ax.set_ylabel("correlation / σ²")
    ax.set_title("same pixel: B(0, dt)")
    ax.legend(fontsize=7)
    ax = axes[1]
    for j, k in enumerate(names[1:]):
        r = res[k]
        col = f"C{j + 2}"
        ax.plot(dt, r["theory"][:, 0], "-", color=col, lw=2, alpha=0.45, label=f"{k}: B_xx theory")
        ax.plot(dt, r["realised"][:, 0], "--", color=col, lw=1)
        # offset a little in dt so that the error bars of tracks that coincide stay visible
        ax.errorbar(dt + 0.12 * (j - 1.5), r["mc"][:, 0], yerr=r["se"][:, 0], fmt="o", color=col, ms=3, capsize=2)
    ax.plot([], [], "k--", lw=1, label="realised (exact)")
    ax.errorbar([], [], yerr=[], fmt="ko", ms=3, label="Monte Carlo ± 1 s.e.")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("frame lag dt")
    ax.set_title("along each layer's track: B_xx(round(d_j dt), dt)")
    ax.legend(fontsize=7)
    h, w = sim.shape
    fig.suptitle(title or f"frozen flow, {w}x{h}, {len(sim.layers)} layers, {sim.frame_rate:g} fps, "
                          f"temporal error {sim.temporal_error:.2g}")
    fig.tight_layout()
    save_fig(fig, path)
    return path


def validate_flow(params, shape, flow: dict, samples: int = 64, seed: int = 0, out_dir: str = "validate-out",
                  device=None, dts=None, plot: str | None = None, progress=None) -> tuple:
    """``turb validate --wind``: the space-time covariance of a frozen-flow simulator,
    theory against the exact realised one and a Monte Carlo over rendered fields.

    Writes ``plot`` (default ``out_dir/validate_flow.png``) and
    ``out_dir/validate_flow.json``; returns (png, json, result).
    """
    from ..simulator import Simulator
    sim = Simulator(params, shape, seed=seed, device=device, **simulator_kwargs(flow))
    if dts is None:
        dts = [0, 1, 2, 3, 4, 6, 8, 12, 16, 24]
    res = flow_monte_carlo(sim, dts, default_tracks(sim), samples=samples, seed0=seed + 1, progress=progress)
    agr = agreement(res)
    h, w = shape
    result = {"params": params.as_dict(), "shape": [h, w], "samples": samples, "flow": flow_metadata(sim),
              "temporal_error": sim.temporal_error, "covariance_error": sim.covariance_error,
              "agreement": agr, "curves": jsonable(res)}
    os.makedirs(out_dir, exist_ok=True)
    png = plot or os.path.join(out_dir, "validate_flow.png")
    d = os.path.dirname(os.path.abspath(png))
    os.makedirs(d, exist_ok=True)
    plot_flow(res, sim, png)
    js = os.path.join(out_dir, "validate_flow.json")
    write_json(js, result, indent=1)
    sim.close()
    return png, js, result
