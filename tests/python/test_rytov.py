"""The Rytov near-object filter of the spherical geometry (docs/geometry.md, "Limit of the
model near the object"): b_par, b_perp against an independent printed-order quadrature
(tests/reference/geometry_rytov.py), the q -> inf limit, the variance the filter keeps,
the above-Nyquist shares against tests/reference/geometry_fresnel.py, bad input, and a
render. Every test names its geometry: the default is about to become "spherical"."""
import os
import sys

import numpy as np
import pytest

import turb

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from reference import geometry_fresnel as gf  # noqa: E402
from reference import geometry_rytov as gr  # noqa: E402


def _b(eta, rho, q):
    return turb.correlation(np.asarray(eta, float), rho, geometry="spherical", near_object="rytov",
                            fresnel_number=q)


# (rho, q, eta): the presets' rho and q (fig10, fig11, fig12), a tiny q and rho = 4
CASES = [
    (29.866666666666667, 1.6152393459523053, 0.4),
    (29.866666666666667, 1.6152393459523053, 2.5),
    (23.57894736842105, 2.5377132585943842, 1.0),
    (128.0, 1.8844459036110226, 0.7),
    (4.0, 0.1, 1.0),
    (4.0, 1.62, 3.0),
]


@pytest.mark.parametrize("rho,q,eta", CASES)
def test_b_against_printed_order_reference(rho, q, eta):
    """|b - reference| < 1e-6 (the house's table level; the reference's own error, from
    refining its rules, is < 1e-7), while the geometric form is > 20x that away."""
    rp, rq, dropped = gr.b_rytov_printed_order(eta, rho, q)
    assert dropped < 1e-7
    bp, bq = _b(eta, rho, q)
    assert abs(bp - rp) < 1e-6 and abs(bq - rq) < 1e-6, (bp, rp, bq, rq)
    gp, gq = turb.correlation(eta, rho, geometry="spherical")
    assert max(abs(gp - rp), abs(gq - rq)) > 2e-5


def test_large_q_gives_the_geometric_form():
    """q -> inf: the filter cos^2(kappa^2 xi / (pi q^2 (1 - xi))) -> 1 except on layers at
    1 - xi < ~1/q^2, which hold ~q^(-16/3) of the weight: at q = 1e4 the two forms agree
    to 1e-9; q = +inf is the geometric form bit for bit (the API routes it there)."""
    eta = np.array([0.0, 0.05, 0.3, 1.0, 4.0, 30.0, 300.0])
    g = turb.correlation(eta, 10.0, geometry="spherical")
    r = _b(eta, 10.0, 1e4)
    assert np.max(np.abs(r[0] - g[0])) < 1e-9 and np.max(np.abs(r[1] - g[1])) < 1e-9
    # and q = 10 is already visibly different (the test can fail)
    r10 = _b(eta, 10.0, 10.0)
    assert np.max(np.abs(r10[0] - g[0])) > 1e-4
    k = np.array([0.3, 1.0, 3.0])
    p = turb.preset("fig10")
    s_inf = turb._turb.spectrum_rytov(k, p.rho, float("inf"), p.f_theta_d_px)
    assert np.array_equal(s_inf, turb.spectrum(k, p, geometry="spherical"))


@pytest.mark.parametrize("name", ["fig10", "fig12"])
def test_variance_kept_against_reference(name):
    """N0(q)/N0(inf), the share of the geometric Z-tilt variance the filter keeps: beyond
    omega = s / (pi q^2) = 64 libturb's G is exactly half the geometric one, so the spectra
    there give S_geo / (2 S_rytov) = N0(q)/N0(inf); against the printed-order quadrature's
    denominators to 1e-6 relative."""
    p = turb.preset(name)
    q = p.fresnel_number
    s = 80.0 * np.pi * q * q * np.array([1.0, 1.5])
    k = s / p.f_theta_d_px
    ratio = turb.spectrum(k, p, geometry="spherical") / (2 * turb.spectrum(k, p, geometry="spherical",
                                                                           near_object="rytov"))
    ref = gr.variance_kept(p.rho, q)
    assert 0.9 < ref < 0.999
    assert ratio == pytest.approx([ref, ref], rel=1e-6)


@pytest.mark.parametrize("name,geo,ryt", [("fig10", 0.0211, 0.0090), ("fig11", 0.0039, 0.0015),
                                          ("fig12", 0.0286, 0.0174)])
def test_variance_above_nyquist_against_quadrature(name, geo, ryt):
    """The share of the variance above the pixel Nyquist frequency (what the alias fold
    carries), (1/4 pi) int_pi^inf S k dk from turb.spectrum, against the direct quadrature of
    the layers' H_xi in tests/reference/geometry_fresnel.py (its rule is good to ~5e-3
    relative), and the numbers docs/geometry.md quotes."""
    p = turb.preset(name)
    d = p.as_dict()
    lk = np.linspace(np.log(np.pi), np.log(1e4), 4001)
    k = np.exp(lk)

    def share(near):
        f = turb.spectrum(k, p, geometry="spherical", near_object=near) * k * k / (4 * np.pi)
        return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(lk)))

    ref = gf.above_nyquist(d["rho"], d["f_theta_d_px"], d["fresnel_number"], n_xi=120, n_kappa=200001)
    got = share("rytov")
    assert got == pytest.approx(ref, rel=5e-3)
    assert got == pytest.approx(ryt, abs=5e-5)
    assert share("geometric") == pytest.approx(geo, abs=5e-5)


def test_bad_input():
    with pytest.raises(ValueError, match="fresnel_number"):
        turb.correlation(1.0, 4.0, geometry="spherical", near_object="rytov")
    with pytest.raises(ValueError, match="geometry"):
        turb.correlation(1.0, 4.0, geometry="paper", near_object="rytov", fresnel_number=1.6)
    with pytest.raises(ValueError, match="near_object"):
        turb.correlation(1.0, 4.0, geometry="spherical", near_object="wave")
    with pytest.raises(ValueError, match="fresnel_number"):
        turb.correlation(1.0, 4.0, geometry="spherical", fresnel_number=1.6)
    for q in (0.0, 0.01, -1.0, 2e6, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="fresnel_number"):
            _b(1.0, 4.0, q)
    with pytest.raises(TypeError, match="fresnel_number"):
        _b(1.0, 4.0, "1.6")
    with pytest.raises(ValueError, match="eta"):
        _b(-1.0, 4.0, 1.6)
    with pytest.raises(ValueError, match="fresnel_number"):
        turb.correlation_table(4.0, 10.0, 1e-6, geometry="spherical", near_object="rytov")
    with pytest.raises(ValueError, match="geometry"):
        turb.spectrum(1.0, turb.preset("fig10"), geometry="paper", near_object="rytov")
    # the binding's C checks (q outside its range, NaN) name q
    with pytest.raises(ValueError, match="q = nan"):
        turb._turb.correlation_rytov(np.array([1.0]), 4.0, float("nan"))
    with pytest.raises(ValueError, match="q = 0.01"):
        turb._turb.spectrum_rytov(np.array([1.0]), 4.0, 0.01, 2.0)
    p = turb.preset("fig10")
    with pytest.raises(ValueError, match="geometry"):
        turb.Simulator(p, (16, 16), geometry="paper", near_object="rytov")
    with pytest.raises(ValueError, match="wind"):
        turb.Simulator(p, (16, 16), geometry="spherical", near_object="rytov", wind=(1.0, 0.0))
    with pytest.raises(ValueError, match="near_object"):
        turb.Simulator(p, (16, 16), geometry="spherical", near_object="Rytov")


def test_render_end_to_end():
    """A Rytov plan renders to its tolerance (the two-scale method's measured covariance
    error, against the Rytov table), keeps sigma, and differs from the geometric field;
    the default near_object is the geometric plan bit for bit."""
    p = turb.preset("fig10")
    r = turb.Simulator(p, (64, 96), geometry="spherical", near_object="rytov", blur="none", seed=4)
    g = turb.Simulator(p, (64, 96), geometry="spherical", blur="none", seed=4)
    g2 = turb.Simulator(p, (64, 96), geometry="spherical", near_object="geometric", blur="none", seed=4)
    assert r.covariance_error < 1e-3
    assert r.sigma_px == g.sigma_px
    fr, fg = r.field(1), g.field(1)
    assert np.all(np.isfinite(fr))
    assert np.array_equal(fg, g2.field(1))
    assert not np.array_equal(fr, fg)
    assert r.info["alias_rings"] < g.info["alias_rings"]
    img = np.random.default_rng(0).random((64, 96)).astype(np.float32)
    out = r.render(img, 2)
    assert out.shape == img.shape and np.all(np.isfinite(out))
