"""OpenCL devices and contexts."""

from . import _turb


class Context:
    """An OpenCL device with libturb's compiled-program cache.

    Parameters
    ----------
    device : str, optional
        None: ``$TURB_DEVICE`` or the first CPU device (PoCL); ``"P:D"``: platform and
        device indices; otherwise a case-insensitive substring of the device name.
    fft : {"auto", "clfft", "fftw"}, optional
        The FFT library for this context's plans. None: ``$TURB_FFT``, else ``"auto"``
        (FFTW on a CPU device when libturb was built with it, clFFT otherwise; GPU
        devices always use clFFT). ``"clfft"`` reproduces the frames of a build without
        FFTW; the backends differ in their low bits.
    fftw_threads : int, optional
        Threads of each FFTW transform, 1..64. None: ``$TURB_FFTW_THREADS``, else the
        online CPUs. The frames do not depend on it.
    zero_copy : bool, optional
        CPU devices render frames straight into the output array (True) or through a
        device read (False); the same bytes either way. None: ``$TURB_ZERO_COPY`` (``0``
        turns it off), else True.
    blur_threads : int, optional
        Host threads that make ``blur="random"`` PSFs, 1..64. None:
        ``$TURB_BLUR_THREADS``, else the online CPUs. The frames do not depend on it.
    kernel_dir : str, optional
        Read the OpenCL sources from this folder instead of the built-in copies (kernel
        development). None: ``$TURB_KERNEL_DIR``, else the built-in copies.

    Every environment variable is read once per process, when the first context is made
    (the table is in ``libturb/src/core/env.c``); an argument given here wins.

    Raises
    ------
    turb.NoDeviceError
        No device matches.
    turb.UnsupportedError
        ``fft="fftw"`` on a build without FFTW or a non-CPU device.
    """

    def __init__(self, device: "str | None" = None, fft: "str | None" = None, *, fftw_threads: "int | None" = None,
                 zero_copy: "bool | None" = None, blur_threads: "int | None" = None,
                 kernel_dir: "str | None" = None):
        if device is not None and not isinstance(device, str):
            raise TypeError(f"device must be a str or None, got {type(device).__name__}")
        if fft is not None and fft not in ("auto", "clfft", "fftw"):
            raise ValueError(f"fft = {fft!r}: must be one of 'auto', 'clfft', 'fftw' or None")
        threads = {}
        for name, v in (("fftw_threads", fftw_threads), ("blur_threads", blur_threads)):
            if v is None:
                threads[name] = 0
                continue
            if isinstance(v, bool) or not isinstance(v, int):
                raise TypeError(f"{name} must be an int or None, got {type(v).__name__}")
            if not 1 <= v <= 64:
                raise ValueError(f"{name} = {v}: must be in 1..64 (or None for the default)")
            threads[name] = v
        if zero_copy is not None and not isinstance(zero_copy, bool):
            raise TypeError(f"zero_copy must be a bool or None, got {type(zero_copy).__name__}")
        if kernel_dir is not None and not isinstance(kernel_dir, str):
            raise TypeError(f"kernel_dir must be a str or None, got {type(kernel_dir).__name__}")
        self._ctx = _turb.Context(device, threads["fftw_threads"], -1 if zero_copy is None else int(zero_copy),
                                  threads["blur_threads"], kernel_dir)
        if fft is not None:
            self._ctx.set_fft(fft)

    @property
    def fft(self) -> str:
        """The FFT library serving this context: ``"clFFT"`` or ``"FFTW"``."""
        return self._ctx.fft

    @classmethod
    def from_pyopencl(cls, queue):
        """A turb context on a pyopencl queue's context and device.

        libturb then enqueues its work on ``queue``, in order with yours, and can
        produce fields and frames into ``pyopencl.array.Array`` objects of that
        context (see :meth:`turb.Simulator.field_to`).

        Parameters
        ----------
        queue : pyopencl.CommandQueue
            An in-order queue.
        """
        for attr in ("context", "device", "int_ptr"):
            if not hasattr(queue, attr):
                raise TypeError(f"queue must be a pyopencl.CommandQueue, got {type(queue).__name__}")
        self = cls.__new__(cls)
        self._ctx = _turb.Context.from_cl(queue.context.int_ptr, queue.device.int_ptr, queue.int_ptr)
        return self

    def to_pyopencl(self):
        """(pyopencl.Context, pyopencl.CommandQueue) for this context's device and queue."""
        import pyopencl as cl
        c, _, q = self._ctx.cl_handles
        return cl.Context.from_int_ptr(c), cl.CommandQueue.from_int_ptr(q)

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


def devices() -> "list[str]":
    """Lines ``"P:D platform / device (type)"`` for every OpenCL device."""
    return _turb.list_devices().splitlines()
