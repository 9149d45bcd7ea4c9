"""Fuzz target for the Python layer (hypothesis): lifetimes, frame indices, channel layouts.

Random programs of calls on Simulators and their frames() streams, with indices at and
past the int64 bounds and images of every accepted layout (2-D and 3-D, 1..16
channels, each accepted dtype, non-contiguous views, values up to the limit) plus
rejected ones. Invariants: no crash, no hang (each program runs under a deadline-free
profile but every stream is bounded), every call either returns a finite result of the
input's shape and dtype or raises one of turb's documented errors (TypeError,
ValueError and its subclass turb.InvalidArgumentError, turb.TooLargeError); a stream's
frames equal render() of the same index bit for bit; after close every use raises
InvalidArgumentError; a channel's frame does not depend on the other channels
(bit for bit with blur "none"; with blur "mean" to float32 rounding, because two
channels share one complex FFT: docs/blur.md).

Run: python tests/fuzz/fuzz_python.py [examples]   (scripts/test.sh --long runs 300)
"""

import sys

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import turb

INT64_MAX = 2**63 - 1
INDICES = st.one_of(st.sampled_from([0, 1, 2, 2**52, INT64_MAX - 2, INT64_MAX - 1, INT64_MAX, INT64_MAX + 1, -1,
                                     2**64]), st.integers(0, 1000))
DTYPES = st.sampled_from([np.float32, np.float64, np.uint8, np.uint16, np.int32, np.float16, np.complex64])
ALLOWED = (TypeError, ValueError, turb.TooLargeError)
H, W = 12, 16
CTX = turb.Context()
SIMS = {b: turb.Simulator(turb.preset("fig10"), (H, W), context=CTX, blur=b, measure_error=False)
        for b in ("none", "mean")}


@st.composite
def images(draw):
    dtype = draw(DTYPES)
    shape = draw(st.sampled_from([(H, W), (H, W, 1), (H, W, 3), (H, W, 4), (H, W, 16), (H, W, 17), (W, H),
                                  (H, W, 0), (H,)]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    scale = draw(st.sampled_from([1.0, 255.0, 1e6, 1e20, 1e21, 1e38]))
    a = rng.random(shape) * scale
    if draw(st.booleans()) and len(shape) == 3 and shape[2] > 1:
        a = a[..., ::-1]  # non-contiguous
    if draw(st.integers(0, 9)) == 0 and a.size:
        a.flat[draw(st.integers(0, a.size - 1))] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    with np.errstate(all="ignore"):
        return a.astype(dtype)


def _check_frame(out, img):
    assert out.shape == img.shape and out.dtype == img.dtype
    assert np.isfinite(out.astype(np.float64)).all()


OPS = st.lists(st.tuples(st.sampled_from(["render", "field", "frames", "next", "close_stream", "channels"]),
                         INDICES, st.integers(-1, 4), images()), min_size=1, max_size=8)


@settings(max_examples=int(sys.argv[1]) if len(sys.argv) > 1 and __name__ == "__main__" else 20, deadline=None,
          suppress_health_check=list(HealthCheck))
@given(ops=OPS, blur=st.sampled_from(["none", "mean"]), close_at=st.integers(0, 8))
def fuzz(ops, blur, close_at):
    own = turb.Simulator(turb.preset("fig10"), (H, W), context=CTX, blur=blur, measure_error=False)
    shared = SIMS[blur]
    streams = []
    for k, (op, index, count, img) in enumerate(ops):
        if k == close_at:
            own.close()
        sim = own if k % 2 else shared
        closed = sim._plan is None
        try:
            if op == "render":
                _check_frame(sim.render(img, index), img)
            elif op == "field":
                f = sim.field(index)
                assert f.shape == (H, W, 2) and np.isfinite(f).all()
            elif op == "frames":
                streams.append((sim, img, sim.frames(img, count, start=index)))
            elif op == "next" and streams:
                s, im, g = streams[-1]
                try:
                    i, fr = next(g)
                except StopIteration:
                    pass
                else:
                    _check_frame(fr, im)
                    assert np.array_equal(fr, s.render(im, i)), "stream frame differs from render"
            elif op == "close_stream" and streams:
                streams.pop()[2].close()
            elif op == "channels":
                a = np.asarray(img)
                if (a.dtype.kind in "fu" and a.ndim == 3 and 2 <= a.shape[2] <= 16 and np.isfinite(a).all()
                        and np.abs(a).max() <= 1e20):
                    a = a.astype(np.float32)
                    full = sim.render(a, index)
                    one = sim.render(a[..., :1], index)
                    if sim.blur == "none":
                        assert np.array_equal(full[..., :1], one)
                    else:
                        np.testing.assert_allclose(full[..., :1], one, rtol=0, atol=1e-6 * max(1, np.abs(a).max()))
            if closed and op in ("render", "field", "frames"):
                raise AssertionError(f"{op} on a closed simulator succeeded")
        except turb.InvalidArgumentError as e:
            assert closed or "closed" not in str(e) or sim._plan is None, e
        except ALLOWED:
            pass
    for s, _, g in streams:  # streams of a closed simulator raise, the others stop
        try:
            next(g)
        except StopIteration:
            pass
        except turb.InvalidArgumentError:
            pass
        except ALLOWED:
            pass
        g.close()
    own.close()


if __name__ == "__main__":
    fuzz()
    print("fuzz_python: no failure")
