"""The per-pixel blend of the range planes on the device (turb_depth_plan_set_weights,
_field, _render, and turb_depth_blend_* for plans built apart, frozen flow with depth
among them; docs/depth.md, "Rendering", "Cost" and "Frozen flow with depth").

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


# ------------------------------------------------------------ plans built apart (turb_depth_blend)
def flat_plans(p, ctx, ranges, shape=SHAPE, **kw):
    """Flat spherical two-scale plans of the scene moved to each range (one grid design at this
    size), of one seed."""
    kw.setdefault("seed", 3)
    return [turb.Simulator(p.replace(distance=R), shape, context=ctx, geometry="spherical", blur="none",
                           measure_error=False, **kw) for R in ranges]


def test_blend_of_plans_built_apart_equals_the_host_blend(p, ctx):
    """turb_depth_blend over six flat plans (one launch), planes with no weight and weights of
    both signs: the host blend of the plans' own fields
    (turb_plan_field, the crop kernel, then numpy's float32 sum in plane order) bit for bit,
    frame by frame, for both frames of a pair, another seed and frames out of order."""
    L = p.distance
    sims = flat_plans(p, ctx, [0.9 * L, 0.92 * L, 0.94 * L, 0.96 * L, 0.98 * L, L])
    infos = {tuple(s.info[k] for k in ("grid_height", "grid_width", "coarse_grid", "coarse_spacing")) for s in sims}
    assert len(infos) == 1
    b = _turb.DepthBlend([s._live() for s in sims])
    assert b.n_planes == 6
    rng = np.random.default_rng(4)
    W = rng.normal(size=(6,) + SHAPE).astype(np.float32)
    W[1] = 0.0  # a plane no pixel uses (never synthesised)
    W[4, :, :20] = 0.0  # a plane some pixels skip
    b.set_weights(W)
    img = rng.random(SHAPE + (2,)).astype(np.float32)
    for seed, t in ((3, 0), (3, 1), (3, 5), (8, 4), (3, 0)):
        fields = np.stack([s._live().field(seed, t) for s in sims])
        ref = host_blend(W, fields)
        np.testing.assert_array_equal(b.field(seed, t), ref)
        np.testing.assert_array_equal(b.render(seed, t, img, 0), turb.warp(img, ref, method="scatter", context=ctx))
        np.testing.assert_array_equal(b.render(seed, t, img, 1), turb.warp(img, ref, method="gather", context=ctx))
    # a weight on one plane only gives that plane's flat field, whatever was blended before
    W[:] = 0
    W[5] = 1.0
    b.set_weights(W)
    np.testing.assert_array_equal(b.field(3, 5), sims[5].field(5))
    # no weight anywhere: a zero field
    b.set_weights(np.zeros((6,) + SHAPE, np.float32))
    assert not np.any(b.field(3, 2))
    b.close()
    for s in sims:
        s.close()


def test_blend_in_blocks_tails_and_launches(p, ctx):
    """The pass blends eight pixels per work-item (a row's last width % 8 one by one) and
    eight planes per launch. At 37 x 53 (5 tail pixels per row) over ten flat plans (two
    launches, 8 + 1 used planes): planes weighted only in the tail columns, only at one pixel
    inside a block, with weights -0.0 and +0.0 mixed in, one never weighted; the host blend
    of the plans' own fields (numpy's float32 sum in plane order) bit for bit."""
    L = p.distance
    shape = (37, 53)
    sims = flat_plans(p, ctx, list(np.linspace(0.9 * L, L, 10)), shape=shape)
    b = _turb.DepthBlend([s._live() for s in sims])
    rng = np.random.default_rng(6)
    W = rng.normal(size=(10,) + shape).astype(np.float32)
    W[0, :, :48] = 0.0  # the tail columns only
    W[3] = 0.0
    W[3, 20, 13] = 2.5  # one pixel inside a block
    W[5, ::3] = -0.0
    W[7] = 0.0  # never weighted: not synthesised
    W[9, :, ::2] = 0.0
    b.set_weights(W)
    for seed, t in ((3, 0), (3, 1), (5, 4)):
        fields = np.stack([s._live().field(seed, t) for s in sims])
        np.testing.assert_array_equal(b.field(seed, t), host_blend(W, fields))
    b.close()
    for s in sims:
        s.close()


def test_wind_with_depth_blends_on_the_device(ctx):
    """Frozen flow with depth renders through the device blend: its field and frames equal the
    host blend of its planes' own flow fields and the host warp of it, bit for bit."""
    p = turb.preset("fig10")
    L = p.distance
    d = bands(p)
    sim = turb.Simulator(p, SHAPE, depth=d, context=ctx, measure_error=False, depth_planes=2, seed=5, blur="none",
                         wind=(0.3, 0.1), frame_rate=30.0)
    assert sim._dblend is not None and sim._dplan is None
    img = np.random.default_rng(1).random(SHAPE + (3,)).astype(np.float32)
    for t in (0, 1, 7, 2):
        ref = host_blend(sim._W, sim.plane_fields(t))
        np.testing.assert_array_equal(sim.field(t), ref)
        np.testing.assert_array_equal(sim.render(img, t), turb.warp(img, ref, method="scatter", context=ctx))
        np.testing.assert_array_equal(sim.render(img, t, method="gather"), turb.warp(img, ref, method="gather",
                                                                                     context=ctx))
    np.testing.assert_array_equal(sim.field(3, seed=9), host_blend(sim._W, sim.plane_fields(3, seed=9)))
    sim.close()
    with pytest.raises(turb.InvalidArgumentError, match="closed"):
        sim.render(img, 0)


def test_blend_bad_input(p, ctx):
    """Plans that cannot blend are named before any device work; bad weights leave nothing
    half set; a closed plane is refused, never read."""
    L = p.distance
    a, c = flat_plans(p, ctx, [0.5 * L, L])
    with pytest.raises(turb.InvalidArgumentError, match="n_planes"):
        _turb.DepthBlend([])
    with pytest.raises(turb.InvalidArgumentError, match=r"planes\[1\] is planes\[0\]"):
        _turb.DepthBlend([a._live(), a._live()])
    with pytest.raises(TypeError, match=r"planes\[1\] must be a _turb.Plan"):
        _turb.DepthBlend([a._live(), "plane"])
    other = turb.Simulator(p, (SHAPE[0], SHAPE[1] + 8), context=ctx, geometry="spherical", blur="none",
                           measure_error=False)
    with pytest.raises(turb.InvalidArgumentError, match=r"planes\[1\] is 40 x 64"):
        _turb.DepthBlend([a._live(), other._live()])
    paper = turb.Simulator(p, SHAPE, context=ctx, method="paper", geometry="paper", blur="none", measure_error=False)
    with pytest.raises(turb.InvalidArgumentError, match=r"planes\[1\] is not a two-scale plan"):
        _turb.DepthBlend([a._live(), paper._live()])
    coarse = turb.Simulator(p, SHAPE, context=ctx, geometry="spherical", blur="none", measure_error=False,
                            tolerance=0.3)
    assert coarse.info["grid_width"] != a.info["grid_width"]  # 100 against 120 px at this size
    with pytest.raises(turb.InvalidArgumentError, match=r"planes\[1\] has another grid design"):
        _turb.DepthBlend([a._live(), coarse._live()])
    exposed = turb.Simulator(p, SHAPE, context=ctx, geometry="spherical", blur="none", measure_error=False,
                             wind=(0.3, 0.0), frame_rate=30.0, exposure=0.01)
    with pytest.raises(turb.InvalidArgumentError, match=r"planes\[1\] has an exposure"):
        _turb.DepthBlend([a._live(), exposed._live()])
    b = _turb.DepthBlend([a._live(), c._live()])
    img = np.zeros(SHAPE + (1,), np.float32)
    with pytest.raises(turb.InvalidArgumentError, match="set_weights"):
        b.field(0, 0)
    with pytest.raises(turb.InvalidArgumentError, match="set_weights"):
        b.render(0, 0, img, 0)
    with pytest.raises(ValueError, match="shape"):
        b.set_weights(np.ones((3,) + SHAPE, np.float32))
    W = np.ones((2,) + SHAPE, np.float32)
    W[0, 1, 2] = np.nan
    with pytest.raises(turb.InvalidArgumentError, match=r"weights\[0\]\[58\]"):
        b.set_weights(W)
    with pytest.raises(turb.InvalidArgumentError, match="set_weights"):  # nothing half set
        b.field(0, 0)
    b.set_weights(np.full((2,) + SHAPE, 0.5, np.float32))
    assert np.all(np.isfinite(b.field(0, 0)))
    with pytest.raises(turb.InvalidArgumentError, match="index"):
        b.field(0, -1)
    with pytest.raises(turb.InvalidArgumentError, match="method"):
        b.render(0, 0, img, 5)
    with pytest.raises(turb.InvalidArgumentError, match="channels"):
        b.render(0, 0, np.zeros(SHAPE + (17,), np.float32), 0)
    with pytest.raises(ValueError, match="shape"):
        b.render(0, 0, np.zeros((SHAPE[0], 8, 1), np.float32), 0)
    cp = c._live()
    c.close()  # a plane closed before the blend
    with pytest.raises(turb.InvalidArgumentError, match="closed"):
        b.field(0, 0)
    with pytest.raises(turb.InvalidArgumentError, match="closed"):
        _turb.DepthBlend([a._live(), cp])
    b.close()
    with pytest.raises(turb.InvalidArgumentError, match="closed"):
        b.set_weights(np.ones((2,) + SHAPE, np.float32))
    b.close()  # twice is fine
    for s in (a, other, paper, coarse, exposed):
        s.close()
