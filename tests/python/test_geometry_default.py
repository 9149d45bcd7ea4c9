"""The derived two-beam geometry is the default (docs/geometry.md).

* Every entry point that takes a geometry defaults to "spherical": the Simulator, the
  correlation functions, the layers, the CLI's --geometry, a dataset's simulator_options;
  "paper" stays selectable.
* A default plan realises the spherical b_par, b_perp: its exactly realised covariance
  lies within its measured error of turb.correlation(geometry="spherical") (checked
  against a first-principles real-space computation in test_geometry.py), and is far
  from the printed geometry's at eta ~ 1.7, where the two differ most.
* Bad geometry values name the parameter and the valid choices, before any device work.
"""
import numpy as np
import pytest

import turb
import turb.dataset as td
from turb.cli import build_parser


def test_simulator_defaults_to_the_spherical_geometry(ctx):
    p = turb.preset("fig10")
    sim = turb.Simulator(p, (48, 64), context=ctx)
    assert sim.geometry == "spherical"
    fthd = p.f_theta_d_px
    vx = np.array([1, 3, 5, 9, 20], np.int32)
    vy = np.zeros_like(vx)
    cp, cq = sim._plan.realised_correlation(vx, vy)
    sp, sq = turb.correlation(vx / fthd, p.rho, geometry="spherical")
    pp, pq = turb.correlation(vx / fthd, p.rho, geometry="paper")
    tol = sim.covariance_error + 1e-6
    assert np.max(np.abs(cp - sp)) <= tol and np.max(np.abs(cq - sq)) <= tol
    # 3.4 px = eta 1.7: the printed geometry's b_par is 0.2 higher (docs/geometry.md)
    assert np.max(np.abs(cp - pp)) > 0.1
    explicit = turb.Simulator(p, (48, 64), context=ctx, geometry="spherical")
    assert np.array_equal(sim.field(3), explicit.field(3))
    paper = turb.Simulator(p, (48, 64), context=ctx, geometry="paper")
    assert paper.geometry == "paper" and paper.info["alias_terms"] == 0
    assert sim.info["alias_terms"] > 0


def test_functions_default_to_the_spherical_geometry():
    p = turb.preset("fig10")
    eta = np.array([0.5, 1.7, 30.0])
    assert np.array_equal(np.array(turb.correlation(eta, 10.0)), np.array(turb.correlation(eta, 10.0, geometry="spherical")))
    k = np.array([0.01, 0.3, 2.0])
    assert np.array_equal(turb.spectrum(k, p), turb.spectrum(k, p, geometry="spherical"))
    assert not np.allclose(turb.spectrum(k, p), turb.spectrum(k, p, geometry="paper"))
    tab = turb.correlation_table(10.0, 5.0)
    assert tab.c_inf == turb.correlation_table(10.0, 5.0, geometry="spherical").c_inf
    a = turb.layers(p, 3, (1.0, 0.0), 30.0)
    b = turb.layers(p, 3, (1.0, 0.0), 30.0, geometry="spherical")
    assert [l["shift"] for l in a] == [l["shift"] for l in b]


def test_cli_geometry_option():
    ap = build_parser()
    assert ap.parse_args(["render", "in.png", "-o", "out.png"]).geometry == "spherical"
    assert ap.parse_args(["render", "in.png", "-o", "out.png", "--geometry", "paper"]).geometry == "paper"
    with pytest.raises(SystemExit):
        ap.parse_args(["render", "in.png", "-o", "out.png", "--geometry", "plane"])


def test_dataset_config_records_the_geometry():
    base = {"images": ["chart"], "size": [32, 32], "samples": 1}
    assert td.validate_config(base)["simulator_options"]["geometry"] == "spherical"
    cfg = td.validate_config(dict(base, simulator_options={"geometry": "paper"}))
    assert cfg["simulator_options"]["geometry"] == "paper"
    with pytest.raises(td.DatasetConfigError, match="simulator_options.geometry"):
        td.validate_config(dict(base, simulator_options={"geometry": "plane"}))


def test_bad_geometry_names_the_parameter(ctx):
    with pytest.raises(ValueError, match="geometry must be one of"):
        turb.Simulator(turb.preset("fig10"), (16, 16), context=ctx, geometry="xi/(1-xi)")
    with pytest.raises(ValueError, match="geometry"):
        turb.spectrum(1.0, turb.preset("fig10"), geometry=None)


def test_variance_above_nyquist_against_quadrature():
    """The default spectrum's share of the variance above the pixel Nyquist frequency
    (what the alias fold carries; docs/geometry.md, near-object limit), from
    turb.spectrum, against a direct quadrature of the layers' H_xi
    (tests/reference/geometry_fresnel.py); the paper geometry's share is ~1e-5."""
    import sys, os
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
    from reference import geometry_fresnel as gf
    p = turb.preset("fig10")
    d = p.as_dict()
    lk = np.linspace(np.log(np.pi), np.log(1e4), 4001)
    k = np.exp(lk)
    def share(g):
        f = turb.spectrum(k, p, geometry=g) * k * k / (4 * np.pi)
        return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(lk)))
    ref = gf.above_nyquist(d["rho"], d["f_theta_d_px"], n_xi=120, n_kappa=200001)
    assert 0.015 < ref < 0.03
    assert share("spherical") == pytest.approx(ref, rel=5e-3)
    assert share("paper") < 1e-4
