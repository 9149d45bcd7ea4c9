"""Reading a generated dataset: :func:`open`, and the Params and Simulator of a manifest row."""

import builtins
import hashlib
import json
import os
from collections import OrderedDict

import numpy as np

from .._errors import TurbError, TurbIOError
from .config import OUTPUTS, PARAM_INPUTS
from .manifest import _read_parquet
from .shards import _decode, _read_members


def params_of(meta):
    """turb.Params of a manifest row: ``turb.Params(**{k: meta[k] for k in PARAM_INPUTS})``."""
    from ..params import Params
    return Params(**{k: meta[k] for k in PARAM_INPUTS})


def simulator_of(meta, context=None):
    """The turb.Simulator that rendered a manifest row (``.render(clean, meta["index"],
    method=meta["warp"])`` gives its ``distorted`` bit for bit)."""
    from ..simulator import Simulator
    opts = json.loads(meta["simulator_options"])
    shape = (meta["image_height"], meta["image_width"])
    if isinstance(opts.get("depth"), dict):  # a depth model or file (dataset/depth.py) -> its range map
        from .depth import depth_of_row
        opts["depth"] = depth_of_row(meta, params_of(meta), shape)
    return Simulator(params_of(meta), shape, seed=meta["seed"],
                     tolerance=meta["tolerance"], method=meta["method"], context=context, **opts)


class Dataset:
    """A generated dataset: ``len()``, iteration over samples, ``manifest`` rows.

    Each sample is a dict with ``meta`` (the manifest row) and ``clean``, ``distorted``,
    ``field`` (float32 H x W x C) for the outputs the dataset holds.
    """

    def __init__(self, path):
        self.path = os.path.abspath(os.fspath(path))
        man = os.path.join(self.path, "manifest.parquet")
        meta = os.path.join(self.path, "dataset.json")
        if not os.path.isfile(man) or not os.path.isfile(meta):
            raise TurbIOError(f"dataset {self.path!r}: no manifest.parquet / dataset.json "
                              f"(not a dataset, or not complete: rerun turb dataset to finish it)")
        with builtins.open(meta, encoding="utf-8") as fh:
            self.info = json.load(fh)
        rows = _read_parquet(man)
        if rows is None:
            raise TurbIOError(f"dataset {self.path!r}: manifest.parquet is unreadable")
        self.manifest = sorted(rows, key=lambda r: r["index"])
        self.layout = self.info["config"]["layout"]

    def __len__(self):
        return len(self.manifest)

    def _shards(self):
        """(shard, its manifest rows, its members {name: bytes}) per shard, in index order: each
        shard is read once."""
        by_shard = OrderedDict()
        for r in self.manifest:
            by_shard.setdefault(r["shard"], []).append(r)
        for shard, rows in by_shard.items():
            members = _read_members(os.path.join(self.path, "shards", shard), self.layout)
            if members is None:
                raise TurbIOError(f"dataset {self.path!r}: shard {shard} is missing or unreadable")
            yield shard, rows, members

    def __iter__(self):
        for shard, rows, members in self._shards():
            for r in rows:
                s = {"meta": r}
                for o in OUTPUTS:
                    if r[f"file_{o}"]:
                        s[o] = self._member(shard, members, r[f"file_{o}"], r.get(f"sha256_{o}"))
                    elif r.get(f"files_{o}"):  # a clip: (frames, H, W, C)
                        s[o] = np.stack([self._member(shard, members, n, h)
                                         for n, h in zip(r[f"files_{o}"], r[f"sha256s_{o}"])])
                yield s

    def read_frames(self, index, a, b, outputs=None):
        """Frames [a, b) of clip ``index``, reading only their members from its shard.

        Parameters
        ----------
        index : int
            The clip's sample index (the manifest's ``index``).
        a, b : int
            The window, 0 <= a < b <= the clip's frames.
        outputs : sequence of str, optional
            Per-frame outputs to read (default: all the dataset holds).

        Returns
        -------
        dict
            ``meta`` (the manifest row), ``frames`` (the Simulator frame indices
            ``clip_t0 + a .. clip_t0 + b - 1``) and per output a float32 array
            (b - a, H, W, C), each member checked against the manifest's sha256.

        Raises
        ------
        turb.InvalidArgumentError
            Not a clip dataset, no such index, a window outside the clip, an unknown output.
        turb.TurbIOError
            A missing, unreadable or corrupt member.
        """
        from .._errors import InvalidArgumentError
        from .clip import FRAME_OUTPUTS, window
        from .shards import _read_named
        if "clip" not in self.info["config"]:
            raise InvalidArgumentError(f"dataset {self.path!r} holds single frames, not clips: "
                                       f"read_frames needs a config with \"clip\"")
        rows = self._by_index()
        from .config import _is_int
        if not _is_int(index) or int(index) not in rows:
            raise InvalidArgumentError(f"index = {index!r}: must be a clip's index, 0..{len(self) - 1}")
        r = rows[int(index)]
        a, b = window(r["clip_frames"], a, b)
        held = [o for o in FRAME_OUTPUTS if r.get(f"files_{o}")]
        if outputs is None:
            outputs = held
        if isinstance(outputs, str) or any(o not in held for o in outputs):
            raise InvalidArgumentError(f"outputs = {outputs!r}: must be a list of the clip's outputs {held}")
        want = {o: list(zip(r[f"files_{o}"][a:b], r[f"sha256s_{o}"][a:b])) for o in outputs}
        members = _read_named(os.path.join(self.path, "shards", r["shard"]), self.layout,
                              [n for o in outputs for n, _ in want[o]])
        if members is None:
            raise TurbIOError(f"dataset {self.path!r}: shard {r['shard']} is missing or unreadable")
        out = {"meta": r, "frames": list(range(r["clip_t0"] + a, r["clip_t0"] + b))}
        for o in outputs:
            out[o] = np.stack([self._member(r["shard"], members, n, h) for n, h in want[o]])
        return out

    def _by_index(self):
        if getattr(self, "_index", None) is None:
            self._index = {r["index"]: r for r in self.manifest}
        return self._index

    def _member(self, shard, members, name, sha256):
        """The decoded member ``name`` of ``shard``, checked against the manifest's sha256:
        a corrupt file raises TurbIOError naming the shard and the member."""
        where = f"dataset {self.path!r}: shard {shard}, member {name}"
        if name not in members:
            raise TurbIOError(f"{where}: missing from the shard")
        data = members[name]
        if sha256 is not None and hashlib.sha256(data).hexdigest() != sha256:
            raise TurbIOError(f"{where}: corrupt (its sha256 is not the manifest's); rerun turb dataset "
                              f"into this folder, which renders again the shards that fail their checksums")
        try:
            return _decode(data, name)
        except (TurbError, ValueError, OSError) as e:
            raise TurbIOError(f"{where}: not readable ({type(e).__name__})") from None


def read_frames(path, index, a, b, outputs=None):
    """Frames [a, b) of clip ``index`` of the dataset in ``path``
    (:meth:`Dataset.read_frames`; only those members are read)."""
    return Dataset(path).read_frames(index, a, b, outputs)


def open(path):  # noqa: A001  (turb.dataset.open mirrors the usual reader name)
    """Open a generated dataset folder for reading; iterate it for the samples.

    Returns
    -------
    Dataset
    """
    return Dataset(path)
