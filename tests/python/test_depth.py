"""Scenes with depth: the two-range cross-covariance (docs/depth.md).

References, none of which shares code with libturb/src/correlation_depth.c:
* tests/reference/depth: the tilt cross-covariance of two sources at different ranges
  built in real space from the rays through shared layers and the von Karman phase
  covariance (no spectrum, no Bessel function, no footprint put in by hand), ~1e-4;
* the library's single-range spherical model (correlation.c, itself checked against the
  first-principles reference in test_geometry.py) for equal ranges;
* Eq. (1) of the scene moved to distance R (params.c) for the variance at range R;
* for the ground plane, the angle below the horizon (h / sin) and the hit point's height.
"""
import math

import numpy as np
import pytest

import turb
from reference import depth as ref


def scene(rho=4.0, L=1000.0, profile=None):
    D = 0.05
    kw = dict(distance=L, focal_length=0.3, aperture=D, pixel_pitch=5e-6, outer_scale=rho * D)
    if profile is None:
        return turb.Params(cn2=1e-14, **kw)
    return turb.Params(cn2=0.0, cn2_profile=profile, **kw)


def test_equal_ranges_at_the_scene_distance_give_the_spherical_model():
    p = turb.preset("fig10")
    r = np.array([0.0, 1.0, 3.0, 10.0, 40.0, 300.0])
    L = p.distance
    bp, bq = turb.depth_covariance(p, r, L, L)
    cp, cq = turb.correlation(r / p.f_theta_d_px, p.rho, geometry="spherical")
    s2 = p.sigma_px ** 2
    assert np.max(np.abs(bp / s2 - cp)) < 1e-6
    assert np.max(np.abs(bq / s2 - cq)) < 1e-6


@pytest.mark.parametrize("frac", [0.3, 0.7])
def test_equal_ranges_inside_the_path_are_the_scene_at_that_range(frac):
    p = scene()
    R = frac * p.distance
    q = scene(L=R)  # the same constant Cn^2 and optics, the object moved to R
    r = np.array([0.0, 2.0, 9.0, 60.0])
    bp, bq = turb.depth_covariance(p, r, R, R)
    cp, cq = turb.correlation(r / q.f_theta_d_px, q.rho, geometry="spherical")
    s2 = q.sigma_px ** 2
    assert np.max(np.abs(bp / s2 - cp)) < 1e-6
    assert np.max(np.abs(bq / s2 - cq)) < 1e-6


@pytest.mark.parametrize("r1, r2, eta", [(1.0, 0.5, 0.0), (1.0, 0.5, 0.5), (0.3, 1.0, 1.0), (1.0, 3.0, 1.0),
                                         (0.5, 2.0, 3.0), (3.0, 3.0, 0.5), (1e4, 1e4, 1.0)])
def test_cross_correlation_matches_first_principles(r1, r2, eta):
    """Ranges inside, at and beyond the turbulent path (the last two: still air beyond L;
    1e4 L is the plane-wave limit)."""
    p = scene()
    L = p.distance
    r = eta * p.f_theta_d_px
    b12 = np.array(turb.depth_covariance(p, r, r1 * L, r2 * L))
    v1 = turb.depth_covariance(p, 0.0, r1 * L, r1 * L)[0]
    v2 = turb.depth_covariance(p, 0.0, r2 * L, r2 * L)[0]
    got = b12 / math.sqrt(v1 * v2)
    want = ref.correlation_coefficient(eta, r1, r2, p.rho)
    assert np.max(np.abs(got - want)) < 1e-3, (got, want)


@pytest.mark.parametrize("r", [0.5, 3.0])
def test_variance_at_range_matches_first_principles(r):
    """Geometric-optics variance ratio to the scene's; the library adds Eq. (3)'s
    diffraction factor gamma(q_R) / gamma(q_L), divided out here."""
    p = scene()
    L = p.distance
    v = turb.depth_covariance(p, 0.0, r * L, r * L)[0] / p.sigma_px ** 2
    g = turb.gamma(turb.fresnel_number(p.aperture_m, p.wavelength, r * L)) / p.gamma
    want = ref.cross_covariance(0.0, r, r, p.rho)[0] / ref.cross_covariance(0.0, 1.0, 1.0, p.rho)[0]
    assert abs(v / g / want - 1) < 1e-3


def test_cross_correlation_with_a_profile_matches_first_principles():
    prof = np.linspace(1e-14, 4e-14, 9)  # Cn^2 grows 4x towards the object
    p = scene(rho=10.0, profile=prof)
    L = p.distance
    for r1, r2, eta in ((1.0, 0.5, 1.0), (0.6, 1.5, 0.5)):
        r = eta * p.f_theta_d_px
        b12 = np.array(turb.depth_covariance(p, r, r1 * L, r2 * L))
        v1 = turb.depth_covariance(p, 0.0, r1 * L, r1 * L)[0]
        v2 = turb.depth_covariance(p, 0.0, r2 * L, r2 * L)[0]
        want = ref.correlation_coefficient(eta, r1, r2, p.rho, cn2=lambda x: 1.0 + 3.0 * x)
        assert np.max(np.abs(b12 / math.sqrt(v1 * v2) - want)) < 1e-3


def test_first_principles_reference_converges():
    """The default rule against a finer one: measured 1.1e-4 / 1.5e-4 (par / perp), so the
    1e-3 bound above leaves room for the model's own error (7e-5 against the finer rule)."""
    a = ref.correlation_coefficient(1.0, 1.0, 0.5, 4.0)
    b = ref.correlation_coefficient(1.0, 1.0, 0.5, 4.0, n_r=11, n_phi=22, n_panels=20, n_gl=7)
    assert np.max(np.abs(a - b)) < 3e-4


def test_sigma_at_range_is_eq1_of_the_scene_at_that_range():
    p = scene()
    R = np.array([0.25, 0.5, 1.0]) * p.distance
    want = [scene(L=r).sigma_px for r in R]
    assert np.max(np.abs(turb.sigma_at_range(p, R) / want - 1)) < 1e-6
    assert turb.sigma_at_range(p, 3 * p.distance) > p.sigma_px  # larger footprints, the same layers


def test_near_range_limit_has_no_distortion():
    """R -> 0: the variance vanishes like R (Eq. 1 at distance R), and so does the cross term."""
    p = scene()
    L = p.distance
    for frac in (1e-2, 1e-4):
        R = frac * L
        v = turb.depth_covariance(p, 0.0, R, R)[0]
        assert abs(v / scene(L=R).sigma_px ** 2 - 1) < 1e-6
        c = turb.depth_covariance(p, 0.0, R, L)[0]
        assert 0 < c <= math.sqrt(v) * p.sigma_px
    assert turb.depth_covariance(p, 0.0, 1e-4 * L, 1e-4 * L)[0] < 2e-4 * p.sigma_px ** 2


def test_zero_lag_covariance_over_ranges_is_positive_semidefinite():
    p = scene()
    R = p.distance * np.geomspace(0.05, 5.0, 6)
    i, j = np.meshgrid(np.arange(6), np.arange(6), indexing="ij")
    B = turb.depth_covariance(p, np.zeros(36), R[i.ravel()], R[j.ravel()])[0].reshape(6, 6)
    assert np.allclose(B, B.T, rtol=1e-12, atol=0)
    ev = np.linalg.eigvalsh(B / p.sigma_px ** 2)
    assert ev.min() > -1e-9
    # correlation falls with the range ratio
    assert B[0, 1] / math.sqrt(B[0, 0] * B[1, 1]) > B[0, 5] / math.sqrt(B[0, 0] * B[5, 5])


def test_no_turbulence_gives_zero():
    p = turb.Params(cn2=0.0, distance=1000.0, focal_length=0.3, aperture=0.05, pixel_pitch=5e-6, outer_scale=0.2)
    bp, bq = turb.depth_covariance(p, [0.0, 5.0], [500.0, 800.0], [1000.0, 2000.0])
    assert np.all(bp == 0) and np.all(bq == 0)


@pytest.mark.parametrize("r, r1, r2, match", [
    (-1.0, 1000.0, 1000.0, "r_px"), (float("nan"), 1000.0, 1000.0, "r_px"), (1e9, 1000.0, 1000.0, "r_px"),
    (0.0, 0.0, 1000.0, "range1"), (0.0, -5.0, 1000.0, "range1"), (0.0, 1000.0, float("inf"), "range2"),
    (0.0, 1000.0, 1e10, "range2"), (0.0, 1000.0, float("nan"), "range2")])
def test_bad_arguments_are_named(r, r1, r2, match):
    p = scene()
    with pytest.raises(turb.InvalidArgumentError, match=match):
        turb.depth_covariance(p, r, r1, r2)


def test_bad_types_and_shapes():
    p = scene()
    with pytest.raises(TypeError, match="params"):
        turb.depth_covariance({"distance": 1.0}, 0.0, 1.0, 1.0)
    with pytest.raises(TypeError, match="range1"):
        turb.depth_covariance(p, 0.0, "far", 1.0)
    with pytest.raises(ValueError):
        turb.depth_covariance(p, [0.0, 1.0, 2.0], [1.0, 2.0], 1.0)
    bp, bq = turb.depth_covariance(p, np.zeros((0,)), 1000.0, 1000.0)
    assert bp.shape == (0,) and bq.shape == (0,)


def test_ground_plane_depth_matches_the_angle_below_the_horizon():
    f, pitch, h, tilt = 0.05, 5e-6, 2.0, 0.02
    H, W = 121, 81
    R = turb.ground_plane_depth((H, W), f, pitch, h, tilt)
    y = (np.arange(H) - 60) * pitch
    phi = tilt + np.arctan(y / f)  # angle of the centre column's rays below the horizon
    below = phi > 0
    assert np.max(np.abs(R[below, 40] / (h / np.sin(phi[below])) - 1)) < 1e-12
    assert np.all(np.isinf(R[~below, 40]))
    # any pixel: the point R along its ray lies on the ground (height h below the camera)
    iy, ix = 110, 3
    d = np.array([(ix - 40) * pitch, (iy - 60) * pitch, f])
    d /= np.linalg.norm(d)
    down = d[1] * math.cos(tilt) + d[2] * math.sin(tilt)  # the ray's downward component, axis tilted by tilt
    assert abs(R[iy, ix] * down - h) < 1e-9
    # near rows are close, the horizon far; sky replaced when asked
    assert R[-1, 40] < R[70, 40]
    S = turb.ground_plane_depth((H, W), f, pitch, h, tilt, sky=5000.0)
    assert np.all(S[~below, 40] == 5000.0) and np.array_equal(S[below], R[below])


@pytest.mark.parametrize("kw, match", [
    (dict(shape=(0, 5)), "shape"), (dict(shape=(4,)), "shape"), (dict(focal_length=0.0), "focal_length"),
    (dict(pixel_pitch=-1.0), "pixel_pitch"), (dict(camera_height=float("nan")), "camera_height"),
    (dict(tilt=2.0), "tilt"), (dict(sky=0.0), "sky"), (dict(sky=float("nan")), "sky")])
def test_ground_plane_bad_arguments(kw, match):
    args = dict(shape=(8, 8), focal_length=0.05, pixel_pitch=5e-6, camera_height=2.0, tilt=0.02)
    args.update(kw)
    with pytest.raises((ValueError, TypeError), match=match):
        turb.ground_plane_depth(**args)


def test_spectrum_at_the_scene_distance_is_the_spherical_spectrum():
    p = turb.preset("fig10")
    k = np.array([1e-3, 0.05, 0.3, 1.0, 3.0])
    S = turb.depth_spectrum(p, k, p.distance, p.distance)
    want = p.sigma_px ** 2 * turb.spectrum(k, p, geometry="spherical")
    assert np.max(np.abs(S / want - 1)) < 1e-6
    assert turb.depth_spectrum(p, 0.0, p.distance, 500.0) == math.inf


@pytest.mark.parametrize("r1, r2", [(1.0, 0.4), (0.2, 3.0)])
def test_spectrum_transforms_to_the_cross_covariance(r1, r2):
    """(1/4 pi) \\int S12 k [J0 -/+ J2](k r) dk, by scipy quadrature on log-spaced panels."""
    from scipy import integrate, special
    p = scene()
    L = p.distance
    # one call for every node: each call builds the pair's table once
    edges = np.concatenate([[0.0], np.geomspace(1e-7, 40.0, 120)])
    panels = [np.linspace(a, b, 65)[1 if a == 0 else 0:] for a, b in zip(edges[:-1], edges[1:])]
    bounds = np.cumsum([0] + [len(q) for q in panels])
    kk = np.concatenate(panels)
    S = turb.depth_spectrum(p, kk, r1 * L, r2 * L) * kk / (4 * math.pi)
    for r in (3.0, 20.0):
        want = turb.depth_covariance(p, r, r1 * L, r2 * L)
        f_par = S * (special.jv(0, kk * r) - special.jv(2, kk * r))
        f_perp = S * (special.jv(0, kk * r) + special.jv(2, kk * r))
        got = np.zeros(2)
        for a, b in zip(bounds[:-1], bounds[1:]):
            got += [integrate.simpson(f_par[a:b], x=kk[a:b]), integrate.simpson(f_perp[a:b], x=kk[a:b])]
        assert np.max(np.abs(got - np.array(want))) < 1e-4 * p.sigma_px ** 2, (got, want)


@pytest.mark.parametrize("k, match", [(-1.0, "k"), (float("nan"), "k"), (float("inf"), "k")])
def test_spectrum_bad_arguments(k, match):
    with pytest.raises(turb.InvalidArgumentError, match=match):
        turb.depth_spectrum(scene(), k, 1000.0, 1000.0)
    with pytest.raises(turb.InvalidArgumentError, match="range2"):
        turb.depth_spectrum(scene(), 1.0, 1000.0, -1.0)


def test_cross_spectral_matrix_over_range_planes_is_positive_semidefinite():
    """Range planes drawn jointly need S_pq(k) >= 0 at every k (it is the covariance of
    the planes' Fourier coefficients). Four planes over 10x, k from 1e-3 to pi rad/px."""
    p = turb.preset("fig10")
    R = p.distance * np.geomspace(0.1, 1.0, 4)
    k = np.geomspace(1e-3, math.pi, 40)
    S = np.zeros((k.size, 4, 4))
    for i in range(4):
        for j in range(i, 4):
            S[:, i, j] = S[:, j, i] = turb.depth_spectrum(p, k, R[i], R[j])
    ev = np.linalg.eigvalsh(S)
    assert np.all(ev[:, 0] >= -1e-9 * ev[:, -1])
    # the near plane's field is the weakest, and the planes are not all alike
    assert np.all(S[:, 0, 0] < S[:, 3, 3])
    assert np.all(ev[:, -2] > 1e-6 * ev[:, -1])
