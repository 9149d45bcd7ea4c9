"""The worker side: one OpenCL context per worker process, its plan and image caches, and
the rendering of one shard."""

import builtins
import hashlib
import io
import json
import os
import tempfile
import time
from collections import OrderedDict

import numpy as np

from ..params import _DERIVED
from . import camera, clip, psf
from .checks import rytov_variance
from .config import _OPTICS_COLUMNS, OUTPUTS, PARAM_INPUTS
from .sampling import _fit, _load_source, image_choice, scene_of
from .shards import _shard_range, shard_name

_STATE = {}  # per process: one OpenCL context per worker process, shared by its tasks
_PLAN_CACHE_SIZE = 4
_IMAGE_CACHE_SIZE = 16


def _state():
    st = _STATE.get("st")
    if st is None:
        st = _STATE["st"] = {"ctx": None, "plans": OrderedDict(), "images": OrderedDict(), "errors": {},
                             "errors_measured": 0, "plans_built": 0}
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
    from ..device import devices
    devs = devices()
    if len(devs) <= 1:
        return None
    return devs[int(m.group(1)) % len(devs)].split()[0]


def _context():
    st = _state()
    if st["ctx"] is None:
        from ..device import Context
        st["ctx"] = Context(_worker_device())
    return st["ctx"]


def _plan_key(inputs, cfg, opts):
    return (tuple(sorted(inputs.items(), key=lambda kv: kv[0])), tuple(cfg["size"]), cfg["method"],
            cfg["tolerance"], json.dumps(opts, sort_keys=True))


def _nominal_tier(tolerance):
    """The calibrated tier the two-scale planner starts from (two_scale.c's TIERS)."""
    for t in (3e-3, 1e-3, 3e-4, 1e-4, 5e-5):
        if t <= tolerance:
            return t
    return 5e-5


def _plan(inputs, cfg, opts, depth=None):
    """The Simulator of a scene, from this worker's cache (LRU of _PLAN_CACHE_SIZE).

    ``depth``: (key, range map) of a per-image depth file (dataset/depth.py), part of the
    cache key. Returns (sim, built, covariance_error, variance_error). The realised error is in
    units of sigma^2 and depends only on what shapes the field (f theta_D, rho, size,
    method, tolerance, options), not on sigma: a scene whose shape was measured before
    (a Cn^2 draw at the same geometry) gets a plan without the error measurement,
    about 60 % of a plan's cost, and the measured value of that shape. The field is the
    same bit for bit (measure_error only adds the measurement); tests check both.
    """
    from ..params import Params
    from ..simulator import Simulator
    st = _state()
    key = _plan_key(inputs, cfg, opts) + (() if depth is None else (depth[0],))
    plans = st["plans"]
    if key in plans:
        plans.move_to_end(key)
        return plans[key] + (False,)
    p = Params(**inputs)
    shape_key = (p.f_theta_d_px, p.rho) + key[1:]
    known = st["errors"].get(shape_key)
    if depth is not None:  # a per-image depth file's map (dataset/depth.py)
        opts = dict(opts, depth=depth[1])
    elif isinstance(opts.get("depth"), dict):  # a depth model (dataset/depth.py) -> its range map
        from .depth import depth_array
        opts = dict(opts, depth=depth_array(opts["depth"], p, cfg["size"]))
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
    from ..io.exr import write_exr
    # a folder of its own for each encode, removed when done: a folder kept per process
    # was left behind (empty) by every run, since worker processes end without cleanup
    with tempfile.TemporaryDirectory(prefix="turb-dataset-") as d:
        path = os.path.join(d, "enc.exr")
        write_exr(path, a, channels=("dx", "dy") if kind == "field" else None, compression=compression)
        with builtins.open(path, "rb") as fh:
            return fh.read()


def render_shard(cfg, j):
    """Render, encode and describe the samples of shard ``j`` (runs on a worker).

    Returns
    -------
    dict
        ``rows`` (manifest rows), ``members`` (list of (name, bytes)) and ``timing``
        (seconds in plan creation, frames, encoding).
    """
    from ..params import Params
    lo, hi = _shard_range(cfg, j)
    fmt = cfg["format"]
    rows, members = [], []
    t_plan = t_frame = t_enc = 0.0
    built = 0
    measured0 = _state()["errors_measured"]
    for k in range(lo, hi):
        scene = k // cfg["frames_per_scene"]
        inputs, opts = scene_of(cfg, scene)
        t_img = time.perf_counter()  # the image first: a per-image depth file keys the plan
        src, u = image_choice(cfg, k)
        clean, box = _image(src, cfg, u)
        t_frame += time.perf_counter() - t_img  # counted with the frame, as before
        depth, depth_cols = None, {}
        if isinstance(opts.get("depth"), dict) and opts["depth"]["model"] == "files":
            from .depth import sample_depth
            dmap, depth_cols = sample_depth(opts["depth"], src, box, cfg["size"])
            depth = ((depth_cols["depth_file"], depth_cols["depth_sha256"], tuple(box)), dmap)
        t0 = time.perf_counter()
        sim, cov_err, var_err, new = _plan(inputs, cfg, opts, depth)
        t1 = time.perf_counter()
        built += new
        if opts.get("depth") is not None:  # the manifest's depth columns (dataset/depth.py)
            depth_cols = {"depth_file": None, "depth_sha256": None, "depth_scale": None, **depth_cols,
                          "depth_planes": [float(r) for r in sim.planes]}
        key = f"{k:09d}"
        if cfg.get("clip") is None:
            field = sim.field(k)
            # the Simulator's own frame: warp and, when the plan blurs, the blur (simulator_of(meta)
            # .render(clean, index) reproduces it)
            distorted = sim.render(clean, k, method=cfg["warp"])
            components = camera.render_components(sim, clean, k, cfg["warp"], cfg["outputs"])
            if "psf_width" in cfg["outputs"]:
                components["psf_width"] = psf.psf_width(sim, k, clean.shape[:2])
            t2 = time.perf_counter()
            data = {"clean": clean, "distorted": distorted, "field": field, **components}
            enc = {o: _encode(data[o], fmt, o, cfg["compression"]) for o in cfg["outputs"]}
            frames, clip_cols = [], {}
            w = components.get("psf_width")
            psf_rms = None if w is None else float(np.mean(w, dtype=np.float64))
        else:  # a clip: frames t0 .. t0 + N - 1, rendered and encoded as a stream (clip.py)
            frames, clip_cols = clip.render_clip(sim, clean, k, cfg, _encode)
            psf_rms = clip_cols.pop("psf_rms_px")
            t2 = time.perf_counter()  # the clip's frames overlap their encoding: counted as frames
            enc = {"clean": _encode(clean, fmt, "clean", cfg["compression"])} if "clean" in cfg["outputs"] else {}
            clip_cols.update(clip.clip_columns(cfg, k, opts, sim))
        t3 = time.perf_counter()
        p = Params(**inputs)
        row = {"index": k, "scene": scene, "key": key, "shard": shard_name(cfg, j), "seed": cfg["seed"]}
        row.update({n: inputs[n] for n in PARAM_INPUTS})
        row.update({n: float(getattr(p, n)) for n in _DERIVED})
        row.update({n: float(getattr(p, n)) for n in _OPTICS_COLUMNS})
        row["blur"] = sim.blur
        row["psf_rms_px"] = psf_rms  # mean of psf_width over the image (and a clip's frames); None without it
        row["rytov_variance"] = rytov_variance(p)
        # the source window's pixels per sample pixel: > 1 upscaled (Lanczos, clipped to the
        # window's range: sampling._resize), 1 with "resample": "none"
        row["resample"] = "none" if (box[2], box[3]) == tuple(cfg["size"]) else "lanczos_clipped"
        row["resample_scale"] = float(max(cfg["size"][0] / box[2], cfg["size"][1] / box[3]))
        row.update(camera.manifest_columns(opts))
        row.update({"method": cfg["method"], "tolerance": cfg["tolerance"], "warp": cfg["warp"],
                    "simulator_options": json.dumps(opts, sort_keys=True),
                    "covariance_error": cov_err, "variance_error": var_err,
                    "device": sim.context.device_name, "source": src, "source_box": list(box),
                    "image_height": cfg["size"][0], "image_width": cfg["size"][1],
                    "channels": int(clean.shape[2])})
        for o in OUTPUTS:
            row[f"file_{o}"] = f"{key}.{o}.{fmt}" if o in enc else None
        row.update(clip_cols)
        row.update(depth_cols)
        meta = json.dumps(row, sort_keys=True).encode()
        row["file_json"] = f"{key}.json"
        for o in OUTPUTS:
            row[f"sha256_{o}"] = hashlib.sha256(enc[o]).hexdigest() if o in enc else None
        row["sha256_json"] = hashlib.sha256(meta).hexdigest()
        if clip_cols:
            sums = {name: hashlib.sha256(b).hexdigest() for name, b in frames}
            for o in clip.FRAME_OUTPUTS:
                names = clip_cols[f"files_{o}"]
                row[f"sha256s_{o}"] = None if names is None else [sums[n] for n in names]
        for o in OUTPUTS:
            if o in enc:
                members.append((row[f"file_{o}"], enc[o]))
        members.extend(frames)
        members.append((row["file_json"], meta))
        rows.append(row)
        t_plan += t1 - t0
        t_frame += t2 - t1
        t_enc += t3 - t2
    return {"shard": j, "rows": rows, "members": members,
            "timing": {"plan": t_plan, "frame": t_frame, "encode": t_enc, "plans_built": built,
                       "errors_measured": _state()["errors_measured"] - measured0}}
