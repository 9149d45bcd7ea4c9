"""File helpers of the dataset writer: atomic writes (temporary name, fsync, rename), removal,
and the error that names what could not be written."""

import builtins
import os
import threading

from .._errors import TurbIOError


def _fsync_dir(d):
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _io_error(what, path, e):
    hint = " (disk full?)" if getattr(e, "errno", None) == 28 else ""
    return TurbIOError(f"dataset: cannot write {what} {path!r}: {e.strerror or e}{hint}")


def _tmp_name(path):
    d, b = os.path.split(path)
    return os.path.join(d, f".{b}.{os.getpid()}.{threading.get_ident()}.tmp")


def _atomic_write_bytes(path, data, what):
    tmp = _tmp_name(path)
    try:
        with builtins.open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        _fsync_dir(os.path.dirname(path))
    except OSError as e:
        _remove(tmp)
        raise _io_error(what, path, e) from None
    except BaseException:
        _remove(tmp)
        raise


def _remove(p):
    import shutil
    try:
        if os.path.isdir(p) and not os.path.islink(p):
            shutil.rmtree(p)
        else:
            os.unlink(p)
    except FileNotFoundError:
        pass
