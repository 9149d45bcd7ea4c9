"""turb.warp against the numpy reference (tests/reference/warp_reference.py) and
against a high-accuracy rendering of Eq. 40 (griddata)."""

import numpy as np
import pytest

import turb
from reference import warp_reference as ref

scipy_ndimage = pytest.importorskip("scipy.ndimage")


def smooth_field(h, w, amplitude, scale, seed):
    """Random smooth field: Gaussian-filtered noise, max |e| = amplitude px."""
    rng = np.random.default_rng(seed)
    f = np.stack([scipy_ndimage.gaussian_filter(rng.standard_normal((h, w)), scale, mode="wrap")
                  for _ in range(2)], axis=-1)
    return (f * (amplitude / np.abs(f).max())).astype(np.float32)


def smooth_image(h, w, channels=None):
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    planes = [np.sin(x / 9.0 + k) * np.cos(y / 13.0 - 0.5 * k) + 0.3 * np.sin((x + 2 * y) / 7.0 + k)
              for k in range(channels or 1)]
    img = np.stack(planes, axis=-1) if channels else planes[0]
    return img.astype(np.float32)


def coord_tol(shape, image):
    """float32 rounding: values of order 1e-7 x range, plus positions resolved to
    half an ulp of the coordinate (ulp(W)/2 px times the steepest gradient)."""
    rng_ = float(np.ptp(image)) or 1.0
    grad = max(float(np.abs(np.diff(image, axis=a)).max()) for a in (0, 1))
    return 1e-6 * rng_ + 0.5 * np.spacing(np.float32(max(shape[:2]))) * grad


@pytest.mark.parametrize("method", ["scatter", "gather"])
@pytest.mark.parametrize("shape", [(61, 97), (64, 64, 3), (45, 128, 1), (23, 41, 4)])
def test_matches_reference(ctx, method, shape):
    rng = np.random.default_rng(hash(shape) % 2**32)
    img = rng.random(shape).astype(np.float32)
    field = smooth_field(shape[0], shape[1], amplitude=4.0, scale=4.0, seed=len(shape))
    out = turb.warp(img, field, method=method, context=ctx)
    assert out.shape == img.shape and out.dtype == np.float32
    if method == "scatter":
        want, w = ref.scatter(img, field, return_weights=True)
        # pixels whose weight sum is within float32 rounding of the hole threshold
        # may be classified either way
        ok = np.abs(w - ref.HOLE_THRESHOLD) > 1e-6
    else:
        want, ok = ref.gather(img, field), np.ones(shape[:2], bool)
    diff = np.abs(out - want)
    if diff.ndim == 3:
        diff = diff.max(axis=-1)
    assert diff[ok].max() <= coord_tol(shape, img), diff[ok].max()


@pytest.mark.parametrize("method", ["scatter", "gather"])
def test_rough_field_matches_reference(ctx, method):
    # turbulence-like roughness: folds, ~10 % holes, displacements of ~10 px
    h, w = 80, 150
    rng = np.random.default_rng(3)
    img = rng.random((h, w, 3)).astype(np.float32)
    field = smooth_field(h, w, amplitude=10.0, scale=1.5, seed=9)
    out = turb.warp(img, field, method=method, context=ctx)
    if method == "scatter":
        want, wsum = ref.scatter(img, field, return_weights=True)
        assert (wsum < ref.HOLE_THRESHOLD).mean() > 0.05  # the test exercises the hole fill
        ok = np.abs(wsum - ref.HOLE_THRESHOLD) > 1e-6
    else:
        want, ok = ref.gather(img, field), np.ones((h, w), bool)
    assert np.abs(out - want).max(axis=-1)[ok].max() <= coord_tol(img.shape, img)


@pytest.mark.parametrize("method", ["scatter", "gather"])
@pytest.mark.parametrize("shape", [(1, 1), (1, 37), (29, 1), (13, 17, 2), (7, 5, 16)])
def test_zero_field_is_identity(ctx, method, shape):
    img = np.random.default_rng(1).random(shape).astype(np.float32)
    out = turb.warp(img, np.zeros(shape[:2] + (2,), np.float32), method=method, context=ctx)
    assert np.array_equal(out, img)


@pytest.mark.parametrize("method", ["scatter", "gather"])
@pytest.mark.parametrize("shift", [(3, -2), (-5, 0), (0, 1)])
def test_integer_shift_is_exact(ctx, method, shift):
    h, w = 40, 57
    img = np.random.default_rng(2).random((h, w, 3)).astype(np.float32)
    field = np.empty((h, w, 2), np.float32)
    field[..., 0], field[..., 1] = shift
    out = turb.warp(img, field, method=method, context=ctx)
    sx, sy = shift
    ys, xs = slice(max(sy, 0), h + min(sy, 0)), slice(max(sx, 0), w + min(sx, 0))
    ys0, xs0 = slice(max(-sy, 0), h + min(-sy, 0)), slice(max(-sx, 0), w + min(-sx, 0))
    assert np.array_equal(out[ys, xs], img[ys0, xs0])


@pytest.mark.parametrize("method", ["scatter", "gather"])
def test_subpixel_shift_is_bilinear(ctx, method):
    # a constant shift s: both methods give the bilinear interpolation at p - s
    h, w, s = 33, 48, (0.3, -0.65)
    img = np.random.default_rng(4).random((h, w)).astype(np.float32)
    field = np.empty((h, w, 2), np.float32)
    field[..., 0], field[..., 1] = s
    out = turb.warp(img, field, method=method, context=ctx)
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    x0, y0 = np.floor(x - s[0]).astype(int), np.floor(y - s[1]).astype(int)
    fx, fy = (x - s[0]) - x0, (y - s[1]) - y0
    inner = (slice(2, h - 2), slice(2, w - 2))
    a = img[np.clip(y0, 0, h - 1), np.clip(x0, 0, w - 1)]
    b = img[np.clip(y0, 0, h - 1), np.clip(x0 + 1, 0, w - 1)]
    c = img[np.clip(y0 + 1, 0, h - 1), np.clip(x0, 0, w - 1)]
    d = img[np.clip(y0 + 1, 0, h - 1), np.clip(x0 + 1, 0, w - 1)]
    analytic = (1 - fx) * (1 - fy) * a + fx * (1 - fy) * b + (1 - fx) * fy * c + fx * fy * d
    assert np.abs(out[inner] - analytic[inner]).max() < 1e-6


@pytest.mark.parametrize("method", ["scatter", "gather"])
@pytest.mark.parametrize("kind", ["noise", "smooth", "constant"])
@pytest.mark.parametrize("amplitude", [200.0, 1e5, 3e38])
def test_large_displacements(ctx, method, kind, amplitude):
    h, w = 48, 70
    img = np.random.default_rng(5).random((h, w, 2)).astype(np.float32)
    rng = np.random.default_rng(6)
    if kind == "noise":
        field = rng.uniform(-1, 1, (h, w, 2))
    elif kind == "smooth":
        field = smooth_field(h, w, 1.0, 6.0, 7).astype(np.float64)
    else:
        field = np.ones((h, w, 2)) * [0.7, -0.4]
    field = (field * amplitude).astype(np.float32)
    out = turb.warp(img, field, method=method, context=ctx)
    assert np.isfinite(out).all()
    assert out.min() >= img.min() - 1e-6 and out.max() <= img.max() + 1e-6


@pytest.mark.parametrize("method", ["scatter", "gather"])
def test_reproducible(ctx, method):
    h, w = 101, 67
    rng = np.random.default_rng(8)
    img = rng.random((h, w, 3)).astype(np.float32)
    field = smooth_field(h, w, 6.0, 1.2, 10)  # rough: folds and holes
    a = turb.warp(img, field, method=method, context=ctx)
    b = turb.warp(img, field, method=method, context=ctx)
    c = turb.warp(img, field, method=method)  # another (the default) context
    assert a.tobytes() == b.tobytes() == c.tobytes()


def test_dtypes_and_shapes(ctx):
    h, w = 20, 30
    field = smooth_field(h, w, 2.0, 3.0, 11)
    base = np.random.default_rng(9).random((h, w, 3))
    f32 = turb.warp(base.astype(np.float32), field, context=ctx)
    for dtype, scale in ((np.uint8, 255), (np.uint16, 65535)):
        img = np.round(base * scale).astype(dtype)
        out = turb.warp(img, field, context=ctx)
        assert out.dtype == dtype and out.shape == img.shape
        want = np.clip(np.rint(turb.warp(img.astype(np.float32), field, context=ctx)), 0, scale)
        assert np.array_equal(out, want.astype(dtype))
    out64 = turb.warp(base, field.astype(np.float64), context=ctx)
    assert out64.dtype == np.float64 and np.allclose(out64, f32, atol=1e-6)
    gray = turb.warp(base[..., 0].astype(np.float32), field, context=ctx)
    assert gray.shape == (h, w)
    assert np.allclose(gray, turb.warp(base[..., :1].astype(np.float32), field, context=ctx)[..., 0], atol=0)
    # non-contiguous views are accepted
    view = np.asfortranarray(base.astype(np.float32))[:, ::1]
    assert np.array_equal(turb.warp(view, field, context=ctx), f32)


def test_bad_arguments(ctx):
    img = np.zeros((8, 9), np.float32)
    field = np.zeros((8, 9, 2), np.float32)
    with pytest.raises(ValueError, match="method"):
        turb.warp(img, field, method="nearest")
    with pytest.raises(TypeError, match="image dtype"):
        turb.warp(img.astype(np.int32), field)
    with pytest.raises(TypeError, match="field dtype"):
        turb.warp(img, field.astype(np.int16))
    with pytest.raises(ValueError, match="field shape"):
        turb.warp(img, field[:, :-1])
    with pytest.raises(ValueError, match="image shape"):
        turb.warp(np.zeros((8,), np.float32), field)
    with pytest.raises(ValueError, match="image shape"):
        turb.warp(np.zeros((8, 9, 17), np.float32), field)
    with pytest.raises(ValueError, match="image shape"):
        turb.warp(np.zeros((0, 9), np.float32), np.zeros((0, 9, 2), np.float32))
    bad = field.copy()
    bad[3, 4, 1] = np.nan
    with pytest.raises(ValueError, match="field"):
        turb.warp(img, bad)
    bad_img = img.copy()
    bad_img[0, 0] = np.inf
    with pytest.raises(ValueError, match="image"):
        turb.warp(bad_img, field)
    with pytest.raises(ValueError, match="image"):
        turb.warp(np.full((8, 9), 1e39), field)  # float64 beyond float32
    with pytest.raises(TypeError, match="context"):
        turb.warp(img, field, context="0:0")


def test_against_griddata(ctx):
    """Eq. 40 rendered exactly (Delaunay linear interpolation of the scattered
    samples) on a smooth image and a smooth invertible field: bound the error of
    the scatter and the gather. Measured (max over the interior, image range
    2.6): scatter 0.027, gather 0.037, first-order gather o - e(o) 0.157, for
    |e| <= 4 px. Scatter is the paper's definition; its error is that of the
    normalised bilinear splat as an interpolant of the scattered samples."""
    h, w = 96, 128
    img = smooth_image(h, w)
    field = smooth_field(h, w, amplitude=4.0, scale=8.0, seed=12)
    exact = ref.griddata_reference(img, field)
    inner = np.zeros((h, w), bool)
    inner[8:-8, 8:-8] = True
    inner &= np.isfinite(exact)
    errs = {}
    for method in ("scatter", "gather"):
        out = turb.warp(img, field, method=method, context=ctx)
        errs[method] = np.abs(out - exact)[inner].max()
    first_order = np.abs(ref.gather(img, field, refine=False) - exact)[inner].max()
    print(f"max error vs griddata: scatter {errs['scatter']:.4f}, gather {errs['gather']:.4f}, "
          f"first-order gather {first_order:.4f} (image range {np.ptp(img):.2f})")
    assert errs["scatter"] < 0.05
    assert errs["gather"] < 0.07
    assert errs["gather"] < 0.5 * first_order  # the refinement step pays off
