"""Reading a generated dataset: :func:`open`, and the Params and Simulator of a manifest row."""

import builtins
import hashlib
import json
import os
from collections import OrderedDict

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
    if isinstance(opts.get("depth"), dict):  # a depth model (dataset/depth.py) -> its range map
        from .depth import depth_array
        opts["depth"] = depth_array(opts["depth"], params_of(meta), shape)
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

    def __iter__(self):
        by_shard = OrderedDict()
        for r in self.manifest:
            by_shard.setdefault(r["shard"], []).append(r)
        for shard, rows in by_shard.items():
            members = _read_members(os.path.join(self.path, "shards", shard), self.layout)
            if members is None:
                raise TurbIOError(f"dataset {self.path!r}: shard {shard} is missing or unreadable")
            for r in rows:
                s = {"meta": r}
                for o in OUTPUTS:
                    if r[f"file_{o}"]:
                        s[o] = self._member(shard, members, r[f"file_{o}"], r.get(f"sha256_{o}"))
                yield s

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


def open(path):  # noqa: A001  (turb.dataset.open mirrors the usual reader name)
    """Open a generated dataset folder for reading; iterate it for the samples.

    Returns
    -------
    Dataset
    """
    return Dataset(path)
