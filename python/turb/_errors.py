"""Exceptions raised by turb, one per libturb status code."""


class TurbError(RuntimeError):
    """Base of every error libturb reports; ``status`` is the C status code."""

    status = 11

    def __init__(self, message, status=None):
        super().__init__(message)
        if status is not None:
            self.status = status


class InvalidArgumentError(TurbError, ValueError):
    """An argument is out of its valid range (TURB_ERR_INVALID_ARG)."""

    status = 1


class NoDeviceError(TurbError):
    """No OpenCL device matches the request (TURB_ERR_NO_DEVICE)."""

    status = 3


class OpenCLError(TurbError):
    """An OpenCL call, kernel build or clFFT call failed."""

    status = 4


class NumericalError(TurbError, ArithmeticError):
    """A numerical method did not reach its tolerance (TURB_ERR_NUMERIC)."""

    status = 7


class TurbIOError(TurbError, OSError):
    """A file could not be read or written (TURB_ERR_IO)."""

    status = 8


class TooLargeError(TurbError, MemoryError):
    """The request exceeds device or host limits (TURB_ERR_TOO_LARGE)."""

    status = 9


class UnsupportedError(TurbError):
    """A valid request this build cannot serve (TURB_ERR_UNSUPPORTED)."""

    status = 10


_BY_STATUS = {
    1: InvalidArgumentError,
    2: TooLargeError,
    3: NoDeviceError,
    4: OpenCLError,
    5: OpenCLError,
    6: OpenCLError,
    7: NumericalError,
    8: TurbIOError,
    9: TooLargeError,
    10: UnsupportedError,
}


def _from_status(status, message):
    """Build the exception for a C status code (called by the binding)."""
    return _BY_STATUS.get(status, TurbError)(message, status)
