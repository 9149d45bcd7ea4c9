"""turb — physically consistent turbulence-induced image distortion on OpenCL.

Implements Schwartzman, Alterman, Zamir, Schechner, "Turbulence-Induced 2D Correlated
Image Distortion", ICCP 2017.
"""

from . import _turb
from ._errors import (BuildError, FFTError, InvalidArgumentError, NoDeviceError, NumericalError, OpenCLError,
                      OutOfMemoryError, TooLargeError, TurbError, TurbIOError, UnsupportedError)
from .device import Context, devices
from .io.exr import read_exr, write_exr
from .params import PRESETS, Params, preset
from .simulator import Simulator
from .sensor import Sensor
from .warp import warp
from .optics import mtf
from .physics import CorrelationTable, correlation, correlation_table, fresnel_number, gamma, spectrum
from .layers import layers, space_time_correlation
from .depth import depth_covariance, depth_spectrum, ground_plane_depth, sigma_at_range
from . import depth_render as _depth_render  # noqa: E402,F401  (Simulator(..., depth=...) finds its class)
from . import dataset  # noqa: E402  (turb.dataset.generate / open; Dask is imported only when used)

__version__ = _turb.version_string()
version_info = (_turb.VERSION_MAJOR, _turb.VERSION_MINOR, _turb.VERSION_PATCH)

__all__ = [
    "Simulator", "Sensor", "warp", "read_exr", "write_exr", "Params", "preset", "PRESETS", "gamma", "fresnel_number", "correlation", "correlation_table",
    "CorrelationTable", "spectrum", "mtf", "layers", "space_time_correlation", "depth_covariance", "depth_spectrum", "ground_plane_depth",
    "sigma_at_range", "Context", "devices", "TurbError",
    "InvalidArgumentError",
    "NoDeviceError", "OpenCLError", "BuildError", "FFTError", "OutOfMemoryError", "NumericalError", "TurbIOError",
    "TooLargeError", "UnsupportedError",
]
