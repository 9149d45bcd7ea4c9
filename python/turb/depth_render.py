"""Scenes with depth: range planes interpolated per pixel in range.

The default draws the planes jointly (``depth_noise="joint"``: the C depth plan,
docs/depth.md "Joint draw"; its error model is turb.depth_joint). What follows describes
the one-noise modes. docs/depth.md, "Rendering". A plane at range R_p is the flat scene moved to R_p (the
spherical geometry, path [0, min(R_p, L)]): for a constant Cn² its covariance is
B(r; R_p, R_p) = sigma(R_p)² b(r / f theta_D(R_p)) (docs/depth.md, "Checks of the form").
All planes are built with the same shape, tolerance and seed, so their two-scale grids
are the same and they filter the same white noise n(k): plane p's field has the
amplitude a_p(k) = sigma_p sqrt(s_p(k)) on that noise, s_p the plane's unit-variance
spectrum. A pixel at range R takes c_a(R) alpha_a + c_b(R) alpha_b from the two planes
around it. Everything is linear in the one noise, so the covariance of any two pixels is
a Hankel transform of a product of amplitudes, which this module computes exactly (up to
its quadrature) to measure the error.
"""

from __future__ import annotations

import math
import numbers
import time
from typing import Any, Iterator, Sequence

import numpy as np

from . import _turb
from . import physics as _physics
from .depth_joint import FAR_INSIDE, WEIGHTS, JointCovariance, JointPlane, worst_pair
from .device import Context
from .params import Params
from .warp import METHODS as _WARP_METHODS
from .warp import prepare_image

#: Lags [px] at which the range error is measured (the worst case sits at 0-1 px, docs/depth.md).
ERROR_LAGS = (0, 1, 2, 4, 8, 16)
#: Planes start at >= this fraction of L: nearer pixels take the nearest plane scaled by
#: sigma(R) / sigma(R_1) (their sigma is below 0.1 sigma(L) there, and -> 0 with R).
PLANE_FLOOR = 0.01
#: Default range-interpolation tolerance: 1e-2 needs 5 planes over a 10x span (fig10),
#: 1e-3 needs 17; either is far below what one shared noise misses against the two-range
#: physics (0.41 at 200 m against 2000 m, fig10), so the cheaper one is the default.
DEFAULT_DEPTH_TOLERANCE = 1e-2
#: How the planes' fields share noise: "joint", P noises mixed per Fourier cell by the
#: Cholesky factor of the planes' coherence (the C depth plan, docs/depth.md "Joint draw":
#: the two-range cross-spectrum between planes); "shared", one noise for the whole path
#: (each plane the same white noise filtered by its range's spectrum); "slabs", one noise
#: per slab of the path between consecutive planes (plane p sums slabs 1..p: P(P+1)/2
#: syntheses).
DEPTH_NOISE = ("joint", "shared", "slabs")
#: Most planes "slabs" picks from the tolerance (17 planes would be 153 syntheses).
SLAB_MAX_PLANES = 5
#: Most planes "joint" picks from the tolerance with "linear" weights (the nested counts up to
#: 5: judging a plane set against the physics costs a two-range table per pair of its 2P - 1
#: ranges, 0.2-0.4 s of CPU each: 45 pairs at 5 planes, 153 at 9).
JOINT_MAX_PLANES = 5
#: Most planes "joint" picks with "blup" or "blup0" weights (every count: 1e-2 over 10x in range
#: needs 5 planes at fig10 with "blup", 6 with "blup0"; docs/depth.md "Weights in range"). Each
#: plane costs about 0.4 of a flat frame.
JOINT_BLUP_MAX_PLANES = 6
#: Plane counts tried in turn (2^n + 1): each set's planes and midpoints are nodes of the next.
NESTED_PLANES = (2, 3, 5, 9, 17)


def _params_at(params: Params, R: float) -> Params:
    """The flat scene moved to range R <= L (path [0, R], the same constant Cn²)."""
    return params if R == params.distance else params.replace(distance=R)


def _bessel_j0_j2(x: np.ndarray) -> "tuple[np.ndarray, np.ndarray]":
    """J0 and J2 by the trapezoid rule on J_n(x) = (2 pi)^-1 \\int cos(x sin t - n t) dt.

    The integrand is periodic and its Fourier coefficients are J_m(x), negligible for
    m > |x| + 10 |x|^(1/3) + 30: N points above that make the rule exact to rounding.
    """
    n = int(np.max(x) + 10 * np.max(x) ** (1 / 3) + 40)
    t = (np.arange(n) + 0.5) * (2 * np.pi / n)
    ph = np.multiply.outer(x, np.sin(t))
    j0 = np.cos(ph).mean(axis=-1)
    j2 = (np.cos(ph) * np.cos(2 * t) + np.sin(ph) * np.sin(2 * t)).mean(axis=-1)
    return j0, j2


class _Hankel:
    """C(r) = (4 pi)^-1 \\int S(k) k [J0 -+ J2](k r) dk (par: -, perp: +) at fixed lags.

    The convention of turb.spectrum: C(v) = (2 pi)^-2 \\int S k̂k̂ᵀ e^{ik.v} d²k. Grid:
    geometric below 1 rad/px (S ~ 1/k there, so S k is flat), 0.01 rad/px steps up to
    24 rad/px (resolves kr up to 16 px lags), geometric beyond (the far tail, about 1e-3
    of the variance, counted at r = 0 only: at r >= 1 px its Bessel factor averages out).
    """

    K_MID = 24.0

    def __init__(self, lags: Sequence[int]):
        k = np.concatenate([np.geomspace(1e-7, 1.0, 701), np.linspace(1.0, self.K_MID, 2301)[1:],
                            np.geomspace(self.K_MID, 4000.0, 301)[1:]])
        w = np.empty_like(k)
        w[1:-1] = 0.5 * (k[2:] - k[:-2])
        w[0], w[-1] = 0.5 * (k[1] - k[0]), 0.5 * (k[-1] - k[-2])
        r = np.asarray(lags, dtype=np.float64)
        j0 = np.zeros((r.size, k.size))
        j2 = np.zeros((r.size, k.size))
        mid = k <= self.K_MID
        for i, ri in enumerate(r):
            if ri == 0:
                j0[i] = 1.0
            else:
                j0[i, mid], j2[i, mid] = _bessel_j0_j2(k[mid] * ri)
        base = w * k / (4 * np.pi)
        self.k = k
        self.par = base * (j0 - j2)
        self.perp = base * (j0 + j2)

    def __call__(self, S: np.ndarray) -> "tuple[np.ndarray, np.ndarray]":
        return self.par @ S, self.perp @ S


#: Samples of a slab's Cn² profile over a plane's path (uniform in xi; a slab edge is a
#: linear ramp one sample wide; the slabs of a plane sum to the constant Cn² exactly).
SLAB_SAMPLES = 257


def slab_params(params: Params, R: float, z0: float, z1: float) -> Params:
    """The scene at range R <= L with Cn² only between z0 and z1 (z1 >= R: to the end): the
    whole path [0, R] gives the flat scene at R."""
    if z0 <= 0 and z1 >= R:
        return _params_at(params, R)
    xi = np.linspace(0.0, 1.0, SLAB_SAMPLES) * R
    inside = (xi >= z0) & ((xi < z1) | (z1 >= R))
    return params.replace(distance=R, cn2=0.0, cn2_profile=np.where(inside, params.cn2, 0.0))


class RangeModel:
    """The amplitudes of a range's field on the noises, and their covariances.

    slabs None: one noise for the whole path, a_R(k) = sigma(R) sqrt(s_R(k)) (shape (1, nk)).
    slabs [(z0, z1), ...]: one noise per slab of the path, a_{R,j}(k) = sqrt(S_j(k; R)) of the
    scene at R with Cn² only in slab j (turb.depth_spectrum; zero where R <= z0).
    """

    def __init__(self, params: Params, lags: Sequence[int], slabs=None, hankel=None, sigma_cache=None):
        self.params = params
        self.L = float(params.distance)
        self.lags = tuple(int(v) for v in lags)
        self.hankel = hankel if hankel is not None else _Hankel(self.lags)
        self.slabs = None if slabs is None else [(float(a), float(b)) for a, b in slabs]
        self._amp: "dict[float, np.ndarray]" = {}
        self._sigma: "dict[float, float]" = {} if sigma_cache is None else sigma_cache

    def sigma(self, R: float) -> float:
        """sigma [px] of the flat scene at range min(R, L) (Eq. 1 at that distance)."""
        R = min(float(R), self.L)
        if R not in self._sigma:
            self._sigma[R] = float(_params_at(self.params, R).sigma_px)
        return self._sigma[R]

    def amplitude(self, R: float) -> np.ndarray:
        R = min(float(R), self.L)
        if R not in self._amp:
            k = self.hankel.k
            if self.slabs is None:
                s = _physics.spectrum(k, _params_at(self.params, R), geometry="spherical")
                self._amp[R] = (self.sigma(R) * np.sqrt(np.maximum(s, 0.0)))[None, :]
            else:
                from .depth import depth_spectrum
                a = np.zeros((len(self.slabs), k.size))
                for j, (z0, z1) in enumerate(self.slabs):
                    if R <= z0:
                        continue
                    ps = slab_params(self.params, R, z0, z1)
                    if ps.cn2_profile is None:
                        s = self.sigma(R) ** 2 * _physics.spectrum(k, ps, geometry="spherical")
                    else:
                        s = depth_spectrum(ps, k, R, R)
                    a[j] = np.sqrt(np.maximum(s, 0.0))
                self._amp[R] = a
        return self._amp[R]

    def cov(self, a1: np.ndarray, a2: np.ndarray) -> "tuple[np.ndarray, np.ndarray]":
        """(par, perp) covariance [px²] at self.lags of two fields with amplitudes a1, a2
        (rows: independent noises)."""
        return self.hankel(np.sum(np.atleast_2d(a1) * np.atleast_2d(a2), axis=0))


def slab_seed(seed: int, j: int) -> int:
    """The noise seed of slab j: the seed itself for slab 0 (the flat scene's noise), else
    offset by j times the 64-bit golden-ratio constant (independent Philox streams)."""
    return (int(seed) + j * 0x9E3779B97F4A7C15) % 2**64


def slabs_of(planes: Sequence[float]) -> "list[tuple[float, float]]":
    """Slab j = [R_{j-1}, R_j) between consecutive planes (R_0 = 0): plane p crosses slabs 1..p."""
    R = [0.0] + [float(r) for r in sorted(planes)]
    return [(R[j], R[j + 1]) for j in range(len(R) - 1)]


class RangePlanes:
    """Plane ranges, per-range weights and the exactly computed range error."""

    def __init__(self, model: RangeModel, planes: Sequence[float]):
        self.model = model
        self.R = np.asarray(sorted(float(r) for r in planes), dtype=np.float64)
        self.sig = np.array([model.sigma(r) for r in self.R])
        # zero-lag covariance of neighbouring planes: the variance of a blend of two
        self.c01 = np.array([model.cov(model.amplitude(a), model.amplitude(b))[0][0]
                             for a, b in zip(self.R[:-1], self.R[1:])])

    def weights(self, R: np.ndarray, sigma: np.ndarray) -> "tuple[np.ndarray, np.ndarray, np.ndarray]":
        """(index a, c_a, c_b) for ranges R (<= last plane) with sigma(R): linear in log R
        between planes a and a + 1, rescaled to the variance sigma(R)²; exact (1, 0) on a
        plane; below the first plane c_a = sigma(R) / sigma_1."""
        P = len(self.R)
        R = np.asarray(R, dtype=np.float64)
        if P == 1:
            ca = np.where(R == self.R[0], 1.0, sigma / self.sig[0])
            return np.zeros(R.shape, np.intp), ca, np.zeros(R.shape)
        a = np.clip(np.searchsorted(self.R, R, side="right") - 1, 0, P - 2)
        lo, hi = self.R[a], self.R[a + 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.clip(np.log(np.maximum(R, 1e-300) / lo) / np.log(hi / lo), 0.0, 1.0)
        ca, cb = 1.0 - t, t
        sa, sb, c = self.sig[a], self.sig[a + 1], self.c01[a]
        var = ca * ca * sa * sa + cb * cb * sb * sb + 2 * ca * cb * c
        scale = sigma / np.sqrt(var)
        below = R < self.R[0]
        ca = np.where(below, sigma / self.sig[0], ca * scale)
        cb = np.where(below, 0.0, cb * scale)
        on_a, on_b = R == lo, R == hi
        ca, cb = np.where(on_a, 1.0, np.where(on_b, 0.0, ca)), np.where(on_a, 0.0, np.where(on_b, 1.0, cb))
        return a, ca, cb

    def blended_amplitude(self, R: float) -> np.ndarray:
        """The amplitude on the shared noise of the field a pixel at range R gets."""
        m = self.model
        R = min(float(R), m.L)
        a, ca, cb = self.weights(np.array([R]), np.array([m.sigma(R)]))
        out = ca[0] * m.amplitude(self.R[a[0]])
        if len(self.R) > 1:
            out = out + cb[0] * m.amplitude(self.R[a[0] + 1])
        return out

    def eval_ranges(self) -> np.ndarray:
        """The planes and the geometric midpoints between them."""
        if len(self.R) == 1:
            return self.R.copy()
        mids = np.sqrt(self.R[:-1] * self.R[1:])
        return np.sort(np.concatenate([self.R, mids]))

    def interpolation_error(self) -> float:
        """Largest |Cov(blend(R), blend(R')) - Cov(plane at R, plane at R')| / (sigma sigma')
        over the planes and midpoints (all pairs), ERROR_LAGS and both components: the error
        of interpolating in range against a plane at every range, same noise."""
        m = self.model
        Rs = self.eval_ranges()
        blend = [self.blended_amplitude(r) for r in Rs]
        exact = [m.amplitude(r) for r in Rs]
        worst = 0.0
        for i in range(len(Rs)):
            for j in range(i, len(Rs)):
                bp, bq = m.cov(blend[i], blend[j])
                ep, eq = m.cov(exact[i], exact[j])
                s = m.sigma(Rs[i]) * m.sigma(Rs[j])
                worst = max(worst, float(np.max(np.abs(bp - ep)) / s), float(np.max(np.abs(bq - eq)) / s))
        return worst

    def physics_error(self, n_ranges: int = 5) -> "tuple[float, dict]":
        """Largest |Cov(blend(R), blend(R')) - B(r; R, R')| / (sigma sigma') against the
        two-range physics (turb.depth_covariance) over n_ranges geometric ranges spanning
        the planes, ERROR_LAGS and both components; also the worst pair."""
        m = self.model
        Rs = np.geomspace(self.R[0], self.R[-1], n_ranges) if len(self.R) > 1 else self.R.copy()
        blend = [self.blended_amplitude(x) for x in Rs]
        return worst_pair(m, Rs, lambda i, j: m.cov(blend[i], blend[j]))


class JointPlanes(JointCovariance, RangePlanes):
    """Plane ranges, weights and the exactly computed errors of the joint draw
    (turb.depth_joint.JointCovariance): coherence None is the target, else the plan's."""

    def __init__(self, model: RangeModel, planes: Sequence[float], coherence=None, weights: str = "linear",
                 far: "float | None" = None):
        self.model = model
        self.R = np.asarray(sorted(float(r) for r in planes), dtype=np.float64)
        self.sig = np.array([model.sigma(r) for r in self.R])
        self.weight_kind = weights
        # the far end of the depth map's range where it lies beyond the last plane ("blup" weights
        # only: its pixels are predicted from the planes; far_plane_set)
        self.far = float(far) if far is not None and weights != "linear" and far > self.R[-1] else None
        self.set_coherence(coherence)


def plane_set(lo: float, hi: float, P: int) -> np.ndarray:
    """P ranges geometric over [lo, hi] (one at hi for P = 1 or lo == hi)."""
    if P == 1 or hi <= lo:
        return np.array([hi])
    return np.geomspace(lo, hi, P)


def far_plane_set(lo: float, hi: float, P: int) -> np.ndarray:
    """P ranges geometric over [lo, R_P], the last one FAR_INSIDE of a plane interval inside hi
    in log R: log(hi / R_P) = FAR_INSIDE log(R_2 / R_1) (the planner's "blup" planes; P = 1 or
    lo == hi: plane_set)."""
    if P == 1 or hi <= lo:
        return plane_set(lo, hi, P)
    x = np.arange(P) / (P - 1 + FAR_INSIDE)
    return lo * (hi / lo) ** x


def choose_planes(model: RangeModel, lo: float, hi: float, tol: float, planes: "int | None",
                  max_planes: int, slabs: bool = False, joint: bool = False,
                  weights: str = "linear") -> "tuple[RangePlanes, float, bool]":
    """The plane set: the given count, or the first of NESTED_PLANES (joint with "blup"
    weights: the fewest of 2, 3, 4, ..., _fewest_planes; up to max_planes) whose
    interpolation error is <= tol.
    Returns (planes, error, met). slabs: each set gets its own model with one noise per
    slab between its planes. joint: the planes are drawn jointly (JointPlanes with
    ``weights``; the error is against the physics)."""
    def model_for(R):
        if not slabs:
            return model
        return RangeModel(model.params, model.lags, slabs_of(R), model.hankel, model._sigma)
    def Planes(m, R, far=None):
        return JointPlanes(m, R, weights=weights, far=far) if joint else RangePlanes(m, R)
    if hi <= lo * (1 + 1e-12):
        rp = Planes(model_for([hi]), [hi])
        return rp, 0.0, True
    if planes is None and joint and weights == "blup" and max_planes >= 3:
        # the far plane inside the far end (far_plane_set); the far end is a weight node
        # a count below the answer is judged first without the far end's two nodes: the minimax
        # over (r0, g) on a subset of the nodes is a lower bound of that on all of them, up to
        # the g grid's step (0.01: < 4 % of the error here) and the quadrature (1e-4), so above
        # 1.1 tol the count fails, 17 two-range tables sooner at 4 planes
        def fails(P):
            return Planes(model, far_plane_set(lo, hi, P)).interpolation_error() > 1.1 * tol
        return _fewest_planes(lambda R: Planes(model, R, hi), lo, hi, tol, max_planes, far_plane_set, fails)
    if planes is None and joint and weights == "blup0" and max_planes >= 3:
        return _fewest_planes(lambda R: Planes(model, R), lo, hi, tol, max_planes)
    counts = [planes] if planes is not None else [p for p in NESTED_PLANES if p <= max_planes] or [max_planes]
    best = None
    for P in counts:
        R = plane_set(lo, hi, P)
        rp = Planes(model_for(R), R)
        err = rp.interpolation_error()
        best = (rp, err)
        if err <= tol:
            return rp, err, True
    return best[0], best[1], best[1] <= tol


def _fewest_planes(make, lo: float, hi: float, tol: float, max_planes: int,
                   placement=None, fails=None) -> "tuple[RangePlanes, float, bool]":
    """The fewest geometric planes (2..max_planes, every count) whose interpolation error is
    <= tol. Each trial costs a two-range table per pair of its 2P - 1 ranges, so the search
    starts at 3 planes and jumps to the count the error's P^-2 fall predicts
    (err(P) ~ err(3) (2 / (P - 1))^2, rounded), then steps down while the count below still
    meets tol, or up while it does not. ``placement(lo, hi, P)`` gives the planes (default
    plane_set). The two-range tables are cached on the model, so nested nodes are computed
    once. ``fails(P)``, if given, is a cheaper sufficient test that P planes miss tol, tried
    before a count below the one that meets it. Returns (planes, error, met)."""
    tried = {}

    def trial(P):
        if P not in tried:
            rp = make((placement or plane_set)(lo, hi, P))
            tried[P] = (rp, rp.interpolation_error())
        return tried[P]

    def below_meets(P):
        return not (fails is not None and fails(P)) and trial(P)[1] <= tol

    if trial(3)[1] <= tol:
        P = 2 if below_meets(2) else 3
        return trial(P)[0], trial(P)[1], True
    # rounded, not ceiled: the fall is a little faster than P^-2 (fig10, 10x: err(5) / err(3) is 0.22
    # against 0.25), and a predicted count that misses costs one step up, a ceiled one that was
    # one too many costs a step down and an extra trial
    P = int(min(max_planes, max(4, round(1 + 2 * math.sqrt(trial(3)[1] / tol)))))
    if trial(P)[1] <= tol:
        while P > 4 and below_meets(P - 1):
            P -= 1
    else:
        while P < max_planes and trial(P)[1] > tol:
            P += 1
    rp, err = trial(P)
    return rp, err, err <= tol


def validate_depth(depth: Any, shape: "tuple[int, int]") -> np.ndarray:
    """The depth map as float64 (H, W): ranges [m] >= 0, +inf allowed (beyond the path)."""
    if depth is None:
        raise TypeError("depth must be an array of ranges [m], got None")
    if isinstance(depth, (str, bytes)) or not hasattr(depth, "__len__") and not isinstance(depth, np.ndarray):
        raise TypeError(f"depth must be an (H, W) array of ranges in metres, got {type(depth).__name__}")
    d = np.asarray(depth)
    if d.dtype.kind not in "fiu":
        raise TypeError(f"depth dtype {d.dtype}: must be a real number type (ranges in metres)")
    if d.shape != tuple(shape):
        raise ValueError(f"depth shape {d.shape}: must be the image shape {tuple(shape)} (one range per pixel)")
    d = d.astype(np.float64)
    if np.isnan(d).any():
        raise ValueError("depth: NaN ranges; give every pixel a range >= 0 m (inf: beyond the turbulent path)")
    if (d < 0).any():
        raise ValueError(f"depth: negative range {float(d.min())!r} m; ranges must be >= 0 m (0: at the camera)")
    return d


def _int(name, v, lo, hi):
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Integral):
        raise TypeError(f"{name} must be an int, got {type(v).__name__}")
    if not lo <= int(v) <= hi:
        raise ValueError(f"{name} = {v}: must be in {lo}..{hi}")
    return int(v)


class DepthSimulator:
    """The depth part of :class:`turb.Simulator` (``Simulator(..., depth=...)`` returns one).

    Attributes
    ----------
    planes : ndarray
        The plane ranges [m].
    depth_interpolation_error : float
        Largest covariance error [units of sigma(R) sigma(R')] of the per-pixel
        interpolation in range over the planes and midpoints, lags 0-16 px, both
        components: with ``"joint"`` against the two-range physics
        (:func:`turb.depth_covariance`), with ``"shared"``/``"slabs"`` against a plane at
        every range (same noise). The planes are chosen so that it is <=
        ``depth_tolerance`` (``depth_tolerance_met``), up to the most planes the mode picks.
    depth_error : float
        The error against the two-range physics over five ranges spanning the planes
        (NaN with ``measure_error=False``). With ``"shared"`` it includes what sharing one
        noise over ranges misses (``depth_error_at`` says where).
    depth_tolerance_met : bool
        Whether ``depth_interpolation_error <= depth_tolerance``.
    depth_noise : str
        ``"joint"``, ``"shared"`` or ``"slabs"``; ``info["depth_syntheses"]`` counts the plans per frame.
    """

    def _init_depth(self, params: Params, shape, depth, *, tolerance, seed, context, measure_error, profile,
                    depth_tolerance, depth_planes, max_planes, depth_noise="shared", depth_weights=None,
                    flow=None):
        t0 = time.perf_counter()
        self.depth = validate_depth(depth, shape)
        L = float(params.distance)
        if depth_noise not in DEPTH_NOISE:
            raise ValueError(f"depth_noise = {depth_noise!r}: must be one of {list(DEPTH_NOISE)}")
        self.depth_noise = depth_noise
        slabs, joint = depth_noise == "slabs", depth_noise == "joint"
        self._flow = None
        wind = flow is not None and flow[0] is not None  # frozen flow with depth (depth_flow.py)
        if depth_weights is None:
            depth_weights = "blup" if joint else "linear"
        if depth_weights not in WEIGHTS:
            raise ValueError(f"depth_weights = {depth_weights!r}: must be one of {list(WEIGHTS)}")
        if depth_weights in ("blup", "blup0") and not joint:
            raise ValueError(f"depth_weights = {depth_weights!r} with depth_noise = {depth_noise!r}: the predictor needs "
                             "the planes' joint covariance (depth_noise='joint'); use 'linear'")
        self.depth_weights = depth_weights
        if depth_tolerance is None:
            depth_tolerance = DEFAULT_DEPTH_TOLERANCE
        if isinstance(depth_tolerance, bool) or not isinstance(depth_tolerance, numbers.Real):
            raise TypeError(f"depth_tolerance must be a real number, got {type(depth_tolerance).__name__}")
        depth_tolerance = float(depth_tolerance)
        if not (math.isfinite(depth_tolerance) and 1e-6 <= depth_tolerance <= 1):
            raise ValueError(f"depth_tolerance = {depth_tolerance!r}: must be in [1e-6, 1]")
        max_planes = _int("max_planes", max_planes, 1, 64)
        if depth_planes is not None:
            depth_planes = _int("depth_planes", depth_planes, 1, 64)
        self.depth_tolerance = depth_tolerance
        R = np.minimum(self.depth, L)  # beyond the path: the path-length field
        pos = R[R > 0]
        self._R = R
        self._model = RangeModel(params, [v for v in ERROR_LAGS if v < max(shape)] or [0])
        self._plane_sims, self._sims = [], []
        if pos.size == 0:  # every pixel at the camera: no distortion
            self.planes = np.zeros(0)
            self._rp = None
            self.depth_interpolation_error, self.depth_tolerance_met = 0.0, True
        else:
            lo, hi = max(float(pos.min()), PLANE_FLOOR * L), float(pos.max())
            lo = min(lo, hi)
            cap = SLAB_MAX_PLANES if slabs else max_planes if not joint else \
                JOINT_BLUP_MAX_PLANES if depth_weights in ("blup", "blup0") else JOINT_MAX_PLANES
            rp, err, met = choose_planes(self._model, lo, hi, depth_tolerance, depth_planes,
                                         min(max_planes, cap), slabs, joint, depth_weights)
            self._rp, self.planes, self._model = rp, rp.R.copy(), rp.model
            self.depth_interpolation_error, self.depth_tolerance_met = err, met
        self._dplan = self._dblend = None
        if wind and len(self.planes):
            self._build_flow(params, shape, tolerance, seed, context, measure_error, profile, flow)
        elif joint and len(self.planes):
            self._build_joint(params, shape, tolerance, context, measure_error, profile)
            if len(self.planes) > 1:  # the error of the construction as built: the plan's coherence
                err = self._rp.interpolation_error()
                self.depth_interpolation_error, self.depth_tolerance_met = err, err <= depth_tolerance
        else:
            self._build(params, shape, tolerance, seed, context, measure_error, profile)
        # per-pixel weights of the planes
        P = len(self.planes)
        self._W = np.zeros((P,) + tuple(shape), np.float32)
        if P and joint:
            sig = self._sigma_map(R)
            self._W[:] = self._rp.weights_matrix(R, sig).T.reshape(self._W.shape)
        elif P:
            sig = self._sigma_map(R)
            a, ca, cb = self._rp.weights(R, sig)
            ca = np.where(R > 0, ca, 0.0)
            cb = np.where(R > 0, cb, 0.0)
            for p in range(P):
                self._W[p] += np.where(a == p, ca, 0.0).astype(np.float32)
                if p > 0:
                    self._W[p] += np.where(a == p - 1, cb, 0.0).astype(np.float32)
        self._used = [p for p in range(P) if np.any(self._W[p] != 0)]
        if self._dplan is not None:
            # the blend runs on the device (turb_depth_plan_render): the weights go up once
            self._dplan.set_weights(self._W)
        elif self._flow is not None:
            # frozen flow with depth: the flow planes blend on the device too (turb_depth_blend_render)
            self._dblend = _turb.DepthBlend([sim._live() for sim in self._flow.sims])
            self._dblend.set_weights(self._W)
        self.depth_error, self.depth_error_at = float("nan"), {}
        if measure_error and P and not wind:
            self.depth_error, self.depth_error_at = self._rp.physics_error()
        self.depth_seconds = time.perf_counter() - t0

    def _build_joint(self, params, shape, tolerance, context, measure_error, profile):
        """The C depth plan (turb_depth_plan_create: the planes' plans on one grid design, the
        coherence table); then the error model takes the coherence it realises."""
        d = dict(params._inputs)
        d["cn2_profile"] = None
        self._dplan = _turb.DepthPlan(context._ctx, d, shape[0], shape[1], float(tolerance), bool(measure_error),
                                      bool(profile), [float(r) for r in self.planes])
        self._plane_sims = [JointPlane(self._dplan, p) for p in range(len(self.planes))]
        self._sims = []
        self._rp.set_coherence(self._dplan.coherence,
                               0.99 * 2 * math.pi / self._plane_sims[0].info["wave_lattice_period"])

    def _build_flow(self, params, shape, tolerance, seed, context, measure_error, profile, flow):
        """Frozen flow with depth (depth_flow.py): per plane a flat flow plan on the shared layers."""
        from .depth_flow import FlowPlanes
        wind, frame_rate, n_layers, boiling = flow
        self._flow = FlowPlanes(params, shape, [float(r) for r in self.planes], wind=wind, frame_rate=frame_rate,
                                n_layers=n_layers or 4, boiling=boiling, tolerance=tolerance, seed=seed,
                                context=context, measure_error=measure_error, profile=profile)
        self._plane_sims = list(self._flow.sims)
        self._sims = [[(sim, 0)] for sim in self._flow.sims]

    def _build(self, params, shape, tolerance, seed, context, measure_error, profile):
        """The plans: per plane one (shared noise) or one per slab it crosses (slabs), all with
        the same shape and tolerance, so the same grids; the same seed per noise. If a plan
        steps to a finer tier, every plan is rebuilt at the finest tier reached."""
        from .depth_flow import DESIGN_KEYS as keys  # what must agree between the planes' plans
        from .simulator import Simulator
        slabs = self._model.slabs
        for _ in range(3):
            self._sims = []
            for Rp in self.planes:
                if slabs is None:
                    specs = [(_params_at(params, float(Rp)), 0)]
                else:
                    specs = [(slab_params(params, float(Rp), z0, z1), j) for j, (z0, z1) in enumerate(slabs)
                             if z0 < Rp]
                self._sims.append([(Simulator(ps, shape, tolerance=tolerance, seed=slab_seed(seed, j),
                                              context=context, measure_error=measure_error, profile=profile,
                                              blur="none", geometry="spherical"), j) for ps, j in specs])
            self._plane_sims = [sim for row in self._sims for sim, _ in row]
            infos = [tuple(sim.info[k] for k in keys) for sim in self._plane_sims]
            if len(set(infos)) <= 1:
                return
            tolerance = min(sim.info["tier"] for sim in self._plane_sims)
            for sim in self._plane_sims:
                sim.close()
        raise RuntimeError("depth: the range planes did not reach one common grid design")

    def _sigma_map(self, R: np.ndarray) -> np.ndarray:
        """sigma(R) per pixel: log-log interpolation in a 65-point table over the pixels'
        ranges (exact at the nodes; sigma -> 0 like sqrt(R) below the table)."""
        pos = R[R > 0]
        lo, hi = float(pos.min()), float(pos.max())
        nodes = np.unique(np.concatenate([np.geomspace(lo, hi, 65) if hi > lo else [hi], self.planes]))
        ls = np.log([self._model.sigma(r) for r in nodes])
        out = np.zeros(R.shape)
        m = R > 0
        out[m] = np.exp(np.interp(np.log(R[m]), np.log(nodes), ls))
        return out

    # ------------------------------------------------------------ frames
    def field(self, index: int, seed: "int | None" = None) -> np.ndarray:
        """Distortion field of frame ``index`` at every pixel's range, (H, W, 2) float32 [px]."""
        from .simulator import _index, _seed
        index = _index(index)
        s = self._seed if seed is None else _seed(seed)
        blend = self._dplan if self._dplan is not None else self._dblend
        if blend is not None:
            return blend.field(s, index)
        out = np.zeros(self.shape + (2,), np.float32)
        for p in self._used:
            out += self._W[p][..., None] * self._plane_field(p, s, index)
        return out

    def _plane_field(self, p: int, s: int, index: int) -> np.ndarray:
        row = self._sims[p]
        f = row[0][0]._live().field(slab_seed(s, row[0][1]), index)
        for sim, j in row[1:]:
            f += sim._live().field(slab_seed(s, j), index)
        return f

    def plane_fields(self, index: int, seed: "int | None" = None) -> np.ndarray:
        """The planes' fields of frame ``index``, (P, H, W, 2) float32 [px] (what the pixels blend)."""
        from .simulator import _index, _seed
        index = _index(index)
        s = self._seed if seed is None else _seed(seed)
        if self._dplan is not None:
            return self._dplan.fields(s, index)
        return np.stack([self._plane_field(p, s, index) for p in range(len(self._sims))]) if self._sims else \
            np.zeros((0,) + self.shape + (2,), np.float32)

    def render(self, image, index, method="scatter", seed=None, stages=None):
        """Frame ``index`` of ``image`` warped by :meth:`field` (Eq. 40); as :meth:`turb.Simulator.render`.

        With ``"joint"`` and with wind the blend and the warp run on the device
        (``turb_depth_plan_render``, ``turb_depth_blend_render``).
        """
        from .simulator import _choice, WARP_METHODS
        warp = _choice("method", method, WARP_METHODS)
        if stages is not None and tuple(stages) != ("warp",):
            raise ValueError(f"stages = {stages!r}: a depth scene renders the warp only (blur and sensor with "
                             "depth are not built)")
        f, restore = prepare_image(image, self.shape)
        code = _WARP_METHODS[list(WARP_METHODS)[warp]]
        blend = self._dplan if self._dplan is not None else self._dblend
        if blend is not None:
            from .simulator import _index, _seed
            s = self._seed if seed is None else _seed(seed)
            return restore(blend.render(s, _index(index), f, code))
        field = self.field(index, seed)
        return restore(_turb.warp(self.context._ctx, f, field, code))

    def frames(self, image, count: int, start: int = 0, method: str = "scatter") -> Iterator[tuple[int, np.ndarray]]:
        """Frames ``start .. start+count-1`` of ``image`` as ``(index, frame)``, each equal to :meth:`render`."""
        from .simulator import _int as _sint, _choice, WARP_METHODS
        count = _sint("count", count, 1)
        start = _sint("start", start, 0)
        _choice("method", method, WARP_METHODS)
        prepare_image(image, self.shape)
        return (( i, self.render(image, i, method)) for i in range(start, start + count))

    def realised_depth_covariance(self, range1: float, range2: float) -> "tuple[np.ndarray, np.ndarray, np.ndarray]":
        """(lags, par, perp): the covariance [px²] the sampler realises between pixels at
        ranges range1 and range2, at :data:`ERROR_LAGS` inside the image (shared noise:
        the Hankel transform of the product of the two blended amplitudes)."""
        for name, v in (("range1", range1), ("range2", range2)):
            x = _physics._real(name, v)
            if not (x >= 0) or math.isnan(x):
                raise ValueError(f"{name} = {x!r} m: must be >= 0")
        if self._rp is None or min(range1, range2) == 0:
            z = np.zeros(len(self._model.lags))
            return np.array(self._model.lags), z, z.copy()
        if self._dplan is not None:
            bp, bq = self._rp.blend_cov(range1, range2)
        else:
            bp, bq = self._model.cov(self._rp.blended_amplitude(range1), self._rp.blended_amplitude(range2))
        return np.array(self._model.lags), bp, bq

    def plan_report(self) -> str:
        """The range planes, the measured range errors, then the first plane's report."""
        err = "not measured" if math.isnan(self.depth_error) else f"{self.depth_error:.3g}"
        noise = ("moved by frozen flow on layers shared by every plane (the far path's, each plane's filter the "
                 "exact slab spectrum at its range)" if self.depth_noise == "layers" else
                 "sharing one noise" if self.depth_noise == "shared" else
                 "drawn jointly (P noises mixed per Fourier cell by the Cholesky factor of the planes' "
                 "coherence)" if self.depth_noise == "joint" else
                 f"one noise per slab between planes ({len(self._plane_sims)} syntheses)")
        rule = ("linear in log R and rescaled to sigma(R) per pixel" if self.depth_weights == "linear" else
                f"weighted per pixel by the best linear predictor at lag "
                f"{getattr(self._rp, 'weight_lag', 0.0):g} px (variance power "
                f"{getattr(self._rp, 'weight_power', float('nan')):.3g})" +
                (f", the far end {self._rp.far:.4g} m predicted" if getattr(self._rp, "far", None) else ""))
        head = (f"depth (docs/depth.md): {len(self.planes)} range plane(s) at "
                f"{', '.join(f'{r:.4g}' for r in self.planes)} m {noise}, {rule}; interpolation error {self.depth_interpolation_error:.3g} "
                f"(depth_tolerance {self.depth_tolerance:.3g}, {'met' if self.depth_tolerance_met else 'NOT met'}); "
                f"error against the two-range physics {err}; ranges beyond L = {self._model.L:.4g} m take the "
                f"field at L")
        blur = getattr(self, "_depth_blur", None)
        head += "; " + (blur.report() if blur is not None else "blur none")
        return head + ("; " + self._plane_sims[0].plan_report() if self._plane_sims else "")


_CLASS = None


def depth_simulator_class():
    """The Simulator subclass ``Simulator(..., depth=...)`` instantiates (built on first use)."""
    global _CLASS
    if _CLASS is not None:
        return _CLASS
    from .simulator import Simulator, _choice, _int as _sint, _seed, METHODS, BLURS

    class DepthScene(DepthSimulator, Simulator):
        __doc__ = DepthSimulator.__doc__

        def __init__(self, params: Params, shape: Sequence[int], *, tolerance: float = 1e-3, method: str = "exact",
                     seed: int = 0, device: "str | None" = None, context: "Context | None" = None,
                     grid_factor: int = 0, refine_cells: int = 1, refine_sub: int = 3, measure_error: bool = True,
                     profile: bool = False, blur: str = "auto", geometry: str = "spherical", wind: Any = None,
                     frame_rate: float = 30.0, layers: "int | None" = None, boiling: float = 0.0,
                     max_memory: "int | None" = None, sensor: Any = None, wavelengths: Any = None,
                     exposure: float = 0.0, exposure_step: float = 0.0, depth: Any = None,
                     depth_tolerance: "float | None" = None, depth_planes: "int | None" = None,
                     max_planes: int = 17, depth_noise: str = "joint", near_object: str = "geometric",
                     depth_weights: "str | None" = None):
            self._plane_sims = []
            self._plan = None
            if not isinstance(params, Params):
                raise TypeError(f"params must be turb.Params, got {type(params).__name__}")
            if not isinstance(shape, (tuple, list)) or len(shape) != 2:
                raise TypeError(f"shape must be a (height, width) tuple, got {shape!r}")
            h, w = (_sint("shape[0] (height)", shape[0], 1), _sint("shape[1] (width)", shape[1], 1))
            _choice("method", method, METHODS)
            _choice("blur", blur, BLURS)
            if isinstance(tolerance, bool) or not isinstance(tolerance, numbers.Real):
                raise TypeError(f"tolerance must be a real number, got {type(tolerance).__name__}")
            if params.cn2_profile is not None:
                raise ValueError("params.cn2_profile with depth: not built (the planes and their measured error "
                                 "assume a constant Cn^2; give cn2)")
            if method not in ("exact", "two_scale"):
                raise ValueError(f"method = {method!r} with depth: depth needs method='exact'")
            if geometry != "spherical":
                raise ValueError(f"geometry = {geometry!r} with depth: the two-range physics is the derived "
                                 "('spherical') geometry")
            if near_object != "geometric":
                raise ValueError(f"near_object = {near_object!r} with depth: not built (the two-range physics "
                                 "is geometric optics)")
            if blur == "random":
                raise ValueError('blur = "random" with depth: not built (each range plane would need its random '
                                 'PSFs drawn from the one set of phase screens its tilt comes from, so that nearby '
                                 'ranges share them); use "mean" or "auto" (the mean blur of each pixel\'s range)')
            unsupported = {"grid_factor": grid_factor != 0, "max_memory": max_memory is not None}
            bad = [k for k, v in unsupported.items() if v]
            if bad:
                raise ValueError(f"{', '.join(bad)} with depth: not built for depth scenes")
            from .simulator import _flow_options
            flow = _flow_options(wind, frame_rate, layers, boiling, "exact")
            if flow[0] is not None and depth_noise != "joint":
                raise ValueError(f"depth_noise = {depth_noise!r} with wind: frozen flow with depth shares the "
                                 "layers between the planes (depth_noise='joint', the default)")
            from .depth_camera import DepthSensor, check_camera
            sensor, wavelengths = check_camera(sensor, wavelengths, exposure, exposure_step)
            self._depth_sensor = None
            self._seed = _seed(seed)
            if context is None:
                context = Context(device)
            elif not isinstance(context, Context):
                raise TypeError(f"context must be turb.Context, got {type(context).__name__}")
            self.context = context
            self.params, self.shape, self.method, self.blur = params, (h, w), "exact", "none"
            self.wind, self.layers, self.exposure, self.exposure_subframes = None, [], 0.0, 0
            self.sensor, self.wavelengths, self.frame_rate, self.boiling = sensor, wavelengths, float(frame_rate), 0.0
            self._init_depth(params, (h, w), depth, tolerance=float(tolerance), seed=self._seed, context=context,
                             measure_error=bool(measure_error), profile=bool(profile),
                             depth_tolerance=depth_tolerance, depth_planes=depth_planes, max_planes=max_planes,
                             depth_noise=depth_noise, depth_weights=depth_weights, flow=flow)
            if self._flow is not None:  # the shared layers (the far path's), as turb.layers gives them
                self.wind, self.frame_rate, self.boiling = flow[0].copy(), flow[1], flow[3]
                self.layers = self._flow.table
                self.depth_noise = "layers"
            first = self._plane_sims[-1].info if self._plane_sims else {}
            self.info = dict(first)
            self.info.update(depth_planes=len(self.planes), depth_plane_ranges=self.planes.tolist(),
                             depth_noise=self.depth_noise, depth_weights=self.depth_weights,
                             depth_syntheses=len(self._plane_sims),
                             depth_interpolation_error=self.depth_interpolation_error,
                             depth_error=self.depth_error, depth_tolerance=self.depth_tolerance,
                             depth_tolerance_met=self.depth_tolerance_met, depth_seconds=self.depth_seconds,
                             covariance_error=max((s.covariance_error for s in self._plane_sims), default=0.0),
                             sigma_px=float(self._model.sigma(float(np.max(self._R)))) if np.max(self._R) > 0 else 0.0)
            if self._flow is not None:  # one flat flow plan per plane: the scene holds them all
                for key in ("memory_host", "memory_device"):
                    self.info[key] = sum(sim.info[key] for sim in self._plane_sims)
            self._depth_blur = None
            self.blur_info = {"blur": BLURS["none"]}
            if blur != "none":  # the mean blur of each pixel's range (depth_blur.py)
                from .depth_blur import DepthBlur
                self._depth_blur = DepthBlur(params, (h, w), self._R, self.planes,
                                             mode="mean" if blur == "mean" else "auto", tolerance=float(tolerance),
                                             blur_tolerance=self.depth_tolerance,
                                             wavelengths=wavelengths, seed=self._seed, context=context)
                self.blur = self._depth_blur.blur
                self.blur_info = {"blur": BLURS[self.blur], "blur_planes": self._depth_blur.ranges.tolist(),
                                  "otf_interpolation_error": self._depth_blur.error,
                                  "blur_seconds": self._depth_blur.seconds,
                                  "report": self._depth_blur.report()}
            if sensor is not None:  # the sensor stage after the warp (depth_camera.py)
                self._depth_sensor = DepthSensor(params, (h, w), sensor, self._seed, context)

        def close(self):
            """Release the range planes (safe more than once)."""
            if getattr(self, "_dblend", None) is not None:  # before the flow planes it reads
                self._dblend.close()
            sims, self._plane_sims = getattr(self, "_plane_sims", []), []
            for s in sims:
                s.close()
            if getattr(self, "_dplan", None) is not None:
                self._dplan.close()
            if getattr(self, "_flow", None) is not None:
                self._flow.close()
            if getattr(self, "_depth_sensor", None) is not None:
                self._depth_sensor.close()
            if getattr(self, "_depth_blur", None) is not None:
                self._depth_blur.close()
            self._closed = True

        def _live(self):
            if getattr(self, "_closed", False):
                from ._errors import InvalidArgumentError
                raise InvalidArgumentError("Simulator is closed: create a new one", _turb.STATUS["ERR_INVALID_ARG"])
            return self

        def field(self, index, seed=None):
            self._live()
            return DepthSimulator.field(self, index, seed)

        def render(self, image, index, method="scatter", seed=None, stages=None):
            self._live()
            from .depth_camera import render_stages
            return render_stages(self, image, index, method, seed, stages,
                                 lambda f, i, s: DepthSimulator.render(self, f, i, method, s, ("warp",)))

        def frames(self, image, count, start=0, method="scatter"):
            self._live()
            return DepthSimulator.frames(self, image, count, start, method)

        def plan_report(self):
            self._live()
            return DepthSimulator.plan_report(self)

        def _unsupported(self, name):
            raise ValueError(f"{name} is not built for depth scenes: use field(), render() or "
                             "realised_depth_covariance()")

        def realised_correlation(self, *a, **k):
            self._unsupported("realised_correlation")

        def field_to(self, *a, **k):
            self._unsupported("field_to")

        def render_to(self, *a, **k):
            self._unsupported("render_to")

        def blur_psfs(self, *a, **k):
            self._unsupported("blur_psfs")

        def field_at(self, *a, **k):
            raise ValueError("field_at with depth: not built (frozen flow with depth renders whole frames: field(t))")

        def __repr__(self):
            return (f"Simulator(exact, depth, shape={self.shape}, planes={len(self.planes)}, "
                    f"depth_interpolation_error={self.depth_interpolation_error:.3g})")

    _CLASS = DepthScene
    return _CLASS


def _register():
    from . import simulator
    if not simulator._DEPTH_CLASS:
        simulator._DEPTH_CLASS.append(depth_simulator_class)


_register()
