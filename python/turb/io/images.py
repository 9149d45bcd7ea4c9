"""Reading and writing images for the command line: EXR through libturb's C core,
PNG/TIFF/JPEG through Pillow. Every write goes to a temporary name in the target
folder and is renamed into place only when complete."""

import os

import numpy as np

from .atomic import atomic_path
from .exr import read_exr, write_exr

_PIL_EXT = (".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp")


def read_image(path):
    """Read an image as float32 (H, W, C) in [0, 1] (EXR: as stored).

    Raises
    ------
    FileNotFoundError, ValueError
        Missing file, or not an image this function can read.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"input image {path!r}: no such file")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".exr":
        a, names = read_exr(path)
        return a
    from PIL import Image, UnidentifiedImageError
    try:
        with Image.open(path) as im:
            im.load()
            if im.mode in ("I;16", "I;16B", "I;16L", "I"):
                a = np.asarray(im, dtype=np.float32) / 65535.0
            else:
                mode = "L" if im.mode in ("L", "1") else ("RGBA" if "A" in im.getbands() else "RGB")
                im = im.convert(mode)
                a = np.asarray(im, dtype=np.float32) / 255.0
    except (UnidentifiedImageError, OSError) as e:
        raise ValueError(f"input image {path!r}: not a readable image ({e})") from None
    if a.ndim == 2:
        a = a[:, :, None]
    return np.ascontiguousarray(a, dtype=np.float32)


def _atomic_pil_save(im, path, **kw):
    fmt = kw.pop("format", None) or _pil_format(path)
    with atomic_path(path) as tmp:
        im.save(tmp, format=fmt, **kw)


def _pil_format(path):
    ext = os.path.splitext(path)[1].lower()
    return {".png": "PNG", ".tif": "TIFF", ".tiff": "TIFF", ".jpg": "JPEG", ".jpeg": "JPEG",
            ".bmp": "BMP", ".gif": "GIF"}[ext]


def to_uint8(a):
    a = np.asarray(a, dtype=np.float32)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    # rint(255 a) clipped to 0..255, in place in one float32 temporary (the same
    # values as np.clip(np.rint(a * 255.0), 0, 255): a * 255.0 is float32 too;
    # half the time, which the video writer threads spend holding the GIL)
    b = np.multiply(a, np.float32(255.0))
    np.rint(b, out=b)
    np.clip(b, 0, 255, out=b)
    return b.astype(np.uint8)


def write_image(path, a, half=False, compression="zip", png_level=None):
    """Write float image a (H, W[, C]) to path; the format follows the extension.
    ``png_level``: zlib level 0..9 of a PNG (None: Pillow's default, 6); the pixels
    are the same at every level."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".exr":
        write_exr(path, a, half=half, compression=compression)
        return path
    if ext not in _PIL_EXT:
        raise ValueError(f"output {path!r}: unknown image format (use .exr, .png, .tif or .jpg)")
    from PIL import Image
    kw = {} if png_level is None or ext != ".png" else {"compress_level": int(png_level)}
    _atomic_pil_save(Image.fromarray(to_uint8(a)), path, **kw)
    return path


def write_gif(path, frames, fps=12):
    """Animated GIF preview of float frames (H, W[, C])."""
    from PIL import Image
    ims = [Image.fromarray(to_uint8(f)) for f in frames]
    _atomic_pil_save(ims[0], path, format="GIF", save_all=True, append_images=ims[1:],
                     duration=int(1000 / fps), loop=0)
    return path
