"""The dataset config's whole-config checks, run by :func:`turb.dataset.validate_config` after
the keys' own checks and before any file or device work (registered in config.VALIDATORS
at the end of this module; a new config section appends its own).

Each check is ``check(cfg, ctx) -> list of warning lines`` and raises DatasetConfigError
naming the key; ``ctx`` has ``origin`` (the ``images`` pattern of each file) and ``preset``.
"""

import inspect
import math

import numpy as np

from .config import VALIDATORS, _base_inputs, _err, _is_dist, _support

# The model's valid range (docs/dataset.md, "The model's valid range").
# Refused: an rms displacement above half the image's shorter side (most pixels of the
# distorted frame would come from outside the clean one, edge-extended).
SIGMA_MAX_FRACTION = 0.5
# Warned: sigma_px above 1/8 of the shorter side (a 3-sigma displacement crosses ~40 % of it).
SIGMA_WARN_FRACTION = 0.125
# Warned: D/r0 above the largest the blur is tested at (docs/blur.md: D/r0 = 50, where the
# random PSFs' 64 px support already folds 17 % of the mean PSF back).
D_OVER_R0_TESTED = 50.0
# Warned: Rytov variance above the paper's own scenes (fig10-12: 39-86). They are already
# past the weak-fluctuation limit (sigma_R^2 < 1) where amplitude scintillation, which the
# phase-only model leaves out, is small; beyond ~100 no scene of the paper or the tests is.
RYTOV_TESTED = 100.0


def rytov_variance(p):
    """Plane-wave Rytov variance sigma_R^2 = 1.23 Cn^2 k^(7/6) L^(11/6), k = 2 pi / lambda
    (Andrews & Phillips, Laser Beam Propagation through Random Media, Eq. 8.31): the
    weak-fluctuation parameter of a constant-Cn^2 path of length L."""
    k = 2.0 * math.pi / p.wavelength
    return 1.23 * p.cn2 * k ** (7.0 / 6.0) * p.distance ** (11.0 / 6.0)


def _dry_run(kw, method):
    """The checks of Simulator.__init__ that need no device, on its keywords ``kw`` (the
    signature's defaults filled in): the same helpers, so the same messages."""
    from .. import physics as _physics
    from .. import simulator as S
    from ..sensor import Sensor
    if method == "two_scale":
        method = "exact"
    S._choice("blur", kw["blur"], S.BLURS)
    S._flow_options(kw["wind"], kw["frame_rate"], kw["layers"], kw["boiling"], method)
    if kw.get("max_memory") is not None:
        S._int("max_memory", kw["max_memory"], 1, 2**63 - 1)
    Sensor.from_any(kw["sensor"])
    if S._wavelengths(kw["wavelengths"]) is not None and kw["blur"] == "random":
        raise ValueError('wavelengths with blur="random": the random blur renders one wavelength')
    S._exposure_options(kw["exposure"], kw["exposure_step"], kw["wind"])
    _physics._geometry(kw["geometry"])
    S._int("grid_factor", kw["grid_factor"], 0)
    S._int("refine_cells", kw["refine_cells"], -1)
    S._int("refine_sub", kw["refine_sub"], 0)
    for b in ("profile",):
        if not isinstance(kw[b], bool):
            raise TypeError(f"{b} must be true or false, got {kw[b]!r}")


# simulator_options keys whose values a config section's own validator checks (e.g. a wind
# distribution that the section turns into Simulator's form per scene): skipped below, their
# Simulator defaults standing in.
OWNED_OPTIONS = set()


def simulator_options(cfg, ctx):
    """Every value (every corner of every distribution, the others at their first value)
    through Simulator.__init__'s own checks: a bad blur or wind is refused here, not in a
    worker's traceback."""
    from ..simulator import Simulator
    from .config import _RESERVED_SIM
    params = inspect.signature(Simulator.__init__).parameters
    defaults = {n: p.default for n, p in params.items() if n not in _RESERVED_SIM}
    opts = {k: v for k, v in cfg["simulator_options"].items() if k not in OWNED_OPTIONS}
    def one(k, v):
        if k == "sensor" and isinstance(v, dict):  # its distributions: camera.check_options
            return {f: (_support(s)[0] if _is_dist(s) else s) for f, s in v.items()}
        return v

    centre = {k: one(k, _support(v)[0] if _is_dist(v) else v) for k, v in opts.items()}
    for k, v in opts.items():
        for x in (_support(v) if _is_dist(v) else [v]):
            kw = dict(defaults, **centre)
            kw[k] = one(k, x)
            try:
                _dry_run(kw, cfg["method"])
            except (TypeError, ValueError) as e:
                raise _err(f"simulator_options.{k}", f"value {x!r}: {e}") from None
    return []


def images(cfg, ctx):
    """Decode every source image (as the workers will) before any work: a corrupt or empty
    file among good ones is refused now, not when a scene happens to draw it. Says how
    many are upscaled (smaller than ``size`` in the window they are fitted from)."""
    import os
    from concurrent.futures import ThreadPoolExecutor

    from .sampling import _load_source
    small = []

    def decode(src):
        """(shape, all finite) of the decoded image, or the decoder's error: no pixels are
        kept, so a large set is checked in constant memory."""
        try:
            a = _load_source(src, cfg)
        except (OSError, ValueError, SyntaxError, RuntimeError) as e:
            # RuntimeError: turb.TurbError of an unreadable EXR; SyntaxError: PIL on some PNGs
            return e
        return a.shape, bool(np.isfinite(a).all())
    files = [(i, src) for i, src in zip(ctx["origin"], cfg["images"]) if src != "chart"]
    # threads: the decoders (PIL, OpenEXR) release the GIL; map keeps the config's order,
    # so the first bad file in it is the one named
    with ThreadPoolExecutor(max_workers=max(1, min(8, os.cpu_count() or 1))) as ex:
        for (i, src), a in zip(files, ex.map(lambda f: decode(f[1]), files)):
            _check_image(i, src, a, cfg, small)
    if not small:
        return []
    return [f"images: {len(small)} of {len(cfg['images'])} source images are smaller than size "
            f"{cfg['size']} (e.g. {small[0]!r}): they are upscaled (Lanczos, clipped to the source "
            f"window's range; the manifest's resample_scale > 1 marks them)"]


def _check_image(i, src, got, cfg, small):
    from .sampling import _fit_box
    h, w = cfg["size"]
    if isinstance(got, Exception):
        raise _err(f"images[{i}]", f"{src!r} cannot be decoded: {got}")
    shape, finite = got
    if len(shape) != 3 or min(shape) < 1:
        raise _err(f"images[{i}]", f"{src!r} decodes to an empty array of shape {shape}")
    if not finite:
        raise _err(f"images[{i}]", f"{src!r} holds NaN or infinite values")
    box = _fit_box(shape[0], shape[1], cfg, (0.0, 0.0))
    if box[2] < h or box[3] < w:
        small.append(src)


def physics(cfg, ctx):
    """The physics at the extremes of every distribution, each with the others at one
    value: the plan's own limits and the model's valid range (module constants)."""
    from ..params import Params
    norm = cfg["scene"]
    pname = ctx["preset"]
    h, w = cfg["size"]
    side = min(h, w)
    centre = {k: _support(v)[0] for k, v in norm.items() if k != "preset"}
    corners = [(k, x) for k, v in norm.items() if k != "preset" for x in _support(v)] or [(None, None)]
    worst = {}
    for k, x in corners:
        key = f"scene.{k}" if k is not None else "scene"
        vals = dict(centre, **({} if k is None else {k: x}))
        what = f"value {x:g}" if k is not None else "the scene"
        try:
            pp = Params(**_base_inputs({"preset": pname, **vals}))
        except (ValueError, TypeError) as e:
            raise _err(key, f"{what} is invalid: {e}") from None
        # the plan's limits (libturb/src/plan/plan.c), checked here before any work
        if not pp.sigma_px <= 1e20:
            raise _err(key, f"{what} gives sigma_px = {pp.sigma_px:g} px: must be <= 1e20 px")
        if not 0.01 <= pp.f_theta_d_px <= 1e12:
            raise _err(key, f"{what} gives f_theta_d_px = {pp.f_theta_d_px:g} px: must be in [0.01, 1e12] px")
        if pp.sigma_px > SIGMA_MAX_FRACTION * side:
            raise _err(key, f"{what} gives sigma_px = {pp.sigma_px:.4g} px (D/r0 = {pp.d_over_r0:.3g}): the "
                            f"rms displacement must be at most {SIGMA_MAX_FRACTION:g} x the image's shorter "
                            f"side ({SIGMA_MAX_FRACTION * side:g} px at size {cfg['size']}); the model's "
                            f"valid range is in docs/dataset.md")
        for name, val, lim in (("sigma_px", pp.sigma_px, SIGMA_WARN_FRACTION * side),
                               ("d_over_r0", pp.d_over_r0, D_OVER_R0_TESTED),
                               ("rytov", rytov_variance(pp), RYTOV_TESTED)):
            if val > lim and val > worst.get(name, (0.0,))[0]:
                worst[name] = (val, key, lim)
    notes = []
    if "sigma_px" in worst:
        v, key, lim = worst["sigma_px"]
        notes.append(f"{key}: sigma_px up to {v:.3g} px is above {SIGMA_WARN_FRACTION:g} x the image's "
                     f"shorter side ({lim:g} px): 3-sigma displacements cross much of the image and its "
                     f"edges are extended")
    if "d_over_r0" in worst:
        v, key, lim = worst["d_over_r0"]
        notes.append(f"{key}: D/r0 up to {v:.3g} is above {lim:g}, the largest the blur is tested at "
                     f"(docs/blur.md)")
    if "rytov" in worst:
        v, key, lim = worst["rytov"]
        notes.append(f"{key}: Rytov variance up to {v:.3g} is above {lim:g} (the paper's scenes: 39-86): "
                     f"strong scintillation, which the phase-only tilt model leaves out")
    return notes


VALIDATORS.extend([simulator_options, images, physics])
