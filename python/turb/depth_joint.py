"""Range planes drawn jointly: the covariances of the construction and its error model.

docs/depth.md, "Joint draw". The planes' fields are jointly Gaussian with the
cross-spectra S~_pq(k) = a_p(k) a_q(k) C~_pq(k): a_p = sigma(R_p) sqrt(s_p(k)) the
plane's flat amplitude (its two-scale plan), C~ the coherence the C depth plan
realises (``_turb.DepthPlan.coherence``: its table, interpolated as the device does),
or, before a plan exists, the target C_pq = S_pq / (a_p a_q) from the two-range
cross-spectrum (:func:`turb.depth_spectrum`). A pixel at range R blends the planes with
weights c_p(R), so the covariance of two pixels is the Hankel transform of
sum_pq c_p c'_q S~_pq.

Weights (docs/depth.md, "Weights in range"): ``"blup"`` (the default) is the best linear
predictor from the two-range physics at a lag r0 of 0-2 px, c(R) = B_PP(r0)^-1 b(R; r0) with
B_PP = B(r0; R_p, R_q), b_p = B(r0; R_p, R) (at r0 = 0 it minimises the variance of
alpha(R) - sum_p c_p alpha_p over all weights on the P planes), times s^g, s the factor that
would restore sigma(R)²; r0 and g are one pair per plane set, the least error over the weight
nodes (the knots: the planes and, where the planner put the last plane inside the far end,
that end; and the geometric midpoints between them), quadratic in log R between the nodes.
``"blup0"`` is the same at r0 = 0 (the rule of before). ``"linear"`` is linear in log R between
the two planes around R, rescaled to sigma(R) (``turb.depth_render.RangePlanes.weights``).
All are exactly (0..1..0) on a plane.
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

#: Per-pixel weights of the joint planes: "blup" (best linear predictor on all planes from the
#: two-range physics at the lag PREDICTOR_LAGS picks per plane set; the planner's far plane inside
#: the far end), "blup0" (the zero-lag predictor on planes geometric over the whole range: the
#: rule of before, its frames bit for bit) or "linear" (linear in log R between neighbours,
#: rescaled to sigma(R)).
WEIGHTS = ("blup", "blup0", "linear")
#: Lags [px] whose covariance B(r; R_p, R_q) (par + perp: the trace of the displacement
#: covariance) the "blup" predictor may use; per plane set the one with the smallest error
#: over the nodes. Zero lag weighs the sub-pixel power, which decorrelates fastest in range,
#: as much as the resolved power; at 1-2 px it counts about as much as the image sees it.
PREDICTOR_LAGS = (0, 1, 2)
#: The planner's "blup" planes (docs/depth.md "Weights in range"): the last plane sits this
#: fraction of a plane interval inside the far end of the depth map's range, whose pixels are
#: predicted from the planes (at far range the layers' footprints D(1 - z/R) change slowly in R,
#: near the camera fast: moving the first plane inside too doubled the error at fig10).
FAR_INSIDE = 1.0 / 6.0


class JointCovariance:
    """The covariances of planes drawn jointly; mixed into :class:`turb.depth_render.RangePlanes`
    (as ``turb.depth_render.JointPlanes``), whose ``R``, ``sig``, ``model``, ``weights`` and
    ``eval_ranges`` it uses, so it imports nothing of that module.

    ``set_coherence(coherence)`` takes ``coherence(p, q, k)`` -> the realised coherence at
    wavenumbers k [rad/px], or None: the target S_pq / (a_p a_q).
    """

    def set_coherence(self, coherence: "Optional[Callable[[int, int, np.ndarray], np.ndarray]]",
                      k_min: float = 0.0) -> None:
        """Recompute the cross-spectra with ``coherence`` (None: the target) at k >= k_min.

        Below k_min (the wave lattice's spacing h) the construction has only the lattice's
        origin, whose coherence the C plan sets to that of the power of |k| < h/2 (its
        node 0); its continuous stand-in here is the target there.
        """
        m, P, k = self.model, len(self.R), self.model.hankel.k
        amp = [m.amplitude(r)[0] for r in self.R]
        if not hasattr(self, "_target"):
            self._target = {}
            cache = _pair_cache(m, "coherence")  # shared by the plane sets the planner tries
            pairs = [(p, q) for p in range(P) for q in range(p)
                     if (float(self.R[p]), float(self.R[q])) not in cache]
            if pairs:
                from .depth import depth_spectrum
                r1 = np.concatenate([np.full(k.size, self.R[p]) for p, _ in pairs])
                r2 = np.concatenate([np.full(k.size, self.R[q]) for _, q in pairs])
                S = depth_spectrum(m.params, np.tile(k, len(pairs)), r1, r2).reshape(len(pairs), k.size)
                for n, (p, q) in enumerate(pairs):
                    den = amp[p] * amp[q]
                    coh = np.where(den > 0, S[n] / np.where(den > 0, den, 1.0), 0.0)
                    cache[float(self.R[p]), float(self.R[q])] = np.clip(coh, -1.0, 1.0)
            for p in range(P):
                for q in range(p):
                    self._target[p, q] = cache[float(self.R[p]), float(self.R[q])]
        self._S = {}
        low = k < k_min
        for p in range(P):
            for q in range(p):
                coh = self._target[p, q]
                if coherence is not None:
                    coh = np.where(low, coh, np.asarray(coherence(p, q, k)))
                self._S[p, q] = self._S[q, p] = amp[p] * amp[q] * coh
            self._S[p, p] = amp[p] ** 2
        self.c01 = np.array([m.hankel(self._S[a, a + 1])[0][0] for a in range(P - 1)])
        self._node_w = None  # "linear" weights use c01

    def node_table(self) -> "tuple[np.ndarray, np.ndarray, np.ndarray]":
        """(nodes, par, perp): B(r; R_i, R_j) [px²] over the weight nodes (the planes and the
        geometric midpoints, :meth:`eval_ranges`) at the model's lags, (n, n, lags); built
        once (one turb.depth_covariance call: 0.3-0.4 s of CPU per range pair)."""
        if getattr(self, "_table", None) is None:
            nodes = self.eval_ranges()
            self._table = (nodes,) + physics_table(self.model, nodes)
        return self._table

    def node_weights(self) -> np.ndarray:
        """(nodes, P) weights of the pixels at the weight nodes (:meth:`eval_ranges`).

        "blup": c = s^g B_PP^-1 b, the zero-lag best linear predictor from the physics
        (B_PP = B(0; R_p, R_q), b_p = B(0; R_p, R)), times a power g of the factor
        s = sigma(R) / sqrt(c B_PP c) that would restore the variance. The predictor alone
        lacks variance between the planes (0.08 sigma² at 3 planes over 10x, fig10); the full
        rescale makes the cross terms too coherent; g in [0, 1] is the one of a grid that
        minimises the largest error over the nodes (one number per plane set, so it cannot
        fit the nodes one by one). On a plane the weights are its unit vector.
        "linear": the neighbours' rule of RangePlanes.weights."""
        if getattr(self, "_node_w", None) is not None:
            return self._node_w
        nodes = self.eval_ranges()
        P = len(self.R)
        kind = getattr(self, "weight_kind", "linear")
        self.weight_lag = 0.0
        if kind == "linear" or P == 1:
            self._node_w, self.weight_power = self._weights_at(nodes), float("nan")
            return self._node_w
        _, tp, tq = self.node_table()
        B0 = tp[:, :, 0]
        on = [int(np.flatnonzero(nodes == r)[0]) for r in self.R]
        Bpp = B0[np.ix_(on, on)]
        sig = np.sqrt(np.diagonal(B0))
        T = np.stack([tp, tq], -1)  # (n, n, lags, 2)
        Tpp = T[np.ix_(on, on)]
        norm = sig[:, None, None, None] * sig[None, :, None, None]
        lags = list(self.model.lags)
        use = [0] if kind == "blup0" else [lags.index(r) for r in PREDICTOR_LAGS if r in lags]
        best = None
        for li in use:
            # the predictor c = B_PP(r0)^-1 b(r0): at r0 = 0 B(0) par (= perp), else par + perp
            Bw = B0 if li == 0 else tp[:, :, li] + tq[:, :, li]
            W = np.linalg.solve(Bw[np.ix_(on, on)], Bw[on, :]).T
            W[on] = np.eye(P)
            s = sig / np.sqrt(np.einsum("ap,pq,aq->a", W, Bpp, W))
            s[on] = 1.0

            def worst(g):
                C = W * (s ** g)[:, None]
                return float(np.max(np.abs(np.einsum("ap,bq,pqlc->ablc", C, C, Tpp) - T) / norm))

            gs = np.linspace(0.0, 1.0, 21)
            g = float(gs[int(np.argmin([worst(x) for x in gs]))])
            fine = np.clip(g + np.linspace(-0.05, 0.05, 11), 0.0, 1.0)
            errs = [worst(x) for x in fine]
            g = float(fine[int(np.argmin(errs))])
            if best is None or min(errs) < best[0]:
                best = (min(errs), W * (s ** g)[:, None], g, float(lags[li]))
        _, self._node_w, self.weight_power, self.weight_lag = best
        return self._node_w

    def _weights_at(self, R: np.ndarray, sigma: "np.ndarray | None" = None) -> np.ndarray:
        """The "linear" rule as an (n, P) matrix (RangePlanes.weights: c_a, c_b)."""
        R = np.asarray(R, dtype=np.float64).ravel()
        if sigma is None:
            sigma = np.array([self.model.sigma(r) if r > 0 else 0.0 for r in R])
        P = len(self.R)
        W = np.zeros((R.size, P))
        a, ca, cb = self.weights(R, sigma)
        rows = np.arange(R.size)
        W[rows, a] = ca
        if P > 1:
            W[rows, a + 1] += cb
        return W

    def weights_matrix(self, R: np.ndarray, sigma: "np.ndarray | None" = None) -> np.ndarray:
        """(n, P) weights of pixels at ranges R (0 <= R <= the last knot) with sigma(R)
        (default: the model's). "linear": RangePlanes.weights. "blup": the node weights,
        quadratic in t = log(R / R_a) / log(R_b / R_a) through the knots R_a, R_b (the planes
        and the far end, :meth:`knots`) and their geometric midpoint (t = 1/2), exactly the
        node's on a node; below the first plane c_0 = sigma(R) / sigma_1. R = 0 gives 0."""
        m = self.model
        R = np.asarray(R, dtype=np.float64).ravel()
        if sigma is None:
            sigma = np.array([m.sigma(r) if r > 0 else 0.0 for r in R])
        sigma = np.asarray(sigma, dtype=np.float64).ravel()
        P = len(self.R)
        if getattr(self, "weight_kind", "linear") == "linear" or P == 1:
            W = self._weights_at(R, sigma)
        else:
            Wn = self.node_weights()  # rows: plane 0, mid 0, plane 1, mid 1, ..., [mid, far end]
            knots = self.knots()
            a = np.clip(np.searchsorted(knots, R, side="right") - 1, 0, knots.size - 2)
            lo, hi = knots[a], knots[a + 1]
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.clip(np.log(np.maximum(R, 1e-300) / lo) / np.log(hi / lo), 0.0, 1.0)
            l0, l1, l2 = 2 * (t - 0.5) * (t - 1), -4 * t * (t - 1), 2 * t * (t - 0.5)  # Lagrange on 0, 1/2, 1
            W = l0[:, None] * Wn[2 * a] + l1[:, None] * Wn[2 * a + 1] + l2[:, None] * Wn[2 * a + 2]
            for i, r in enumerate(self.eval_ranges()):  # exactly the node's weights on a node
                W[R == r] = Wn[i]
            below = R < self.R[0]
            W[below] = 0.0
            W[below, 0] = sigma[below] / self.sig[0]
        W[R <= 0] = 0.0
        return W

    def blend(self, R: float) -> "dict[int, float]":
        """The plane weights {p: c_p} of a pixel at range R (<= L)."""
        m = self.model
        R = min(float(R), m.L)
        if R <= 0:
            return {}
        w = self.weights_matrix(np.array([R]), np.array([m.sigma(R)]))[0]
        return {p: float(c) for p, c in enumerate(w) if c != 0}

    def blend_cov(self, R1: float, R2: float) -> "tuple[np.ndarray, np.ndarray]":
        """(par, perp) covariance [px²] at the model's lags of pixels at ranges R1, R2."""
        w1, w2 = self.blend(R1), self.blend(R2)
        S = np.zeros(self.model.hankel.k.size)
        for p, cp in w1.items():
            for q, cq in w2.items():
                S = S + cp * cq * self._S[p, q]
        return self.model.hankel(S)

    def blended_amplitude(self, R: float):  # the one-noise form does not exist here
        raise NotImplementedError("joint planes: use blend_cov")

    def _physics(self, Rs: np.ndarray) -> "tuple[float, dict]":
        """Largest |Cov(blend(R), blend(R')) - B(r; R, R')| / (sigma sigma') over all pairs of Rs,
        the model's lags and both components (B from turb.depth_covariance)."""
        return worst_pair(self.model, Rs, lambda i, j: self.blend_cov(Rs[i], Rs[j]))

    def interpolation_error(self) -> float:
        """The error against the two-range physics over the planes and the geometric
        midpoints between them: with the joint draw the planes carry the physics, so what
        is left is the interpolation in range (and the construction's own quadrature)."""
        nodes, tp, tq = self.node_table()
        return worst_pair(self.model, nodes, lambda i, j: self.blend_cov(nodes[i], nodes[j]), (tp, tq))[0]

    def physics_error(self, n_ranges: int = 5) -> "tuple[float, dict]":
        """As :meth:`RangePlanes.physics_error`: n_ranges geometric ranges spanning the planes."""
        knots = self.knots()
        Rs = np.geomspace(knots[0], knots[-1], n_ranges) if knots.size > 1 else knots.copy()
        return self._physics(Rs)

    def knots(self) -> np.ndarray:
        """The planes, then the far end of the range (``far``) where it lies beyond the last
        plane: the ends of the intervals the weights are quadratic in."""
        far = getattr(self, "far", None)
        return np.append(self.R, far) if far is not None and far > self.R[-1] else self.R.copy()

    def eval_ranges(self) -> np.ndarray:
        """The knots (the planes and the far end beyond the last plane, if any) and the
        geometric midpoints between them: the weight nodes, where the error is measured."""
        k = self.knots()
        if k.size == 1:
            return k
        return np.sort(np.concatenate([k, np.sqrt(k[:-1] * k[1:])]))


class JointPlane:
    """One plane of a ``_turb.DepthPlan`` with the attributes the depth renderer reads
    from a plane's Simulator (``info``, ``covariance_error``, ``plan_report``, ``close``)."""

    def __init__(self, dplan, p: int):
        self._dplan, self._p = dplan, p
        self.info = dplan.info(p)

    @property
    def covariance_error(self) -> float:
        return self.info["covariance_error"]

    def plan_report(self) -> str:
        return self._dplan.report(self._p)

    def close(self) -> None:
        self._dplan.close()


def _pair_cache(m, name: str) -> dict:
    """A per-model cache keyed by range pairs (the plane sets the planner tries share ranges:
    the nodes of 3 geometric planes are planes of 5). turb.depth_covariance normalises every
    call with the (L, L) table, so a pair's values do not depend on which call computed them."""
    if not hasattr(m, "_pair_caches"):
        m._pair_caches = {}
    return m._pair_caches.setdefault(name, {})


def physics_table(m, Rs: np.ndarray) -> "tuple[np.ndarray, np.ndarray]":
    """(par, perp) [px²], each (n, n, lags): B(r; R_i, R_j) at the lags m.lags for every pair of
    Rs (turb.depth_covariance, one call for the pairs not yet in the model's cache)."""
    from .depth import depth_covariance
    n = len(Rs)
    cache = _pair_cache(m, "physics")
    key = [float(r) for r in Rs]
    pairs = [(i, j) for i in range(n) for j in range(i, n)]
    need = sorted({(key[i], key[j]) for i, j in pairs} - set(cache))
    lags = np.array(m.lags, dtype=np.float64)
    if need:
        r = np.concatenate([lags for _ in need])
        R1 = np.concatenate([np.full(lags.size, a) for a, _ in need])
        R2 = np.concatenate([np.full(lags.size, b) for _, b in need])
        bp, bq = depth_covariance(m.params, r, R1, R2)
        for k, (a, b) in enumerate(need):
            sl = slice(k * lags.size, (k + 1) * lags.size)
            cache[a, b] = cache[b, a] = (bp[sl], bq[sl])
    tp, tq = np.zeros((n, n, lags.size)), np.zeros((n, n, lags.size))
    for i, j in pairs:
        tp[i, j], tq[i, j] = cache[key[i], key[j]]
        tp[j, i], tq[j, i] = tp[i, j], tq[i, j]
    return tp, tq


def worst_pair(m, Rs: np.ndarray, cov: "Callable[[int, int], tuple]", table=None) -> "tuple[float, dict]":
    """Largest |cov(i, j) - B(r; R_i, R_j)| / (sigma_i sigma_j) over the pairs i <= j of Rs,
    the lags m.lags and both components (B from turb.depth_covariance, or ``table``, the
    (par, perp) of :func:`physics_table` over Rs), and the worst pair.
    cov(i, j) gives the sampler's (par, perp) covariance of ranges Rs[i], Rs[j] at m.lags."""
    tp, tq = physics_table(m, Rs) if table is None else table
    worst, at = 0.0, {}
    for i in range(len(Rs)):
        for j in range(i, len(Rs)):
            bp, bq = cov(i, j)
            s = m.sigma(Rs[i]) * m.sigma(Rs[j])
            e = max(float(np.max(np.abs(bp - tp[i, j]))), float(np.max(np.abs(bq - tq[i, j])))) / s
            if e > worst:
                worst, at = e, {"range1": float(Rs[i]), "range2": float(Rs[j]),
                                "sampler_corr": float(bp[0] / s), "physics_corr": float(tp[i, j, 0] / s)}
    return worst, at
