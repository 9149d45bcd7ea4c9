"""File helpers of the dataset writer: atomic writes through :mod:`turb.io.atomic` (fsynced:
shards, manifests and dataset.json must survive a crash), and the error that names what
could not be written."""

from .._errors import TurbIOError
from ..io.atomic import discard as _remove  # noqa: F401  (files and folders, absent ones too)
from ..io.atomic import is_temporary, write_bytes  # noqa: F401


def _io_error(what, path, e):
    hint = " (disk full?)" if getattr(e, "errno", None) == 28 else ""
    return TurbIOError(f"dataset: cannot write {what} {path!r}: {e.strerror or e}{hint}")


def _atomic_write_bytes(path, data, what):
    try:
        write_bytes(path, data, fsync=True)
    except OSError as e:
        raise _io_error(what, path, e) from None
