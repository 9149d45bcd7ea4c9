"""Findings of the second adversarial pass on the image formats, output folders,
interrupts and the command line (issue "Hardening, round 2"). Each test reproduces
the finding as it was reported, then checks the fix."""

import os

import numpy as np
import pytest

import turb  # noqa: F401  (the package under test; imported first for its error types)
from turb import cli


def _run(capsys, *args):
    rc = cli.main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


# ---- item 10: validate's counts ---------------------------------------------------------
@pytest.mark.parametrize("args, needle", [
    (["--frames", "-3"], r"--frames -3: the fields in the estimate must be in 1\.\.1000000"),
    (["--frames", "0"], r"--frames 0: the fields in the estimate must be in 1\.\.1000000"),
    (["--size", "1"], r"--size 1: must be in 16\.\.4096"),
    (["--size", "0"], r"--size 0: must be in 16\.\.4096"),
])
def test_validate_bad_counts_exit_2_and_write_nothing(tmp_path, capsys, args, needle):
    # --frames -3 and 0 exited 0 with a validate.json of -0.0; --size 1 said
    # "Geometric sequence cannot include zero"
    import re
    out = tmp_path / "v"
    rc, _, err = _run(capsys, "validate", "-o", out, *args)
    assert rc == 2
    assert re.search(needle, err), err
    assert err.count("\n") == 1  # one line, no traceback
    assert not out.exists()


def test_validate_function_refuses_bad_counts(tmp_path):
    from turb.cli.validate import validate
    with pytest.raises(ValueError, match=r"frames = 0: .* 1\.\.1000000"):
        validate(turb.preset("fig10"), (32, 32), frames=0, out_dir=str(tmp_path / "v"))
    with pytest.raises(ValueError, match=r"shape = \(1, 32\): .* 16\.\.4096"):
        validate(turb.preset("fig10"), (1, 32), frames=4, out_dir=str(tmp_path / "v"))
    assert not (tmp_path / "v").exists()
