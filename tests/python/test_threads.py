"""Thread safety: plans on one context from several Python threads at once (the
binding releases the GIL around device work), and one plan shared by threads
(its calls serialise); every frame equals the serial result bit for bit."""

import threading

import numpy as np

import turb
from turb.chart import test_chart as make_chart


def _run_threads(fn, n):
    errors = []

    def guarded(i):
        try:
            fn(i)
        except BaseException as e:  # collected and re-raised in the main thread
            errors.append(e)

    ts = [threading.Thread(target=guarded, args=(i,)) for i in range(n)]
    for t in ts:
        t.start()
    for t in ts:
        t.join(300)
    if errors:
        raise errors[0]


def test_separate_plans_in_threads(ctx):
    p = turb.preset("fig10")
    img = make_chart(64, 96)
    shapes = [(64, 96), (64, 96), (64, 96)]
    serial = [[turb.Simulator(p, s, seed=i, context=ctx, geometry="paper").render(img, k) for k in range(4)]
              for i, s in enumerate(shapes)]
    got = [None] * len(shapes)

    def work(i):
        sim = turb.Simulator(p, shapes[i], seed=i, context=ctx, geometry="paper")   # plan creation in the thread too
        got[i] = [sim.render(img, k) for k in range(4)]

    _run_threads(work, len(shapes))
    for a, b in zip(got, serial):
        for x, y in zip(a, b):
            assert np.array_equal(x, y)


def test_one_plan_shared_by_threads(ctx):
    sim = turb.Simulator(turb.preset("fig10"), (48, 64), seed=9, context=ctx, geometry="paper")
    img = make_chart(64, 64)[:48]
    expected = {k: sim.render(img, k) for k in range(12)}
    fields = {k: sim.field(k) for k in range(12)}
    out = {}

    def work(i):
        for k in range(i, 12, 3):
            out[("r", k)] = sim.render(img, k)
            out[("f", k)] = sim.field(k)

    _run_threads(work, 3)
    for k in range(12):
        assert np.array_equal(out[("r", k)], expected[k])
        assert np.array_equal(out[("f", k)], fields[k])


def test_frames_iterator_while_calling_field(ctx):
    """frames() renders in a worker thread; field() from the caller meanwhile."""
    sim = turb.Simulator(turb.preset("fig10"), (32, 48), seed=2, context=ctx, geometry="paper")
    img = make_chart(64, 64)[:32, :48]
    ref = [sim.render(img, k) for k in range(6)]
    for k, frame in sim.frames(img, 6):
        sim.field(100 + k)
        assert np.array_equal(frame, ref[k])
