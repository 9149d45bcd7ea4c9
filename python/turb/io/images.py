"""Reading and writing images for the command line: EXR through libturb's C core,
PNG/TIFF/JPEG through Pillow. Every write goes to a temporary name in the target
folder and is renamed into place only when complete."""

import os

import numpy as np

from .atomic import atomic_path
from .exr import read_exr, write_exr

_PIL_EXT = (".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp")


#: the channels that have a meaning as colour, in the order they are rendered and
#: written: an EXR's channels are mapped to this order by name (EXR stores them sorted
#: by name, "A" < "B" < "G" < "R"), any others follow in the file's order
COLOUR_ORDER = ("R", "G", "B", "Y", "A")
#: the channel layouts a PNG/TIFF/JPEG/BMP file (and a video container) can hold
PIXEL_LAYOUTS = (("Y",), ("R", "G", "B"), ("R", "G", "B", "A"))


def channel_order(names):
    """Indices that put the channels ``names`` in the order of :data:`COLOUR_ORDER`
    (by name), the other channels after them in their given order."""
    names = list(names)
    first = [names.index(n) for n in COLOUR_ORDER if n in names]
    return first + [i for i in range(len(names)) if i not in first]


def default_channels(c):
    """The channel names of an unnamed C-channel image (Y; R, G, B; R, G, B, A), None for other C."""
    return {1: ["Y"], 3: ["R", "G", "B"], 4: ["R", "G", "B", "A"]}.get(c)


def check_output_channels(path, channels):
    """Raise ValueError (before any work) when the image file ``path`` cannot hold the
    channels ``channels`` by their names: an EXR holds any names, the other formats
    Y, RGB or RGBA only."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".exr":
        return
    if tuple(channels) not in PIXEL_LAYOUTS:
        raise ValueError(f"output {path!r}: a {ext or 'non-EXR'} file holds the channels Y, RGB or RGBA, the input "
                         f"has {', '.join(channels)}; write an .exr, which keeps every channel by name")


def read_image(path):
    """Read an image as float32 (H, W, C) in [0, 1] (EXR: as stored; its channels in
    the order of :func:`read_image_channels`).

    Raises
    ------
    FileNotFoundError, ValueError
        Missing file, or not an image this function can read.
    """
    return read_image_channels(path)[0]


def read_image_channels(path):
    """Read an image and its channel names: ``(array, names)``.

    ``array`` is float32 (H, W, C); an EXR's channels are mapped by name to
    R, G, B, Y, A (those present, in that order), then any other channels in the
    file's order, so R, G, B are the same colours whatever order the file stores
    them in. Other formats give Y, R G B or R G B A.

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
        order = channel_order(names)
        return np.ascontiguousarray(a[:, :, order]), [names[i] for i in order]
    a = None
    if ext in (".tif", ".tiff"):
        a = _read_tiff(path)
    elif ext == ".png" and _png_depth_colour(path)[0] == 16 and _png_depth_colour(path)[1] != 0:
        a = _read_png16(path)
    if a is None:
        a = _read_pil(path)
    if a.ndim == 2:
        a = a[:, :, None]
    return np.ascontiguousarray(a, dtype=np.float32), default_channels(a.shape[2])


def _too_large(path, w, h):
    m = _IMAGE_MAX()
    return ValueError(f"input image {path!r}: {w} x {h} pixels: turb renders images of at most {m} x {m}")


def _read_pil(path):
    from PIL import Image, UnidentifiedImageError
    try:
        with Image.open(path) as im:
            if max(im.size) > _IMAGE_MAX():
                raise _too_large(path, *im.size)
            im.load()
            if im.mode in ("I;16", "I;16B", "I;16L", "I"):
                return np.asarray(im, dtype=np.float32) / 65535.0
            if im.mode == "F":  # 32-bit float samples: as stored, like EXR
                return np.asarray(im, dtype=np.float32)
            mode = "L" if im.mode in ("L", "1") else ("RGBA" if "A" in im.getbands() else "RGB")
            im = im.convert(mode)
            return np.asarray(im, dtype=np.float32) / 255.0
    except Image.DecompressionBombError:
        # Pillow refuses to decode more than 2 MAX_IMAGE_PIXELS pixels, before the size
        # check above can run; the size is in the PNG header (or unknown)
        w, h = _png_size(path)
        m = _IMAGE_MAX()
        size = f"{w} x {h} pixels" if w else "more pixels than Pillow decodes"
        raise ValueError(f"input image {path!r}: {size}: turb renders images of at most {m} x {m}") from None
    except (UnidentifiedImageError, OSError) as e:
        raise ValueError(f"input image {path!r}: not a readable image ({e})") from None


def _IMAGE_MAX():
    """The largest side of an image turb renders (turb.warp.MAX_SIDE)."""
    from ..warp import MAX_SIDE
    return MAX_SIDE


def _png_size(path):
    """(width, height) from a PNG's IHDR chunk (PNG spec 11.2.2), (0, 0) if not a PNG."""
    with open(path, "rb") as f:
        head = f.read(24)
    if len(head) < 24 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        return 0, 0
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


def _png_depth_colour(path):
    """(bit depth, colour type) from a PNG's IHDR chunk (PNG spec 11.2.2: bytes 24 and
    25 of the file), (0, 0) when the file is not a PNG."""
    with open(path, "rb") as f:
        head = f.read(26)
    if len(head) < 26 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        return 0, 0
    return head[24], head[25]


def _read_png16(path):
    """A 16-bit colour (RGB, RGBA) or grey+alpha PNG through pypng: Pillow opens these
    with 8 bits per sample. Values are v / 65535."""
    import png
    w, h = _png_size(path)
    if max(w, h) > _IMAGE_MAX():
        raise _too_large(path, w, h)
    try:
        w, h, rows, info = png.Reader(filename=path).asDirect()
        a = np.vstack([np.asarray(r, dtype=np.uint16) for r in rows])
    except (png.Error, OSError, ValueError) as e:
        raise ValueError(f"input image {path!r}: not a readable PNG ({e})") from None
    planes = info["planes"]
    a = a.reshape(h, w, planes).astype(np.float32) / np.float32(65535.0)
    if planes == 2:  # grey + alpha: as RGBA, the layout the other readers give
        a = np.concatenate([a[:, :, :1]] * 3 + [a[:, :, 1:]], axis=2)
    return a


def _read_tiff(path):
    """A TIFF's first page through tifffile (8/16-bit integer or 16/32/64-bit float
    samples, 1..4 channels): Pillow reads a float RGB TIFF as zeros. None when
    tifffile cannot decode it (e.g. a compression it needs imagecodecs for), so that
    Pillow tries."""
    import tifffile
    try:
        with tifffile.TiffFile(path) as tf:
            page = tf.pages[0]
            if max(page.imagewidth, page.imagelength) > _IMAGE_MAX():
                raise _too_large(path, page.imagewidth, page.imagelength)
            a = page.asarray()
            planar = page.planarconfig == tifffile.PLANARCONFIG.SEPARATE
    except ValueError as e:
        if "renders images of at most" in str(e):
            raise
        return None
    except Exception:  # noqa: BLE001  tifffile raises many types; Pillow then decides
        return None
    if planar and a.ndim == 3:
        a = np.moveaxis(a, 0, 2)
    if a.ndim == 3 and a.shape[2] == 2:  # grey + alpha
        a = np.concatenate([a[:, :, :1]] * 3 + [a[:, :, 1:]], axis=2)
    if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (1, 3, 4)):
        raise ValueError(f"input image {path!r}: TIFF of shape {a.shape}: must be H x W with 1, 2, 3 or 4 samples")
    if a.dtype == np.uint8:
        return a.astype(np.float32) / np.float32(255.0)
    if a.dtype == np.uint16:
        return a.astype(np.float32) / np.float32(65535.0)
    if a.dtype.kind == "f":
        return a.astype(np.float32)  # as stored, like EXR
    if a.dtype == np.bool_:
        return a.astype(np.float32)
    raise ValueError(f"input image {path!r}: TIFF samples of type {a.dtype}: must be 8/16-bit unsigned or float")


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


def write_image(path, a, half=False, compression="zip", png_level=None, channels=None):
    """Write float image a (H, W[, C]) to path; the format follows the extension.
    ``png_level``: zlib level 0..9 of a PNG (None: Pillow's default, 6); the pixels
    are the same at every level. ``channels``: the C channel names (default Y, RGB
    or RGBA by C); an EXR keeps any names, other formats hold Y, RGB or RGBA only
    (ValueError otherwise, nothing written)."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".exr":
        write_exr(path, a, channels=channels, half=half, compression=compression)
        return path
    if ext not in _PIL_EXT:
        raise ValueError(f"output {path!r}: unknown image format (use .exr, .png, .tif or .jpg)")
    c = a.shape[2] if np.ndim(a) == 3 else 1
    names = default_channels(c) if channels is None else list(channels)
    if names is None:
        raise ValueError(f"output {path!r}: a {ext} file holds 1, 3 or 4 channels (Y, RGB, RGBA), got {c}")
    check_output_channels(path, names)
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
