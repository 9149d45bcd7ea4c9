"""The manifest (one Parquet row per sample: its physics, settings, files and checksums)
and the dataset's record of its config and versions."""

import hashlib
import json

from ..params import _DERIVED
from ._files import _atomic_write_bytes
from .config import _OPTICS_COLUMNS, OUTPUTS, PARAM_INPUTS

_SCHEMA_CACHE = {}


#: The columns of a dataset with simulator_options.depth (dataset/depth.py): the depth file
#: (None for a built-in model), its sha256 and scale, and the plane ranges [m] of the scene.
DEPTH_COLUMNS = ("depth_file", "depth_sha256", "depth_scale", "depth_planes")


def _schema(clip=False, depth=False):
    import pyarrow as pa
    if depth:
        key = ("depth", clip)
        if key not in _SCHEMA_CACHE:
            f64, s = pa.float64(), pa.string()
            _SCHEMA_CACHE[key] = pa.schema(list(_schema(clip)) + [
                pa.field("depth_file", s), pa.field("depth_sha256", s), pa.field("depth_scale", f64),
                pa.field("depth_planes", pa.list_(f64))])
        return _SCHEMA_CACHE[key]
    if clip:  # a clip dataset's rows also have the clip's columns (clip.py)
        if "clip" not in _SCHEMA_CACHE:
            from .clip import clip_fields
            _SCHEMA_CACHE["clip"] = pa.schema(list(_schema()) + [pa.field(n, t) for n, t in clip_fields()])
        return _SCHEMA_CACHE["clip"]
    if "s" in _SCHEMA_CACHE:
        return _SCHEMA_CACHE["s"]
    f64, i64, s = pa.float64(), pa.int64(), pa.string()
    fields = [("index", i64), ("scene", i64), ("key", s), ("shard", s), ("seed", i64)]
    fields += [(n, f64) for n in PARAM_INPUTS]
    fields += [(n, f64) for n in _DERIVED]
    fields += [(n, f64) for n in _OPTICS_COLUMNS] + [("blur", s), ("psf_rms_px", f64),
                                                          ("rytov_variance", f64)]
    fields += [("sensor", s), ("wavelengths", pa.list_(f64))]
    fields += [("method", s), ("tolerance", f64), ("warp", s), ("simulator_options", s),
               ("covariance_error", f64), ("variance_error", f64), ("device", s), ("source", s),
               ("source_box", pa.list_(i64)), ("resample", s), ("resample_scale", f64),
               ("image_height", i64), ("image_width", i64),
               ("channels", i64)]
    fields += [(f"file_{o}", s) for o in OUTPUTS + ("json",)]
    fields += [(f"sha256_{o}", s) for o in OUTPUTS + ("json",)]
    _SCHEMA_CACHE["s"] = pa.schema(fields)
    return _SCHEMA_CACHE["s"]


def _write_parquet(path, rows, what):
    import pyarrow as pa
    import pyarrow.parquet as pq
    table = pa.Table.from_pylist(rows, schema=_schema(clip=bool(rows) and "clip_frames" in rows[0],
                                                      depth=bool(rows) and "depth_planes" in rows[0]))
    buf = pa.BufferOutputStream()
    pq.write_table(table, buf)
    _atomic_write_bytes(path, buf.getvalue().to_pybytes(), what)


def _read_parquet(path):
    import pyarrow.parquet as pq
    try:
        return pq.read_table(path).to_pylist()
    except Exception:  # a corrupt or foreign file: treat as absent, the shards get redone
        return None


def _versions():
    import platform
    v = {"python": platform.python_version()}
    from .. import _turb
    v["turb"] = _turb.version_string()  # turb.__version__, without importing the package from inside it
    for m in ("numpy", "dask", "distributed", "pyarrow", "PIL", "webdataset"):
        try:
            v[m] = __import__(m).__version__
        except (ImportError, AttributeError):
            pass
    return v


def _config_digest(cfg):
    return hashlib.sha256(json.dumps(cfg, sort_keys=True).encode()).hexdigest()
