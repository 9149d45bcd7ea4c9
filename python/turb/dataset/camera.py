"""The dataset engine's camera options: the sensor (constants or per-scene
distributions of its fields), wavelengths per channel, and the components ``tilt`` (warp
only) and ``blur`` (blur only, no warp) rendered from the distorted frame's realisation.

Called from config.py (check_options), sampling.py (draw_options) and worker.py (the
components and the manifest columns).
"""

from __future__ import annotations

import json

COMPONENTS = ("tilt", "blur")
# the stages of each frame output (Simulator.render(stages=...)); "distorted" is the full frame
STAGES_OF = {"tilt": ("warp",), "blur": ("blur",)}


def check_options(opts, cfg, err, check_value, is_dist, support):
    """Validate and normalise simulator_options.sensor / .wavelengths and the components
    against the blur mode, before any work. ``err(key, msg)`` makes the config error;
    ``check_value`` / ``is_dist`` / ``support`` are the engine's distribution helpers.
    Returns the normalised options."""
    from ..sensor import Sensor
    from ..simulator import _wavelengths

    opts = dict(opts)
    s = opts.get("sensor")
    if s is not None:
        if not isinstance(s, dict):
            raise err("simulator_options.sensor", f"must be an object of turb.Sensor fields, got {s!r}")
        names = [f for f in Sensor.__dataclass_fields__]
        norm = {}
        for k, v in s.items():
            if k not in names:
                raise err(f"simulator_options.sensor.{k}", f"unknown field; turb.Sensor fields are {names}")
            if k == "tone":
                norm[k] = v  # a constant string, checked below
            elif is_dist(v):
                norm[k] = check_value(f"simulator_options.sensor.{k}", v)
            else:
                norm[k] = v
        # every corner of every distribution, the others at their first value
        centre = {k: (support(v)[0] if is_dist(v) else v) for k, v in norm.items()}
        for k, v in norm.items():
            for x in (support(v) if is_dist(v) else [v]):
                vals = dict(centre, **{k: int(x) if k == "adc_bits" and float(x).is_integer() else x})
                try:
                    Sensor(**vals)
                except (TypeError, ValueError) as e:
                    raise err(f"simulator_options.sensor.{k}", f"value {x!r}: {e}") from None
        opts["sensor"] = norm
    w = opts.get("wavelengths")
    if w is not None:
        try:
            w = list(_wavelengths(w))
        except (TypeError, ValueError) as e:
            raise err("simulator_options.wavelengths", str(e)) from None
        if len(w) != cfg["channels"]:
            raise err("simulator_options.wavelengths",
                      f"{len(w)} wavelengths for channels = {cfg['channels']}: give one per channel")
        if opts.get("blur") == "random":
            raise err("simulator_options.wavelengths", 'not with blur "random" (one wavelength only)')
        opts["wavelengths"] = w
    if "blur" in cfg["outputs"] and opts.get("blur") == "none":
        raise err("outputs", 'the "blur" component needs a blur: simulator_options.blur is "none"')
    if "psf_width" in cfg["outputs"] and opts.get("blur") == "none":
        raise err("outputs", '"psf_width" (the rms radius of the PSF that blurred each pixel) needs a blur: '
                             'simulator_options.blur is "none" (components the blur mode cannot give); '
                             'use "mean" or "random"')
    if "psf_width" in cfg["outputs"] and opts.get("depth") is not None:
        raise err("outputs", '"psf_width" with simulator_options.depth: the PSF width of a depth scene\'s '
                             'per-pixel blend of range blurs is not built (components the blur mode cannot give)')
    return opts


def draw_options(opts, seed, scene, draw, name_key, stream):
    """The sensor's distributions drawn for one scene (pure in (seed, scene), one Philox
    stream per field, so adding a field never shifts another's draws)."""
    s = opts.get("sensor")
    if s is None:
        return opts
    out = {}
    for k, v in s.items():
        if isinstance(v, dict):
            x = draw(v, seed, stream, scene, name_key("sim.sensor." + k))
            out[k] = int(round(x)) if k == "adc_bits" else x
        else:
            out[k] = v
    return dict(opts, sensor=out)


def render_components(sim, clean, index, warp, outputs):
    """{output: frame} for the components in ``outputs``, from the distorted frame's draws."""
    return {o: sim.render(clean, index, method=warp, stages=STAGES_OF[o]) for o in COMPONENTS if o in outputs}


def manifest_columns(opts):
    """The manifest's sensor (JSON of the scene's drawn turb.Sensor fields, or None) and
    wavelengths (list [m], or None) of one sample."""
    s = opts.get("sensor")
    return {"sensor": None if s is None else json.dumps(s, sort_keys=True),
            "wavelengths": None if opts.get("wavelengths") is None else [float(x) for x in opts["wavelengths"]]}
