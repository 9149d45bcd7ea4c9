"""Exporters: a generated dataset rewritten in the layouts that turbulence-mitigation
codes read as is.

``tmt``
    ``OUT/{gt,turb,blur}/NAME.mp4``: TMT's ``DataLoaderTurbVideo`` (Zhang et al.,
    xg416/TMT, ``code/data/dataset_video_train.py``) lists ``root/gt`` and opens the
    same file name under ``turb`` and ``blur`` with ``cv2.VideoCapture``.
``datum``
    LMDB environments ``OUT/{split}_{gt,turb,tilt,blur}`` and ``OUT/{split}_info.json``:
    DATUM's ``DataLoaderTurbVideo`` (xg416/DATUM, ``code/data/dataset_LMDB_train.py``,
    written by its ``code/make_lmdb.py``) reads the key ``"{video_name}_{frame:05d}"``,
    a raw ``uint8`` H x W x 3 frame in OpenCV's BGR order, and from the info JSON every
    value that is a dict (``video_name``, ``h``, ``w``, ``length``, ``turb_level``)
    beside ``num_videos`` and ``num_frames``.
``pairs``
    ``OUT/{clean,distorted,tilt,blur}/NAME.png`` (and ``OUT/field/NAME.exr``, float32
    dx, dy), matched by name, for single-frame networks.

Every layout also gets ``OUT/meta/NAME.json`` (the manifest rows of the video or pair,
its transfer, fps and turb level) and ``OUT/export.json`` (where it came from).

A video is a clip (a sample stored as ``KEY.<output>.<f:05d>.<ext>`` members) or, for
single-frame datasets, a scene's ``frames_per_scene`` samples when the scene shares one
image (``image_per`` ``"scene"``), else one sample (a video of length 1). NAME is the KEY
of its first sample. A pair is one sample (NAME = KEY), or frame f of a clip (NAME =
KEY_fffff).

Tone: turb reads 8-bit images as code value / 255 without linearising them, so the
dataset's floats carry the source's own encoding; ``transfer="none"`` (the default)
stores ``round(clip(v, 0, 1) * 255)`` (an 8-bit source's clean image comes back as its
own bytes), ``"srgb"`` first applies the IEC 61966-2-1 encoding, for datasets whose
floats are linear light (linear EXR sources); a distorted frame that the sensor's tone
curve already encoded is not encoded twice.

The whole output is written in a temporary folder beside ``OUT`` and renamed onto it
when complete: a failed or interrupted export leaves nothing.
"""

from __future__ import annotations

import builtins
import datetime
import hashlib
import json
import math
import os
import time
from typing import Any

import numpy as np

from .._errors import InvalidArgumentError, TurbIOError

__all__ = ["export", "EXPORT_LAYOUTS", "TRANSFERS", "ExportError", "srgb_encode"]

#: the layouts :func:`export` writes
EXPORT_LAYOUTS = ("tmt", "datum", "pairs")
#: float -> 8-bit transfers
TRANSFERS = ("none", "srgb")
#: the folder (TMT, pairs) or LMDB (DATUM) name of each dataset output
FOLDER_OF = {
    "tmt": {"clean": "gt", "distorted": "turb", "blur": "blur"},
    "datum": {"clean": "gt", "distorted": "turb", "tilt": "tilt", "blur": "blur"},
    "pairs": {"clean": "clean", "distorted": "distorted", "tilt": "tilt", "blur": "blur", "field": "field"},
}
#: outputs a layout cannot do without (TMT's loader opens blur/NAME.mp4 for every video)
REQUIRED = {"tmt": ("clean", "distorted", "blur"), "datum": ("clean", "distorted"), "pairs": ("distorted",)}
#: frame rate of the videos of a single-frame dataset (its frames carry no time)
DEFAULT_FPS = 25.0


class ExportError(InvalidArgumentError):
    """An export's arguments are invalid; the message names the argument and what it accepts."""


def _err(field, msg):
    return ExportError(f"dataset export: {field}: {msg}")


def srgb_encode(v: np.ndarray) -> np.ndarray:
    """The sRGB encoding of IEC 61966-2-1 applied to clip(v, 0, 1): 12.92 v below
    0.0031308, else 1.055 v^(1/2.4) - 0.055 (float32)."""
    v = np.clip(np.nan_to_num(np.asarray(v, dtype=np.float32), nan=0.0), 0.0, 1.0)
    hi = np.float32(1.055) * np.power(v, np.float32(1 / 2.4)) - np.float32(0.055)
    return np.where(v <= np.float32(0.0031308), np.float32(12.92) * v, hi).astype(np.float32)


def to_code_values(v: np.ndarray, transfer: str) -> np.ndarray:
    """uint8 code values of a float frame: ``round(clip(t(v), 0, 1) * 255)``, t the
    transfer (identity for ``"none"``), rounding half to even, NaN -> 0 (the rule of
    turb's PNG and video writers)."""
    from ..io.video import quantize
    return quantize(srgb_encode(v) if transfer == "srgb" else v, 8)


def _finite(x):
    """x with non-finite floats replaced by None (strict JSON)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def _split_member(name):
    """(key, output, frame or None, ext) of a shard member ``KEY.out.ext`` or
    ``KEY.out.FFFFF.ext``; None for any other name (``KEY.json``)."""
    parts = name.split(".")
    if len(parts) == 3:
        return parts[0], parts[1], None, parts[2]
    if len(parts) == 4 and parts[2].isdigit():
        return parts[0], parts[1], int(parts[2]), parts[3]
    return None


def _sensor_encoded(row):
    """True when the sample's distorted frame already went through a tone curve (the sensor's srgb/gamma)."""
    s = row.get("sensor")
    if not s:
        return False
    try:
        return str(json.loads(s).get("tone", "linear")).lower() != "linear"
    except (ValueError, AttributeError):
        return False


def _check(ds_path, out, layout, split, transfer, crf, blur):
    """Every check that can fail, before anything is read or written; returns the Dataset."""
    from . import reader
    if not isinstance(layout, str) or layout not in EXPORT_LAYOUTS:
        raise _err("layout", f"must be one of {', '.join(EXPORT_LAYOUTS)}, got {layout!r}")
    if not isinstance(transfer, str) or transfer not in TRANSFERS:
        raise _err("transfer", f"must be one of {', '.join(TRANSFERS)}, got {transfer!r}")
    if not isinstance(split, str) or not split or not all(c.isalnum() or c in "-_" for c in split):
        raise _err("split", f"must be a non-empty name of letters, digits, - and _, got {split!r}")
    if crf is not None and (isinstance(crf, bool) or not isinstance(crf, (int, np.integer)) or not 0 <= crf <= 51):
        raise _err("crf", f"must be an integer in 0..51 (0 = lossless RGB), got {crf!r}")
    if crf is not None and layout != "tmt":
        raise _err("crf", f"only for layout tmt (mp4); layout {layout} stores 8-bit frames losslessly")
    if not isinstance(out, (str, os.PathLike)) or not os.fspath(out):
        raise _err("out", f"must be a folder path, got {out!r}")
    out = os.path.abspath(os.fspath(out))
    src = os.path.abspath(os.fspath(ds_path))
    if not os.path.isdir(src):
        raise _err("dataset", f"{src!r} is not a folder")
    if os.path.exists(out) and not (os.path.isdir(out) and not os.listdir(out)):
        raise _err("out", f"{out!r} exists; give a new folder (an export never replaces files)")
    rs, ro = os.path.realpath(src), os.path.realpath(out)
    if ro == rs or ro.startswith(rs + os.sep) or rs.startswith(ro + os.sep):
        raise _err("out", f"{out!r} overlaps the dataset folder {src!r}; give a folder outside it")
    parent = os.path.dirname(out)
    if not os.path.isdir(parent):
        raise _err("out", f"its parent folder {parent!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise _err("out", f"its parent folder {parent!r} is not writable")
    try:
        ds = reader.open(src)
    except TurbIOError as e:
        raise _err("dataset", str(e)) from None
    outputs = ds.info["config"]["outputs"]
    need = [o for o in REQUIRED[layout] if not (o == "blur" and not blur)]
    missing = [o for o in need if o not in outputs]
    if missing:
        hint = (' (TMT\'s loader opens blur/NAME.mp4 for every video: render with "blur" in outputs, '
                'or pass blur=False / --no-blur for gt and turb only)' if "blur" in missing else "")
        raise _err("layout", f"{layout} needs the outputs {', '.join(need)}; the dataset has "
                             f"{', '.join(outputs)}{hint}")
    if layout == "tmt":
        from ..io.video import check_container_args
        check_container_args("x.mp4", "h264", crf, 8, DEFAULT_FPS)  # PyAV present
        h, w = ds.info["config"]["size"]
        if min(h, w) < 2:
            raise _err("layout", f"tmt: h264 needs frames of at least 2 x 2, the dataset's are {h} x {w}")
    if layout == "datum":
        try:
            import lmdb  # noqa: F401
        except ImportError:
            raise ImportError("layout datum needs the lmdb package: pip install lmdb") from None
    return ds


def _units(ds):
    """(row, {output: [(member, bytes) per frame]}, is_clip) per sample, in index order; a
    clip's once-stored output (its clean image) is repeated over its frames."""
    for shard, rows, members in ds._shards():
        sums = {}
        for r in rows:
            for k, name in r.items():
                h = (r.get("sha256_" + k[5:]) if k.startswith("file_")
                     else r.get("sha256s_" + k[6:]) if k.startswith("files_") else None)  # a clip's frames
                if isinstance(name, str) and isinstance(h, str):
                    sums[name] = h
                elif isinstance(name, list) and isinstance(h, list):  # per-frame names and sums
                    sums.update(zip(name, h))
        per_key = {}
        for name in members:
            p = _split_member(name)
            if p is not None:
                per_key.setdefault(p[0], {}).setdefault(p[1], {})[p[2]] = name
        for r in rows:
            got = per_key.get(r["key"], {})
            n = max((len([f for f in v if f is not None]) for v in got.values()), default=0) or 1
            frames = {}
            for o, by_f in got.items():
                names = [by_f[None]] * n if list(by_f) == [None] else [by_f[f] for f in sorted(by_f)]
                if len(names) != n:
                    raise TurbIOError(f"dataset {ds.path!r}: shard {shard}, sample {r['key']}: output {o} has "
                                      f"{len(names)} frames, the others {n}")
                for name in set(names):
                    if name in sums and hashlib.sha256(members[name]).hexdigest() != sums[name]:
                        raise TurbIOError(f"dataset {ds.path!r}: shard {shard}, member {name}: corrupt (its "
                                          f"sha256 is not the manifest's)")
                frames[o] = [(name, members[name]) for name in names]
            yield r, frames, any(f is not None for v in got.values() for f in v)


def _videos(ds, by_scene):
    """(rows, {output: [(member, bytes)]}) per video, in index order (see the module docstring):
    a clip, or with ``by_scene`` a scene's samples, else one sample."""
    cur, rows, frames = None, [], {}
    for r, f, clip in _units(ds):
        gk = ("clip", r["index"]) if clip else (("scene", r["scene"]) if by_scene else ("sample", r["index"]))
        if rows and (gk != cur or clip):
            yield rows, frames
            rows, frames = [], {}
        cur = gk
        rows.append(r)
        for o, v in f.items():
            frames.setdefault(o, []).extend(v)
    if rows:
        yield rows, frames


def _decode(member):
    from .shards import _decode as dec
    name, data = member
    return dec(data, name)


def _fps_of(rows):
    fps = rows[0].get("fps")
    return float(fps) if isinstance(fps, (int, float)) and fps and math.isfinite(fps) and fps > 0 else DEFAULT_FPS


def _meta(rows, name, layout, transfer, length, h, w, c, fps):
    """The per-video (or per-pair) JSON record."""
    d0r = rows[0].get("d_over_r0")
    enc = _sensor_encoded(rows[0])
    return _finite({
        "video_name": name, "h": int(h), "w": int(w), "length": int(length), "channels": int(c),
        "turb_level": d0r, "turb_level_is": "D/r0 of the scene (manifest column d_over_r0)",
        "fps": fps, "layout": layout,
        "transfer": transfer, "code_values": "round(clip(t(v), 0, 1) * 255), t = " +
        ("IEC 61966-2-1 sRGB encoding" if transfer == "srgb" else "identity (the dataset's values as stored)"),
        "distorted_tone_from_sensor": enc,
        "samples": [int(r["index"]) for r in rows], "rows": rows,
    })


def _write_json(path, obj):
    with builtins.open(path, "w", encoding="utf-8") as fh:
        json.dump(obj, fh, indent=1, sort_keys=True, allow_nan=False)


class _Datum:
    """DATUM's LMDB environments (one per modality) and its info JSON."""

    def __init__(self, root, split, modalities, estimate):
        import lmdb
        self.lmdb, self.root, self.split = lmdb, root, split
        self.map_size = {m: max(1 << 20, 2 * estimate) for m in modalities}
        self.env = {m: lmdb.open(os.path.join(root, f"{split}_{m}"), map_size=self.map_size[m], subdir=True,
                                 meminit=False) for m in modalities}
        self.info, self.frames = {}, 0

    def put(self, modality, name, codes):
        """Store a video's frames (uint8 H x W x C, RGB) under name_00000, name_00001, ... in one
        transaction; the map grows and the transaction is redone when it is full."""
        vals = []
        for fi, q in enumerate(codes):
            bgr = np.repeat(q, 3, axis=2) if q.shape[2] == 1 else q[:, :, 2::-1]
            vals.append((f"{name}_{fi:05d}".encode(), np.ascontiguousarray(bgr).tobytes()))
        env = self.env[modality]
        while True:
            try:
                with env.begin(write=True) as txn:
                    for k, v in vals:
                        txn.put(k, v)
                return
            except self.lmdb.MapFullError:
                self.map_size[modality] *= 2
                env.set_mapsize(self.map_size[modality])

    def add_info(self, meta):
        self.info[str(len(self.info))] = meta
        self.frames += meta["length"]

    def close(self):
        for e in self.env.values():
            e.sync(True)
            e.close()
        info = dict(self.info, num_videos=len(self.info), num_frames=self.frames)
        _write_json(os.path.join(self.root, f"{self.split}_info.json"), info)


def export(dataset: str | os.PathLike, out: str | os.PathLike, layout: str = "pairs", *, split: str = "train",
           transfer: str = "none", crf: int | None = None, blur: bool = True, progress: bool = False) -> dict[str, Any]:
    """Write the dataset in folder ``dataset`` to the new folder ``out`` in ``layout``.

    Parameters
    ----------
    dataset : str or os.PathLike
        A complete dataset folder of ``turb dataset`` (manifest.parquet, dataset.json, shards).
    out : str or os.PathLike
        The folder to create (absent or empty; its parent must exist, outside ``dataset``).
    layout : {"tmt", "datum", "pairs"}
        See the module docstring.
    split : str
        DATUM's split name: the LMDBs are ``{split}_gt``, ... and ``{split}_info.json``.
    transfer : {"none", "srgb"}
        Float -> 8-bit transfer (module docstring), recorded in every meta JSON.
    crf : int, optional
        tmt only: h264 quality 0..51 (default 18, lossy YUV 4:2:0; 0 = lossless RGB 4:4:4).
    blur : bool
        tmt only: False exports gt and turb without the blur folder TMT's training loader opens.
    progress : bool
        A progress bar (samples) on stderr.

    Returns
    -------
    dict
        ``videos``, ``frames`` (per output folder), ``seconds``, ``out``, ``layout``.

    Raises
    ------
    ExportError
        A bad argument (naming it), before anything is read or written.
    turb.TurbIOError
        A missing, unreadable or corrupt shard; ``out`` is then not created.
    """
    from ..io.atomic import atomic_path
    ds = _check(dataset, out, layout, split, transfer, crf, blur)
    out = os.path.abspath(os.fspath(out))
    cfg = ds.info["config"]
    folders = {o: f for o, f in FOLDER_OF[layout].items() if o in cfg["outputs"] and (blur or o != "blur")}
    h, w = cfg["size"]
    c = cfg.get("channels", 3)
    from .run import _Progress
    bar = _Progress(len(ds.manifest), enabled=progress)  # samples (a clip is one)
    t0 = time.perf_counter()
    nvid = nframes = 0
    try:
        with atomic_path(out, fsync=True, directory=True) as tmp:
            os.makedirs(os.path.join(tmp, "meta"))
            for f in folders.values():
                if layout != "datum":
                    os.makedirs(os.path.join(tmp, f))
            datum = None
            if layout == "datum":
                est = sum(int(r.get("clip_frames") or 1) for r in ds.manifest) * h * w * 3
                datum = _Datum(tmp, split, [folders[o] for o in folders], est)
            try:
                by_scene = layout != "pairs" and cfg.get("image_per", "scene") == "scene"
                for rows, frames in _videos(ds, by_scene):
                    name = rows[0]["key"]
                    length = len(frames["distorted"]) if "distorted" in frames else len(next(iter(frames.values())))
                    fps = _fps_of(rows)
                    enc = _sensor_encoded(rows[0])
                    meta = _meta(rows, name, layout, transfer, length, h, w, c, fps)
                    _write_video(tmp, layout, name, frames, folders, transfer, enc, crf, fps, h, w, c, datum)
                    if datum is not None:
                        datum.add_info({k: meta[k] for k in ("video_name", "h", "w", "length", "turb_level",
                                                             "fps", "transfer", "channels", "samples")})
                    _write_json(os.path.join(tmp, "meta", name + ".json"), meta)
                    nvid += 1
                    nframes += length
                    bar.update(len(rows))
            finally:
                if datum is not None:
                    datum.close()
            from .. import _turb  # turb.__version__, without importing the package from inside it
            from .manifest import _config_digest
            _write_json(os.path.join(tmp, "export.json"), _finite({
                "dataset": ds.path, "config_sha256": ds.info.get("config_sha256") or _config_digest(cfg),
                "layout": layout, "split": split if layout == "datum" else None, "transfer": transfer,
                "crf": (18 if crf is None else crf) if layout == "tmt" else None,
                "folders": folders, "videos": nvid, "frames": nframes, "turb": _turb.version_string(),
                "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}))
    finally:
        bar.close()
    return {"videos": nvid, "frames": nframes, "seconds": time.perf_counter() - t0, "out": out, "layout": layout}


def _write_video(tmp, layout, name, frames, folders, transfer, enc, crf, fps, h, w, c, datum):
    """One video (or pair) of every output in ``folders``."""
    for o, folder in folders.items():
        members = frames.get(o)
        if members is None:
            continue
        t = "none" if (o == "distorted" and enc) else transfer
        if o == "field":  # pairs only: the float field as stored (EXR members copied, npy re-encoded)
            for fi, m in enumerate(members):
                p = os.path.join(tmp, folder, (name if len(members) == 1 else f"{name}_{fi:05d}") + ".exr")
                if m[0].endswith(".exr"):
                    with builtins.open(p, "wb") as fh:
                        fh.write(m[1])
                else:
                    from ..io.exr import write_exr
                    write_exr(p, _decode(m), channels=("dx", "dy"))
            continue
        if layout == "tmt":
            from ..io.video import VideoWriter
            vw = VideoWriter(os.path.join(tmp, folder, name + ".mp4"), h, w, c, fps=fps, codec="h264", crf=crf)
            with vw:
                for m in members:
                    a = _decode(m)
                    vw.write(srgb_encode(a) if t == "srgb" else a)
        elif layout == "datum":
            datum.put(folder, name, [_codes(_decode(m), t) for m in members])
        else:
            from PIL import Image
            for fi, m in enumerate(members):
                q = _codes(_decode(m), t)
                p = os.path.join(tmp, folder, (name if len(members) == 1 else f"{name}_{fi:05d}") + ".png")
                Image.fromarray(q[:, :, 0] if q.shape[2] == 1 else q).save(p, format="PNG", compress_level=1)


def _codes(a, transfer):
    a = np.asarray(a)
    if a.ndim == 2:
        a = a[:, :, None]
    return to_code_values(a, transfer)
