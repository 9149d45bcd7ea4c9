"""blur="random", blur_model="physical" by a low-rank PSF basis (blur_basis_tolerance > 0; libturb/src/imaging/blur_basis.c,
kernels/blur_basis.cl; docs/blur.md "Convolution by a PSF basis"), each against an independent
reference:
- the output against a direct numpy sum of the frame's own PSFs (tests/reference/
  blur_random_reference.py, blur_pooled_reference.py) within the stated bound
  blur_basis_tolerance x max|image| (plus float32 rounding), at both layouts (patches, pooled),
  1 and 3 channels, non-square, prime and PSF-larger-than-image sizes, with wind, with clFFT;
- the reported bound (the largest patch residual's l1 norm) against numpy's own projection of
  the frame's PSFs onto a basis of the same rank (no basis is better than the SVD's: Eckart-Young);
- frames a pure function of (seed, t); tolerance 0 bit for bit the direct sum; bad input."""

import numpy as np
import pytest

import turb
from blur_scenes import long_focal, short_path
from reference import blur_random_reference as rref
from reference import blur_pooled_reference as pref

FLOAT_SLOP = 2e-5  # the direct path's own float32 agreement with numpy (test_blur_random.py)


def _want(p, sim, none, img, t, seed):
    ri = sim.blur_info["random"]
    psfs = sim.blur_psfs(t)["psfs"]
    if ri["layout"] == "pooled":
        return pref.blur(none.render(img, t), psfs, pref.mean_psf(p, ri["support"]), ri, seed, t)
    return rref.blur(none.render(img, t), psfs, ri["spacing"])


# 3 x 3 patches: the full rank (B = 8) already meets the tolerance, the exact case; the others
# truncate (a non-trivial bound)
@pytest.mark.parametrize("scene,shape,tol,truncated", [
    ("short", (40, 52), 0.1, False),
    ("short", (37, 41), 0.05, False),  # prime sides
    ("short", (9, 160), 0.1, True),    # the 32 px support taller than the image
    ("fig10", (24, 32), 0.3, True),    # the pooled layout, M = 64 > the image
    ("long_focal", (31, 64), 0.2, True),
])
def test_basis_against_numpy_direct_sum(ctx, scene, shape, tol, truncated):
    p = {"short": short_path, "fig10": lambda: turb.preset("fig10"), "long_focal": long_focal}[scene]()
    kw = dict(context=ctx, seed=5, geometry="paper")
    sim = turb.Simulator(p, shape, blur="random", blur_model="physical", blur_basis_tolerance=tol, blur_convolution="basis", **kw)
    none = turb.Simulator(p, shape, blur="none", **kw)
    rng = np.random.default_rng(1)
    used, bounds = [], []
    for c in (1, 3):
        img = rng.random(shape + (c,)).astype(np.float32)
        got = sim.render(img, 2)
        ri, fr = sim.blur_info["random"], sim.last_blur_basis()
        assert ri["convolution"] == "basis" and ri["basis_max"] == ri["patches"][0] * ri["patches"][1]
        used.append(fr["convolution"] == "basis")
        assert fr["basis_error"] <= tol and fr["basis_functions"] >= 0
        want = _want(p, sim, none, img, 2, 5)
        err = np.abs(got - want).max()
        print(scene, shape, c, ri["layout"], ri["support"], "B", fr["basis_functions"], "of", ri["patches"],
              "max", ri["basis_max"], "bound", fr["basis_error"], "err", err)
        assert err <= fr["basis_error"] * img.max() + FLOAT_SLOP
        bounds.append(fr["basis_error"])
    assert all(used) and (bounds[0] > 1e-3 if truncated else bounds[0] < 1e-9)
    sim.close(), none.close()


def test_bound_is_the_residual_and_no_better_than_svd(ctx):
    """The reported bound against numpy: the frame's deviations from their average projected on
    the best rank-B basis (the SVD's) leave a Frobenius residual no larger than the library's
    basis of the same rank, whose largest l1 residual is the bound; and B is the smallest rank
    whose SVD l1 residual is not far below the tolerance (the greedy basis is near-optimal)."""
    p, shape, tol = short_path(), (40, 52), 2e-3
    sim = turb.Simulator(p, shape, context=ctx, seed=5, geometry="paper", blur="random", blur_model="physical", blur_basis_tolerance=tol,
                         blur_convolution="basis")
    img = np.random.default_rng(0).random(shape + (1,)).astype(np.float32)
    sim.render(img, 2)
    ri = sim.blur_info["random"]
    ri.update(sim.last_blur_basis())
    B = ri["basis_functions"]
    d = sim.blur_psfs(2)["psfs"].astype(np.float64).reshape(-1, ri["support"] ** 2)
    dev = d - d.mean(0)
    u, s, vt = np.linalg.svd(dev, full_matrices=False)
    svd_res = dev - (dev @ vt[:B].T) @ vt[:B]
    print("B", B, "P", len(d), "bound", ri["basis_error"], "svd l1 max", np.abs(svd_res).sum(1).max(),
          "singular values", s[:B + 2])
    assert 0 < B < len(d)
    assert 0 < ri["basis_error"] <= tol
    # Eckart-Young: Frobenius residual of rank B >= the SVD's sum of the discarded s^2; ours has
    # every row's l1 <= bound, so its Frobenius^2 <= P bound^2 (l2 <= l1): the SVD's must be below
    assert np.sum(s[B:] ** 2) <= len(d) * ri["basis_error"] ** 2 * (1 + 1e-6)
    # near-optimal: the SVD's own smallest rank meeting the tolerance is not far below B
    l1 = [np.abs(dev - (dev @ vt[:k].T) @ vt[:k]).sum(1).max() for k in range(B + 1)]
    b_svd = next(k for k in range(B + 1) if l1[k] <= tol) if min(l1) <= tol else B
    print("SVD rank for the tolerance", b_svd)
    assert B <= max(2 * b_svd, b_svd + 3)


def test_wind_and_purity(ctx):
    p, shape, tol = turb.preset("fig10"), (40, 48), 3e-3
    kw = dict(context=ctx, seed=3, geometry="paper", wind=(0.5, 0.0), frame_rate=30.0, measure_error=False)
    sim = turb.Simulator(p, shape, blur="random", blur_model="physical", blur_basis_tolerance=tol, blur_convolution="basis", **kw)
    none = turb.Simulator(p, shape, blur="none", **kw)
    img = np.random.default_rng(4).random(shape + (3,)).astype(np.float32)
    a5 = sim.render(img, 5)
    a2 = sim.render(img, 2)
    assert np.array_equal(sim.render(img, 5), a5)  # any order: frame t a pure function of (seed, t)
    assert not np.array_equal(a2, a5)
    ri = sim.blur_info["random"]
    assert ri["layout"] == "patches" and ri["convolution"] == "basis"
    want = rref.blur(none.render(img, 2), sim.blur_psfs(2)["psfs"], ri["spacing"])
    sim.render(img, 2)
    fr = sim.last_blur_basis()
    assert fr["convolution"] == "basis"
    bound = fr["basis_error"]
    assert np.abs(a2 - want).max() <= bound * img.max() + FLOAT_SLOP
    sim.close(), none.close()


@pytest.mark.slow  # ~50 s, most of it clFFT's first build of its kernels; the only check of clFFT here
def test_clfft(ctx):
    c = turb.Context(fft="clfft")
    p, shape, tol = short_path(), (33, 40), 3e-3
    sim = turb.Simulator(p, shape, context=c, seed=5, geometry="paper", blur="random", blur_model="physical", blur_basis_tolerance=tol,
                         blur_convolution="basis")
    none = turb.Simulator(p, shape, context=c, seed=5, geometry="paper", blur="none")
    img = np.random.default_rng(2).random(shape + (3,)).astype(np.float32)
    got = sim.render(img, 1)
    fr = sim.last_blur_basis()
    assert fr["convolution"] == "basis"
    want = _want(p, sim, none, img, 1, 5)
    assert np.abs(got - want).max() <= fr["basis_error"] * img.max() + FLOAT_SLOP
    sim.close(), none.close()


def test_tolerance_zero_is_the_direct_sum_bit_for_bit(ctx):
    p, shape = short_path(), (24, 30)
    img = np.random.default_rng(5).random(shape + (3,)).astype(np.float32)
    a = turb.Simulator(p, shape, context=ctx, seed=2, geometry="paper", blur="random", blur_model="physical")
    b = turb.Simulator(p, shape, context=ctx, seed=2, geometry="paper", blur="random", blur_model="physical", blur_basis_tolerance=0.0)
    assert np.array_equal(a.render(img, 1), b.render(img, 1))
    ri = b.blur_info["random"]
    assert ri["convolution"] == "direct" and ri["basis_functions"] == -1 and ri["basis_max"] == -1
    assert b.last_blur_basis() == {"convolution": "direct", "basis_functions": -1, "basis_error": 0.0}
    a.close(), b.close()


def test_cost_model_takes_the_direct_sum_on_small_frames(ctx):
    """40 x 52, M = 32: 9 patch PSFs cost less by the direct sum (the cost model's basis_max for
    RGB is below the 8 the frame needs): "auto" falls back, frame for frame the direct sum's bits."""
    p, shape = short_path(), (40, 52)
    img = np.random.default_rng(6).random(shape + (3,)).astype(np.float32)
    a = turb.Simulator(p, shape, context=ctx, seed=2, geometry="paper", blur="random", blur_model="physical")
    b = turb.Simulator(p, shape, context=ctx, seed=2, geometry="paper", blur="random", blur_model="physical", blur_basis_tolerance=0.1)
    assert b.blur_info["random"]["basis_max"] < 8
    assert np.array_equal(a.render(img, 1), b.render(img, 1))
    assert b.last_blur_basis()["convolution"] == "direct"
    a.close(), b.close()


def test_bad_tolerance(ctx):
    p = short_path()
    for bad in (-1e-3, 0.6, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="blur_basis_tolerance"):
            turb.Simulator(p, (16, 16), context=ctx, blur="random", blur_model="physical", blur_basis_tolerance=bad)
    with pytest.raises(ValueError, match="not \"random\""):
        turb.Simulator(p, (16, 16), context=ctx, blur="mean").last_blur_basis()
    with pytest.raises(ValueError, match="blur_convolution"):
        turb.Simulator(p, (16, 16), context=ctx, blur="random", blur_model="physical", blur_basis_tolerance=0.1, blur_convolution="fft")
    for bad in ("0.1", True, None):
        with pytest.raises(TypeError, match="blur_basis_tolerance"):
            turb.Simulator(p, (16, 16), context=ctx, blur="random", blur_model="physical", blur_basis_tolerance=bad)
    # the C check behind the binding (the Python check bypassed)
    from turb import _turb
    d = dict(p._inputs)
    d["cn2_profile"] = None
    with pytest.raises(Exception, match="blur_basis_tolerance"):
        _turb.Plan(ctx._ctx, d, 16, 16, 0, 1e-3, 0, 1, 3, False, False, 2, 1, blur_basis_tolerance=-1.0)
    with pytest.raises(Exception, match="blur_convolution"):
        _turb.Plan(ctx._ctx, d, 16, 16, 0, 1e-3, 0, 1, 3, False, False, 2, 1, blur_basis_tolerance=0.1,
                   blur_convolution=7)
