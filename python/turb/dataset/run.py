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
from .config import DatasetConfigError, DatasetWarning, _is_int, _validate
from .manifest import _config_digest, _read_parquet, _versions, _write_parquet
from .shards import _shard_ok, _shard_range, _write_shard, num_shards, shard_name
from .worker import render_shard


def _check_out_dir(d):
    """Create DIR, DIR/shards and DIR/.parts as needed; returns the paths this call created
    (deepest last), which a failed start removes again."""
    created = []
    try:
        for sub in (d, os.path.join(d, "shards"), os.path.join(d, ".parts")):
            missing = []
            p = sub
            while not os.path.isdir(p):
                missing.append(p)
                p = os.path.dirname(p)
            os.makedirs(sub, exist_ok=True)
            created += [m for m in reversed(missing) if m not in created]
        fd, probe = tempfile.mkstemp(prefix=".turb-probe-", dir=d)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        _undo(created)
        raise TurbIOError(f"dataset: output folder {d!r} cannot be created or written: "
                          f"{e.strerror or e}") from None
    return created


def _undo(paths):
    """Remove what a failed start created (files, and folders that are then empty), deepest first."""
    for p in reversed(paths):
        try:
            if os.path.isdir(p) and not os.path.islink(p):
                os.rmdir(p)  # only if empty: nothing of anyone else's is removed
            else:
                os.unlink(p)
        except OSError:
            pass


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


_GUARD_HINT = ('a script that calls turb.dataset.generate() must call it under '
               '`if __name__ == "__main__":` (the local Dask workers are spawned processes that '
               'import the script again; docs/dataset.md)')


def _in_spawned_import():
    """True while a spawned child (a Dask worker starting) runs the parent's main script as
    ``__mp_main__``: a generate() there would start clusters recursively."""
    f = sys._getframe(1)
    while f is not None:
        if f.f_code.co_name == "<module>" and f.f_globals.get("__name__") == "__mp_main__":
            return True
        f = f.f_back
    return False


def _unguarded_main_call():
    """(script, line) when generate() is called from the top-level code of the main script
    outside an ``if __name__ == "__main__":`` block, else None (read from the script's AST)."""
    import ast
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if not path or not os.path.isfile(path):
        return None
    spec = getattr(main, "__spec__", None)
    if spec is not None and (spec.name == "__main__" or spec.name.endswith(".__main__")):
        return None  # `python -m pkg`: spawned children do not run pkg/__main__.py (multiprocessing.spawn)
    f = sys._getframe(1)
    while f is not None and not (f.f_code.co_name == "<module>" and f.f_globals is vars(main)):
        f = f.f_back
    if f is None:
        return None
    try:
        with builtins.open(path, encoding="utf-8") as fh:
            tree = ast.parse(fh.read())
    except (OSError, SyntaxError, ValueError):
        return None
    line = f.f_lineno
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and _is_main_test(node.test):
            if node.lineno <= line <= (node.end_lineno or node.lineno):
                return None
    return path, line


def _is_main_test(t):
    import ast
    if not (isinstance(t, ast.Compare) and len(t.ops) == 1 and isinstance(t.ops[0], (ast.Eq, ast.NotEq))):
        return False
    names = [t.left, t.comparators[0]]
    return (any(isinstance(n, ast.Name) and n.id == "__name__" for n in names)
            and any(isinstance(n, ast.Constant) and n.value == "__main__" for n in names))


def _start_cluster(workers):
    """A LocalCluster of `workers` processes with one thread each (spawned with this
    interpreter, so they import the same turb); its dashboard on a free port."""
    import logging

    import dask
    from distributed import Client, LocalCluster
    # spawn, whatever the user's dask config says: this process may hold an OpenCL
    # context already (devices() above), which a forked child must not inherit
    try:
        with dask.config.set({"distributed.worker.multiprocessing-method": "spawn"}):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.ERROR)
    except Exception as e:  # "Nanny failed to start", a timeout, ...
        main = sys.modules.get("__main__")
        hint = f"; {_GUARD_HINT}" if getattr(main, "__file__", None) else ""
        raise TurbError(f"dataset: the local Dask cluster of {workers} worker(s) failed to start "
                        f"({type(e).__name__}: {e}){hint}") from None
    return cluster, Client(cluster)


def _warm(size):
    """A worker's OpenCL context and compiled programs (a tiny plan and frame), so that the
    first shard does not pay them; returns its pid."""
    from ..params import preset
    from ..simulator import Simulator
    from .worker import _context
    with Simulator(preset("fig10"), tuple(size), context=_context()) as sim:
        sim.field(0)
    return os.getpid()


def warm_up(client, size=(16, 16), timeout=60.0):
    """Start every worker of ``client`` (its OpenCL context, compiled programs) before the
    work or a timing: a fresh worker process's first job costs 4-7 s on the 2-core PoCL
    machine.

    Parameters
    ----------
    client : distributed.Client
    size : tuple of int, optional
        The (height, width) of the tiny plan each worker builds.
    timeout : float, optional
        Seconds to wait; a worker that dies or stalls meanwhile is left cold (its warm-up
        task is cancelled: it was pinned to that worker and would wait for it forever).

    Returns
    -------
    dict
        ``{worker address: pid}`` of the workers warmed.
    """
    from distributed import Client, wait
    if not isinstance(client, Client):
        raise InvalidArgumentError(f"client must be a distributed.Client, got {type(client).__name__}")
    if (not isinstance(size, (tuple, list)) or len(size) != 2 or not all(_is_int(v) and 1 <= v <= 4096 for v in size)):
        raise InvalidArgumentError(f"size = {size!r}: must be (height, width) with integers in 1..4096")
    try:
        info = client.scheduler_info(n_workers=-1)
    except TypeError:  # distributed < 2025: every worker by default
        info = client.scheduler_info()
    futs = {w: client.submit(_warm, tuple(size), workers=[w], allow_other_workers=False, pure=False)
            for w in info["workers"]}
    try:
        wait(list(futs.values()), timeout=timeout)
    except TimeoutError:
        pass
    out = {}
    for w, f in futs.items():
        if f.done():
            out[w] = f.result()  # a worker that cannot start (no OpenCL device, ...) says so here
        else:
            f.cancel()
    return out


def _alive_workers(client):
    try:
        return len(client.nthreads())
    except Exception as e:  # the scheduler is gone
        raise TurbError(f"dataset: lost the Dask scheduler ({type(e).__name__}: {e}); complete "
                        f"shards are kept, rerun the same command to finish") from None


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
             on_shard=None, log=None, worker_timeout=60.0):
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
    worker_timeout : float, optional
        Seconds with no Dask worker alive while shards are left before the run stops with
        :class:`turb.TurbError` (default 60; a LocalCluster's nanny restarts a killed
        worker within seconds).

    Returns
    -------
    dict
        ``samples``, ``shards``, ``written``, ``skipped``, ``bytes`` (written this run),
        ``seconds``, ``dashboard`` and the summed ``timing`` (plan, frame, encode, write
        seconds; plans built, errors measured; ``startup``: seconds to start or join the
        cluster and warm its workers, 0 without Dask).

    Raises
    ------
    DatasetConfigError
        Bad config (before any work; nothing is written).
    turb.TurbIOError
        The folder cannot be written (before any work), or a write failed (no partial
        file is left).
    turb.TurbError
        No worker alive for ``worker_timeout`` s, the scheduler lost, or the local cluster
        failed to start (then also from a script without an ``if __name__ == "__main__":``
        guard). A start that fails before the first shard leaves the folder as it was.

    Warns
    -----
    DatasetWarning
        A scene outside the model's tested range, or upscaled images (docs/dataset.md);
        the lines are also kept in dataset.json's ``warnings``.
    """
    t_start = time.perf_counter()
    if _in_spawned_import():
        raise TurbError(f"dataset: generate() called while a Dask worker process imports the main "
                        f"script: {_GUARD_HINT}")
    import warnings
    cfg, notes = _validate(config)
    if workers is not None and (not _is_int(workers) or workers < 0):
        raise InvalidArgumentError(f"workers = {workers!r}: must be an integer >= 0")
    if sum(x is not None for x in (client, scheduler)) > 1:
        raise InvalidArgumentError("give client or scheduler, not both")
    if (isinstance(worker_timeout, bool) or not isinstance(worker_timeout, (int, float))
            or not 0 < worker_timeout < float("inf")):
        raise InvalidArgumentError(f"worker_timeout = {worker_timeout!r}: must be a finite number of seconds > 0")
    if log is None:
        def log(msg):
            if progress:
                print(msg, file=sys.stderr, flush=True)
    _require("pyarrow")
    local = not (workers == 0 or client is not None or scheduler is not None)
    if not (workers == 0 and client is None and scheduler is None):
        _require("distributed")
    if local:
        where = _unguarded_main_call()
        if where is not None:
            raise TurbError(f"dataset: {where[0]}, line {where[1]}: {_GUARD_HINT}")
    for n in notes:
        warnings.warn(n, DatasetWarning, stacklevel=2)
    out = os.path.abspath(os.fspath(out))
    created = _check_out_dir(out)
    lock_path = os.path.join(out, ".lock")
    had_lock = os.path.exists(lock_path)
    try:
        lock = _lock(out)
    except BaseException:
        _undo(created + ([] if had_lock else [lock_path]))
        raise
    state = {"started": False, "created": created + ([] if had_lock else [lock_path])}
    ok = False
    try:
        res = _generate(cfg, out, client, workers, scheduler, progress, on_shard, log, t_start,
                        dict(state=state, notes=notes, worker_timeout=float(worker_timeout)))
        ok = True
        return res
    finally:
        if ok:
            _remove(lock_path)  # held until here; a finished dataset keeps no lock file
        elif not ok and not state["started"]:
            _undo(state["created"])  # a failed start leaves the folder as it was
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


def _holds_samples(out):
    """True if DIR holds any shard, manifest part or manifest (of whatever config)."""
    for sub in ("shards", ".parts"):
        p = os.path.join(out, sub)
        if os.path.isdir(p) and any(not is_temporary(f) for f in os.listdir(p)):
            return True
    return os.path.exists(os.path.join(out, "manifest.parquet"))


def _generate(cfg, out, client, workers, scheduler, progress, on_shard, log, t_start, run):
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
            if old.get("complete") is False and not _holds_samples(out):
                # an unfinished start of another config that wrote no sample (e.g. a bad
                # config of an older release): nothing to keep, this run takes the folder over
                log(f"turb dataset: {out!r} holds an unfinished dataset of another config with no "
                    f"sample written; replacing it")
                old = {}
            else:
                raise DatasetConfigError(f"dataset: {out!r} holds a dataset of another config "
                                         f"(config_sha256 {old.get('config_sha256')}); use a new folder")
    else:
        run["state"]["created"].append(meta_path)  # ours: a failed start removes it
    info = {"config": cfg, "config_sha256": digest, "versions": _versions(),
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "created": None,
            "samples": cfg["samples"], "shards": num_shards(cfg), "complete": False,
            "warnings": list(run["notes"])}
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
              "bytes": 0, "startup": 0.0}
    bar = _Progress(cfg["samples"], sum(len(r) for r in done_rows.values()), enabled=progress)
    bar.update(0)

    def finish_shard(res):
        j = res["shard"]
        t0 = time.perf_counter()
        # The checksums first: a shard on disk can then always be verified (interrupted
        # between the two, the rerun finds a part without its shard and renders it).
        _write_parquet(os.path.join(parts, shard_name(cfg, j).split(".")[0] + ".parquet"),
                       res["rows"], "manifest part")
        run["state"]["started"] = True  # from here a failure leaves a state the rerun resumes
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
            t_up = time.perf_counter()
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
            nw = _wait_for_a_worker(client, run["worker_timeout"], len(todo), nsh)
            # every worker's context and programs before the first shard (a fresh worker's
            # first job costs 4-7 s here), so that the shards' timing and ETA are the work's
            warm_up(client, timeout=run["worker_timeout"])
            timing["startup"] = time.perf_counter() - t_up
            log(f"turb dataset: {nw} worker(s) ready in {timing['startup']:.1f} s")
            if len(todo) < nw:
                log(f"turb dataset: {len(todo)} shard(s) to render for {nw} workers: some workers stay "
                    f"idle (samples_per_shard = {cfg['samples_per_shard']})")
            import uuid
            tag = f"{digest[:12]}-{uuid.uuid4().hex[:8]}"  # this run's tasks, never another's
            futs = [client.submit(render_shard, cfg, j, key=f"turb-dataset-{tag}-{j}", pure=False,
                                  priority=-j) for j in todo]
            try:
                _collect(client, futs, nsh, run["worker_timeout"], finish_shard, on_shard)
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

    run["state"]["started"] = True
    rows = [r for j in range(nsh) for r in done_rows[j]]
    _write_parquet(man, rows, "manifest")
    _remove(parts)
    info["complete"] = True
    _atomic_write_bytes(meta_path, json.dumps(info, indent=1).encode(), "dataset.json")
    return {"samples": len(rows), "shards": nsh, "written": nsh - skipped, "skipped": skipped,
            "bytes": timing.pop("bytes"), "seconds": time.perf_counter() - t_start,
            "dashboard": dashboard, "timing": timing}


def _wait_for_a_worker(client, timeout, left, nsh):
    """The number of workers once there is one; TurbError after ``timeout`` s with none."""
    t0 = time.perf_counter()
    while True:
        n = _alive_workers(client)
        if n:
            return n
        if time.perf_counter() - t0 > timeout:
            raise _no_worker(timeout, left, nsh)
        time.sleep(0.2)


def _no_worker(timeout, left, nsh):
    return TurbError(f"dataset: no Dask worker alive for {timeout:g} s with {left} of {nsh} shards left "
                     f"(every worker died or left; see the worker logs); complete shards are kept, "
                     f"rerun the same command to finish")


def _collect(client, futs, nsh, timeout, finish_shard, on_shard):
    """Write each shard as its future completes; a watchdog polls the scheduler once a second
    and stops the run when no worker has been alive for ``timeout`` s (Dask itself would wait
    for a worker forever). The watchdog also runs while a result is fetched: a future that is
    done can still lose its result with its worker before the client gathers it, and Dask
    then reschedules it and its ``result()`` waits for a worker."""
    from distributed import KilledWorker
    pending = list(futs)
    watch = {"last": 0.0, "lost_since": None}

    def check():
        now = time.perf_counter()
        if now - watch["last"] < 1.0:
            return
        watch["last"] = now
        if _alive_workers(client):
            watch["lost_since"] = None
        elif watch["lost_since"] is None:
            watch["lost_since"] = now
        elif now - watch["lost_since"] > timeout:
            raise _no_worker(timeout, len(pending), nsh)

    while pending:
        ready = [f for f in pending if f.done()]
        if not ready:
            check()
            time.sleep(0.02)
            continue
        for fut in ready:
            while True:
                try:
                    res = fut.result(timeout=1.0)
                    break
                except KilledWorker as e:
                    raise TurbError(f"dataset: the workers rendering {fut.key} died repeatedly "
                                    f"(out of memory? see the worker logs): {e}") from None
                except TimeoutError:  # lost with its worker and rescheduled
                    check()
            pending.remove(fut)
            fut.release()
            finish_shard(res)
            if on_shard:
                on_shard(res["shard"], client)
