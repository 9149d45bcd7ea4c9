"""pyopencl interop: a turb context on a pyopencl queue; fields and frames into
pyopencl arrays without a host round trip, bit-identical to the host path; the
caller's own kernels chained on the same queue."""

import numpy as np
import pyopencl as cl
import pyopencl.array as cla
import pytest

import turb
from turb.chart import test_chart as make_chart


@pytest.fixture(scope="module")
def queue():
    platforms = cl.get_platforms()
    dev = [d for p in platforms for d in p.get_devices()][0]
    ctx = cl.Context([dev])
    return cl.CommandQueue(ctx)


def test_context_from_pyopencl(queue):
    tctx = turb.Context.from_pyopencl(queue)
    assert tctx.device_name.endswith(queue.device.name)
    c, q = tctx.to_pyopencl()
    assert c.int_ptr == queue.context.int_ptr and q.int_ptr == queue.int_ptr


def test_field_and_render_into_device_arrays(queue):
    tctx = turb.Context.from_pyopencl(queue)
    H, W = 48, 80
    sim = turb.Simulator(turb.preset("fig10"), (H, W), context=tctx, seed=4, geometry="paper")
    out = cla.empty(queue, (H, W, 2), np.float32)
    sim.field_to(out, 3)
    assert np.array_equal(out.get(), sim.field(3))

    img = make_chart(64, W)[:H].copy()
    d_img = cla.to_device(queue, np.ascontiguousarray(img, dtype=np.float32))
    d_out = cla.empty(queue, (H, W, 3), np.float32)
    sim.render_to(d_img, d_out, 7)
    assert np.array_equal(d_out.get(), sim.render(img, 7))

    # chain the caller's own kernel on the same queue: brightness x2 on the device
    prg = cl.Program(queue.context, "__kernel void twice(__global float *a) { a[get_global_id(0)] *= 2.0f; }").build()
    prg.twice(queue, (H * W * 3,), None, d_out.data)
    assert np.array_equal(d_out.get(), 2 * sim.render(img, 7))


def test_device_array_bad_input(queue):
    tctx = turb.Context.from_pyopencl(queue)
    sim = turb.Simulator(turb.preset("fig10"), (16, 24), context=tctx, geometry="paper")
    with pytest.raises(ValueError, match="shape"):
        sim.field_to(cla.empty(queue, (16, 24, 3), np.float32), 0)
    with pytest.raises(TypeError, match="float32"):
        sim.field_to(cla.empty(queue, (16, 24, 2), np.float64), 0)
    with pytest.raises(TypeError):
        sim.field_to(np.zeros((16, 24, 2), np.float32), 0)
    other = cl.CommandQueue(cl.Context([queue.device]))
    with pytest.raises(ValueError, match="another OpenCL context"):
        sim.field_to(cla.empty(other, (16, 24, 2), np.float32), 0)
    with pytest.raises(TypeError):
        turb.Context.from_pyopencl("not a queue")
