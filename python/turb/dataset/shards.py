"""Shards: their names and sample ranges, the encoding of their members (EXR, npy), and
writing, reading and verifying them."""

import builtins
import hashlib
import io
import os
import tarfile
import tempfile

import numpy as np

from ..io.atomic import atomic_path
from ._files import _io_error
from .config import OUTPUTS


def shard_name(cfg, j):
    return f"shard-{j:06d}" + (".tar" if cfg["layout"] == "tar" else "")


def _shard_range(cfg, j):
    n, sps = cfg["samples"], cfg["samples_per_shard"]
    return j * sps, min(n, (j + 1) * sps)


def num_shards(cfg):
    return -(-cfg["samples"] // cfg["samples_per_shard"])


def _decode(data, ext):
    if ext.endswith("npy"):
        return np.load(io.BytesIO(data), allow_pickle=False)
    return decode_exr(data)


def wds_decoder(key, data):
    """A WebDataset decoder for the shards' .exr and .npy members (float32 H x W x C);
    other members go to webdataset's own decoders (``.json`` becomes a dict).

    Examples
    --------
    >>> ds = wds.WebDataset(urls).decode(turb.dataset.wds_decoder).to_tuple("distorted.exr", "json")
    """
    if key.endswith(".exr") or key == "exr":
        return decode_exr(data)
    if key.endswith(".npy") or key == "npy":
        return np.load(io.BytesIO(data), allow_pickle=False)
    return None


def decode_exr(data):
    """float32 (H, W, C) array of an EXR file's bytes (a WebDataset decoder helper).

    Raises
    ------
    turb.TurbError
        Bytes that are not a readable EXR; the message names no temporary file (the
        bytes pass through one, which the caller never sees).
    """
    from .._errors import TurbError
    from ..io.exr import read_exr
    fd, path = tempfile.mkstemp(suffix=".exr")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        try:
            return read_exr(path)[0]
        except TurbError as e:
            raise type(e)(str(e).replace(f'"{path}"', "EXR bytes").replace(path, "EXR bytes"),
                          getattr(e, "status", None)) from None
    finally:
        os.unlink(path)


def _write_shard(path, members, layout):
    """Write a shard complete or not at all: temporary name, fsync, rename (a folder shard
    replacing a corrupt one removes it just before the rename)."""
    try:
        with atomic_path(path, fsync=True, directory=layout != "tar") as tmp:
            if layout == "tar":
                with builtins.open(tmp, "wb") as fh:
                    with tarfile.open(fileobj=fh, mode="w", format=tarfile.USTAR_FORMAT) as tf:
                        for name, data in members:
                            ti = tarfile.TarInfo(name)  # fixed metadata: same bytes on every run
                            ti.size, ti.mtime, ti.mode, ti.uid, ti.gid = len(data), 0, 0o644, 0, 0
                            ti.uname = ti.gname = ""
                            tf.addfile(ti, io.BytesIO(data))
            else:
                for name, data in members:
                    with builtins.open(os.path.join(tmp, name), "wb") as fh:
                        fh.write(data)
    except OSError as e:
        raise _io_error("shard", path, e) from None


def _read_members(path, layout):
    """{name: bytes} of a shard, or None if it is missing or unreadable."""
    try:
        if layout == "tar":
            out = {}
            with tarfile.open(path, "r:") as tf:
                for ti in tf:
                    if ti.isfile():
                        out[ti.name] = tf.extractfile(ti).read()
            return out
        return {n: builtins.open(os.path.join(path, n), "rb").read() for n in sorted(os.listdir(path))}
    except (OSError, tarfile.TarError):
        return None


def _read_named(path, layout, names):
    """{name: bytes} of the named members of a shard only (a tar is scanned header by header
    and only those members' data is read), or None if the shard is missing or unreadable.
    A name the shard lacks is absent from the result."""
    want = set(names)
    try:
        if layout == "tar":
            out = {}
            with tarfile.open(path, "r:") as tf:
                for ti in tf:
                    if ti.isfile() and ti.name in want:
                        out[ti.name] = tf.extractfile(ti).read()
                        if len(out) == len(want):
                            break
            return out
        out = {}
        for n in names:
            p = os.path.join(path, n)
            if os.path.isfile(p):
                with builtins.open(p, "rb") as fh:
                    out[n] = fh.read()
        if not os.path.isdir(path):
            return None
        return out
    except (OSError, tarfile.TarError):
        return None


def _shard_ok(path, rows, layout):
    """True if the shard holds exactly the files of its manifest rows, checksums matching."""
    if not os.path.exists(path):
        return False
    got = _read_members(path, layout)
    if got is None:
        return False
    want = {}
    for r in rows:
        for o in OUTPUTS + ("json",):
            if r.get(f"file_{o}"):
                want[r[f"file_{o}"]] = r[f"sha256_{o}"]
            # a clip's per-frame members (clip.py)
            want.update(zip(r.get(f"files_{o}") or (), r.get(f"sha256s_{o}") or ()))
    if set(got) != set(want):
        return False
    return all(hashlib.sha256(got[n]).hexdigest() == h for n, h in want.items())
