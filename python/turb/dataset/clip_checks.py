"""The checks of a dataset config's ``clip`` section and of its frozen-flow options (wind as
a vector or a distribution, exposure, layers, boiling), run by validate_config before any
file or device work (registered in config.VALIDATORS at the end of this module, after the
engine's checks.py; the wind, exposure, layers and boiling options are in
checks.OWNED_OPTIONS, since their validity depends on a wind that may be a distribution).

Every corner of every distribution goes through the Simulator's own checks
(checks._dry_run) with the wind vector it draws, so a bad value is refused here with the
key named, not in a worker's traceback.
"""

import inspect
import math

from . import checks
from .clip import (_CLIP_KEYS, _CLIP_SIM_KEYS, _DEFAULT_FPS, _EXPOSED_FRAME_END, _FLOW_FRAME_END, _MAX_EXPOSURE,
                   _MAX_FPS, FRAME_OUTPUTS, MAX_CLIP_BYTES, MAX_FRAMES, _is_int, check_wind, corners)
from .config import VALIDATORS, _check_value, _err

# simulator_options whose check needs the (possibly drawn) wind: checked here, not by
# checks.simulator_options with the default wind None.
_FLOW_OPTIONS = ("wind", "exposure", "layers", "boiling")


def _wind_corners(w):
    """Wind vectors at every corner of a normalised wind (a list is one)."""
    if isinstance(w, list):
        return [w]
    ds = corners(w["direction"])
    out = []
    for s in corners(w["speed"]):
        for d in ds:
            r = math.radians(d)
            out.append([s * math.cos(r), s * math.sin(r)])
    return out


def _dry_run(cfg, key, opts):
    """The Simulator's checks of the frozen-flow options at every corner, the other options
    at their Simulator defaults (checks.simulator_options checked those)."""
    from ..simulator import Simulator
    params = inspect.signature(Simulator.__init__).parameters
    kw0 = {n: p.default for n, p in params.items() if n not in ("self", "params", "shape", "tolerance", "method",
                                                                  "seed", "device", "context", "measure_error")}
    for k in ("layers", "exposure_step", "frame_rate"):
        if k in opts and not isinstance(opts[k], dict):
            kw0[k] = opts[k]
    winds = _wind_corners(opts["wind"]) if opts.get("wind") is not None else [None]
    varied = {k: corners(opts[k]) for k in ("exposure", "boiling", "frame_rate") if k in opts}
    centre = {k: v[0] for k, v in varied.items()}
    for w in winds:
        for k, vals in list(varied.items()) or [(None, [None])]:
            for x in vals:
                kw = dict(kw0, **centre, wind=w)
                if k is not None:
                    kw[k] = x
                try:
                    checks._dry_run(kw, cfg["method"])
                except (TypeError, ValueError) as e:
                    name = {None: f"{key}.wind", "exposure": f"{key}.exposure", "boiling": "simulator_options.boiling",
                            "frame_rate": "clip.fps" if key == "clip" else "simulator_options.frame_rate"}[k]
                    raise _err(name, f"{'' if x is None else f'value {x!r}: '}{e}") from None


def _exposure_end(cfg, key, last, e_frames):
    if e_frames > 0 and not last + e_frames < _EXPOSED_FRAME_END:
        raise _err(key, f"frames up to {last} with an exposure of up to {e_frames:g} frames end at frame "
                        f"{last + e_frames:g}: exposed frames must end before 2^40 (fewer samples or frames, "
                        f"a shorter exposure)")


def _check_simulator_options(cfg):
    opts = cfg["simulator_options"]
    if opts.get("wind") is not None:
        opts["wind"] = check_wind("simulator_options.wind", opts["wind"], _err, _check_value)
    for k in ("exposure", "boiling"):
        if k in opts and (not isinstance(opts[k], (int, float, dict)) or isinstance(opts[k], bool)):
            raise _err(f"simulator_options.{k}", f"must be a number or a distribution, got {opts[k]!r}")
    if opts.get("wind") is None:
        for k in ("exposure", "layers", "boiling"):
            if k in opts and (k != "exposure" or max(corners(opts[k])) > 0):
                raise _err(f"simulator_options.{k}", "needs wind (simulator_options.wind, or a clip): "
                                                     "independent frames have no time between them")
    _dry_run(cfg, "simulator_options", opts)
    if opts.get("wind") is not None and "exposure" in opts and not isinstance(opts.get("frame_rate"), dict):
        e_frames = max(corners(opts["exposure"])) * float(opts.get("frame_rate", _DEFAULT_FPS))
        _exposure_end(cfg, "simulator_options.exposure", cfg["samples"] - 1, e_frames)


def _check_clip(cfg):
    """Normalise cfg["clip"]: frames, fps, wind, exposure; refuse what the scene does not allow."""
    opts = cfg["simulator_options"]
    clip = cfg["clip"]
    if not isinstance(clip, dict):
        raise _err("clip", f"must be an object with keys {list(_CLIP_KEYS)}, got {clip!r}")
    for k in clip:
        if k not in _CLIP_KEYS:
            raise _err(f"clip.{k}", f"unknown key; valid keys are {list(_CLIP_KEYS)}")
    for k, own in _CLIP_SIM_KEYS.items():
        if k in opts:
            raise _err(f"simulator_options.{k}", f"a clip sets it: give clip.{own} instead")
    n = clip.get("frames")
    if n is None:
        raise _err("clip.frames", "required key is missing (frames per clip)")
    if not _is_int(n) or not 1 <= n <= MAX_FRAMES:
        raise _err("clip.frames", f"must be an integer in 1..{MAX_FRAMES}, got {n!r}")
    n = int(n)
    fps = _check_value("clip.fps", clip.get("fps", _DEFAULT_FPS))
    for x in corners(fps):
        if not 0 < x <= _MAX_FPS:
            raise _err("clip.fps", f"must be in (0, {_MAX_FPS:g}] frames/s, got {x!r}")
    if "wind" not in clip:
        raise _err("clip.wind", "required key is missing: a clip's frames are coherent only under "
                                "frozen flow (wind [vx, vy] m/s or {\"speed\": ..., \"direction\": ...}; "
                                "[0, 0] for a still atmosphere)")
    wind = check_wind("clip.wind", clip["wind"], _err, _check_value)
    if isinstance(wind, list) and (len(wind) != 2 or any(isinstance(x, list) for x in wind)):
        raise _err("clip.wind", f"must be one vector [vx, vy] (the manifest records wind_x, wind_y), got {wind!r}")
    e = _check_value("clip.exposure", clip.get("exposure", 0.0))
    for x in corners(e):
        if not 0 <= x <= _MAX_EXPOSURE:
            raise _err("clip.exposure", f"must be in [0, {_MAX_EXPOSURE:g}] s, got {x!r}")
    cfg["clip"] = {"frames": n, "fps": fps, "wind": wind, "exposure": e}
    if cfg["method"] not in ("exact", "two_scale"):
        raise _err("method", f"a clip's frozen flow needs method \"exact\", not {cfg['method']!r}")
    _dry_run(cfg, "clip", dict(opts, wind=wind, frame_rate=fps, exposure=e))
    # clip k holds Simulator frames N k .. N k + N - 1
    last = cfg["samples"] * n - 1
    _exposure_end(cfg, "clip.frames", last, max(corners(e)) * max(corners(fps)))
    if not last < _FLOW_FRAME_END:
        raise _err("clip.frames", f"{cfg['samples']} clips of {n} frames reach frame {last}: frozen-flow "
                                  f"frames must be below 2^52")
    h, w = cfg["size"]
    c = cfg["channels"]
    per_frame = 4 * h * w * sum(2 if o == "field" else c for o in cfg["outputs"] if o in FRAME_OUTPUTS)
    total = n * per_frame + 4 * h * w * c
    if total > MAX_CLIP_BYTES:
        raise _err("clip.frames", f"{n} frames of {h}x{w} with outputs {cfg['outputs']} are "
                                  f"{total / 2**30:.2f} GiB of float32 per clip: one task renders a clip "
                                  f"and must hold <= {MAX_CLIP_BYTES / 2**30:g} GiB (fewer frames, a "
                                  f"smaller size or fewer outputs)")


def clip_and_flow(cfg, ctx):
    """The registered check: the clip section and the frozen-flow simulator_options."""
    if "clip" in cfg:
        _check_clip(cfg)
    else:
        _check_simulator_options(cfg)
    return []


checks.OWNED_OPTIONS.update(_FLOW_OPTIONS)
VALIDATORS.append(clip_and_flow)
