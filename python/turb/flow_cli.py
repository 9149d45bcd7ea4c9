"""Frozen flow on the command line (issue 12): the ``--wind`` options of ``turb video``
and ``turb info``, the run sidecar of a frame folder, and ``turb validate --wind``.

The synthesis itself is :class:`turb.Simulator` (``wind=``, ``frame_rate=``,
``layers=``, ``boiling=``; docs/frozen_flow.md). This module only parses and checks
the options (before any device work, naming the option and its valid range), records
them next to the frames, and checks the simulator's space-time covariance by Monte
Carlo over rendered fields.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any

import numpy as np

#: limits of the options (the C library's: layers.c, simulator.py; fps: videoio.py)
MAX_WIND = 1e6  # m/s
MAX_LAYERS = 16
MAX_BOILING = 1e12  # 1/s
MAX_EXPOSURE = 1e6  # s, the library's limit
MAX_FPS = 1000.0  # Hz, the container's limit, used for every output so one --fps means one thing
MAX_PROFILE_ROWS = 100000
#: sidecar of a frame folder written with --wind (settings, layers, runs)
SIDECAR = "turb_video.json"


def parse_wind(text: str) -> tuple[float, float]:
    """``"VX,VY"`` (m/s) -> (vx, vy); ValueError naming ``--wind`` otherwise."""
    parts = str(text).split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        v = tuple(float(s) for s in parts)
    except ValueError:
        raise ValueError(f"--wind {text!r}: expected VX,VY in m/s (two numbers separated by a comma, "
                         f"x to the image's right, y down), e.g. --wind 0.2,0") from None
    for name, c in zip(("VX", "VY"), v):
        if not math.isfinite(c) or abs(c) > MAX_WIND:
            raise ValueError(f"--wind {text!r}: {name} = {c:g} m/s must be finite with |{name}| <= {MAX_WIND:g}")
    return v


def read_wind_profile(path: str) -> np.ndarray:
    """A CSV of rows ``xi,vx,vy`` -> (n, 3) float64 samples of the wind along the path.

    ``xi`` is the distance from the camera / L, in [0, 1], strictly increasing; vx, vy
    are in m/s. Blank lines, ``#`` comments and one header line (``xi,vx,vy``) are
    skipped. Every fault names ``--wind-profile``, the file and the line.
    """
    name = f"--wind-profile {path!r}"
    try:
        with open(path, encoding="utf-8") as fh:
            lines = fh.read().splitlines()
    except OSError as e:
        raise ValueError(f"{name}: cannot be read: {e.strerror}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{name}: not a text (UTF-8) CSV file") from None
    rows = []
    for no, raw in enumerate(lines, 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        cells = [c.strip() for c in line.split(",")]
        if not rows and [c.lower() for c in cells] == ["xi", "vx", "vy"]:
            continue
        try:
            if len(cells) != 3:
                raise ValueError
            xi, vx, vy = (float(c) for c in cells)
        except ValueError:
            raise ValueError(f"{name} line {no}: {raw.strip()!r}: expected three numbers xi,vx,vy") from None
        if not (math.isfinite(xi) and 0.0 <= xi <= 1.0):
            raise ValueError(f"{name} line {no}: xi = {xi:g} must be in [0, 1] (distance from the camera / L)")
        for c, v in (("vx", vx), ("vy", vy)):
            if not math.isfinite(v) or abs(v) > MAX_WIND:
                raise ValueError(f"{name} line {no}: {c} = {v:g} m/s must be finite with |{c}| <= {MAX_WIND:g}")
        if rows and xi <= rows[-1][0]:
            raise ValueError(f"{name} line {no}: xi = {xi:g} must be larger than the previous row's "
                             f"{rows[-1][0]:g} (strictly increasing)")
        rows.append((xi, vx, vy))
        if len(rows) > MAX_PROFILE_ROWS:
            raise ValueError(f"{name}: more than {MAX_PROFILE_ROWS} rows")
    if not rows:
        raise ValueError(f"{name}: no rows xi,vx,vy")
    return np.array(rows, dtype=np.float64)


def check_fps(fps: Any) -> float:
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.integer, np.floating)) \
            or not math.isfinite(float(fps)) or not 0 < float(fps) <= MAX_FPS:
        raise ValueError(f"--fps {fps!r}: the frame rate must be in (0, {MAX_FPS:g}] frames per second")
    return float(fps)


def flow_settings(args) -> dict | None:
    """The frozen-flow options of a parsed command line, checked; None without wind.

    Returns ``{"wind": (n, 3) samples, "fps", "layers", "boiling", "exposure"}``
    (``layers`` None = the library's default; ``exposure`` in s, 0 = instantaneous).
    ``--layers``, ``--boiling`` and ``--exposure`` without a wind, or a wind with a method
    other than exact, are errors.
    """
    wind_s = getattr(args, "wind", None)
    prof = getattr(args, "wind_profile", None)
    layers = getattr(args, "layers", None)
    boiling = getattr(args, "boiling", None)
    exposure = getattr(args, "exposure", None)
    if exposure is not None and not (math.isfinite(exposure) and 0.0 <= exposure <= MAX_EXPOSURE):
        raise ValueError(f"--exposure {exposure!r}: the exposure time must be in [0, {MAX_EXPOSURE:g}] s")
    if wind_s is not None and prof is not None:
        raise ValueError("--wind and --wind-profile both given: give one (a constant VX,VY or a CSV of xi,vx,vy)")
    if wind_s is None and prof is None:
        if layers is not None or boiling is not None:
            raise ValueError("--layers and --boiling need a wind: give --wind VX,VY or --wind-profile FILE.csv")
        if exposure:
            raise ValueError("--exposure needs a wind (independent frames have no time between them): give "
                             "--wind VX,VY or --wind-profile FILE.csv")
        return None
    if wind_s is not None:
        vx, vy = parse_wind(wind_s)
        wind = np.array([[0.0, vx, vy]])
    else:
        wind = read_wind_profile(prof)
    if getattr(args, "method", "exact") != "exact":
        raise ValueError(f"--wind: frozen flow needs --method exact, not {args.method!r}")
    fps = check_fps(getattr(args, "fps", 25.0))
    if layers is not None and not 1 <= layers <= MAX_LAYERS:
        raise ValueError(f"--layers {layers}: must be in 1..{MAX_LAYERS}")
    b = 0.0 if boiling is None else float(boiling)
    if not (math.isfinite(b) and 0.0 <= b <= MAX_BOILING):
        raise ValueError(f"--boiling {boiling!r}: the eddy decorrelation rate must be in [0, {MAX_BOILING:g}] 1/s "
                         f"(0 = pure frozen flow)")
    return {"wind": wind, "fps": fps, "layers": layers, "boiling": b, "exposure": float(exposure or 0.0)}


def simulator_kwargs(flow: dict | None) -> dict:
    """Keyword arguments of :class:`turb.Simulator` for ``flow`` ({} without wind)."""
    if flow is None:
        return {}
    return {"wind": flow["wind"], "frame_rate": flow["fps"], "layers": flow["layers"], "boiling": flow["boiling"],
            "exposure": flow.get("exposure", 0.0)}


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    return x


def flow_metadata(sim) -> dict:
    """What a frozen-flow run records (container tags, sidecar): the wind samples
    (xi, vx, vy) in m/s, the frame rate, the layers asked and each layer's figures."""
    d = {"wind": np.asarray(sim.wind).tolist(), "frame_rate": sim.frame_rate, "boiling": sim.boiling,
         "n_layers": len(sim.layers), "layers": _jsonable(sim.layers)}
    if getattr(sim, "exposure", 0.0):  # recorded only when set: earlier sidecars stay comparable
        d.update(exposure=sim.exposure, exposure_subframes=sim.exposure_subframes)
    return d


def sidecar_settings(params, seed, method, tolerance, warp, blur, fmt, half, compression, shape, flow) -> dict:
    """The settings that fix the frames of a folder: a resume must use the same ones."""
    return _jsonable({"params": params.as_dict(), "seed": int(seed), "method": method, "tolerance": float(tolerance),
                      "warp": warp, "blur": blur, "format": fmt, "half": bool(half), "compression": compression,
                      "size": f"{shape[1]}x{shape[0]}", "wind": flow["wind"], "fps": flow["fps"],
                      "layers": flow["layers"], "boiling": flow["boiling"],
                      **({"exposure": flow["exposure"]} if flow.get("exposure") else {})})


def check_sidecar(out_dir: str, settings: dict, start: int) -> dict | None:
    """Before any device work: a resumed run (``start`` > 0) into a folder whose sidecar
    records other settings would splice two different videos; that is an error naming
    the settings that differ. Returns the existing sidecar (or None)."""
    path = os.path.join(out_dir, SIDECAR)
    if not os.path.exists(path):
        return None
    try:
        with open(path, encoding="utf-8") as fh:
            old = json.load(fh)
    except (OSError, ValueError):
        old = None
    if start > 0:
        if not isinstance(old, dict) or not isinstance(old.get("settings"), dict):
            raise ValueError(f"--start {start}: {path} is unreadable, so the resumed frames cannot be checked "
                             f"against the first run's settings; remove it to resume anyway")
        differ = sorted(k for k in set(settings) | set(old["settings"])
                        if _jsonable(settings.get(k)) != old["settings"].get(k))
        if differ:
            raise ValueError(f"--start {start}: the frames in {out_dir} were made with other settings "
                             f"(differing: {', '.join(differ)}; see {SIDECAR}); resume with the same options "
                             f"or write to another folder")
        return old
    return None


def write_sidecar(out_dir: str, settings: dict, sim, start: int, frames: int, old: dict | None, version: str) -> str:
    """Write ``out_dir/turb_video.json`` atomically: settings, the layers, the runs so far."""
    runs = list(old.get("runs", [])) if old else []
    runs.append({"first_frame": int(start), "frames": int(frames)})
    doc = {"turb_version": version, "settings": settings, "flow": flow_metadata(sim), "runs": runs,
           "files": "frame_NNNNNN.<format>, frame t at time t / fps seconds"}
    path = os.path.join(out_dir, SIDECAR)
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1)
    os.replace(tmp, path)
    return path


def layer_lines(layers: list) -> list:
    """Human-readable rows of a layer table (turb.layers or Simulator.layers)."""
    out = []
    for i, L in enumerate(layers):
        sx, sy = L.get("shift_px_per_frame", L.get("shift"))
        v = L.get("wind", (L.get("vx"), L.get("vy")))
        s = (f"  layer {i}: xi {L['xi_a']:.3f}..{L['xi_b']:.3f} (centre {L['xi']:.3f}), share {L['share']:.3f}, "
             f"wind ({v[0]:.3g}, {v[1]:.3g}) m/s, shift ({sx:.3f}, {sy:.3f}) px/frame")
        if "screen_life_frames" in L:
            s += (f", screen lives {L['screen_life_frames']} (fine" + (", wrap-limited" if L["wrap_limited"] else "")
                  + f") and {L['screen_life_frames_coarse']} frames (coarse"
                  + (", wrap-limited" if L["wrap_limited_coarse"] else "") + ")")
        out.append(s)
    return out


# --------------------------------------------------------------------------------------
# Monte Carlo check of the space-time covariance (turb validate --wind, README figure)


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

    from .cli import _save_fig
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
    _save_fig(fig, path)
    return path


def validate_flow(params, shape, flow: dict, samples: int = 64, seed: int = 0, out_dir: str = "validate-out",
                  device=None, dts=None, plot: str | None = None, progress=None) -> tuple:
    """``turb validate --wind``: the space-time covariance of a frozen-flow simulator,
    theory against the exact realised one and a Monte Carlo over rendered fields.

    Writes ``plot`` (default ``out_dir/validate_flow.png``) and
    ``out_dir/validate_flow.json``; returns (png, json, result).
    """
    from .simulator import Simulator
    sim = Simulator(params, shape, seed=seed, device=device, **simulator_kwargs(flow))
    if dts is None:
        dts = [0, 1, 2, 3, 4, 6, 8, 12, 16, 24]
    res = flow_monte_carlo(sim, dts, default_tracks(sim), samples=samples, seed0=seed + 1, progress=progress)
    agr = agreement(res)
    h, w = shape
    result = {"params": params.as_dict(), "shape": [h, w], "samples": samples, "flow": flow_metadata(sim),
              "temporal_error": sim.temporal_error, "covariance_error": sim.covariance_error,
              "agreement": agr, "curves": _jsonable(res)}
    os.makedirs(out_dir, exist_ok=True)
    png = plot or os.path.join(out_dir, "validate_flow.png")
    d = os.path.dirname(os.path.abspath(png))
    os.makedirs(d, exist_ok=True)
    plot_flow(res, sim, png)
    js = os.path.join(out_dir, "validate_flow.json")
    with open(js + ".tmp", "w", encoding="utf-8") as fh:
        json.dump(result, fh, indent=1)
    os.replace(js + ".tmp", js)
    sim.close()
    return png, js, result
