"""Training sets at scale: clean / distorted / field samples with their physics, on Dask.

A dataset is a pure function of its config: sample ``k`` belongs to scene
``k // frames_per_scene``; the scene's physical parameters (and, by default, its source
image) are drawn from counter-based Philox streams keyed on ``(seed, scene)``, and the
distortion is frame ``k`` of a :class:`turb.Simulator` with the dataset's seed. No state
is carried from one sample to the next, so the work splits into shards that any worker
renders in any order, and the same config gives the same bytes on one machine or many.

Layout of the output folder ``DIR``::

    DIR/dataset.json              config, library and dependency versions, date
    DIR/manifest.parquet          one row per sample (see MANIFEST below)
    DIR/shards/shard-000000.tar   WebDataset shards: KEY.clean.exr, KEY.distorted.exr,
                                  KEY.field.exr, KEY.json  (KEY = 9-digit sample index)

(``"layout": "folder"`` writes ``DIR/shards/shard-000000/KEY.*`` instead.) Every shard
is written to a temporary name, fsynced and renamed, so it is complete or absent; a
rerun verifies the shards present against the checksums of the manifest and renders
only the missing ones.
"""

import builtins
import copy
import datetime
import glob as _glob
import hashlib
import inspect
import io
import json
import math
import numbers
import os
import sys
import tarfile
import tempfile
import threading
import time
import zlib
from collections import OrderedDict

import numpy as np

from ._errors import InvalidArgumentError, TurbError, TurbIOError, UnsupportedError
from .params import _DERIVED, _INPUTS

# The optics of the scene (issue 11) recorded with every sample, and the blur the plan chose.
_OPTICS_COLUMNS = ("r0", "d_over_r0", "isoplanatic_angle")

__all__ = ["generate", "open", "validate_config", "load_config", "DatasetConfigError",
           "params_of", "simulator_of", "PARAM_INPUTS", "OUTPUTS"]

PARAM_INPUTS = _INPUTS  # turb.Params keyword names, in the manifest under these names
# tilt (warp only) and blur (blur only, no warp): components of the distorted frame's
# realisation (dataset_camera.py)
OUTPUTS = ("clean", "distorted", "field", "tilt", "blur")
FORMATS = ("exr", "npy")
LAYOUTS = ("tar", "folder")
DISTRIBUTIONS = ("uniform", "loguniform", "choice")
# Simulator keywords the engine sets itself; every other keyword of Simulator.__init__
# (blur, wind, ... once they exist) may be given in "simulator_options".
_RESERVED_SIM = ("self", "params", "shape", "tolerance", "method", "seed", "device", "context",
                 "measure_error")
_MAX_SIDE = 16384

# Philox stream tags: one stream per (purpose, unit, key), so adding a distribution to
# the config never shifts the draws of another.
_STREAM_PARAM, _STREAM_IMAGE = 1, 2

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


class DatasetConfigError(InvalidArgumentError):
    """A dataset config is invalid; the message names the key and what it accepts."""


def _err(key, msg):
    return DatasetConfigError(f"dataset config: {key}: {msg}")


# ---------------------------------------------------------------------------------------
# config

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


def _expand_images(images):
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
    return out


def _sim_option_names():
    from .simulator import Simulator
    return [n for n in inspect.signature(Simulator.__init__).parameters if n not in _RESERVED_SIM]


def validate_config(config):
    """Check a config and return it normalised (defaults filled in, globs expanded).

    Every check runs before any device work: unknown keys, types and ranges, the image
    files, and the physics of the extreme values of every distribution (each is turned
    into a :class:`turb.Params` with the other inputs at the preset's values).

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
    raw = load_config(config)
    if not isinstance(raw, dict):
        raise DatasetConfigError(f"dataset config must be a JSON object, got {type(raw).__name__}")
    for k in raw:
        if k not in _DEFAULTS:
            raise _err(k, f"unknown key; valid keys are {sorted(_DEFAULTS)}")
    for k in _REQUIRED:
        if k not in raw:
            raise _err(k, "required key is missing")
    cfg = copy.deepcopy(_DEFAULTS)
    cfg.update(raw)

    cfg["images"] = _expand_images(cfg["images"])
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
    if cfg["samples_per_shard"] is None and "samples_per_shard" not in raw:
        cfg["samples_per_shard"] = _default_shard(cfg)
    cfg["samples_per_shard"] = _int_key(cfg, "samples_per_shard", 1)
    from .simulator import METHODS, WARP_METHODS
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
    from .params import PRESETS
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
    from . import dataset_camera
    cfg["simulator_options"] = dataset_camera.check_options(nopts, cfg, _err, _check_value, _is_dist, _support)

    # Physics at the extremes of every distribution, each with the others at one value.
    from .params import Params
    centre = {k: _support(v)[0] for k, v in norm.items() if k != "preset"}
    for k, v in norm.items():
        if k == "preset":
            continue
        for x in _support(v):
            try:
                pp = Params(**_base_inputs({"preset": pname, **centre, k: x}))
            except (ValueError, TypeError) as e:
                raise _err(f"scene.{k}", f"value {x:g} is invalid: {e}") from None
            # the plan's limits (libturb/src/plan/plan.c), checked here before any work
            if not pp.sigma_px <= 1e20:
                raise _err(f"scene.{k}", f"value {x:g} gives sigma_px = {pp.sigma_px:g} px: "
                                         f"must be <= 1e20 px")
            if not 0.01 <= pp.f_theta_d_px <= 1e12:
                raise _err(f"scene.{k}", f"value {x:g} gives f_theta_d_px = {pp.f_theta_d_px:g} px: "
                                         f"must be in [0.01, 1e12] px")
    return cfg


def _default_shard(cfg):
    """Whole scenes holding about 64 MiB of raw float32 outputs (at most 1000 samples):
    a task's encoded bytes stay well within a worker's memory at any size."""
    h, w = cfg["size"]
    fps = cfg["frames_per_scene"]
    per = 4 * h * w * (2 * cfg["channels"] + 2)
    n = max(1, min(1000, (64 << 20) // per))
    return fps * max(1, n // fps)


def _base_inputs(scene_values):
    """Params keywords from a preset and constant overrides (None where not given)."""
    from .params import preset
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


# ---------------------------------------------------------------------------------------
# pure functions of (seed, k)

def _uniform01(seed, stream, *key):
    """A double in [0, 1) from the first output of Philox keyed on (seed, stream, key).

    Built from the raw 64-bit output (53 high bits), not from Generator methods, so the
    value does not depend on numpy's sampling algorithms, only on Philox4x32-10 and
    SeedSequence, whose outputs numpy keeps fixed.
    """
    ss = np.random.SeedSequence(seed, spawn_key=(stream,) + tuple(int(k) for k in key))
    raw = int(np.random.Philox(ss).random_raw())
    return (raw >> 11) * (1.0 / 9007199254740992.0)


def _draw(v, seed, stream, *key):
    if isinstance(v, float):
        return v
    (kind, arg), = v.items()
    u = _uniform01(seed, stream, *key)
    if kind == "uniform":
        lo, hi = arg
        return min(hi, lo + (hi - lo) * u)
    if kind == "loguniform":
        lo, hi = arg
        return min(hi, math.exp(math.log(lo) + (math.log(hi) - math.log(lo)) * u))
    return arg[min(len(arg) - 1, int(u * len(arg)))]


def _name_key(name):
    return zlib.crc32(name.encode())


def scene_of(cfg, scene):
    """(Params keywords, simulator options) of scene ``scene``: pure in (seed, scene)."""
    seed = cfg["seed"]
    vals = {"preset": cfg["scene"]["preset"]}
    for k, v in cfg["scene"].items():
        if k != "preset":
            vals[k] = _draw(v, seed, _STREAM_PARAM, scene, _name_key(k))
    opts = {}
    for k, v in cfg["simulator_options"].items():
        opts[k] = _draw(v, seed, _STREAM_PARAM, scene, _name_key("sim." + k)) if _is_dist(v) else v
    from . import dataset_camera
    opts = dataset_camera.draw_options(opts, seed, scene, _draw, _name_key, _STREAM_PARAM)
    return _base_inputs(vals), opts


def image_choice(cfg, k):
    """(source, (u_y, u_x)) of sample k: which image and where to crop, pure in (seed, k)."""
    unit = k // cfg["frames_per_scene"] if cfg["image_per"] == "scene" else k
    n = len(cfg["images"])
    seed = cfg["seed"]
    i = 0 if n == 1 else min(n - 1, int(_uniform01(seed, _STREAM_IMAGE, unit, 0) * n))
    return cfg["images"][i], (_uniform01(seed, _STREAM_IMAGE, unit, 1), _uniform01(seed, _STREAM_IMAGE, unit, 2))


def _resize(a, h, w):
    from PIL import Image
    if a.shape[:2] == (h, w):
        return a
    chans = [np.asarray(Image.fromarray(np.ascontiguousarray(a[..., c])).resize(
        (w, h), Image.Resampling.LANCZOS), dtype=np.float32) for c in range(a.shape[2])]
    return np.stack(chans, axis=2)


def _fit(a, cfg, u):
    """Crop/resize float32 (H, W, C) to the config's size; returns (image, box)."""
    h, w = cfg["size"]
    H, W = a.shape[:2]
    if cfg["fit"] == "crop" and H >= h and W >= w:
        y0 = min(H - h, int(u[0] * (H - h + 1)))
        x0 = min(W - w, int(u[1] * (W - w + 1)))
        out, box = a[y0:y0 + h, x0:x0 + w], (y0, x0, h, w)
    else:  # the largest centred window of the target aspect, resized
        s = min(H / h, W / w)
        ch, cw = max(1, min(H, round(h * s))), max(1, min(W, round(w * s)))
        y0, x0 = (H - ch) // 2, (W - cw) // 2
        out, box = _resize(a[y0:y0 + ch, x0:x0 + cw], h, w), (y0, x0, ch, cw)
    c = out.shape[2]
    if cfg["channels"] == 3:
        out = np.repeat(out, 3, axis=2) if c == 1 else out[..., :3]
    else:
        out = out[..., :1] if c == 1 else (out[..., :3] @ np.array([0.2126, 0.7152, 0.0722], np.float32))[..., None]
    out = np.ascontiguousarray(out, dtype=np.float32)
    return out, box


def _load_source(src, cfg):
    from .chart import test_chart
    from .imageio import read_image
    if src == "chart":
        h, w = cfg["size"]
        return test_chart(max(h, 64), max(w, 64))
    return read_image(src)


# ---------------------------------------------------------------------------------------
# worker side: context, plan and image caches live in the worker process

_STATE = {}  # per process: one OpenCL context per worker process, shared by its tasks
_PLAN_CACHE_SIZE = 4
_IMAGE_CACHE_SIZE = 16


def _state():
    st = _STATE.get("st")
    if st is None:
        st = _STATE["st"] = {"ctx": None, "plans": OrderedDict(), "images": OrderedDict(), "errors": {}, "errors_measured": 0,
                          "plans_built": 0, "tmp": tempfile.mkdtemp(prefix="turb-dataset-")}
    return st


def _worker_device():
    """Worker i uses OpenCL device i (mod the count): i is a LocalCluster worker's name,
    or the -i that ``dask worker --nworkers N --name NAME`` appends. Otherwise, or with
    $TURB_DEVICE set, the default device."""
    if os.environ.get("TURB_DEVICE"):
        return None
    try:
        from distributed import get_worker
        name = get_worker().name
    except (ImportError, ValueError, AttributeError):
        return None
    import re
    m = re.fullmatch(r"(?:.*-)?(\d+)", str(name))
    if m is None:
        return None
    from .device import devices
    devs = devices()
    if len(devs) <= 1:
        return None
    return devs[int(m.group(1)) % len(devs)].split()[0]


def _context():
    st = _state()
    if st["ctx"] is None:
        from .device import Context
        st["ctx"] = Context(_worker_device())
    return st["ctx"]


def _plan_key(inputs, cfg, opts):
    return (tuple(sorted(inputs.items(), key=lambda kv: kv[0])), tuple(cfg["size"]), cfg["method"],
            cfg["tolerance"], json.dumps(opts, sort_keys=True))


def _plan(inputs, cfg, opts):
    """The Simulator of a scene, from this worker's cache (LRU of _PLAN_CACHE_SIZE).

    Returns (sim, built, covariance_error, variance_error). The realised error is in
    units of sigma^2 and depends only on what shapes the field (f theta_D, rho, size,
    method, tolerance, options), not on sigma: a scene whose shape was measured before
    (a Cn^2 draw at the same geometry) gets a plan without the error measurement,
    about 60 % of a plan's cost, and the measured value of that shape. The field is the
    same bit for bit (measure_error only adds the measurement); tests check both.
    """
    from .params import Params
    from .simulator import Simulator
    st = _state()
    key = _plan_key(inputs, cfg, opts)
    plans = st["plans"]
    if key in plans:
        plans.move_to_end(key)
        return plans[key] + (False,)
    p = Params(**inputs)
    shape_key = (p.f_theta_d_px, p.rho) + key[1:]
    known = st["errors"].get(shape_key)
    sim = Simulator(p, tuple(cfg["size"]), tolerance=cfg["tolerance"], method=cfg["method"],
                    seed=cfg["seed"], context=_context(), measure_error=known is None, **opts)
    if known is None:
        known = (float(sim.covariance_error), float(sim.variance_error))
        # Without a measurement a plan cannot step to a finer tier; a geometry whose first
        # plan stepped is therefore measured every time (never cached), so every plan
        # equals the Simulator a user builds from the manifest.
        if sim.info.get("tier", 0) == _nominal_tier(cfg["tolerance"]) or cfg["method"] != "exact":
            st["errors"][shape_key] = known
        st["errors_measured"] += 1
        if len(st["errors"]) > 10000:
            st["errors"].pop(next(iter(st["errors"])))
    plans[key] = (sim,) + known
    st["plans_built"] += 1
    while len(plans) > _PLAN_CACHE_SIZE:
        plans.popitem(last=False)[1][0].close()
    return plans[key] + (True,)


def _image(src, cfg, u):
    st = _state()
    imgs = st["images"]
    if src not in imgs:
        imgs[src] = _load_source(src, cfg)
        while len(imgs) > _IMAGE_CACHE_SIZE:
            imgs.popitem(last=False)
    imgs.move_to_end(src)
    return _fit(imgs[src], cfg, u)


def _encode(a, fmt, kind, compression="zip"):
    if fmt == "npy":
        b = io.BytesIO()
        np.save(b, np.ascontiguousarray(a, dtype=np.float32), allow_pickle=False)
        return b.getvalue()
    from .exr import write_exr
    path = os.path.join(_state()["tmp"], f"enc-{threading.get_ident()}.exr")
    write_exr(path, a, channels=("dx", "dy") if kind == "field" else None, compression=compression)
    try:
        with builtins.open(path, "rb") as fh:
            return fh.read()
    finally:
        os.unlink(path)


def _decode(data, ext):
    if ext.endswith("npy"):
        return np.load(io.BytesIO(data), allow_pickle=False)
    return decode_exr(data)


def wds_decoder(key, data):
    """A WebDataset decoder for the shards' .exr and .npy members (float32 H x W x C);
    other members go to webdataset's own decoders (``.json`` becomes a dict).

    Examples
    --------
    >>> ds = wds.WebDataset(urls).decode(turb.dataset.wds_decoder).to_tuple("distorted.exr", "json")
    """
    if key.endswith(".exr") or key == "exr":
        return decode_exr(data)
    if key.endswith(".npy") or key == "npy":
        return np.load(io.BytesIO(data), allow_pickle=False)
    return None


def decode_exr(data):
    """float32 (H, W, C) array of an EXR file's bytes (a WebDataset decoder helper)."""
    from .exr import read_exr
    fd, path = tempfile.mkstemp(suffix=".exr")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        return read_exr(path)[0]
    finally:
        os.unlink(path)


def shard_name(cfg, j):
    return f"shard-{j:06d}" + (".tar" if cfg["layout"] == "tar" else "")


def _shard_range(cfg, j):
    n, sps = cfg["samples"], cfg["samples_per_shard"]
    return j * sps, min(n, (j + 1) * sps)


def num_shards(cfg):
    return -(-cfg["samples"] // cfg["samples_per_shard"])


def render_shard(cfg, j):
    """Render, encode and describe the samples of shard ``j`` (runs on a worker).

    Returns
    -------
    dict
        ``rows`` (manifest rows), ``members`` (list of (name, bytes)) and ``timing``
        (seconds in plan creation, frames, encoding).
    """
    from .params import Params
    lo, hi = _shard_range(cfg, j)
    fmt = cfg["format"]
    rows, members = [], []
    t_plan = t_frame = t_enc = 0.0
    built = 0
    measured0 = _state()["errors_measured"]
    for k in range(lo, hi):
        scene = k // cfg["frames_per_scene"]
        inputs, opts = scene_of(cfg, scene)
        t0 = time.perf_counter()
        sim, cov_err, var_err, new = _plan(inputs, cfg, opts)
        t1 = time.perf_counter()
        built += new
        src, u = image_choice(cfg, k)
        clean, box = _image(src, cfg, u)
        field = sim.field(k)
        # the Simulator's own frame: warp and, when the plan blurs, the blur (simulator_of(meta)
        # .render(clean, index) reproduces it)
        distorted = sim.render(clean, k, method=cfg["warp"])
        from . import dataset_camera
        components = dataset_camera.render_components(sim, clean, k, cfg["warp"], cfg["outputs"])
        t2 = time.perf_counter()
        key = f"{k:09d}"
        data = {"clean": clean, "distorted": distorted, "field": field, **components}
        enc = {o: _encode(data[o], fmt, o, cfg["compression"]) for o in cfg["outputs"]}
        t3 = time.perf_counter()
        p = Params(**inputs)
        row = {"index": k, "scene": scene, "key": key, "shard": shard_name(cfg, j), "seed": cfg["seed"]}
        row.update({n: inputs[n] for n in PARAM_INPUTS})
        row.update({n: float(getattr(p, n)) for n in _DERIVED})
        row.update({n: float(getattr(p, n)) for n in _OPTICS_COLUMNS})
        row["blur"] = sim.blur
        row.update(dataset_camera.manifest_columns(opts))
        row.update({"method": cfg["method"], "tolerance": cfg["tolerance"], "warp": cfg["warp"],
                    "simulator_options": json.dumps(opts, sort_keys=True),
                    "covariance_error": cov_err, "variance_error": var_err,
                    "device": sim.context.device_name, "source": src, "source_box": list(box),
                    "image_height": cfg["size"][0], "image_width": cfg["size"][1],
                    "channels": int(clean.shape[2])})
        for o in OUTPUTS:
            row[f"file_{o}"] = f"{key}.{o}.{fmt}" if o in enc else None
        meta = json.dumps(row, sort_keys=True).encode()
        row["file_json"] = f"{key}.json"
        for o in OUTPUTS:
            row[f"sha256_{o}"] = hashlib.sha256(enc[o]).hexdigest() if o in enc else None
        row["sha256_json"] = hashlib.sha256(meta).hexdigest()
        for o in OUTPUTS:
            if o in enc:
                members.append((row[f"file_{o}"], enc[o]))
        members.append((row["file_json"], meta))
        rows.append(row)
        t_plan += t1 - t0
        t_frame += t2 - t1
        t_enc += t3 - t2
    return {"shard": j, "rows": rows, "members": members,
            "timing": {"plan": t_plan, "frame": t_frame, "encode": t_enc, "plans_built": built,
                       "errors_measured": _state()["errors_measured"] - measured0}}


# ---------------------------------------------------------------------------------------
# client side: atomic writes, manifest, resume

def _fsync_dir(d):
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _io_error(what, path, e):
    hint = " (disk full?)" if getattr(e, "errno", None) == 28 else ""
    return TurbIOError(f"dataset: cannot write {what} {path!r}: {e.strerror or e}{hint}")


def _tmp_name(path):
    d, b = os.path.split(path)
    return os.path.join(d, f".{b}.{os.getpid()}.{threading.get_ident()}.tmp")


def _atomic_write_bytes(path, data, what):
    tmp = _tmp_name(path)
    try:
        with builtins.open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        _fsync_dir(os.path.dirname(path))
    except OSError as e:
        _remove(tmp)
        raise _io_error(what, path, e) from None
    except BaseException:
        _remove(tmp)
        raise


def _remove(p):
    import shutil
    try:
        if os.path.isdir(p) and not os.path.islink(p):
            shutil.rmtree(p)
        else:
            os.unlink(p)
    except FileNotFoundError:
        pass


def _write_shard(path, members, layout):
    """Write a shard complete or not at all: temporary name, fsync, rename."""
    tmp = _tmp_name(path)
    try:
        if layout == "tar":
            with builtins.open(tmp, "wb") as fh:
                with tarfile.open(fileobj=fh, mode="w", format=tarfile.USTAR_FORMAT) as tf:
                    for name, data in members:
                        ti = tarfile.TarInfo(name)  # fixed metadata: same bytes on every run
                        ti.size, ti.mtime, ti.mode, ti.uid, ti.gid = len(data), 0, 0o644, 0, 0
                        ti.uname = ti.gname = ""
                        tf.addfile(ti, io.BytesIO(data))
                fh.flush()
                os.fsync(fh.fileno())
        else:
            os.mkdir(tmp)
            for name, data in members:
                with builtins.open(os.path.join(tmp, name), "wb") as fh:
                    fh.write(data)
                    fh.flush()
                    os.fsync(fh.fileno())
            _fsync_dir(tmp)
        if layout == "folder" and os.path.isdir(path):
            _remove(path)  # a corrupt shard being replaced
        os.replace(tmp, path)
        _fsync_dir(os.path.dirname(path))
    except OSError as e:
        _remove(tmp)
        raise _io_error("shard", path, e) from None
    except BaseException:
        _remove(tmp)
        raise


def _read_members(path, layout):
    """{name: bytes} of a shard, or None if it is missing or unreadable."""
    try:
        if layout == "tar":
            out = {}
            with tarfile.open(path, "r:") as tf:
                for ti in tf:
                    if ti.isfile():
                        out[ti.name] = tf.extractfile(ti).read()
            return out
        return {n: builtins.open(os.path.join(path, n), "rb").read() for n in sorted(os.listdir(path))}
    except (OSError, tarfile.TarError):
        return None


def _shard_ok(path, rows, layout):
    """True if the shard holds exactly the files of its manifest rows, checksums matching."""
    if not os.path.exists(path):
        return False
    got = _read_members(path, layout)
    if got is None:
        return False
    want = {}
    for r in rows:
        for o in OUTPUTS + ("json",):
            if r.get(f"file_{o}"):
                want[r[f"file_{o}"]] = r[f"sha256_{o}"]
    if set(got) != set(want):
        return False
    return all(hashlib.sha256(got[n]).hexdigest() == h for n, h in want.items())


_SCHEMA_CACHE = {}


def _nominal_tier(tolerance):
    """The calibrated tier the two-scale planner starts from (two_scale.c's TIERS)."""
    for t in (3e-3, 1e-3, 3e-4, 1e-4, 5e-5):
        if t <= tolerance:
            return t
    return 5e-5


def _schema():
    import pyarrow as pa
    if "s" in _SCHEMA_CACHE:
        return _SCHEMA_CACHE["s"]
    f64, i64, s = pa.float64(), pa.int64(), pa.string()
    fields = [("index", i64), ("scene", i64), ("key", s), ("shard", s), ("seed", i64)]
    fields += [(n, f64) for n in PARAM_INPUTS]
    fields += [(n, f64) for n in _DERIVED]
    fields += [(n, f64) for n in _OPTICS_COLUMNS] + [("blur", s)]
    fields += [("sensor", s), ("wavelengths", pa.list_(f64))]
    fields += [("method", s), ("tolerance", f64), ("warp", s), ("simulator_options", s),
               ("covariance_error", f64), ("variance_error", f64), ("device", s), ("source", s),
               ("source_box", pa.list_(i64)), ("image_height", i64), ("image_width", i64),
               ("channels", i64)]
    fields += [(f"file_{o}", s) for o in OUTPUTS + ("json",)]
    fields += [(f"sha256_{o}", s) for o in OUTPUTS + ("json",)]
    _SCHEMA_CACHE["s"] = pa.schema(fields)
    return _SCHEMA_CACHE["s"]


def _write_parquet(path, rows, what):
    import pyarrow as pa
    import pyarrow.parquet as pq
    table = pa.Table.from_pylist(rows, schema=_schema())
    buf = pa.BufferOutputStream()
    pq.write_table(table, buf)
    _atomic_write_bytes(path, buf.getvalue().to_pybytes(), what)


def _read_parquet(path):
    import pyarrow.parquet as pq
    try:
        return pq.read_table(path).to_pylist()
    except Exception:  # a corrupt or foreign file: treat as absent, the shards get redone
        return None


def _versions():
    import platform
    v = {"python": platform.python_version()}
    from . import __version__
    v["turb"] = __version__
    for m in ("numpy", "dask", "distributed", "pyarrow", "PIL", "webdataset"):
        try:
            v[m] = __import__(m).__version__
        except (ImportError, AttributeError):
            pass
    return v


def _config_digest(cfg):
    return hashlib.sha256(json.dumps(cfg, sort_keys=True).encode()).hexdigest()


def _check_out_dir(d):
    try:
        os.makedirs(os.path.join(d, "shards"), exist_ok=True)
        os.makedirs(os.path.join(d, ".parts"), exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".turb-probe-", dir=d)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise TurbIOError(f"dataset: output folder {d!r} cannot be created or written: "
                          f"{e.strerror or e}") from None


class _Progress:
    """A one-line progress bar on stderr: samples, samples/s, ETA."""

    def __init__(self, total, done=0, stream=None, enabled=True):
        self.total, self.done0, self.done = total, done, done
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.t0 = time.perf_counter()

    def update(self, n):
        self.done += n
        if not self.enabled:
            return
        el = time.perf_counter() - self.t0
        rate = (self.done - self.done0) / el if el > 0 else 0.0
        left = self.total - self.done
        eta = f"{left / rate:.0f} s" if rate > 0 else "?"
        m = int(30 * self.done / max(1, self.total))
        self.stream.write(f"\r[{'#' * m}{'.' * (30 - m)}] {self.done}/{self.total} samples, "
                          f"{rate:.2f} samples/s, ETA {eta}   ")
        self.stream.flush()

    def close(self):
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def default_workers():
    """One worker per OpenCL device (PoCL already uses every core of a CPU device)."""
    try:
        from .device import devices
        return max(1, len(devices()))
    except Exception:
        return 1


def _start_cluster(workers):
    """A LocalCluster of `workers` processes with one thread each (spawned with this
    interpreter, so they import the same turb); its dashboard on a free port."""
    import logging

    import dask
    from distributed import Client, LocalCluster
    # spawn, whatever the user's dask config says: this process may hold an OpenCL
    # context already (devices() above), which a forked child must not inherit
    with dask.config.set({"distributed.worker.multiprocessing-method": "spawn"}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.ERROR)
    return cluster, Client(cluster)


def _dashboard(client, own):
    """The dashboard link, if the scheduler serves one (a local one needs bokeh)."""
    try:
        if own:
            import bokeh  # noqa: F401  (without it the page only asks to install bokeh)
        if "dashboard" in client.scheduler_info().get("services", {}):
            return client.dashboard_link
    except Exception:
        pass
    return None


def generate(config, out, client=None, *, workers=None, scheduler=None, progress=True,
             on_shard=None, log=None):
    """Generate (or complete) a dataset in folder ``out``.

    Parameters
    ----------
    config : dict or str or os.PathLike
        The config (see docs/dataset.md), or a .json / .toml file.
    out : str or os.PathLike
        Output folder; created if needed. A folder holding part of the same dataset is
        completed (shards that verify against their checksums are kept).
    client : distributed.Client, optional
        Run on this client's cluster. Default: ``scheduler`` if given, else a
        LocalCluster of ``workers`` processes with one thread each.
    workers : int, optional
        Worker processes of the LocalCluster (default: one per OpenCL device);
        0 runs in this process with no Dask at all.
    scheduler : str, optional
        Address of a running Dask scheduler to join (``tcp://host:8786``).
    progress : bool, optional
        Progress bar on stderr.
    on_shard : callable, optional
        Called as ``on_shard(j, client)`` after shard ``j`` is written (tests, monitoring).
    log : callable, optional
        Receives status lines (default: print to stderr when ``progress``).

    Returns
    -------
    dict
        ``samples``, ``shards``, ``written``, ``skipped``, ``bytes`` (written this run),
        ``seconds``, ``dashboard`` and the summed ``timing`` (plan, frame, encode, write
        seconds; plans built, errors measured).

    Raises
    ------
    DatasetConfigError
        Bad config (before any work).
    turb.TurbIOError
        The folder cannot be written (before any work), or a write failed (no partial
        file is left).
    """
    t_start = time.perf_counter()
    cfg = validate_config(config)
    if workers is not None and (not _is_int(workers) or workers < 0):
        raise InvalidArgumentError(f"workers = {workers!r}: must be an integer >= 0")
    if sum(x is not None for x in (client, scheduler)) > 1:
        raise InvalidArgumentError("give client or scheduler, not both")
    if log is None:
        def log(msg):
            if progress:
                print(msg, file=sys.stderr, flush=True)
    _require("pyarrow")
    if not (workers == 0 and client is None and scheduler is None):
        _require("distributed")
    out = os.path.abspath(os.fspath(out))
    _check_out_dir(out)
    lock = _lock(out)
    try:
        return _generate(cfg, out, client, workers, scheduler, progress, on_shard, log, t_start)
    finally:
        lock.close()


def _require(module):
    import importlib
    try:
        importlib.import_module(module)
    except ImportError:
        raise UnsupportedError(f"dataset: needs the Python package {module!r} "
                               f"(pip install 'turb[dataset]': dask, distributed, pyarrow)") from None


def _lock(out):
    """An exclusive lock on DIR/.lock: two runs into one folder would remove each
    other's temporary files."""
    import fcntl
    path = os.path.join(out, ".lock")
    try:
        fh = builtins.open(path, "a")
    except OSError as e:
        raise _io_error("lock file", path, e) from None
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise TurbIOError(f"dataset: another turb dataset run is writing {out!r}") from None
    return fh


def _generate(cfg, out, client, workers, scheduler, progress, on_shard, log, t_start):
    digest = _config_digest(cfg)
    meta_path = os.path.join(out, "dataset.json")
    old = {}
    if os.path.exists(meta_path):
        try:
            with builtins.open(meta_path, encoding="utf-8") as fh:
                old = json.load(fh)
        except (OSError, ValueError):
            old = {}
        if old.get("config_sha256") not in (None, digest):
            raise DatasetConfigError(f"dataset: {out!r} holds a dataset of another config "
                                     f"(config_sha256 {old.get('config_sha256')}); use a new folder")
    info = {"config": cfg, "config_sha256": digest, "versions": _versions(),
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "created": None,
            "samples": cfg["samples"], "shards": num_shards(cfg), "complete": False}
    info["created"] = old.get("created") or info["date"]  # "date": this run's start
    _atomic_write_bytes(meta_path, json.dumps(info, indent=1).encode(), "dataset.json")

    # What is there already: rows from the manifest and the per-shard parts.
    nsh = num_shards(cfg)
    known = {}
    man = os.path.join(out, "manifest.parquet")
    parts = os.path.join(out, ".parts")
    for r in (_read_parquet(man) or []) if os.path.exists(man) else []:
        known.setdefault(r["shard"], []).append(r)
    for f in sorted(os.listdir(parts)):
        if f.endswith(".parquet") and not f.startswith("."):
            rows = _read_parquet(os.path.join(parts, f))
            if rows:
                known[rows[0]["shard"]] = rows
    for sub in (out, parts, os.path.join(out, "shards")):
        for f in os.listdir(sub):
            if f.startswith(".") and f.endswith(".tmp"):  # left by a killed run
                _remove(os.path.join(sub, f))
    done_rows, todo = {}, []
    for j in range(nsh):
        name = shard_name(cfg, j)
        lo, hi = _shard_range(cfg, j)
        rows = sorted(known.get(name, []), key=lambda r: r["index"])
        if ([r["index"] for r in rows] == list(range(lo, hi))
                and _shard_ok(os.path.join(out, "shards", name), rows, cfg["layout"])):
            done_rows[j] = rows
        else:
            todo.append(j)
    skipped = len(done_rows)
    if skipped:
        log(f"turb dataset: {skipped} of {nsh} shards already complete (checksums verified), skipped")

    timing = {"plan": 0.0, "frame": 0.0, "encode": 0.0, "write": 0.0, "plans_built": 0, "errors_measured": 0,
              "bytes": 0}
    bar = _Progress(cfg["samples"], sum(len(r) for r in done_rows.values()), enabled=progress)
    bar.update(0)

    def finish_shard(res):
        j = res["shard"]
        t0 = time.perf_counter()
        # The checksums first: a shard on disk can then always be verified (interrupted
        # between the two, the rerun finds a part without its shard and renders it).
        _write_parquet(os.path.join(parts, shard_name(cfg, j).split(".")[0] + ".parquet"),
                       res["rows"], "manifest part")
        _write_shard(os.path.join(out, "shards", shard_name(cfg, j)), res["members"], cfg["layout"])
        timing["write"] += time.perf_counter() - t0
        timing["bytes"] += sum(len(b) for _, b in res["members"])
        for k in ("plan", "frame", "encode", "plans_built", "errors_measured"):
            timing[k] += res["timing"][k]
        done_rows[j] = res["rows"]
        bar.update(len(res["rows"]))

    own = None
    dashboard = None
    try:
        if todo and workers == 0 and client is None and scheduler is None:
            for j in todo:
                finish_shard(render_shard(cfg, j))
                if on_shard:
                    on_shard(j, None)
        elif todo:
            if client is None:
                if scheduler is not None:
                    from distributed import Client
                    client = own = Client(scheduler)
                else:
                    n = default_workers() if workers is None else workers
                    cluster, client = _start_cluster(n)
                    own = (cluster, client)
            dashboard = _dashboard(client, own is not None and scheduler is None)
            if dashboard:
                log(f"turb dataset: Dask dashboard at {dashboard}")
            from distributed import as_completed
            import uuid
            tag = f"{digest[:12]}-{uuid.uuid4().hex[:8]}"  # this run's tasks, never another's
            futs = [client.submit(render_shard, cfg, j, key=f"turb-dataset-{tag}-{j}", pure=False,
                                  priority=-j) for j in todo]
            from distributed import KilledWorker
            try:
                for fut in as_completed(futs):
                    try:
                        res = fut.result()
                    except KilledWorker as e:
                        raise TurbError(f"dataset: the workers rendering {fut.key} died repeatedly "
                                        f"(out of memory? see the worker logs): {e}") from None
                    fut.release()
                    finish_shard(res)
                    if on_shard:
                        on_shard(res["shard"], client)
            except BaseException:
                client.cancel(futs)
                raise
    finally:
        bar.close()
        if own is not None:
            if isinstance(own, tuple):
                own[1].close()
                own[0].close()
            else:
                own.close()

    rows = [r for j in range(nsh) for r in done_rows[j]]
    _write_parquet(man, rows, "manifest")
    _remove(parts)
    info["complete"] = True
    _atomic_write_bytes(meta_path, json.dumps(info, indent=1).encode(), "dataset.json")
    return {"samples": len(rows), "shards": nsh, "written": nsh - skipped, "skipped": skipped,
            "bytes": timing.pop("bytes"), "seconds": time.perf_counter() - t_start,
            "dashboard": dashboard, "timing": timing}


# ---------------------------------------------------------------------------------------
# reading

def params_of(meta):
    """turb.Params of a manifest row: ``turb.Params(**{k: meta[k] for k in PARAM_INPUTS})``."""
    from .params import Params
    return Params(**{k: meta[k] for k in PARAM_INPUTS})


def simulator_of(meta, context=None):
    """The turb.Simulator that rendered a manifest row (``.render(clean, meta["index"],
    method=meta["warp"])`` gives its ``distorted`` bit for bit)."""
    from .simulator import Simulator
    return Simulator(params_of(meta), (meta["image_height"], meta["image_width"]), seed=meta["seed"],
                     tolerance=meta["tolerance"], method=meta["method"], context=context,
                     **json.loads(meta["simulator_options"]))


class Dataset:
    """A generated dataset: ``len()``, iteration over samples, ``manifest`` rows.

    Each sample is a dict with ``meta`` (the manifest row) and ``clean``, ``distorted``,
    ``field`` (float32 H x W x C) for the outputs the dataset holds.
    """

    def __init__(self, path):
        self.path = os.path.abspath(os.fspath(path))
        man = os.path.join(self.path, "manifest.parquet")
        meta = os.path.join(self.path, "dataset.json")
        if not os.path.isfile(man) or not os.path.isfile(meta):
            raise TurbIOError(f"dataset {self.path!r}: no manifest.parquet / dataset.json "
                              f"(not a dataset, or not complete: rerun turb dataset to finish it)")
        with builtins.open(meta, encoding="utf-8") as fh:
            self.info = json.load(fh)
        rows = _read_parquet(man)
        if rows is None:
            raise TurbIOError(f"dataset {self.path!r}: manifest.parquet is unreadable")
        self.manifest = sorted(rows, key=lambda r: r["index"])
        self.layout = self.info["config"]["layout"]

    def __len__(self):
        return len(self.manifest)

    def __iter__(self):
        by_shard = OrderedDict()
        for r in self.manifest:
            by_shard.setdefault(r["shard"], []).append(r)
        for shard, rows in by_shard.items():
            members = _read_members(os.path.join(self.path, "shards", shard), self.layout)
            if members is None:
                raise TurbIOError(f"dataset {self.path!r}: shard {shard} is missing or unreadable")
            for r in rows:
                s = {"meta": r}
                for o in OUTPUTS:
                    if r[f"file_{o}"]:
                        s[o] = _decode(members[r[f"file_{o}"]], r[f"file_{o}"])
                yield s


def open(path):  # noqa: A001  (turb.dataset.open mirrors the usual reader name)
    """Open a generated dataset folder for reading; iterate it for the samples.

    Returns
    -------
    Dataset
    """
    return Dataset(path)
