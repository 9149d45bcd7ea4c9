"""Training sets at scale: clean / distorted / field samples with their physics, on Dask.

A dataset is a pure function of its config: sample ``k`` belongs to scene
``k // frames_per_scene``; the scene's physical parameters (and, by default, its source
image) are drawn from counter-based Philox streams keyed on ``(seed, scene)``, and the
distortion is frame ``k`` of a :class:`turb.Simulator` with the dataset's seed. No state
is carried from one sample to the next, so the work splits into shards that any worker
renders in any order, and the same config gives the same bytes on one machine or many.

Layout of the output folder ``DIR``::

    DIR/dataset.json              config, library and dependency versions, date
    DIR/manifest.parquet          one row per sample (see MANIFEST below)
    DIR/shards/shard-000000.tar   WebDataset shards: KEY.clean.exr, KEY.distorted.exr,
                                  KEY.field.exr, KEY.json  (KEY = 9-digit sample index)

(``"layout": "folder"`` writes ``DIR/shards/shard-000000/KEY.*`` instead.) Every shard
is written to a temporary name, fsynced and renamed, so it is complete or absent; a
rerun verifies the shards present against the checksums of the manifest and renders
only the missing ones. :func:`export` rewrites a dataset for TMT (mp4), DATUM (LMDB) or
single-frame networks (PNG pairs).
"""

from . import checks  # noqa: F401  (registers the whole-config checks in config.VALIDATORS)
from . import clip_checks  # noqa: F401  (registers the clip and frozen-flow checks after them)
from . import depth_checks  # noqa: F401  (registers the depth checks: combinations first, depth files last)
from .config import (
    DISTRIBUTIONS,
    FORMATS,
    LAYOUTS,
    OUTPUTS,
    PARAM_INPUTS,
    DatasetConfigError,
    DatasetWarning,
    load_config,
    validate_config,
)
from .exporters import EXPORT_LAYOUTS, ExportError, export
from .reader import Dataset, open, params_of, read_frames, simulator_of  # noqa: A004  (turb.dataset.open: the reader)
from .run import default_workers, generate, warm_up
from .sampling import image_choice, scene_of
from .shards import decode_exr, num_shards, shard_name, wds_decoder
from .worker import render_shard

__all__ = ["generate", "open", "validate_config", "load_config", "DatasetConfigError", "DatasetWarning",
           "params_of", "simulator_of", "read_frames", "PARAM_INPUTS", "OUTPUTS", "export", "ExportError",
           "EXPORT_LAYOUTS",
           # also public: the reader's class, the config's choices, the pure functions of (seed, k)
           # and the shard helpers (docs/dataset.md, bench/bench_dataset.py)
           "Dataset", "DISTRIBUTIONS", "FORMATS", "LAYOUTS", "scene_of", "image_choice", "shard_name",
           "num_shards", "render_shard", "default_workers", "warm_up", "wds_decoder", "decode_exr"]
