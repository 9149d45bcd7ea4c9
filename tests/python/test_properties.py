"""Property-based tests (hypothesis) of the public Python entry points: any input
gives either a valid result or a specific exception that names the problem --
never a crash, a NaN, or a silent wrong shape.

The number of examples is bounded (HYPOTHESIS_PROFILE=long raises it)."""

import math
import os

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import turb  # noqa: E402

# slow (references, subprocesses, property runs): left out by scripts/test.sh --quick
pytestmark = pytest.mark.slow

settings.register_profile("ci", max_examples=60, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("long", max_examples=2000, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

# floats of every kind, including the ones that break naive code
any_float = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(
    [0.0, -0.0, 5e-324, 1e-300, 1e300, -1.0]))


def positive_near(x):
    return st.floats(min_value=x / 300, max_value=x * 300, allow_nan=False)


FIG10 = turb.preset("fig10")
PARAM_NAMES = ("cn2", "distance", "focal_length", "wavelength", "pixel_pitch", "height")


@given(name=st.sampled_from(PARAM_NAMES), v=any_float)
def test_params_any_value_valid_or_named_error(name, v):
    try:
        p = FIG10.replace(**{name: v})
    except ValueError as e:
        assert name in str(e), str(e)
        return
    # accepted: every derived quantity is finite and of the right sign
    for attr in ("fresnel_number", "gamma", "sigma_aa", "sigma_px", "theta_d", "f_theta_d_px", "rho"):
        x = getattr(p, attr)
        assert math.isfinite(x) and x >= 0, (attr, x)


@given(cn2=positive_near(1e-14), distance=positive_near(1000.0), f=positive_near(0.3),
       pitch=positive_near(5e-6), height=positive_near(10.0))
def test_params_physical_ranges_are_consistent(cn2, distance, f, pitch, height):
    try:
        p = FIG10.replace(cn2=cn2, distance=distance, focal_length=f, pixel_pitch=pitch, height=height)
    except ValueError as e:
        assert any(n in str(e) for n in ("rho", "outer", "height", "aperture", "Fresnel", "distance",
                                         "focal", "pitch", "cn2")), str(e)
        return
    # Eq. 1: sigma^2 is linear in Cn^2 and L
    q = p.replace(cn2=2 * cn2)
    assert q.sigma_aa ** 2 == pytest.approx(2 * p.sigma_aa ** 2, rel=1e-12)
    assert p.sigma_px == pytest.approx(p.sigma_aa * f / pitch, rel=1e-12)


@given(eta=st.lists(st.floats(min_value=0, max_value=1e4), min_size=1, max_size=20),
       rho=st.floats(min_value=1.0, max_value=1e5))
def test_correlation_bounded_and_ordered(eta, rho):
    bp, bq = turb.correlation(np.array(eta), rho, geometry="paper")
    assert np.all(np.isfinite(bp)) and np.all(np.isfinite(bq))
    assert np.all(np.abs(bp) <= 1 + 1e-9) and np.all(np.abs(bq) <= 1 + 1e-9)
    e = np.array(eta)
    assert np.allclose(bp[e == 0], 1) and np.allclose(bq[e == 0], 1)


@given(eta=any_float, rho=any_float)
def test_correlation_bad_input_is_named(eta, rho):
    ok_eta = math.isfinite(eta) and eta >= 0
    ok_rho = math.isfinite(rho) and rho >= 1
    try:
        bp, bq = turb.correlation(np.array([eta]), rho, geometry="paper")
    except ValueError as e:
        assert "eta" in str(e) or "rho" in str(e), str(e)
        assert not (ok_eta and ok_rho and rho <= 1e6), (eta, rho, str(e))
        return
    assert ok_eta and np.all(np.isfinite(bp)) and np.all(np.isfinite(bq))


shapes = st.tuples(st.integers(1, 24), st.integers(1, 24), st.sampled_from([0, 1, 3, 4]))


@given(shape=shapes, dtype=st.sampled_from([np.float32, np.float64, np.uint8, np.uint16]),
       scale=st.sampled_from([0.0, 0.3, 3.0, 50.0, 1e4]), method=st.sampled_from(["scatter", "gather"]),
       seed=st.integers(0, 2**32 - 1))
def test_warp_any_image_keeps_shape_dtype_and_is_finite(shape, dtype, scale, method, seed):
    h, w, c = shape
    rng = np.random.default_rng(seed)
    img = rng.uniform(0, 200, (h, w) if c == 0 else (h, w, c)).astype(dtype)
    field = (scale * rng.standard_normal((h, w, 2))).astype(np.float32)
    out = turb.warp(img, field, method=method)
    assert out.shape == img.shape and out.dtype == img.dtype
    if np.issubdtype(dtype, np.floating):
        assert np.all(np.isfinite(out))
        # the result is a weighted mean of image values: within their range
        assert out.min() >= img.min() - 1e-3 * max(1, abs(img.min())) and out.max() <= img.max() * (1 + 1e-5) + 1e-3
    if scale == 0.0:
        np.testing.assert_allclose(out.astype(np.float64), img.astype(np.float64), rtol=1e-6, atol=1e-4)


@given(bad=st.sampled_from(["nan_field", "inf_image", "shape", "dtype", "method", "fshape"]))
def test_warp_bad_input_raises_specific_errors(bad):
    img = np.ones((8, 9, 3), np.float32)
    field = np.zeros((8, 9, 2), np.float32)
    kw = {}
    if bad == "nan_field":
        field[2, 3, 0] = np.nan
    elif bad == "inf_image":
        img[1, 1, 1] = np.inf
    elif bad == "shape":
        img = np.ones((8,), np.float32)
    elif bad == "dtype":
        img = img.astype(np.complex64)
    elif bad == "method":
        kw["method"] = "splat"
    elif bad == "fshape":
        field = np.zeros((8, 8, 2), np.float32)
    with pytest.raises((ValueError, TypeError)) as e:
        turb.warp(img, field, **kw)
    assert str(e.value)
