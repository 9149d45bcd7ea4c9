"""Image warp: an image as seen through a distortion field (paper Sec. 7, Eq. 40)."""

import numpy as np

from . import _turb
from .device import Context

METHODS = {"scatter": 0, "gather": 1}
MAX_SIDE = 16384
MAX_CHANNELS = 16
#: Largest |value| of an image (TURB_IMAGE_MAX in turb.h: 1e20 rounded to float32).
IMAGE_MAX = _turb.IMAGE_MAX
_DTYPES = {("f", 4), ("f", 8), ("u", 1), ("u", 2)}  # float32, float64, uint8, uint16 (either byte order)

_default_context = None


def _default():
    global _default_context
    if _default_context is None:
        _default_context = Context()
    return _default_context


def prepare_image(image, shape=None):
    """Validate an image and convert it for the device.

    Returns ``(img32, restore)``: a C-contiguous float32 (H, W, C) copy and a function
    that turns a float32 (H, W, C) result back into the input's shape and dtype
    (integers rounded to nearest and clipped; a non-finite result raises
    turb.NumericalError instead of being returned). ``shape``, if given, is the (H, W) the
    image must have. Raises TypeError for a dtype other than float32, float64, uint8
    or uint16 and ValueError for bad shapes, non-finite values or |values| > IMAGE_MAX (1e20).
    """
    img = np.asarray(image)
    if (img.dtype.kind, img.dtype.itemsize) not in _DTYPES:
        raise TypeError(f"image dtype {img.dtype}: must be float32, float64, uint8 or uint16")
    if img.ndim not in (2, 3):
        raise ValueError(f"image shape {img.shape}: must be (H, W) or (H, W, C)")
    h, w = img.shape[:2]
    c = img.shape[2] if img.ndim == 3 else 1
    if shape is not None and (h, w) != tuple(shape):
        raise ValueError(f"image shape {img.shape}: must be {tuple(shape)} or {tuple(shape)} + (channels,)")
    if not (1 <= h <= MAX_SIDE and 1 <= w <= MAX_SIDE):
        raise ValueError(f"image shape {img.shape}: H and W must be in 1..{MAX_SIDE}")
    if not 1 <= c <= MAX_CHANNELS:
        raise ValueError(f"image shape {img.shape}: channels must be in 1..{MAX_CHANNELS}")
    with np.errstate(over="ignore", invalid="ignore"):  # reported below as non-finite
        img32 = np.ascontiguousarray(img, dtype=np.float32).reshape(h, w, c)
    if img.dtype.kind == "f" and not np.isfinite(img32).all():
        raise ValueError("image: values must be finite, no NaN or Inf (and within the float32 range)")
    if img.dtype.kind == "f" and img32.size and float(np.abs(img32).max()) > IMAGE_MAX:
        raise ValueError(f"image: |values| must be <= {IMAGE_MAX:g} (TURB_IMAGE_MAX: larger values overflow the "
                         f"warp's and the blur's float32 sums), got {float(np.abs(img32).max()):g}")
    dtype, in_shape = img.dtype, img.shape

    def restore(out):
        if not np.isfinite(out).all():
            from ._errors import NumericalError
            raise NumericalError("the frame has non-finite values (an overflow in float32); nothing was returned")
        out = out.reshape(in_shape)
        if dtype.kind == "u":
            return np.clip(np.rint(out), 0, np.iinfo(dtype).max).astype(dtype)
        return out.astype(dtype, copy=False)

    return img32, restore


def warp(image: np.ndarray, field: np.ndarray, method: str = "scatter", context: "Context | None" = None) -> np.ndarray:
    """Warp an image by a distortion field on the OpenCL device.

    Parameters
    ----------
    image : array_like, shape (H, W) or (H, W, C)
        The undistorted image g_raw (Sec. 7), C = 1..16 channels, dtype float32,
        float64, uint8 or uint16. H and W in 1..16384.
    field : array_like, shape (H, W, 2), floating point
        Displacement e(p) in pixels, as returned by :meth:`turb.Simulator.field`:
        ``field[..., 0]`` along x (columns, right positive), ``field[..., 1]``
        along y (rows, down positive). Must be finite.
    method : {"scatter", "gather"}, optional
        ``"scatter"`` (default), Eq. 40: every pixel p carries its value to
        p + e(p) and is splatted bilinearly onto the 4 neighbouring pixels;
        out = sum(w g) / sum(w). Pixels with total weight below 1e-3 (holes)
        are filled by a radius-2 tent over the same sources, else by the
        gather value. Deterministic (no atomics): the same inputs give the
        same bits. ``"gather"``: the backward map, bilinear sample of the image
        at p - e(p - e(p)), coordinates clamped to the frame; faster, and
        exact for a constant field, but an approximation of Eq. 40 where the
        field varies (see the README for the errors of both).
    context : turb.Context, optional
        Device context; by default one shared context on the default device.

    Returns
    -------
    ndarray
        The distorted image, same shape and dtype as ``image``. Computed in
        float32; integer images are rounded to nearest and clipped to the
        dtype's range, float64 images are returned as float64 (of float32
        precision).

    Raises
    ------
    TypeError
        Wrong dtype of image or field, or context not a turb.Context.
    ValueError
        Bad shapes or sizes, unknown method, non-finite values (or float64
        values beyond the float32 range).

    Examples
    --------
    >>> sim = turb.Simulator(turb.preset("fig10"), image.shape[:2])
    >>> distorted = turb.warp(image, sim.field(0))
    """
    if context is not None and not isinstance(context, Context):
        raise TypeError(f"context must be turb.Context or None, got {type(context).__name__}")
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"method = {method!r}: must be one of {sorted(METHODS)}")
    img32, restore = prepare_image(image)
    h, w = img32.shape[:2]
    f = np.asarray(field)
    if f.dtype.kind != "f":
        raise TypeError(f"field dtype {f.dtype}: must be floating point")
    if f.shape != (h, w, 2):
        raise ValueError(f"field shape {f.shape}: must be {(h, w, 2)} to match image {np.shape(image)}")
    with np.errstate(over="ignore", invalid="ignore"):  # reported below as non-finite
        f32 = np.ascontiguousarray(f, dtype=np.float32)
    if not np.isfinite(f32).all():
        raise ValueError("field: values must be finite (and within the float32 range)")

    ctx = context if context is not None else _default()  # first device work
    return restore(_turb.warp(ctx._ctx, img32, f32, METHODS[method]))
