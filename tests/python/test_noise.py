"""Counter-based Gaussian noise on the device: statistics and independence."""

import numpy as np
import pytest
from scipy import stats

import turb


def test_moments_and_ks(ctx):
    z = ctx.gaussian_noise(1_000_003, seed=123, stream=4).astype(np.float64)
    n = z.size
    assert abs(z.mean()) < 5 / np.sqrt(n)
    assert abs(z.var() - 1) < 5 * np.sqrt(2 / n)
    assert abs(stats.skew(z)) < 5 * np.sqrt(6 / n)
    assert abs(stats.kurtosis(z)) < 5 * np.sqrt(24 / n)
    assert stats.kstest(z, "norm").pvalue > 1e-4


def test_no_correlation_between_neighbours_streams_and_seeds(ctx):
    n = 400_000
    a = ctx.gaussian_noise(n, seed=1, stream=0).astype(np.float64)
    b = ctx.gaussian_noise(n, seed=1, stream=1).astype(np.float64)
    c = ctx.gaussian_noise(n, seed=2, stream=0).astype(np.float64)
    lim = 5 / np.sqrt(n)
    for lag in (1, 2, 3, 4, 5, 8):
        assert abs(np.corrcoef(a[:-lag], a[lag:])[0, 1]) < lim
    assert abs(np.corrcoef(a, b)[0, 1]) < lim
    assert abs(np.corrcoef(a, c)[0, 1]) < lim


def test_reproducible_and_prefix_stable(ctx):
    a = ctx.gaussian_noise(1001, seed=9, stream=3)
    b = ctx.gaussian_noise(17, seed=9, stream=3)
    assert np.array_equal(a[:17], b)


def test_bad_input(ctx):
    with pytest.raises(ValueError):
        ctx.gaussian_noise(-1)
    with pytest.raises(TypeError):
        ctx.gaussian_noise(1.5)
    with pytest.raises(ValueError):
        ctx.gaussian_noise(4, seed=-1)
    with pytest.raises(turb.NoDeviceError, match="no-such"):
        turb.Context("no-such-device")
