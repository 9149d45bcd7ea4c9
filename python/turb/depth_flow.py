"""Frozen flow with depth: the layers move once, for every range (docs/depth.md, "Frozen flow
with depth").

The layers are fixed in absolute distance z from the camera, cut from the farthest range's
path (R_far = min(largest range, L)) exactly as a flat scene at R_far cuts its own
(docs/frozen_flow.md: equal parts of ∫Cn²Q dξ, shift v·f/(z_j·p·F) with z_j the layer's
variance-weighted centre). Range plane p (range R_p <= R_far) sees layer j over
[z_a, min(z_b, R_p)] and nothing of it when z_a >= R_p. In the plane's own ξ_p = z/R_p that
is the interval [z_a/R_p, min(z_b/R_p, 1)]: its flow plan is the flat scene at distance R_p
with these intervals and the far layers' shifts prescribed (``turb_opts.flow_layers``), so
each plane's filter for layer j is the exact spectrum of that slab at range R_p (footprint
D(1 − z/R_p), spherical weight for R_p), while the layer's noise (Philox streams keyed by
the seed and the layer index), its windows and screen lives and its image motion are the
same for every plane. The planes' fields are then correlated as shared layers make them
(within one layer the two footprints differ: the construction's cross-spectrum per layer is
√(S_j,p S_j,q), coherent per layer) and they move together.

The planes are blended per pixel with the depth scene's weights (linear in log R, rescaled
to σ(R)) on the device (``turb_depth_blend``: one pass per frame pair over the planes'
synthesised grids, then the warp), as the joint planes are.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from .params import Params

#: A plane's range a rounding error beyond a layer boundary would leave that layer a sliver of
#: width below this (in xi_R): it is given to the layer before.
SLIVER = 1e-9
#: What must agree between the planes' plans: one grid design, so that the layers' coarse screens
#: (noise per cell of the coarse grid and the waves) are the same noise in every plane. Layers
#: beyond a plane's range keep a row with xi_a >= 1 (not built; their shifts size the margins).
DESIGN_KEYS = ("grid_height", "grid_width", "coarse_grid", "coarse_spacing", "wave_lattice_side",
               "wave_lattice_period", "tier")


def _params_at(params: Params, R: float) -> Params:
    """The flat scene moved to range R (as depth_render's planes are)."""
    return params if R == params.distance else params.replace(distance=R)


def layer_table(params: Params, far: float, n_layers: int, wind: np.ndarray, frame_rate: float) -> "list[dict]":
    """The shared layers: the flat scene at range ``far``'s own layers (turb.layers, spherical).

    The wind samples' ξ is read as z / far (the path of the farthest range)."""
    from .layers import layers
    return layers(_params_at(params, float(far)), int(n_layers), wind, frame_rate, geometry="spherical")


def plane_rows(table: "Sequence[dict]", far: float, R: float) -> np.ndarray:
    """Rows (xi_a, xi_b, shift_x, shift_y) of ``turb_opts.flow_layers`` for the plane at range R.

    The boundaries are the far path's, in ξ_R = z / R: b·(far / R), exactly b for R = far
    (then the rows are the far scene's own layers bit for bit). The layer that R falls in ends
    at ξ_R = 1; the layers beyond R follow with xi_a >= 1."""
    R, far = float(R), float(far)
    if not (0 < R <= far):
        raise ValueError(f"R = {R!r} m: a plane's range must be in (0, {far!r}]")
    ratio = 1.0 if R == far else far / R
    b = np.array([t["xi_a"] for t in table] + [table[-1]["xi_b"]], dtype=np.float64)
    b[0], b[-1] = 0.0, 1.0
    c = b * ratio
    rows = np.zeros((len(table), 4))
    for j, t in enumerate(table):
        a, e = c[j], c[j + 1]
        if a < 1.0 and e >= 1.0:
            e = 1.0  # the layer that R falls in: up to the plane's scene point
        rows[j] = (a, e, t["shift"][0], t["shift"][1])
    for j in range(1, len(table)):
        if rows[j, 0] < 1.0 <= rows[j, 1] and 1.0 - rows[j, 0] < SLIVER:
            # R a rounding error past a boundary: the sliver (share < 1e-9) goes to the layer before
            rows[j - 1, 1], rows[j, 0], rows[j, 1] = 1.0, 1.0, max(c[j + 1], 2.0)
    return rows


def _plane_simulator(rows: np.ndarray, *args: Any, **kwargs: Any):
    """A flat Simulator whose layers are the prescribed rows (the plan option flow_layers)."""
    from .simulator import Simulator

    class _PlaneFlow(Simulator):
        def __init__(self, rows, *a, **k):
            self._flow_layers = np.ascontiguousarray(rows, dtype=np.float64)
            super().__init__(*a, **k)

    return _PlaneFlow(rows, *args, **kwargs)


class FlowPlanes:
    """The range planes' frozen-flow plans: one flat flow plan per plane on the shared layers.

    Attributes
    ----------
    table : list of dict
        The shared layers (the far path's, turb.layers): intervals in ξ = z / far, shifts.
    rows : list of ndarray
        Per plane its ``flow_layers`` rows.
    sims : list of turb.Simulator
        Per plane its flow Simulator (all of one seed and one grid design).
    """

    def __init__(self, params: Params, shape: "tuple[int, int]", planes: Sequence[float], *, wind: np.ndarray,
                 frame_rate: float, n_layers: int, boiling: float, tolerance: float, seed: int, context,
                 measure_error: bool, profile: bool):
        self.far = float(planes[-1])
        self.table = layer_table(params, self.far, n_layers, wind, frame_rate)
        self.rows = [plane_rows(self.table, self.far, R) for R in planes]
        self.sims: list = []
        for _ in range(3):
            self.sims = [_plane_simulator(rows, _params_at(params, float(R)), shape, tolerance=tolerance, seed=seed,
                                          context=context, measure_error=measure_error, profile=profile,
                                          blur="none", geometry="spherical", wind=wind, frame_rate=frame_rate,
                                          layers=len(rows), boiling=boiling)
                         for R, rows in zip(planes, self.rows)]
            designs = {tuple(s.info[k] for k in DESIGN_KEYS) for s in self.sims}
            if len(designs) <= 1:
                return
            tolerance = min(s.info["tier"] for s in self.sims)
            for s in self.sims:
                s.close()
        raise RuntimeError("depth with wind: the range planes did not reach one common grid design")

    def field(self, p: int, seed: int, index: int) -> np.ndarray:
        return self.sims[p]._live().field(index, seed=seed)

    def close(self):
        for s in self.sims:
            s.close()
        self.sims = []
