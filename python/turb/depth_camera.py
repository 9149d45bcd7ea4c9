"""The stages of a depth scene after its warp: the sensor, and colour (docs/depth.md, "Sensor
and colour with depth").

- **Sensor.** A per-pixel stage on the rendered linear frame (docs/sensor.md): it does not
  depend on the range, so the depth frame goes through the flat plan's own sensor stage
  (``turb_plan_render_stages`` with ``TURB_RENDER_SENSOR`` only), with the same counter-based
  draws of (seed, frame, element). A depth scene's frame t with a sensor is therefore the
  flat sensor applied to its tilt-only frame t, bit for bit.
- **Colour.** The library's colour model (docs/colour.md) shares one tilt field over the
  channels, drawn at ``params.wavelength``; the wavelengths change only the blur (and the
  tilt's chromatic part, at most 0.21 % of sigma between 610 and 465 nm through gamma(q),
  is neglected). Each channel takes the same depth field (the planes drawn at
  ``params.wavelength``); each wavelength's own planes would differ from that field by the
  same < 0.3 %. The blur (depth_blur.py) blurs each channel with its own wavelength's OTF.
- **Blur.** Between the warp and the sensor: the mean blur of each pixel's range
  (depth_blur.py, docs/depth.md "Blur with depth"), when the scene has one.
- **Exposure** with depth is not built (frozen flow with depth renders instantaneous frames): refused.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .sensor import Sensor


def check_camera(sensor: Any, wavelengths: Any, exposure: float, exposure_step: float):
    """(Sensor or None, wavelengths tuple or None) of a depth scene, validated; exposure refused."""
    from .simulator import _wavelengths
    if exposure != 0 or exposure_step != 0:
        name = "exposure" if exposure != 0 else "exposure_step"
        raise ValueError(f"{name} with depth: an exposure with depth is not built (frozen flow with depth, wind=, renders instantaneous frames)")
    return Sensor.from_any(sensor), _wavelengths(wavelengths)


class DepthSensor:
    """The sensor stage of a depth scene: a flat plan of the same shape and seed that only
    senses (its field is never drawn). ``method="paper"``, ``blur="none"`` and no error
    measurement keep its plan cheap; the sensor's draws depend on none of them."""

    def __init__(self, params, shape, sensor: Sensor, seed: int, context):
        from .simulator import Simulator
        self._sim = Simulator(params, tuple(shape), method="paper", geometry="paper", blur="none", seed=seed,
                              context=context, measure_error=False, sensor=sensor)

    def apply(self, frame: np.ndarray, seed: int, index: int) -> np.ndarray:
        """The sensor stage of frame ``index`` on a float32 (H, W, C) linear frame."""
        from .simulator import STAGES
        return self._sim._live().render(seed, index, np.ascontiguousarray(frame, np.float32), 0, STAGES["sensor"])

    def close(self) -> None:
        self._sim.close()


def render_stages(scene, image, index: int, method: str, seed, stages, warp_only):
    """A depth scene's frame with only ``stages`` (as :meth:`turb.Simulator.render`): the warp
    (``warp_only(float image)``: the depth field applied), the range blur when the scene has
    one (depth_blur.py), then the sensor when the scene has one. Integer images are rounded
    once, after the sensor, as the flat plan does."""
    from .simulator import _choice, _index, _seed, _stages, WARP_METHODS
    from .warp import prepare_image
    _choice("method", method, WARP_METHODS)
    index = _index(index)
    code = _stages(stages)
    s = scene._seed if seed is None else _seed(seed)
    f, restore = prepare_image(image, scene.shape)
    scene._check_channels(f)
    if code & 1:
        f = warp_only(f, index, s)
    if code & 2 and getattr(scene, "_depth_blur", None) is not None:
        f = scene._depth_blur.apply(f, s, index)
    if code & 4 and scene._depth_sensor is not None:
        f = scene._depth_sensor.apply(f, s, index)
    return restore(f)
