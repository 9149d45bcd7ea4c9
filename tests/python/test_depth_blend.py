"""The per-pixel blend of the range planes on the device (turb_depth_plan_set_weights,
_field, _render; docs/depth.md, "Rendering" and "Cost").

References: the host blend sum_p W_p alpha_p of the planes' own fields
(turb_depth_plan_fields, the previous render path) with the weights of
turb.depth_render.RangePlanes, in float32 in plane order; the host warp of that field
(turb.warp); the flat Simulator at a plane's range (bit for bit where every pixel sits
on one plane).
"""

import numpy as np
import pytest

import turb
from turb import _turb

SHAPE = (40, 56)


def host_blend(W, fields):
    """sum_p W_p alpha_p in float32, plane by plane (the reference the device must equal)."""
    out = np.zeros(fields.shape[1:], np.float32)
    for p in range(W.shape[0]):
        out += W[p][..., None].astype(np.float32) * fields[p]
    return out


def bands(p):
    """Bands: at the camera, on plane 0 (0.1 L), between the planes, beyond L (on plane 1)."""
    L = p.distance
    d = np.empty(SHAPE)
    for i, r in enumerate([0.0, 0.1 * L, 0.2 * L, 0.55 * L, 3 * L, 0.1 * L, 0.7 * L]):
        d[:, 8 * i:8 * (i + 1)] = r
    return d


def test_device_blend_equals_the_host_blend(p, ctx):
    """Field and frame of the device blend against the host blend of the planes' fields
    and the host warp of it: equal to float32 rounding (measured: bit for bit)."""
    sim = turb.Simulator(p, SHAPE, depth=bands(p), context=ctx, measure_error=False, depth_planes=2, seed=5,
                         blur="none")
    img = np.random.default_rng(1).random(SHAPE + (3,)).astype(np.float32)
    W = sim._W
    assert W.shape[0] == 2 and np.count_nonzero(W[:, :, 16:24]) == 2 * SHAPE[0] * 8  # two planes per pixel in between
    for t in (0, 1, 6):
        ref = host_blend(W, sim.plane_fields(t))
        f = sim.field(t)
        assert f.dtype == np.float32 and f.shape == SHAPE + (2,)
        assert np.max(np.abs(f - ref)) <= 1e-6 * np.max(np.abs(ref))
        np.testing.assert_array_equal(f, ref)
        for method in ("scatter", "gather"):
            frame = sim.render(img, t, method=method)
            np.testing.assert_array_equal(frame, turb.warp(img, ref, method=method, context=ctx))
    # another seed, and frames out of order (each plane's pair cache)
    np.testing.assert_array_equal(sim.field(3, seed=9), host_blend(W, sim.plane_fields(3, seed=9)))
    np.testing.assert_array_equal(sim.field(0), host_blend(W, sim.plane_fields(0)))
    sim.close()


def test_one_plane_weighted_gives_that_plane(p, ctx):
    """Every pixel on one plane of three: that plane's field bit for bit, whichever planes are
    synthesised before it (the planes share their noise streams); on plane 0, the flat
    spherical scene of the same seed."""
    L = p.distance
    R = [0.1 * L, 0.3 * L, L]
    d = dict(p._inputs)
    d["cn2_profile"] = None
    dp = _turb.DepthPlan(ctx._ctx, d, SHAPE[0], SHAPE[1], 1e-3, False, False, R)
    W = np.zeros((3,) + SHAPE, np.float32)
    W[1] = 1.0
    dp.set_weights(W)
    # plane 1 mixes the noises of streams 0 and 1 (the joint draw): its own field is the reference
    np.testing.assert_array_equal(dp.field(7, 2), dp.fields(7, 2)[1])
    # plane 2 alone, asked first (streams 0 and 1 drawn for it), against the planes drawn in
    # order after another pair (plane 2 then reads the streams the nearer planes stored)
    W[:] = 0
    W[2] = 1.0
    dp.set_weights(W)
    first = dp.field(11, 4)
    dp.fields(11, 6)
    np.testing.assert_array_equal(first, dp.fields(11, 4)[2])
    W[:] = 0
    W[0] = 1.0
    dp.set_weights(W)
    flat0 = turb.Simulator(p.replace(distance=R[0]), SHAPE, context=ctx, geometry="spherical", blur="none",
                           seed=7, measure_error=False)
    np.testing.assert_array_equal(dp.field(7, 2), flat0.field(2))
    img = np.random.default_rng(2).random(SHAPE + (1,)).astype(np.float32)
    np.testing.assert_array_equal(dp.render(7, 2, img, 0), flat0.render(img, 2))
    flat0.close(), dp.close()


def test_bad_calls(p, ctx):
    d = dict(p._inputs)
    d["cn2_profile"] = None
    dp = _turb.DepthPlan(ctx._ctx, d, 16, 16, 1e-3, False, False, [400.0, 2000.0])
    img = np.zeros((16, 16, 1), np.float32)
    with pytest.raises(turb.InvalidArgumentError, match="set_weights"):
        dp.field(0, 0)
    with pytest.raises(turb.InvalidArgumentError, match="set_weights"):
        dp.render(0, 0, img, 0)
    with pytest.raises(ValueError, match="shape"):
        dp.set_weights(np.ones((3, 16, 16), np.float32))
    with pytest.raises(ValueError, match="shape"):
        dp.set_weights(np.ones((2, 16, 15), np.float32))
    for bad in (np.nan, np.inf, 1e7):
        W = np.ones((2, 16, 16), np.float32)
        W[1, 3, 4] = bad
        with pytest.raises(turb.InvalidArgumentError, match=r"weights\[1\]\[52\]"):
            dp.set_weights(W)
    with pytest.raises(turb.InvalidArgumentError, match="set_weights"):  # nothing half set
        dp.field(0, 0)
    dp.set_weights(np.full((2, 16, 16), 0.5, np.float32))
    assert np.all(np.isfinite(dp.field(0, 0)))
    with pytest.raises(turb.InvalidArgumentError, match="index"):
        dp.field(0, -1)
    with pytest.raises(turb.InvalidArgumentError, match="index"):
        dp.render(0, -1, img, 0)
    with pytest.raises(turb.InvalidArgumentError, match="method"):
        dp.render(0, 0, img, 5)
    with pytest.raises(turb.InvalidArgumentError, match="channels"):
        dp.render(0, 0, np.zeros((16, 16, 17), np.float32), 0)
    with pytest.raises(ValueError, match="shape"):
        dp.render(0, 0, np.zeros((16, 8, 1), np.float32), 0)
    nan_img = img.copy()
    nan_img[2, 2, 0] = np.nan
    with pytest.raises(turb.InvalidArgumentError, match="image"):
        dp.render(0, 0, nan_img, 0)
    assert np.all(np.isfinite(dp.render(0, 1, img + 1, 0)))
    dp.close()
    for call in (lambda: dp.field(0, 0), lambda: dp.render(0, 0, img, 0),
                 lambda: dp.set_weights(np.ones((2, 16, 16), np.float32))):
        with pytest.raises(turb.InvalidArgumentError, match="closed"):
            call()
