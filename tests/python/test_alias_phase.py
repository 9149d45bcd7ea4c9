"""Folded aliases that move with their own phase (docs/frozen_flow.md, "Alias phase groups";
libturb/src/synthesis/flow_alias.c).

Under boiling 0, where the pixel grid folds aliases (every preset under the spherical
geometry), the fold is split into groups of equal temporal phase (wind along x: group n_x),
each +-m pair moved by e^{-i 2 pi m d t} on top of its cell's ramp.

References:
- the continuous physics' space-time covariance of one layer, C(v - d dt), from Hankel
  quadrature of turb.spectrum (tests/reference/alias_phase.py: shares nothing with the
  plan's realised sums or its correlation tables);
- a Monte Carlo of rendered frames against the plan's exact realised covariance (z-scores),
  which also rejects the lumped construction (the same scene with a wind a hair off the
  axis keeps every alias in its cell, and its realised covariance is many standard errors
  from the frames);
- off-axis winds and boiling > 0: nothing split (limits the report states).
Every test names its geometry.
"""
import numpy as np
import pytest

import turb
from reference import alias_phase as ap
from test_frozen_flow import _mc, structure

FR = 30.0


def unit_shift(P, geometry):
    return turb.layers(P, 1, (1.0, 0.0), FR, geometry=geometry)[0]["shift"][0]


def one_layer(preset, d, shape=(40, 56), geometry="spherical", **kw):
    P = turb.preset(preset)
    u = unit_shift(P, geometry)
    return turb.Simulator(P, shape, blur="none", wind=(d[0] / u, d[1] / u), frame_rate=FR, layers=1, boiling=0.0,
                          geometry=geometry, **kw)


@pytest.mark.parametrize("preset", ["fig10", "fig11", "fig12"])
def test_sub_pixel_frozen_flow_matches_the_continuous_physics(preset):
    """One layer at 0.23 px/frame along x (sub-pixel: the lumped fold erred by ~1e-2 here):
    the exact realised B_xx, B_yy at dt = 1..8, on and near the track, agree with the
    continuous C(v - d dt) to 1e-3 (measured at 40x56: 4.8e-4, 3.0e-4, 8.1e-4 for
    fig10, fig11, fig12, the spatial error of this small grid included), and the plan's
    temporal_error says <= 1e-3 too."""
    sim = one_layer(preset, (0.23, 0.0))
    (L,) = sim.layers
    assert sim.info["alias_rings"] > 0 and L["rigid"] and L["alias_groups"] >= 1
    assert 0 <= L["alias_rest"] < 2.5e-4
    d = L["shift_px_per_frame"][0]
    dts, lx = np.array([1, 2, 3, 6, 8]), np.array([0, 0, 1, 1, 2])
    real, _ = sim.space_time_correlation(lx, np.zeros(5, int), dts)
    par, perp = ap.space_time(turb.preset(preset), "spherical", d, lx, dts)
    err = max(np.abs(real[:, 0, 0] - par).max(), np.abs(real[:, 1, 1] - perp).max())
    print(f"{preset}: {L['alias_groups']} pairs, rest {L['alias_rest']:.2g}; |realised - continuous| {err:.2e}, "
          f"temporal_error {sim.temporal_error:.2e}")
    assert err <= 1e-3 and sim.temporal_error <= 1e-3


def test_one_pair_budget_over_the_layers():
    """Three layers (fig10 spherical, 0.05 m/s along x at 30 fps: 0.92, 0.27, 0.12 px/frame,
    40x56): the pairs come from one budget over the path (the lumped rest of all layers
    together, whose error is at most twice its power, within tol / 2), so the near layers,
    which hold little alias power under the spherical geometry, take none. The plan's
    temporal error (its exact realised space-time covariance against the layers' theory,
    itself checked against quadrature in test_layers.py) stays <= 1e-3 (measured 5.0e-4 with
    4 pairs on the far layer), where the lumped construction (the wind 1e-6 m/s off the axis)
    errs by more than 1e-3 (measured 1.5e-2)."""
    P = turb.preset("fig10")
    kw = dict(blur="none", frame_rate=FR, layers=3, boiling=0.0, geometry="spherical")
    sim = turb.Simulator(P, (40, 56), wind=(0.05, 0.0), **kw)
    pairs = [L["alias_groups"] for L in sim.layers]
    assert sim.info["alias_rings"] > 0 and sum(pairs) >= 1 and pairs[0] == 0, pairs
    assert "of all layers, budget" in sim.plan_report()
    lumped = turb.Simulator(P, (40, 56), wind=(0.05, 1e-6), **kw)
    assert sum(L["alias_groups"] for L in lumped.layers) == 0
    print(f"pairs {pairs}, temporal error {sim.temporal_error:.2e} (lumped {lumped.temporal_error:.2e})")
    assert sim.temporal_error <= 1e-3 < lumped.temporal_error


def test_the_continuous_reference_is_normalised():
    """The reference's own check: C(0) = 1 per component (unit variance, both geometries)."""
    for geometry in ("spherical", "paper"):
        par, perp = ap.layer_covariance(turb.preset("fig10"), geometry, np.array([0.0]))
        assert par[0] == pytest.approx(1, abs=1e-5) and perp[0] == pytest.approx(1, abs=1e-5)


def test_monte_carlo_of_rendered_frames_against_the_realised_covariance_and_not_the_lumped_one():
    """fig10 spherical, one layer at 0.3 px/frame along x (a phase of 0.6 pi per frame for
    the first group, so a wrong sign or a missing group shows): the structure function of
    rendered fields over 32 seeds at random frames agrees with the exact realised
    covariance (|z| < 4.5; measured <= 2.9), and is far from the lumped construction's
    (the same scene with the wind 1e-6 px/frame off the axis, where every alias stays in
    its cell: measured |z| > 20)."""
    sim = one_layer("fig10", (0.3, 0.0), shape=(48, 64), seed=0, measure_error=False)
    assert sim.layers[0]["alias_groups"] >= 1
    dts = [1, 1, 2, 3, 6]
    lags = [(0, 0), (1, 0), (1, 0), (1, 0), (2, 0)]
    lx, ly = np.array([l[0] for l in lags]), np.array([l[1] for l in lags])
    (C0,), _ = sim.space_time_correlation(np.array([0]), np.array([0]), np.array([0]))
    real, _ = sim.space_time_correlation(lx, ly, np.array(dts))
    mean, se = _mc(sim, lags, dts, n_seeds=32)
    diag = [0, 1], [0, 1]
    z = ((mean - structure(real, C0)) / se)[:, diag[0], diag[1]]
    lumped = one_layer("fig10", (0.3, 1e-6), shape=(48, 64), seed=0, measure_error=False)
    assert lumped.layers[0]["alias_groups"] == 0 and lumped.layers[0]["alias_rest"] == -1
    (L0,), _ = lumped.space_time_correlation(np.array([0]), np.array([0]), np.array([0]))
    lreal, _ = lumped.space_time_correlation(lx, ly, np.array(dts))
    zl = ((mean - structure(lreal, L0)) / se)[:, diag[0], diag[1]]
    print("z against realised", np.abs(z).max(), "against lumped", np.abs(zl).max())
    assert np.all(np.abs(z) < 4.5), z
    assert np.abs(zl).max() > 20, zl


def test_what_is_not_split():
    """Nothing split where nothing needs it or the construction does not apply: a wind along
    neither axis nor a diagonal (every alias its own phase: alias_rest = -1, the report says
    lumped), boiling > 0 (crossfaded screens), no wind shift, and grids that fold no alias
    (fig10 under the paper geometry)."""
    off = one_layer("fig10", (0.23, 0.1), measure_error=False)
    assert off.layers[0]["alias_groups"] == 0 and off.layers[0]["alias_rest"] == -1
    assert "neither axis nor a diagonal" in off.plan_report()
    diag = one_layer("fig10", (0.2, -0.2), measure_error=False)
    assert diag.layers[0]["alias_groups"] >= 1
    P = turb.preset("fig10")
    boil = turb.Simulator(P, (40, 56), blur="none", wind=(0.02, 0.0), frame_rate=FR, layers=1, boiling=2.0,
                          geometry="spherical", measure_error=False)
    assert boil.layers[0]["alias_groups"] == 0
    paper = one_layer("fig10", (0.23, 0.0), geometry="paper", measure_error=False)
    assert paper.info["alias_rings"] == 0 and paper.layers[0]["alias_groups"] == 0
