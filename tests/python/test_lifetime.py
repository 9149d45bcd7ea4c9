"""A Simulator owns its frames() streams (issue "Hardening, round 2", items 1 and 2).

Each finding is reproduced in a fresh interpreter (subprocess), many times, because
the failures were races: a hang (caught by the timeout), a segfault or an abort
(caught by the exit status), a frame delivered after close (checked in the script).
"""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

import turb

PRELUDE = """
import sys, threading, time
import numpy as np
import turb
p = turb.preset("fig10")
img = np.random.default_rng(0).random((64, 64, 3), dtype=np.float32)
ctx = turb.Context()
def sim():
    return turb.Simulator(p, (64, 64), context=ctx, blur="none", measure_error=False)
"""


def _run(body: str, timeout: float = 120) -> subprocess.CompletedProcess:
    code = PRELUDE + textwrap.dedent(body)
    try:
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as e:  # the hang of the finding
        pytest.fail(f"hung (> {timeout} s): {e.stderr!r}")
    return r


def _ok(r: subprocess.CompletedProcess) -> None:
    assert r.returncode == 0, f"exit {r.returncode}\nstdout: {r.stdout[-2000:]}\nstderr: {r.stderr[-2000:]}"
    assert "terminate called" not in r.stderr
    assert r.stderr == "", r.stderr


def test_close_under_a_live_stream_in_every_order():
    """del gen in a with block; close then gen.close(); close then next(gen); close then
    iterate; 25 repetitions each, in one fresh interpreter."""
    _ok(_run("""
        for rep in range(25):
            with sim() as s:
                gen = s.frames(img, 100)
                next(gen)
                del gen
            s = sim(); gen = s.frames(img, 100); next(gen)
            s.close(); gen.close()
            s = sim(); gen = s.frames(img, 100); next(gen)
            s.close()
            for k in range(3):  # never a frame after close, always the same error
                try:
                    next(gen)
                except turb.InvalidArgumentError as e:
                    assert "closed" in str(e), e
                else:
                    raise AssertionError("next(gen) returned a frame after Simulator.close()")
            s = sim(); gen = s.frames(img, 100)
            s.close()  # before the first next: the stream never starts
            try:
                next(gen)
                raise AssertionError("a stream of a closed simulator started")
            except turb.InvalidArgumentError:
                pass
            s = sim(); gen = s.frames(img, 5)
            assert [i for i, _ in gen] == [0, 1, 2, 3, 4]
            s.close()
            try:  # an exhausted stream stays exhausted
                next(gen)
                raise AssertionError("exhausted stream delivered")
            except StopIteration:
                pass
    """))


def test_close_from_another_thread_while_one_iterates():
    """The consumer blocks in next() while a second thread closes the simulator: the
    consumer gets the closed error (or finishes), never a crash; 20 repetitions at
    moments from 0 to 40 ms."""
    _ok(_run("""
        for rep in range(20):
            s = sim()
            errors, got = [], []
            def consume():
                try:
                    for i, f in s.frames(img, 1000):
                        got.append(i)
                except turb.InvalidArgumentError as e:
                    errors.append(e)
            t = threading.Thread(target=consume)
            t.start()
            time.sleep(0.002 * rep)
            s.close()
            t.join(60)
            assert not t.is_alive(), "consumer still blocked after close"
            assert len(errors) == 1 and "closed" in str(errors[0]), (errors, len(got))
            n = len(got)
            time.sleep(0.05)
            assert len(got) == n
    """))


@pytest.mark.parametrize("rep", range(6))
def test_exit_with_a_live_generator(rep):
    """A script that ends with a live generator exits 0 and prints nothing (it printed
    'terminate called without an active exception' and exited 134)."""
    body = "s = sim()\ngen = s.frames(img, 100)\nnext(gen)\n"
    if rep % 2:  # two simulators, two live streams
        body += "s2 = sim()\ngen2 = s2.frames(img, 100)\nnext(gen2)\nnext(gen2)\n"
    _ok(_run(body, timeout=60))


def test_a_stream_abandoned_without_close_stops():
    """Dropping the last reference to an iterating stream stops its worker thread."""
    _ok(_run("""
        s = sim()
        gen = s.frames(img, 10**6)
        next(gen)
        del gen
        import gc; gc.collect()
        time.sleep(0.2)
        assert [t for t in threading.enumerate() if t.name == "turb-frames"] == [], "worker left running"
        assert len(s._streams) == 0
        s.render(img, 3)  # the plan is free for other calls
    """))


def test_frames_checks_its_arguments_before_any_work():
    """frames() validates when called (a generator checked only on the first next())."""
    s = turb.Simulator(turb.preset("fig10"), (16, 16), blur="none", measure_error=False, geometry="paper")
    img = np.zeros((16, 16), np.float32)
    with pytest.raises(ValueError, match="count"):
        s.frames(img, 0)
    with pytest.raises(ValueError, match="start"):
        s.frames(img, 1, start=-1)
    with pytest.raises(TypeError, match="image dtype"):
        s.frames(img.astype(np.int32), 1)
    s.close()
    with pytest.raises(turb.InvalidArgumentError, match="closed"):
        s.frames(img, 1)
    with pytest.raises(ValueError, match="closed"):  # still a ValueError, as before
        s.render(img, 0)
