"""turb.io.atomic, the one atomic writer of the package: a destination is replaced only by
a complete file, failures leave it as it was and leave no temporary file, and the files
get the permissions a plain open() would give them. (Two writers sharing a folder:
test_house.py.)"""

import os
import stat

import pytest

from turb.io import atomic


def _names(d):
    return sorted(os.listdir(d))


def test_write_replaces_and_leaves_nothing_else(tmp_path):
    p = tmp_path / "a.bin"
    p.write_bytes(b"old")
    assert atomic.write_bytes(p, b"new") == str(p)
    assert p.read_bytes() == b"new"
    assert atomic.write_json(tmp_path / "b.json", {"x": [1, 2]}, fsync=True, indent=1) == str(tmp_path / "b.json")
    assert (tmp_path / "b.json").read_text() == '{\n "x": [\n  1,\n  2\n ]\n}'  # json.dumps(..., indent=1)
    assert _names(tmp_path) == ["a.bin", "b.json"]


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_a_failing_writer_leaves_the_destination_as_it_was(tmp_path, exc):
    p = tmp_path / "a.bin"
    p.write_bytes(b"old")
    with pytest.raises(exc):
        with atomic.atomic_open(p) as fh:
            fh.write(b"half of it")
            raise exc()
    assert p.read_bytes() == b"old"
    assert _names(tmp_path) == ["a.bin"]
    with pytest.raises(exc):
        with atomic.atomic_path(tmp_path / "shard", directory=True) as tmp:
            (open(os.path.join(tmp, "m"), "wb")).close()
            raise exc()
    assert _names(tmp_path) == ["a.bin"]


def test_bad_input(tmp_path):
    with pytest.raises(ValueError, match="mode = 'a'"):
        with atomic.atomic_open(tmp_path / "x", "a"):
            pass
    with pytest.raises(FileNotFoundError):
        atomic.write_bytes(tmp_path / "no-such-folder" / "x", b"1")
    # a file cannot replace a folder: the rename fails, the folder and its file stay
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "keep").write_bytes(b"k")
    with pytest.raises(IsADirectoryError):
        atomic.write_bytes(tmp_path / "d", b"1")
    assert (tmp_path / "d" / "keep").read_bytes() == b"k"
    assert _names(tmp_path) == ["d"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_folder(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o555)
    try:
        with pytest.raises(PermissionError):
            atomic.write_bytes(d / "x", b"1")
        assert _names(d) == []
    finally:
        d.chmod(0o755)


def test_folder_destination_is_replaced_whole(tmp_path):
    old = tmp_path / "shard"
    old.mkdir()
    (old / "stale").write_bytes(b"s")
    with atomic.atomic_path(old, directory=True, fsync=True) as tmp:
        assert atomic.is_temporary(os.path.basename(tmp)) and os.path.dirname(tmp) == str(tmp_path)
        for n in ("a", "b"):
            with open(os.path.join(tmp, n), "wb") as fh:
                fh.write(n.encode())
    assert _names(old) == ["a", "b"] and (old / "b").read_bytes() == b"b"
    assert _names(tmp_path) == ["shard"]


def test_permissions_are_those_of_a_plain_open(tmp_path):
    """mkstemp makes 0600 and mkdtemp 0700; the writer gives what open() / mkdir() would."""
    old = os.umask(0o027)
    try:
        atomic.write_bytes(tmp_path / "a", b"1")
        with open(tmp_path / "plain", "wb"):
            pass
        with atomic.atomic_path(tmp_path / "d", directory=True):
            pass
        os.mkdir(tmp_path / "plain_dir")
    finally:
        os.umask(old)
    mode = lambda n: stat.S_IMODE(os.stat(tmp_path / n).st_mode)  # noqa: E731
    assert mode("a") == mode("plain") == 0o640
    assert mode("d") == mode("plain_dir") == 0o750


def test_temporary_names_are_unique_and_recognisable(tmp_path):
    made = [atomic.make_temporary(tmp_path / "x.png") for _ in range(50)]
    assert len(set(made)) == 50
    assert all(os.path.basename(m).startswith(".x.png.") and atomic.is_temporary(os.path.basename(m))
               for m in made)
    assert not atomic.is_temporary("x.png") and not atomic.is_temporary(".lock")
    for m in made:
        atomic.discard(m)
    atomic.discard(made[0])  # already gone: no error
    assert _names(tmp_path) == []
