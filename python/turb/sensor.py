"""The camera sensor applied after the blur (docs/sensor.md; C: ``turb_sensor``)."""

from __future__ import annotations

import dataclasses
import numbers
from typing import Any, Mapping

from . import _turb

TONES = {"linear": 0, "srgb": 1, "gamma": 2}
_DEFAULTS = _turb.sensor_defaults()


@dataclasses.dataclass(frozen=True)
class Sensor:
    """A camera sensor: shot noise, full well, read noise, dark current, ADC and tone curve.

    A rendered linear value ``v`` (1 = the white of the input image) becomes, per pixel and
    channel, ``e = min(full_well, Poisson(max(v, 0) electrons_per_unit + dark_current
    exposure_time))`` electrons, ``DN = clip(round(black_level + (e + read_noise z) / gain), 0,
    2**adc_bits - 1)`` with ``z ~ N(0, 1)``, and the frame holds ``y = (DN - black_level) gain /
    electrons_per_unit`` (``tone="linear"``) or the tone curve of ``clip(y, 0, 1)``. Shot noise is
    exact Poisson. The draws are counter-based, so frame ``t`` stays a pure function of
    ``(seed, t)``. The defaults are those of ``turb_sensor_default``.

    Parameters
    ----------
    electrons_per_unit : float
        Mean photo-electrons at ``v = 1``, in (0, 1e9].
    full_well : float
        Well capacity [e-], in [1, 4e6].
    gain : float
        Conversion gain [e-/DN], in (0, 1e9].
    read_noise : float
        Read noise [e- rms], in [0, 1e9].
    dark_current : float
        Dark current [e-/s], in [0, 1e9].
    exposure_time : float
        Exposure [s] (multiplies the dark current only), in [0, 1e6].
    adc_bits : int
        ADC resolution, 1..24.
    black_level : float
        Offset [DN], in [0, 2**adc_bits - 1).
    tone : {"linear", "srgb", "gamma"}
        Tone curve of the output (IEC 61966-2-1 sRGB, or ``y ** (1 / gamma)``).
    gamma : float
        Exponent of ``tone="gamma"``, in [0.01, 100].

    Raises
    ------
    turb.InvalidArgumentError
        A value out of range (the message names the field and its range).
    TypeError
        A value of the wrong type.
    """

    electrons_per_unit: float = _DEFAULTS["electrons_per_unit"]
    full_well: float = _DEFAULTS["full_well"]
    gain: float = _DEFAULTS["gain"]
    read_noise: float = _DEFAULTS["read_noise"]
    dark_current: float = _DEFAULTS["dark_current"]
    exposure_time: float = _DEFAULTS["exposure_time"]
    adc_bits: int = _DEFAULTS["adc_bits"]
    black_level: float = _DEFAULTS["black_level"]
    tone: str = "linear"
    gamma: float = _DEFAULTS["gamma"]

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "tone":
                if not isinstance(v, str):
                    raise TypeError(f"sensor.tone must be a str, got {type(v).__name__}")
                if v.lower() not in TONES:
                    raise ValueError(f"sensor.tone = {v!r}: must be one of {sorted(TONES)}")
                object.__setattr__(self, "tone", v.lower())
            elif f.name == "adc_bits":
                if isinstance(v, bool) or not isinstance(v, numbers.Integral):
                    raise TypeError(f"sensor.adc_bits must be an integer, got {type(v).__name__}")
                object.__setattr__(self, "adc_bits", int(v))
            else:
                if isinstance(v, bool) or not isinstance(v, numbers.Real):
                    raise TypeError(f"sensor.{f.name} must be a real number, got {type(v).__name__}")
                object.__setattr__(self, f.name, float(v))
        try:
            _turb.sensor_check(self._c_dict())
        except ValueError as e:  # the C message names opts.sensor.<field>; here it is sensor.<field>
            raise type(e)(str(e).replace("opts.sensor", "sensor")) from None

    def _c_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["tone"] = TONES[d["tone"]]
        return d

    def as_dict(self) -> dict:
        """The fields as a plain dict (for manifests and configs)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_any(cls, v: Any) -> "Sensor | None":
        """``None``, a ``Sensor`` or a mapping of its fields (unknown keys are refused)."""
        if v is None or isinstance(v, Sensor):
            return v
        if isinstance(v, Mapping):
            names = {f.name for f in dataclasses.fields(cls)}
            bad = sorted(set(v) - names)
            if bad:
                raise ValueError(f"sensor: unknown field(s) {bad}; valid: {sorted(names)}")
            return cls(**v)
        raise TypeError(f"sensor must be None, turb.Sensor or a dict of its fields, got {type(v).__name__}")
