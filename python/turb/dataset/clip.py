"""Coherent clips, wind distributions and the exposure in datasets.

A config with ``"clip": {"frames": N, "fps": F, "wind": W, "exposure": E}`` makes every
sample a clip: frames ``t0 .. t0 + N - 1`` (``t0 = N * index``) of one frozen-flow
:class:`turb.Simulator` of the sample's scene (docs/frozen_flow.md), so neighbouring frames
are correlated as the layers' moving screens make them, each with the exposure E
(docs/exposure.md). The wind is a vector or a distribution of speed and direction, drawn
per scene like every other scene input.

Called from config.py (:func:`check_wind`, :func:`check_config`), sampling.py
(:func:`draw_options`), worker.py (:func:`render_clip`, :func:`clip_columns`), manifest.py
(:data:`CLIP_FIELDS`) and reader.py (:func:`window`).
"""

from __future__ import annotations

import math
import numbers

import numpy as np

# Outputs stored once per clip (the clean image is shared by its frames); the others per frame.
SHARED_OUTPUTS = ("clean",)
FRAME_OUTPUTS = ("distorted", "field", "tilt", "blur")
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
        raise err(key, "must be [vx, vy] in m/s, a speed distribution such as {\"uniform\": [0, 5]}, or "
                       "{\"speed\": number or distribution, \"direction\": degrees or distribution}; "
                       f"got {v!r}")
    speed = check_value(f"{key}.speed", v["speed"])
    for x in _corners(speed):
        if not 0 <= x <= _MAX_SPEED:
            raise err(f"{key}.speed", f"must be in [0, {_MAX_SPEED:g}] m/s, got {x!r}")
    direction = check_value(f"{key}.direction", v.get("direction", 0.0))
    return {"speed": speed, "direction": direction}


def _is_int(v):
    # config.py's check (config.py imports this module, so it is not imported from there)
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))


def _corners(v):
    if not isinstance(v, dict):
        return [float(v)]
    (kind, arg), = v.items()
    return list(arg)


def check_config(cfg, raw, err, check_value):
    """Validate ``cfg["clip"]`` and the frozen-flow options of ``cfg["simulator_options"]``
    (already normalised by config.py) before any work; returns cfg with ``clip``
    normalised and, for clips, the default ``samples_per_shard`` in clips."""
    opts = cfg["simulator_options"]
    clip = cfg.get("clip")
    if clip is None:
        _check_flow_options(opts, err, check_value, "simulator_options", cfg, None)
        return cfg
    if not isinstance(clip, dict):
        raise err("clip", f"must be an object with keys {list(_CLIP_KEYS)}, got {clip!r}")
    for k in clip:
        if k not in _CLIP_KEYS:
            raise err(f"clip.{k}", f"unknown key; valid keys are {list(_CLIP_KEYS)}")
    for k, own in _CLIP_SIM_KEYS.items():
        if k in opts:
            raise err(f"simulator_options.{k}", f"a clip sets it: give clip.{own} instead")
    n = clip.get("frames")
    if n is None:
        raise err("clip.frames", "required key is missing (frames per clip)")
    if not _is_int(n) or not 1 <= n <= MAX_FRAMES:
        raise err("clip.frames", f"must be an integer in 1..{MAX_FRAMES}, got {n!r}")
    n = int(n)
    fps = check_value("clip.fps", clip.get("fps", _DEFAULT_FPS))
    for x in _corners(fps):
        if not 0 < x <= _MAX_FPS:
            raise err("clip.fps", f"must be in (0, {_MAX_FPS:g}] frames/s, got {x!r}")
    if "wind" not in clip:
        raise err("clip.wind", "required key is missing: a clip's frames are coherent only under "
                               "frozen flow (wind [vx, vy] m/s or {\"speed\": ..., \"direction\": ...}; "
                               "[0, 0] for a still atmosphere)")
    wind = check_wind("clip.wind", clip["wind"], err, check_value)
    if isinstance(wind, list) and (len(wind) != 2 or any(isinstance(x, list) for x in wind)):
        raise err("clip.wind", f"must be one vector [vx, vy] (the manifest records wind_x, wind_y), got {wind!r}")
    norm = {"frames": n, "fps": fps, "wind": wind,
            "exposure": check_value("clip.exposure", clip.get("exposure", 0.0))}
    cfg["clip"] = norm
    _check_flow_options(dict(opts, wind=wind, frame_rate=fps, exposure=norm["exposure"]), err, check_value,
                        "clip", cfg, n)
    # Frame indices: clip k holds frames N k .. N k + N - 1 (exposed frames end before 2^40).
    last = cfg["samples"] * n - 1
    e_frames = max(_corners(norm["exposure"])) * max(_corners(fps))
    if e_frames > 0 and not last + e_frames < _EXPOSED_FRAME_END:
        raise err("clip.frames", f"{cfg['samples']} clips of {n} frames with an exposure of up to "
                                 f"{e_frames:g} frames end at frame {last + e_frames:g}: exposed frames "
                                 f"must end before 2^40 (fewer samples or frames)")
    if not last < _FLOW_FRAME_END:
        raise err("clip.frames", f"{cfg['samples']} clips of {n} frames reach frame {last}: frozen-flow "
                                 f"frames must be below 2^52")
    per_frame = _frame_bytes(cfg)
    total = n * per_frame + 4 * cfg["size"][0] * cfg["size"][1] * cfg["channels"]
    if total > MAX_CLIP_BYTES:
        raise err("clip.frames", f"{n} frames of {cfg['size'][0]}x{cfg['size'][1]} with outputs "
                                 f"{cfg['outputs']} are {total / 2**30:.2f} GiB of float32 per clip: one "
                                 f"task renders a clip and must hold <= {MAX_CLIP_BYTES / 2**30:g} GiB "
                                 f"(fewer frames, a smaller size or fewer outputs)")
    if "samples_per_shard" not in raw:
        # whole scenes of about 64 MiB of raw float32 outputs, as for single frames
        spc = cfg["frames_per_scene"]
        k = max(1, min(1000, (64 << 20) // total))
        cfg["samples_per_shard"] = spc * max(1, k // spc)
    return cfg


def _frame_bytes(cfg):
    h, w = cfg["size"]
    c = cfg["channels"]
    return 4 * h * w * sum(2 if o == "field" else c for o in cfg["outputs"] if o in FRAME_OUTPUTS)


def _check_flow_options(opts, err, check_value, where, cfg, frames):
    """exposure / frame_rate / layers / boiling against the wind and libturb's ranges
    (``opts`` holds the normalised wind, if any)."""
    pre = "simulator_options." if where == "simulator_options" else "clip."
    wind = opts.get("wind")
    e = opts.get("exposure", 0.0)
    ekey = pre + "exposure"
    if not isinstance(e, (int, float, dict)) or isinstance(e, bool):
        raise err(ekey, f"must be a number of seconds or a distribution, got {e!r}")
    for x in _corners(e):
        if not 0 <= x <= _MAX_EXPOSURE:
            raise err(ekey, f"must be in [0, {_MAX_EXPOSURE:g}] s, got {x!r}")
        if x > 0 and wind is None:
            raise err(ekey, f"{x!r} s needs a wind (simulator_options.wind, or a clip): independent "
                            f"frames have no time between them")
    if wind is None:
        for k in ("layers", "boiling"):
            if k in opts:
                raise err(f"simulator_options.{k}", "a frozen-flow option: needs simulator_options.wind "
                                                    "(or a clip)")
        return
    if cfg["method"] not in ("exact", "two_scale"):
        raise err("method", f"frozen flow (the {pre}wind) needs method \"exact\", not {cfg['method']!r}")
    fr = opts.get("frame_rate", _DEFAULT_FPS)
    if where == "simulator_options" and isinstance(fr, (int, float, dict)) and not isinstance(fr, bool):
        e_frames = max(_corners(e)) * max(_corners(fr))
        if e_frames > 0 and not cfg["samples"] - 1 + e_frames < _EXPOSED_FRAME_END:
            raise err(ekey, f"an exposure of up to {e_frames:g} frames: exposed frames must end before "
                            f"frame 2^40 (fewer samples, a shorter exposure)")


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
    from . import camera
    n = cfg["clip"]["frames"]
    t0 = n * index
    key = f"{index:09d}"
    fmt = cfg["format"]
    outs = [o for o in cfg["outputs"] if o in FRAME_OUTPUTS]
    members = []
    files = {o: [] for o in outs}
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
            for o in outs:
                name = member(key, o, f, fmt)
                members.append((name, encode(data[o], fmt, o, cfg["compression"])))
                files[o].append(name)
    finally:
        if stream is not None:
            stream.close()
    return members, {f"files_{o}": files.get(o) for o in FRAME_OUTPUTS}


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
