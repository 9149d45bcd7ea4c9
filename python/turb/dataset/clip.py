"""Coherent clips, wind distributions and the exposure in datasets.

A config with ``"clip": {"frames": N, "fps": F, "wind": W, "exposure": E}`` makes every
sample a clip: frames ``t0 .. t0 + N - 1`` (``t0 = N * index``) of one frozen-flow
:class:`turb.Simulator` of the sample's scene (docs/frozen_flow.md), so neighbouring frames
are correlated as the layers' moving screens make them, each with the exposure E
(docs/exposure.md). The wind is a vector or a distribution of speed and direction, drawn
per scene like every other scene input.

Checked by clip_checks.py (registered in config.VALIDATORS); called from sampling.py
(:func:`draw_options`), worker.py (:func:`render_clip`, :func:`clip_columns`), manifest.py
(:func:`clip_fields`) and reader.py (:func:`window`). Imports no other dataset module but
camera.py, so any of them may import it.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

# Outputs stored per frame (the clean image is stored once per clip).
FRAME_OUTPUTS = ("distorted", "field", "tilt", "blur", "psf_width")
# Member names KEY.<output>.<f:05d>.<ext>: five digits hold frames 0 .. 99999.
MAX_FRAMES = 100000
# A clip is rendered and encoded by one task, which holds all its members at once.
MAX_CLIP_BYTES = 2 << 30
_CLIP_KEYS = ("frames", "fps", "wind", "exposure")
_DEFAULT_FPS = 30.0
# Limits of libturb (layers.c: |v| <= 1e6 m/s; plan.c: frame_rate in (0, 1e9] Hz;
# exposure.c: exposure in [0, 1e6] s, exposed frames end before 2^40; frozen flow: t < 2^52).
_MAX_SPEED = 1e6
_MAX_FPS = 1e9
_MAX_EXPOSURE = 1e6
_EXPOSED_FRAME_END = 2.0 ** 40
_FLOW_FRAME_END = 2 ** 52
# The Simulator keywords a clip sets itself from its own keys.
_CLIP_SIM_KEYS = {"wind": "wind", "frame_rate": "fps", "exposure": "exposure"}


def _columns():
    import pyarrow as pa
    i64, f64, s = pa.int64(), pa.float64(), pa.string()
    fields = [("clip_frames", i64), ("clip_t0", i64), ("fps", f64), ("wind_x", f64), ("wind_y", f64),
              ("exposure", f64), ("exposure_subframes", i64)]
    fields += [(f"files_{o}", pa.list_(s)) for o in FRAME_OUTPUTS]
    fields += [(f"sha256s_{o}", pa.list_(s)) for o in FRAME_OUTPUTS]
    return fields


def clip_fields():
    """The manifest columns a clip dataset adds (pyarrow fields)."""
    return _columns()


def check_wind(key, v, err, check_value):
    """A dataset's wind, normalised. Accepts a constant vector ``[vx, vy]`` (m/s; kept as
    given), a constant profile ``[[xi, vx, vy], ...]`` (simulator_options only), a speed
    distribution ``{"uniform": [lo, hi]}`` (direction 0: along +x), or
    ``{"speed": S, "direction": D}`` with S, D numbers or distributions (D in degrees from
    +x towards +y, the image's right towards down; default 0). Returns a list or
    ``{"speed": ..., "direction": ...}``."""
    from ..layers import _wind_array
    if isinstance(v, list):
        try:
            a = _wind_array(v)
        except (TypeError, ValueError) as e:
            raise err(key, f"{e}; or a distribution {{\"speed\": ..., \"direction\": ...}}") from None
        if not all(math.isfinite(x) for x in a.ravel()) or (abs(a[:, 1:]) > _MAX_SPEED).any():
            raise err(key, f"must be finite with |v| <= {_MAX_SPEED:g} m/s, got {v!r}")
        return v
    if isinstance(v, dict) and len(v) == 1 and next(iter(v)) in ("uniform", "loguniform", "choice"):
        v = {"speed": v}
    if not isinstance(v, dict) or "speed" not in v or any(k not in ("speed", "direction") for k in v):
        raise err(key, "wind must be [vx, vy] in m/s, a speed distribution such as {\"uniform\": [0, 5]}, or "
                       "{\"speed\": number or distribution, \"direction\": degrees or distribution}; "
                       f"got {v!r}")
    speed = check_value(f"{key}.speed", v["speed"])
    for x in corners(speed):
        if not 0 <= x <= _MAX_SPEED:
            raise err(f"{key}.speed", f"must be in [0, {_MAX_SPEED:g}] m/s, got {x!r}")
    direction = check_value(f"{key}.direction", v.get("direction", 0.0))
    return {"speed": speed, "direction": direction}


def _is_int(v):
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))


def corners(v):
    """The values that bound a number or a normalised distribution."""
    if not isinstance(v, dict):
        return [float(v)]
    (kind, arg), = v.items()
    return list(arg)


def draw_options(opts, cfg, seed, scene, draw, name_key, stream):
    """The scene's Simulator options with the wind drawn (speed and direction from their own
    Philox streams) and, for clips, the clip's wind, frame rate and exposure. Pure in
    (seed, scene); a config without a wind distribution or clip gets ``opts`` unchanged."""
    clip = cfg.get("clip")
    w = opts.get("wind")
    if isinstance(w, dict):
        opts = dict(opts, wind=_draw_wind(w, seed, scene, draw, name_key, stream, "sim.wind"))
    if clip is None:
        return opts
    out = dict(opts)
    w = clip["wind"]
    out["wind"] = (_draw_wind(w, seed, scene, draw, name_key, stream, "clip.wind") if isinstance(w, dict)
                   else [float(x) for x in w])
    out["frame_rate"] = draw(clip["fps"], seed, stream, scene, name_key("clip.fps"))
    out["exposure"] = draw(clip["exposure"], seed, stream, scene, name_key("clip.exposure"))
    return out


def _draw_wind(w, seed, scene, draw, name_key, stream, name):
    s = draw(w["speed"], seed, stream, scene, name_key(name + ".speed"))
    d = math.radians(draw(w["direction"], seed, stream, scene, name_key(name + ".direction")))
    return [s * math.cos(d), s * math.sin(d)]


def member(key, output, f, fmt):
    """A clip member's name: KEY.<output>.<f:05d>.<ext> (per frame) or KEY.clean.<ext>."""
    return f"{key}.{output}.{f:05d}.{fmt}" if output in FRAME_OUTPUTS else f"{key}.{output}.{fmt}"


def render_clip(sim, clean, index, cfg, encode):
    """Frames t0 .. t0 + N - 1 of clip ``index`` (t0 = N index), encoded as they come.

    The distorted frames come from :meth:`turb.Simulator.frames` (the simulator's video
    stream: the device renders frame f + 1 while frame f is encoded here); the field and the
    components are frame t0 + f of the same simulator, so one realisation gives them all.

    Returns
    -------
    (members, columns)
        ``members``: list of (name, bytes) in frame order; ``columns``: the row's clip
        columns (``files_*`` lists; ``sha256s_*`` are added by the caller).
    """
    from . import camera, psf
    n = cfg["clip"]["frames"]
    t0 = n * index
    key = f"{index:09d}"
    fmt = cfg["format"]
    outs = [o for o in cfg["outputs"] if o in FRAME_OUTPUTS]
    members = []
    files = {o: [] for o in outs}
    widths = []  # psf_width's mean per frame
    stream = sim.frames(clean, n, start=t0, method=cfg["warp"]) if "distorted" in outs else None
    try:
        for f in range(n):
            t = t0 + f
            data = {}
            if stream is not None:
                _, data["distorted"] = next(stream)  # frame t: the stream runs t0 .. t0 + N - 1 in order
            if "field" in outs:
                data["field"] = sim.field(t)
            data.update(camera.render_components(sim, clean, t, cfg["warp"], outs))
            if "psf_width" in outs:
                data["psf_width"] = psf.psf_width(sim, t, clean.shape[:2])
                widths.append(float(np.mean(data["psf_width"], dtype=np.float64)))
            for o in outs:
                name = member(key, o, f, fmt)
                members.append((name, encode(data[o], fmt, o, cfg["compression"])))
                files[o].append(name)
    finally:
        if stream is not None:
            stream.close()
    cols = {f"files_{o}": files.get(o) for o in FRAME_OUTPUTS}
    cols["psf_rms_px"] = float(np.mean(widths)) if widths else None
    return members, cols


def clip_columns(cfg, index, opts, sim):
    """The manifest's clip columns of clip ``index`` (its drawn wind, rate and exposure)."""
    n = cfg["clip"]["frames"]
    return {"clip_frames": n, "clip_t0": n * index, "fps": float(opts["frame_rate"]),
            "wind_x": float(opts["wind"][0]), "wind_y": float(opts["wind"][1]),
            "exposure": float(opts["exposure"]), "exposure_subframes": int(sim.exposure_subframes)}


def window(n, a, b):
    """Check a frame window [a, b) of an n-frame clip; returns (a, b) as ints."""
    from .._errors import InvalidArgumentError
    if not _is_int(a) or not _is_int(b) or not 0 <= a < b <= n:
        raise InvalidArgumentError(f"frames [a, b) = [{a!r}, {b!r}): must be integers with "
                                   f"0 <= a < b <= {n} (the clip's frames)")
    return int(a), int(b)
