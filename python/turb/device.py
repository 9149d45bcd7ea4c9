"""OpenCL devices and contexts."""

from . import _turb


class Context:
    """An OpenCL device with libturb's compiled-program cache.

    Parameters
    ----------
    device : str, optional
        None: ``$TURB_DEVICE`` or the first CPU device (PoCL); ``"P:D"``: platform and
        device indices; otherwise a case-insensitive substring of the device name.

    Raises
    ------
    turb.NoDeviceError
        No device matches.
    """

    def __init__(self, device=None):
        if device is not None and not isinstance(device, str):
            raise TypeError(f"device must be a str or None, got {type(device).__name__}")
        self._ctx = _turb.Context(device)

    @property
    def device_name(self):
        """``"platform / device"`` of the selected device."""
        return self._ctx.device_name

    @property
    def programs_built(self):
        """Number of OpenCL programs compiled on this context (cache diagnostics)."""
        return self._ctx.programs_built

    def gaussian_noise(self, n, seed=0, stream=0):
        """n standard normal float32 values computed on the device.

        Value i is a pure function of (seed, stream, i): Philox4x32-10 and Box–Muller.
        """
        for name, v in (("n", n), ("seed", seed), ("stream", stream)):
            if isinstance(v, bool) or not isinstance(v, int):
                raise TypeError(f"{name} must be an int, got {type(v).__name__}")
        if n < 0:
            raise ValueError(f"n = {n}: must be >= 0")
        if not (0 <= seed < 2**64) or not (0 <= stream < 2**64):
            raise ValueError("seed and stream must be in [0, 2**64)")
        return self._ctx.gaussian_noise(seed, stream, n)


def devices():
    """Lines ``"P:D platform / device (type)"`` for every OpenCL device."""
    return _turb.list_devices().splitlines()
