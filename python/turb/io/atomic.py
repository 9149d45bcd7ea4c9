"""Atomic file writes: every file turb writes is complete or absent.

The data go to a temporary file (or folder) of a unique name in the destination's own
folder, created with ``O_EXCL`` by :func:`tempfile.mkstemp` / :func:`tempfile.mkdtemp`,
so two writers sharing a folder, in one process or many, never write into each
other's temporary file. When the data are complete the temporary file is (if asked)
fsynced and renamed onto the destination with :func:`os.replace`, which POSIX makes
atomic within one file system (a reader sees the old file or the new one, never a
part); with ``fsync`` the destination's folder is fsynced too, so the rename itself
survives a crash. On any failure, an interruption included, the temporary file is
removed and the destination is left as it was.

Temporary names are ``.<name>.<random>.tmp``: hidden, and recognisable by a later run
that cleans up after a killed one (turb.dataset does).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from typing import IO, Any, Iterator

__all__ = ["atomic_path", "atomic_open", "write_bytes", "write_json", "make_temporary", "commit", "discard",
           "is_temporary", "TMP_SUFFIX"]

#: the suffix of every temporary name
TMP_SUFFIX = ".tmp"


def _umask() -> int:
    """The process's umask, read without changing it where Linux allows (``os.umask`` alone
    sets it, which would race with threads creating files meanwhile)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    m = os.umask(0o022)
    os.umask(m)
    return m


def is_temporary(name: str) -> bool:
    """True if the file name ``name`` (no folder) has the form of a temporary name of
    :func:`make_temporary`, e.g. one left by a killed writer."""
    return name.startswith(".") and name.endswith(TMP_SUFFIX)


def _fsync_dir(d: str) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some file systems cannot fsync a folder; the data themselves are synced
        pass
    finally:
        os.close(fd)


def _fsync_file(p: str) -> None:
    fd = os.open(p, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _remove(p: str) -> None:
    try:
        if os.path.isdir(p) and not os.path.islink(p):
            shutil.rmtree(p)
        else:
            os.unlink(p)
    except FileNotFoundError:
        pass


def make_temporary(path: str | os.PathLike, *, directory: bool = False) -> str:
    """Create and return a temporary file (or folder) of a unique name in the folder of
    ``path``, with the usual permissions (``0o666``, a folder ``0o777``, less the umask).
    :func:`commit` renames it onto ``path``, :func:`discard` removes it."""
    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path))
    prefix = "." + os.path.basename(path) + "."
    if directory:
        tmp = tempfile.mkdtemp(prefix=prefix, suffix=TMP_SUFFIX, dir=d)
        try:
            os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700
        except BaseException:
            _remove(tmp)
            raise
        return tmp
    fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=TMP_SUFFIX, dir=d)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600
    except BaseException:
        os.close(fd)
        _remove(tmp)
        raise
    os.close(fd)
    return tmp


def commit(tmp: str, path: str | os.PathLike, *, fsync: bool = False) -> None:
    """Rename the complete temporary file (or folder) ``tmp`` of :func:`make_temporary`
    onto ``path``; with ``fsync``, its data first and the folder after. On failure
    ``tmp`` is removed and ``path`` is left as it was."""
    path = os.fspath(path)
    try:
        directory = os.path.isdir(tmp)
        if fsync:
            if directory:
                for name in sorted(os.listdir(tmp)):
                    _fsync_file(os.path.join(tmp, name))
                _fsync_dir(tmp)
            else:
                _fsync_file(tmp)
        if directory and os.path.isdir(path) and not os.path.islink(path):
            _remove(path)  # a folder cannot be replaced by rename
        os.replace(tmp, path)
    except BaseException:
        _remove(tmp)
        raise
    if fsync:
        _fsync_dir(os.path.dirname(os.path.abspath(path)))


def discard(tmp: str) -> None:
    """Remove the temporary file (or folder) ``tmp``, if it is still there."""
    _remove(tmp)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, fsync: bool = False, directory: bool = False) -> Iterator[str]:
    """A temporary path to write, renamed onto ``path`` when the block completes.

    Parameters
    ----------
    path : str or os.PathLike
        The destination; its folder must exist.
    fsync : bool, optional
        Flush the data to the device before the rename, and the folder after it (for
        data that must survive a crash: dataset shards and manifests, video files).
    directory : bool, optional
        Yield an empty folder instead of an empty file (a shard of loose files). An
        existing destination folder is removed just before the rename (a folder cannot
        be replaced atomically: between the two it is absent).

    Yields
    ------
    str
        The temporary path (:func:`make_temporary`).

    Raises
    ------
    OSError
        The temporary file cannot be created, written or renamed (the destination is
        left as it was and the temporary file is removed). Any exception of the block
        also removes the temporary file and propagates.
    """
    tmp = make_temporary(path, directory=directory)
    try:
        yield tmp
    except OSError as e:
        discard(tmp)
        raise _naming(e, path, tmp) from None
    except BaseException:
        discard(tmp)
        raise
    try:
        commit(tmp, path, fsync=fsync)
    except OSError as e:
        raise _naming(e, path, tmp) from None


def _naming(e: OSError, path, tmp: str) -> OSError:
    """``e`` as an error naming the destination ``path``: a write that fails for lack of
    space (ENOSPC, EFBIG) raises an OSError naming no file, or the temporary one."""
    if e.errno is None or (e.filename is not None and os.fspath(e.filename) != tmp) or e.filename2 is not None:
        return e
    return OSError(e.errno, f"writing {os.fspath(path)!r}: {e.strerror}")


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "wb", *, fsync: bool = False,
                encoding: str | None = None) -> Iterator[IO[Any]]:
    """Open a temporary file for writing (``mode`` ``"wb"`` or ``"w"``); it is closed
    and renamed onto ``path`` when the block completes (see :func:`atomic_path`)."""
    if mode not in ("w", "wb"):
        raise ValueError(f"mode = {mode!r}: must be 'w' or 'wb'")
    with atomic_path(path, fsync=fsync) as tmp:
        with open(tmp, mode, encoding=encoding) as fh:
            yield fh


def write_bytes(path: str | os.PathLike, data: bytes, *, fsync: bool = False) -> str:
    """Write ``data`` to ``path`` atomically; returns ``path``."""
    with atomic_open(path, "wb", fsync=fsync) as fh:
        fh.write(data)
    return os.fspath(path)


def write_json(path: str | os.PathLike, obj: Any, *, fsync: bool = False, **dump_kwargs: Any) -> str:
    """Write ``json.dump(obj, **dump_kwargs)`` to ``path`` atomically (UTF-8); returns ``path``."""
    with atomic_open(path, "w", fsync=fsync, encoding="utf-8") as fh:
        json.dump(obj, fh, **dump_kwargs)
    return os.fspath(path)
