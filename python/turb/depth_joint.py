"""Range planes drawn jointly: the covariances of the construction and its error model.

docs/depth.md, "Joint draw". The planes' fields are jointly Gaussian with the
cross-spectra S~_pq(k) = a_p(k) a_q(k) C~_pq(k): a_p = sigma(R_p) sqrt(s_p(k)) the
plane's flat amplitude (its two-scale plan), C~ the coherence the C depth plan
realises (``_turb.DepthPlan.coherence``: its table, interpolated as the device does),
or, before a plan exists, the target C_pq = S_pq / (a_p a_q) from the two-range
cross-spectrum (:func:`turb.depth_spectrum`). A pixel at range R blends the planes with
the weights of ``turb.depth_render.RangePlanes``, so the covariance of two pixels
is the Hankel transform of sum_pq c_p c'_q S~_pq.
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np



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
            if P > 1:
                from .depth import depth_spectrum
                pairs = [(p, q) for p in range(P) for q in range(p)]
                r1 = np.concatenate([np.full(k.size, self.R[p]) for p, _ in pairs])
                r2 = np.concatenate([np.full(k.size, self.R[q]) for _, q in pairs])
                S = depth_spectrum(m.params, np.tile(k, len(pairs)), r1, r2).reshape(len(pairs), k.size)
                for n, (p, q) in enumerate(pairs):
                    den = amp[p] * amp[q]
                    coh = np.where(den > 0, S[n] / np.where(den > 0, den, 1.0), 0.0)
                    self._target[p, q] = np.clip(coh, -1.0, 1.0)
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

    def blend(self, R: float) -> "dict[int, float]":
        """The plane weights {p: c_p} of a pixel at range R (<= L)."""
        m = self.model
        R = min(float(R), m.L)
        if R <= 0:
            return {}
        a, ca, cb = self.weights(np.array([R]), np.array([m.sigma(R)]))
        w = {int(a[0]): float(ca[0])}
        if len(self.R) > 1 and cb[0] != 0:
            w[int(a[0]) + 1] = float(cb[0])
        return w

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
        return self._physics(self.eval_ranges())[0]

    def physics_error(self, n_ranges: int = 5) -> "tuple[float, dict]":
        """As :meth:`RangePlanes.physics_error`: n_ranges geometric ranges spanning the planes."""
        Rs = np.geomspace(self.R[0], self.R[-1], n_ranges) if len(self.R) > 1 else self.R.copy()
        return self._physics(Rs)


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


def worst_pair(m, Rs: np.ndarray, cov: "Callable[[int, int], tuple]") -> "tuple[float, dict]":
    """Largest |cov(i, j) - B(r; R_i, R_j)| / (sigma_i sigma_j) over the pairs i <= j of Rs,
    the lags m.lags and both components (B from turb.depth_covariance), and the worst pair.
    cov(i, j) gives the sampler's (par, perp) covariance of ranges Rs[i], Rs[j] at m.lags."""
    from .depth import depth_covariance
    pairs = [(i, j) for i in range(len(Rs)) for j in range(i, len(Rs))]
    lags = np.array(m.lags, dtype=np.float64)
    r = np.concatenate([lags for _ in pairs])
    R1 = np.concatenate([np.full(lags.size, Rs[i]) for i, _ in pairs])
    R2 = np.concatenate([np.full(lags.size, Rs[j]) for _, j in pairs])
    tp, tq = depth_covariance(m.params, r, R1, R2)
    worst, at = 0.0, {}
    for n, (i, j) in enumerate(pairs):
        bp, bq = cov(i, j)
        sl = slice(n * lags.size, (n + 1) * lags.size)
        s = m.sigma(Rs[i]) * m.sigma(Rs[j])
        e = max(float(np.max(np.abs(bp - tp[sl]))), float(np.max(np.abs(bq - tq[sl])))) / s
        if e > worst:
            worst, at = e, {"range1": float(Rs[i]), "range2": float(Rs[j]),
                            "sampler_corr": float(bp[0] / s), "physics_corr": float(tp[sl][0] / s)}
    return worst, at
