"""Frozen flow on the command line: the ``--wind`` options of ``turb video``, ``turb info``
and ``turb validate``, parsed and checked before any device work (errors name the option
and its valid range), and what a frozen-flow run records about its layers.

The synthesis itself is :class:`turb.Simulator` (``wind=``, ``frame_rate=``,
``layers=``, ``boiling=``; docs/frozen_flow.md).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: limits of the options (the C library's: layers.c, simulator.py; fps: turb/io/video.py)
MAX_WIND = 1e6  # m/s
MAX_LAYERS = 16
MAX_BOILING = 1e12  # 1/s
MAX_EXPOSURE = 1e6  # s, the library's limit
MAX_FPS = 1000.0  # Hz, the container's limit, used for every output so one --fps means one thing
MAX_PROFILE_ROWS = 100000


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
    if getattr(args, "method", "exact") not in ("exact", "two_scale"):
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


def jsonable(x):
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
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
         "n_layers": len(sim.layers), "layers": jsonable(sim.layers)}
    if getattr(sim, "exposure", 0.0):  # recorded only when set: earlier sidecars stay comparable
        d.update(exposure=sim.exposure, exposure_subframes=sim.exposure_subframes)
    return d


def layer_lines(layers: list) -> list:
    """Human-readable rows of a layer table (turb.layers or Simulator.layers)."""
    out = []
    for i, L in enumerate(layers):
        sx, sy = L.get("shift_px_per_frame", L.get("shift"))
        v = L.get("wind", (L.get("vx"), L.get("vy")))
        s = (f"  layer {i}: xi {L['xi_a']:.3f}..{L['xi_b']:.3f} (centre {L['xi']:.3f}), share {L['share']:.3f}, "
             f"wind ({v[0]:.3g}, {v[1]:.3g}) m/s, shift ({sx:.3f}, {sy:.3f}) px/frame")
        if L.get("rigid"):
            s += (f", fine part rigid (windows of {L['window_frames']} frames, reach {L['reach_px']} px), coarse screen"
                  f" life {L['screen_life_frames_coarse']} frames" + (" (wrap-limited)" if L["wrap_limited_coarse"] else ""))
        elif "screen_life_frames" in L:
            s += (f", screen lives {L['screen_life_frames']} (fine" + (", wrap-limited" if L["wrap_limited"] else "")
                  + f") and {L['screen_life_frames_coarse']} frames (coarse"
                  + (", wrap-limited" if L["wrap_limited_coarse"] else "") + ")")
        out.append(s)
    return out
