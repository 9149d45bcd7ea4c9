"""The dataset config: its keys, defaults and checks (every check runs before any device
work and names the key and what it accepts)."""

import builtins
import copy
import glob as _glob
import inspect
import json
import math
import numbers
import os

import numpy as np

from .._errors import InvalidArgumentError
from ..params import _INPUTS

# The optics of the scene (r0, D/r0, isoplanatic angle: docs/blur.md) recorded with every sample,
# and the blur the plan chose.
_OPTICS_COLUMNS = ("r0", "d_over_r0", "isoplanatic_angle")


PARAM_INPUTS = _INPUTS  # turb.Params keyword names, in the manifest under these names
# tilt (warp only) and blur (blur only, no warp): components of the distorted frame's
# realisation (camera.py); psf_width: per pixel, the rms radius of the PSF that blurred it (psf.py)
OUTPUTS = ("clean", "distorted", "field", "tilt", "blur", "psf_width")
FORMATS = ("exr", "npy")
LAYOUTS = ("tar", "folder")
DISTRIBUTIONS = ("uniform", "loguniform", "choice")
# Simulator keywords the engine sets itself; every other keyword of Simulator.__init__
# (blur, wind, ... once they exist) may be given in "simulator_options".
_RESERVED_SIM = ("self", "params", "shape", "tolerance", "method", "seed", "device", "context",
                 "measure_error")
_MAX_SIDE = 16384

# The whole-config checks, run in order by validate_config after the keys' own checks and
# before any file or device work: fn(cfg, ctx) -> list of warning lines, raising
# DatasetConfigError. checks.py registers the engine's (simulator options, images, physics)
# when turb.dataset is imported; a new config section appends its own the same way.
VALIDATORS = []


_DEFAULTS = {
    "images": None, "size": None, "samples": None,
    "frames_per_scene": 1, "seed": 0,
    "scene": {"preset": "fig10"},
    "outputs": ["clean", "distorted", "field"], "format": "exr", "compression": "zip", "layout": "tar",
    "samples_per_shard": None,
    "method": "exact", "tolerance": 1e-3, "warp": "scatter",
    "simulator_options": {},
    "fit": "resize", "image_per": "scene", "channels": 3,
}
_REQUIRED = ("images", "size", "samples")
# Keys with no default, absent from the normalised config unless given (so configs without
# them keep their config_sha256): "clip" (checked by clip_checks.py).
_OPTIONAL = ("clip",)


class DatasetConfigError(InvalidArgumentError):
    """A dataset config is invalid; the message names the key and what it accepts."""


class DatasetWarning(UserWarning):
    """A dataset config leaves the range the model is tested in (docs/dataset.md) or changes
    its images (upscaling); the dataset is still written, and dataset.json keeps the lines."""


def _err(key, msg):
    return DatasetConfigError(f"dataset config: {key}: {msg}")


def load_config(config):
    """A config as a dict: a dict is copied, a str or path names a .json or .toml file.

    Raises
    ------
    DatasetConfigError
        The file is missing or is not valid JSON / TOML.
    """
    if isinstance(config, dict):
        return copy.deepcopy(config)
    if not isinstance(config, (str, os.PathLike)):
        raise DatasetConfigError(f"config must be a dict or a path to a .json/.toml file, "
                                 f"got {type(config).__name__}")
    path = os.fspath(config)
    if not os.path.isfile(path):
        raise DatasetConfigError(f"config file {path!r}: no such file")
    is_toml = path.lower().endswith(".toml")
    if is_toml:
        try:
            import tomllib
        except ImportError:  # Python < 3.11
            raise DatasetConfigError(f"config file {path!r}: TOML needs Python >= 3.11; "
                                     f"use JSON") from None
    try:
        if is_toml:
            with builtins.open(path, "rb") as fh:
                return tomllib.load(fh)
        with builtins.open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (ValueError, UnicodeDecodeError) as e:  # JSONDecodeError, TOMLDecodeError
        raise DatasetConfigError(f"config file {path!r}: not valid JSON/TOML: {e}") from None


def _is_int(v):
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))


def _is_real(v):
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_)) and math.isfinite(v)


def _int_key(cfg, key, lo, hi=None):
    v = cfg[key]
    if not _is_int(v) or v < lo or (hi is not None and v > hi):
        rng = f">= {lo}" if hi is None else f"in {lo}..{hi}"
        raise _err(key, f"must be an integer {rng}, got {v!r}")
    return int(v)


def _choice_key(cfg, key, options):
    v = cfg[key]
    if v not in options:
        raise _err(key, f"must be one of {list(options)}, got {v!r}")
    return v


def _check_value(key, v):
    """A constant (number) or a distribution {uniform|loguniform|choice: ...}; normalised."""
    if _is_real(v):
        return float(v)
    if not isinstance(v, dict) or len(v) != 1:
        raise _err(key, "must be a finite number or one of {\"uniform\": [lo, hi]}, "
                        "{\"loguniform\": [lo, hi]} (0 < lo), {\"choice\": [v1, v2, ...]}; "
                        f"got {v!r}")
    (kind, arg), = v.items()
    if kind not in DISTRIBUTIONS:
        raise _err(f"{key}.{kind}", f"unknown distribution; must be one of {list(DISTRIBUTIONS)}")
    if kind == "choice":
        if not isinstance(arg, list) or not arg or not all(_is_real(a) for a in arg):
            raise _err(f"{key}.choice", f"must be a non-empty list of finite numbers, got {arg!r}")
        return {"choice": [a if _is_int(a) else float(a) for a in arg]}  # ints stay ints
    if (not isinstance(arg, list) or len(arg) != 2 or not all(_is_real(a) for a in arg)
            or arg[0] > arg[1]):
        raise _err(f"{key}.{kind}", f"must be [lo, hi] with finite lo <= hi, got {arg!r}")
    if kind == "loguniform" and arg[0] <= 0:
        raise _err(f"{key}.loguniform", f"needs 0 < lo <= hi, got {arg!r}")
    return {kind: [float(arg[0]), float(arg[1])]}


def _is_dist(v):
    return isinstance(v, dict) and len(v) == 1 and next(iter(v)) in DISTRIBUTIONS


def _support(v):
    """Values that bound a distribution (its corners), for the range checks."""
    if isinstance(v, float):
        return [v]
    (kind, arg), = v.items()
    return list(arg) if kind != "choice" else sorted(set(arg))


def _expand_images(images, origin=None):
    """Absolute paths (or "chart") of the config's images; ``origin`` (a list) receives the
    index of the pattern each one came from, for the error messages of the decode check."""
    if isinstance(images, str):
        images = [images]
    if not isinstance(images, list) or not images:
        raise _err("images", f'must be a non-empty list of paths, globs or "chart", got {images!r}')
    out = []
    for i, pat in enumerate(images):
        if not isinstance(pat, str) or not pat:
            raise _err(f"images[{i}]", f"must be a non-empty string, got {pat!r}")
        if pat == "chart":
            out.append("chart")
            if origin is not None:
                origin.append(i)
            continue
        hits = sorted(_glob.glob(os.path.expanduser(pat), recursive=True))
        hits = [h for h in hits if os.path.isfile(h)]
        if not hits:
            raise _err(f"images[{i}]", f"{pat!r} matches no file")
        for h in hits:
            ext = os.path.splitext(h)[1].lower()
            if ext not in (".exr", ".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp"):
                raise _err(f"images[{i}]", f"{h!r}: not an image (.exr, .png, .tif, .jpg, .bmp)")
            out.append(os.path.abspath(h))
            if origin is not None:
                origin.append(i)
    return out


def _sim_option_names():
    from ..simulator import Simulator
    return [n for n in inspect.signature(Simulator.__init__).parameters if n not in _RESERVED_SIM]


def validate_config(config):
    """Check a config and return it normalised (defaults filled in, globs expanded).

    Every check runs before any file or device work: unknown keys, types and ranges,
    every ``simulator_options`` value through the Simulator's own checks, every source
    image decoded, and the physics of the extreme values of every distribution (each is
    turned into a :class:`turb.Params` with the other inputs at the preset's values)
    against the model's valid range (docs/dataset.md): outside a hard limit the config is
    refused, outside the tested range a :class:`DatasetWarning` is issued.

    Parameters
    ----------
    config : dict or str or os.PathLike
        The config, or a .json / .toml file holding it.

    Returns
    -------
    dict

    Raises
    ------
    DatasetConfigError
        Naming the offending key and what it accepts.
    """
    import warnings
    cfg, notes = _validate(config)
    for n in notes:
        warnings.warn(n, DatasetWarning, stacklevel=2)
    return cfg


def _validate(config):
    """(normalised config, warning lines): validate_config without issuing the warnings."""
    raw = load_config(config)
    if not isinstance(raw, dict):
        raise DatasetConfigError(f"dataset config must be a JSON object, got {type(raw).__name__}")
    for k in raw:
        if k not in _DEFAULTS and k not in _OPTIONAL:
            raise _err(k, f"unknown key; valid keys are {sorted(list(_DEFAULTS) + list(_OPTIONAL))}")
    for k in _REQUIRED:
        if k not in raw:
            raise _err(k, "required key is missing")
    cfg = copy.deepcopy(_DEFAULTS)
    cfg.update(raw)

    origin = []
    cfg["images"] = _expand_images(cfg["images"], origin)
    size = cfg["size"]
    if isinstance(size, int) and not isinstance(size, bool):
        size = [size, size]
    if (not isinstance(size, (list, tuple)) or len(size) != 2 or not all(_is_int(s) for s in size)
            or not all(1 <= s <= _MAX_SIDE for s in size)):
        raise _err("size", f"must be [height, width] with integers in 1..{_MAX_SIDE}, got {cfg['size']!r}")
    cfg["size"] = [int(size[0]), int(size[1])]
    cfg["samples"] = _int_key(cfg, "samples", 1, 10**12)
    cfg["frames_per_scene"] = _int_key(cfg, "frames_per_scene", 1)
    cfg["seed"] = _int_key(cfg, "seed", 0, 2**63 - 1)
    outs = cfg["outputs"]
    if (not isinstance(outs, list) or not outs or any(o not in OUTPUTS for o in outs)
            or len(set(outs)) != len(outs)):
        raise _err("outputs", f"must be a non-empty list of distinct names from {list(OUTPUTS)}, got {outs!r}")
    cfg["outputs"] = [o for o in OUTPUTS if o in outs]
    _choice_key(cfg, "format", FORMATS)
    _choice_key(cfg, "compression", ("zip", "none", "zips", "piz", "rle"))
    _choice_key(cfg, "layout", LAYOUTS)
    _choice_key(cfg, "fit", ("resize", "crop"))
    _choice_key(cfg, "image_per", ("scene", "sample"))
    _choice_key(cfg, "channels", (1, 3))
    if cfg["samples_per_shard"] is None:
        cfg["samples_per_shard"] = _default_shard(cfg)
    cfg["samples_per_shard"] = _int_key(cfg, "samples_per_shard", 1)
    from ..simulator import METHODS, WARP_METHODS
    _choice_key(cfg, "method", tuple(METHODS))
    _choice_key(cfg, "warp", tuple(WARP_METHODS))
    tol = cfg["tolerance"]
    if not _is_real(tol) or not tol > 0:
        raise _err("tolerance", f"must be a finite number > 0, got {tol!r}")
    cfg["tolerance"] = float(tol)

    scene = cfg["scene"]
    if not isinstance(scene, dict):
        raise _err("scene", f"must be an object of turb.Params inputs, got {scene!r}")
    scene = dict(scene)
    pname = scene.pop("preset", None)
    from ..params import PRESETS
    if pname is not None and pname not in PRESETS:
        raise _err("scene.preset", f"must be one of {list(PRESETS)} or absent, got {pname!r}")
    norm = {"preset": pname}
    for k, v in scene.items():
        if k == "cn2_profile":
            raise _err("scene.cn2_profile", "is not supported in datasets (use cn2)")
        if k not in PARAM_INPUTS:
            raise _err(f"scene.{k}", f"unknown input; turb.Params inputs are {list(PARAM_INPUTS)}")
        norm[k] = _check_value(f"scene.{k}", v)
    for a, b in (("f_number", "aperture"), ("height", "outer_scale")):
        if a in norm and b in norm:
            raise _err(f"scene.{a}", f"give {a} or {b}, not both")
    cfg["scene"] = norm
    _base_inputs({k: (_support(v)[0] if k != "preset" else v) for k, v in norm.items()})

    opts = cfg["simulator_options"]
    if not isinstance(opts, dict):
        raise _err("simulator_options", f"must be an object of turb.Simulator keywords, got {opts!r}")
    allowed = _sim_option_names()
    nopts = {}
    for k, v in opts.items():
        if k not in allowed:
            raise _err(f"simulator_options.{k}", f"not a turb.Simulator option here; valid: {allowed} "
                                                 f"(method, tolerance, seed are top-level keys)")
        if _is_int(v):
            nopts[k] = int(v)
        elif _is_real(v) or _is_dist(v):
            nopts[k] = _check_value(f"simulator_options.{k}", v)
        else:  # any other JSON value is passed through as a constant
            try:
                json.dumps(v)
            except (TypeError, ValueError):
                raise _err(f"simulator_options.{k}", f"must be a JSON value, got {v!r}") from None
            nopts[k] = v
    if "geometry" in nopts and nopts["geometry"] not in ("spherical", "paper"):
        raise _err("simulator_options.geometry",
                   f'must be "spherical" (the default) or "paper", got {nopts["geometry"]!r}')
    # recorded in the normalised config (and so in the manifest's config): the default
    # changed in 0.4 (paper before), and a dataset says which geometry made it
    nopts.setdefault("geometry", "spherical")
    if "depth" in nopts:
        from .depth import check_depth
        nopts["depth"] = check_depth(nopts["depth"], _err)
        if nopts["depth"]["model"] == "files":  # NAME.depth.exr / .png beside the images are not images
            from .depth import drop_depth_files
            cfg["images"], origin = drop_depth_files(cfg["images"], origin, _err)
    from . import camera
    cfg["simulator_options"] = camera.check_options(nopts, cfg, _err, _check_value, _is_dist, _support)

    notes = []
    for check in VALIDATORS:
        notes += check(cfg, {"origin": origin, "preset": pname}) or []
    return cfg, notes


# Default shards: at least this many when the samples allow (whole scenes), so that the
# workers of a cluster and of a training loop's DataLoader (num_workers) each get shards;
# a pure function of the config (not of the worker count), so the bytes are the same on
# any cluster and a rerun with other workers resumes the same shards.
_MIN_SHARDS = 16
_SHARD_BYTES = 64 << 20


def _default_shard(cfg):
    """Whole scenes: about samples / 16 per shard (at least one scene), at most 64 MiB of raw
    float32 outputs and 1000 samples, so a task's bytes stay well within a worker's memory."""
    h, w = cfg["size"]
    fps = cfg["frames_per_scene"]
    per = 4 * h * w * (2 * cfg["channels"] + 2)
    clip = cfg.get("clip")
    if isinstance(clip, dict) and _is_int(clip.get("frames")) and clip["frames"] >= 1:
        per *= clip["frames"]  # a clip's frames (clip_checks.py refuses a bad count)
    cap = max(1, min(1000, _SHARD_BYTES // per))
    n = min(cap, -(-cfg["samples"] // _MIN_SHARDS))
    return fps * max(1, n // fps)


def _base_inputs(scene_values):
    """Params keywords from a preset and constant overrides (None where not given)."""
    from ..params import preset
    pname = scene_values.get("preset")
    if pname is not None:
        base = dict(preset(pname)._inputs)
        kw = {k: (v if v != 0 else None) for k, v in base.items()}
        kw["cn2"] = base["cn2"]
    else:
        kw = {k: None for k in PARAM_INPUTS}
        kw["wavelength"] = 550e-9
    for k, v in scene_values.items():
        if k == "preset":
            continue
        if k == "aperture":
            kw["f_number"] = None
        if k == "f_number":
            kw["aperture"] = None
        if k == "height":
            kw["outer_scale"] = None
        if k == "outer_scale":
            kw["height"] = None
        kw[k] = v
    if pname is None:
        missing = [k for k in ("cn2", "distance", "focal_length", "pixel_pitch") if kw[k] is None]
        if kw["f_number"] is None and kw["aperture"] is None:
            missing.append("f_number or aperture")
        if kw["height"] is None and kw["outer_scale"] is None:
            missing.append("height or outer_scale")
        if missing:
            raise _err("scene", f"without a preset these inputs must be given: {missing}")
    return kw

