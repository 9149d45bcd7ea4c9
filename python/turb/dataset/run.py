"""The run loop of :func:`turb.dataset.generate`: the output folder and its lock, resume from
the shards that verify, the Dask cluster, and the manifest at the end."""

import builtins
import datetime
import json
import os
import sys
import tempfile
import time

from .._errors import InvalidArgumentError, TurbError, TurbIOError, UnsupportedError
from ._files import _atomic_write_bytes, _io_error, _remove, is_temporary
from .config import DatasetConfigError, _is_int, validate_config
from .manifest import _config_digest, _read_parquet, _versions, _write_parquet
from .shards import _shard_ok, _shard_range, _write_shard, num_shards, shard_name
from .worker import render_shard


def _check_out_dir(d):
    try:
        os.makedirs(os.path.join(d, "shards"), exist_ok=True)
        os.makedirs(os.path.join(d, ".parts"), exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".turb-probe-", dir=d)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise TurbIOError(f"dataset: output folder {d!r} cannot be created or written: "
                          f"{e.strerror or e}") from None


class _Progress:
    """A one-line progress bar on stderr: samples, samples/s, ETA."""

    def __init__(self, total, done=0, stream=None, enabled=True):
        self.total, self.done0, self.done = total, done, done
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.t0 = time.perf_counter()

    def update(self, n):
        self.done += n
        if not self.enabled:
            return
        el = time.perf_counter() - self.t0
        rate = (self.done - self.done0) / el if el > 0 else 0.0
        left = self.total - self.done
        eta = f"{left / rate:.0f} s" if rate > 0 else "?"
        m = int(30 * self.done / max(1, self.total))
        self.stream.write(f"\r[{'#' * m}{'.' * (30 - m)}] {self.done}/{self.total} samples, "
                          f"{rate:.2f} samples/s, ETA {eta}   ")
        self.stream.flush()

    def close(self):
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def default_workers():
    """One worker per OpenCL device (PoCL already uses every core of a CPU device)."""
    try:
        from ..device import devices
        return max(1, len(devices()))
    except Exception:
        return 1


def _start_cluster(workers):
    """A LocalCluster of `workers` processes with one thread each (spawned with this
    interpreter, so they import the same turb); its dashboard on a free port."""
    import logging

    import dask
    from distributed import Client, LocalCluster
    # spawn, whatever the user's dask config says: this process may hold an OpenCL
    # context already (devices() above), which a forked child must not inherit
    with dask.config.set({"distributed.worker.multiprocessing-method": "spawn"}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.ERROR)
    return cluster, Client(cluster)


def _dashboard(client, own):
    """The dashboard link, if the scheduler serves one (a local one needs bokeh)."""
    try:
        if own:
            import bokeh  # noqa: F401  (without it the page only asks to install bokeh)
        if "dashboard" in client.scheduler_info().get("services", {}):
            return client.dashboard_link
    except Exception:
        pass
    return None


def generate(config, out, client=None, *, workers=None, scheduler=None, progress=True,
             on_shard=None, log=None):
    """Generate (or complete) a dataset in folder ``out``.

    Parameters
    ----------
    config : dict or str or os.PathLike
        The config (see docs/dataset.md), or a .json / .toml file.
    out : str or os.PathLike
        Output folder; created if needed. A folder holding part of the same dataset is
        completed (shards that verify against their checksums are kept).
    client : distributed.Client, optional
        Run on this client's cluster. Default: ``scheduler`` if given, else a
        LocalCluster of ``workers`` processes with one thread each.
    workers : int, optional
        Worker processes of the LocalCluster (default: one per OpenCL device);
        0 runs in this process with no Dask at all.
    scheduler : str, optional
        Address of a running Dask scheduler to join (``tcp://host:8786``).
    progress : bool, optional
        Progress bar on stderr.
    on_shard : callable, optional
        Called as ``on_shard(j, client)`` after shard ``j`` is written (tests, monitoring).
    log : callable, optional
        Receives status lines (default: print to stderr when ``progress``).

    Returns
    -------
    dict
        ``samples``, ``shards``, ``written``, ``skipped``, ``bytes`` (written this run),
        ``seconds``, ``dashboard`` and the summed ``timing`` (plan, frame, encode, write
        seconds; plans built, errors measured).

    Raises
    ------
    DatasetConfigError
        Bad config (before any work).
    turb.TurbIOError
        The folder cannot be written (before any work), or a write failed (no partial
        file is left).
    """
    t_start = time.perf_counter()
    cfg = validate_config(config)
    if workers is not None and (not _is_int(workers) or workers < 0):
        raise InvalidArgumentError(f"workers = {workers!r}: must be an integer >= 0")
    if sum(x is not None for x in (client, scheduler)) > 1:
        raise InvalidArgumentError("give client or scheduler, not both")
    if log is None:
        def log(msg):
            if progress:
                print(msg, file=sys.stderr, flush=True)
    _require("pyarrow")
    if not (workers == 0 and client is None and scheduler is None):
        _require("distributed")
    out = os.path.abspath(os.fspath(out))
    _check_out_dir(out)
    lock = _lock(out)
    try:
        return _generate(cfg, out, client, workers, scheduler, progress, on_shard, log, t_start)
    finally:
        lock.close()


def _require(module):
    import importlib
    try:
        importlib.import_module(module)
    except ImportError:
        raise UnsupportedError(f"dataset: needs the Python package {module!r} "
                               f"(pip install 'turb[dataset]': dask, distributed, pyarrow)") from None


def _lock(out):
    """An exclusive lock on DIR/.lock: two runs into one folder would remove each
    other's temporary files."""
    import fcntl
    path = os.path.join(out, ".lock")
    try:
        fh = builtins.open(path, "a")
    except OSError as e:
        raise _io_error("lock file", path, e) from None
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise TurbIOError(f"dataset: another turb dataset run is writing {out!r}") from None
    return fh


def _generate(cfg, out, client, workers, scheduler, progress, on_shard, log, t_start):
    digest = _config_digest(cfg)
    meta_path = os.path.join(out, "dataset.json")
    old = {}
    if os.path.exists(meta_path):
        try:
            with builtins.open(meta_path, encoding="utf-8") as fh:
                old = json.load(fh)
        except (OSError, ValueError):
            old = {}
        if old.get("config_sha256") not in (None, digest):
            raise DatasetConfigError(f"dataset: {out!r} holds a dataset of another config "
                                     f"(config_sha256 {old.get('config_sha256')}); use a new folder")
    info = {"config": cfg, "config_sha256": digest, "versions": _versions(),
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "created": None,
            "samples": cfg["samples"], "shards": num_shards(cfg), "complete": False}
    info["created"] = old.get("created") or info["date"]  # "date": this run's start
    _atomic_write_bytes(meta_path, json.dumps(info, indent=1).encode(), "dataset.json")

    # What is there already: rows from the manifest and the per-shard parts.
    nsh = num_shards(cfg)
    known = {}
    man = os.path.join(out, "manifest.parquet")
    parts = os.path.join(out, ".parts")
    for r in (_read_parquet(man) or []) if os.path.exists(man) else []:
        known.setdefault(r["shard"], []).append(r)
    for f in sorted(os.listdir(parts)):
        if f.endswith(".parquet") and not f.startswith("."):
            rows = _read_parquet(os.path.join(parts, f))
            if rows:
                known[rows[0]["shard"]] = rows
    for sub in (out, parts, os.path.join(out, "shards")):
        for f in os.listdir(sub):
            if is_temporary(f):  # left by a killed run
                _remove(os.path.join(sub, f))
    done_rows, todo = {}, []
    for j in range(nsh):
        name = shard_name(cfg, j)
        lo, hi = _shard_range(cfg, j)
        rows = sorted(known.get(name, []), key=lambda r: r["index"])
        if ([r["index"] for r in rows] == list(range(lo, hi))
                and _shard_ok(os.path.join(out, "shards", name), rows, cfg["layout"])):
            done_rows[j] = rows
        else:
            todo.append(j)
    skipped = len(done_rows)
    if skipped:
        log(f"turb dataset: {skipped} of {nsh} shards already complete (checksums verified), skipped")

    timing = {"plan": 0.0, "frame": 0.0, "encode": 0.0, "write": 0.0, "plans_built": 0, "errors_measured": 0,
              "bytes": 0}
    bar = _Progress(cfg["samples"], sum(len(r) for r in done_rows.values()), enabled=progress)
    bar.update(0)

    def finish_shard(res):
        j = res["shard"]
        t0 = time.perf_counter()
        # The checksums first: a shard on disk can then always be verified (interrupted
        # between the two, the rerun finds a part without its shard and renders it).
        _write_parquet(os.path.join(parts, shard_name(cfg, j).split(".")[0] + ".parquet"),
                       res["rows"], "manifest part")
        _write_shard(os.path.join(out, "shards", shard_name(cfg, j)), res["members"], cfg["layout"])
        timing["write"] += time.perf_counter() - t0
        timing["bytes"] += sum(len(b) for _, b in res["members"])
        for k in ("plan", "frame", "encode", "plans_built", "errors_measured"):
            timing[k] += res["timing"][k]
        done_rows[j] = res["rows"]
        bar.update(len(res["rows"]))

    own = None
    dashboard = None
    try:
        if todo and workers == 0 and client is None and scheduler is None:
            for j in todo:
                finish_shard(render_shard(cfg, j))
                if on_shard:
                    on_shard(j, None)
        elif todo:
            if client is None:
                if scheduler is not None:
                    from distributed import Client
                    client = own = Client(scheduler)
                else:
                    n = default_workers() if workers is None else workers
                    cluster, client = _start_cluster(n)
                    own = (cluster, client)
            dashboard = _dashboard(client, own is not None and scheduler is None)
            if dashboard:
                log(f"turb dataset: Dask dashboard at {dashboard}")
            import uuid

            from distributed import as_completed
            tag = f"{digest[:12]}-{uuid.uuid4().hex[:8]}"  # this run's tasks, never another's
            futs = [client.submit(render_shard, cfg, j, key=f"turb-dataset-{tag}-{j}", pure=False,
                                  priority=-j) for j in todo]
            from distributed import KilledWorker
            try:
                for fut in as_completed(futs):
                    try:
                        res = fut.result()
                    except KilledWorker as e:
                        raise TurbError(f"dataset: the workers rendering {fut.key} died repeatedly "
                                        f"(out of memory? see the worker logs): {e}") from None
                    fut.release()
                    finish_shard(res)
                    if on_shard:
                        on_shard(res["shard"], client)
            except BaseException:
                client.cancel(futs)
                raise
    finally:
        bar.close()
        if own is not None:
            if isinstance(own, tuple):
                own[1].close()
                own[0].close()
            else:
                own.close()

    rows = [r for j in range(nsh) for r in done_rows[j]]
    _write_parquet(man, rows, "manifest")
    _remove(parts)
    info["complete"] = True
    _atomic_write_bytes(meta_path, json.dumps(info, indent=1).encode(), "dataset.json")
    return {"samples": len(rows), "shards": nsh, "written": nsh - skipped, "skipped": skipped,
            "bytes": timing.pop("bytes"), "seconds": time.perf_counter() - t_start,
            "dashboard": dashboard, "timing": timing}
