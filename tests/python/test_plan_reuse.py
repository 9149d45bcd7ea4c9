"""A later plan on a context reuses what the earlier plans of the same scene built
(docs/geometry.md, "Plan creation"): the correlation table and model (plan/scene_cache.c)
and the alias far-sum tables (synthesis/alias_fold.c). The reference is the same plan on
a fresh context, which builds everything itself: frames and measured errors must match
bit for bit, also after other scenes have filled the caches in between."""
import numpy as np
import pytest

import turb

SHAPE = (40, 56)
FRAMES = (0, 7)


def _plan(ctx, name, geometry, **kw):
    s = turb.Simulator(turb.preset(name), SHAPE, geometry=geometry, seed=5, context=ctx, **kw)
    out = [s.field(t) for t in FRAMES], s.covariance_error, s.info["alias_terms"]
    s.close()
    return out


@pytest.mark.parametrize("geometry", ["spherical", "paper"])
def test_reused_plan_matches_a_fresh_context(geometry):
    shared = turb.Context()
    first = _plan(shared, "fig12", geometry)
    _plan(shared, "fig10", geometry)  # another scene between: its tables must not be taken
    again = _plan(shared, "fig12", geometry)
    fresh = _plan(turb.Context(), "fig12", geometry)
    if geometry == "spherical":
        assert fresh[2] == 1368  # 18 rings: the far table is used
    for got in (first, again):
        for a, b in zip(got[0], fresh[0]):
            assert np.array_equal(a, b)
        assert got[1] == fresh[1]


def test_reused_rytov_and_wind_plans_match_a_fresh_context():
    shared = turb.Context()
    _plan(shared, "fig10", "spherical")
    for kw in ({"near_object": "rytov"}, {"wind": (1.0, 0.3)}):
        got = _plan(shared, "fig10", "spherical", **kw)
        fresh = _plan(turb.Context(), "fig10", "spherical", **kw)
        for a, b in zip(got[0], fresh[0]):
            assert np.array_equal(a, b)
        assert got[1] == fresh[1]
