"""OpenEXR files of float images and fields, through libturb's C core (OpenEXR 3.1 C API)."""

import os
from typing import Sequence

import numpy as np

from .. import _turb

_COMPRESSIONS = {"none": 0, "zip": 1, "piz": 2, "zips": 3, "rle": 4}
_MAX_DIM = 65536
_MAX_CHANNELS = 64


def _path(path):
    if not isinstance(path, (str, bytes, os.PathLike)):
        raise TypeError(f"path must be a str or os.PathLike, got {type(path).__name__}")
    p = os.fsdecode(os.fspath(path))
    if not p:
        raise ValueError("path must not be empty")
    return p


def write_exr(path: "str | os.PathLike", array: np.ndarray, channels: "Sequence[str] | None" = None, half: bool = False,
              compression: str = "zip", threads: "int | None" = None) -> None:
    """Write a float image or field to a single-part scanline OpenEXR file.

    The file is written to a temporary file in the same folder and renamed onto
    ``path`` only when complete: an existing file is replaced atomically, and on
    any error ``path`` is left as it was and no temporary file remains.

    Parameters
    ----------
    path : str or os.PathLike
        Destination file.
    array : array_like, shape (H, W) or (H, W, C)
        Real values, converted to float32; row 0 is the top of the image.
        1 <= H, W <= 65536 and 1 <= C <= 64. NaN and ±Inf are stored as they are.
    channels : sequence of str, optional
        C distinct, non-empty channel names of at most 63 UTF-8 bytes, e.g.
        ``("dx", "dy")`` for a distortion field. Default: ``"Y"`` for C = 1,
        ``"R", "G", "B"`` for 3, ``"R", "G", "B", "A"`` for 4; other C need names.
    half : bool, optional
        Store 16-bit half floats instead of float32: each value is rounded to the
        nearest half (ties to even), ``|x| >= 65520`` becomes ±Inf.
    compression : {"zip", "none", "piz", "zips", "rle"}, optional
        Lossless compression (default "zip").
    threads : int, optional
        Threads that pack and compress the scanline chunks (1..256); the chunks
        are written in order, so the file is the same byte for byte for every
        count. Default: the environment variable ``TURB_EXR_THREADS`` (an
        integer in 1..256) if set, else the number of online CPUs.

    Raises
    ------
    TypeError, ValueError
        Bad argument types, shape, dtype or compression name (no file is touched).
    turb.InvalidArgumentError
        A value rejected by libturb (e.g. duplicate or too long channel names).
    turb.TurbIOError
        The file could not be written (message names the path and the cause).
    """
    p = _path(path)
    a = np.asarray(array)
    if a.dtype.kind not in "iuf":
        raise TypeError(f"array must hold real numbers, got dtype {a.dtype}")
    if a.ndim not in (2, 3):
        raise ValueError(f"array must have shape (H, W) or (H, W, C), got shape {a.shape}")
    h, w = a.shape[:2]
    c = a.shape[2] if a.ndim == 3 else 1
    if not (1 <= h <= _MAX_DIM and 1 <= w <= _MAX_DIM):
        raise ValueError(f"array shape {a.shape}: H and W must be in 1..{_MAX_DIM}")
    if not 1 <= c <= _MAX_CHANNELS:
        raise ValueError(f"array shape {a.shape}: C must be in 1..{_MAX_CHANNELS}")
    names = None
    if channels is not None:
        if isinstance(channels, (str, bytes)):
            raise TypeError("channels must be a sequence of str, not a single string")
        names = list(channels)
        if not all(isinstance(n, str) for n in names):
            raise TypeError("channels must be a sequence of str")
        if len(names) != c:
            raise ValueError(f"channels: {len(names)} names for {c} channels")
    elif c not in (1, 3, 4):
        raise ValueError(f"channels must be given for C = {c} (defaults exist for 1, 3 and 4)")
    if not isinstance(half, (bool, np.bool_)):
        raise TypeError(f"half must be a bool, got {type(half).__name__}")
    if not isinstance(compression, str) or compression.lower() not in _COMPRESSIONS:
        raise ValueError(f"compression = {compression!r}: must be one of {', '.join(_COMPRESSIONS)}")
    if threads is None:
        nthreads = 0
    elif isinstance(threads, (bool, np.bool_)) or not isinstance(threads, (int, np.integer)):
        raise TypeError(f"threads must be an int or None, got {type(threads).__name__}")
    elif not 1 <= threads <= 256:
        raise ValueError(f"threads = {threads}: must be in 1..256 (or None for the default)")
    else:
        nthreads = int(threads)
    data = np.ascontiguousarray(a, dtype=np.float32)
    if data.ndim == 2:
        data = data[:, :, np.newaxis]
    _turb.write_exr(p, data, names, bool(half), _COMPRESSIONS[compression.lower()], nthreads)


def read_exr(path: "str | os.PathLike") -> "tuple[np.ndarray, list[str]]":
    """Read a single-part scanline OpenEXR file with HALF / FLOAT channels.

    Parameters
    ----------
    path : str or os.PathLike
        File to read (any compression OpenEXR supports; written by any program).

    Returns
    -------
    array : ndarray of float32, shape (H, W, C)
        The data window (its origin dropped); half values converted exactly.
    channels : list of str
        Channel names in the order of ``array``'s last axis: the file's order,
        which EXR sorts by name (``"A" < "B" < "G" < "R" < "dx" < "dy"``), except
        that exactly {R, G, B} or {R, G, B, A} come back as R, G, B(, A).

    Raises
    ------
    turb.TurbIOError
        Missing, unreadable, truncated or corrupt file.
    turb.TurbError
        Unsupported file (multi-part, tiled, deep, UINT or subsampled channels);
        status TURB_ERR_UNSUPPORTED.
    """
    arr, names = _turb.read_exr(_path(path))
    return arr, list(names)
