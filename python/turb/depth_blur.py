"""The mean blur of a scene with depth: a pixel at range R gets the blur of range R
(docs/depth.md, "Blur with depth"; docs/blur.md, "Blur with depth").

- **Blur planes.** The flat ``blur="mean"`` at range R is the mean short-exposure OTF
  T(nu; R) = min(1, LE_atm(nu; R) / exp(-2 pi^2 sigma(R)^2 nu^2)) x diffraction(nu) of the scene
  moved to R (docs/blur.md, "Transfer functions": the blur that, with the tilt jitter of the
  same sigma(R), gives the long exposure at R). The depth frame's warped image is blurred once
  per blur plane R_q: the tilt's range planes, plus R = 0 (diffraction only: no air between
  the camera and the object) when pixels lie nearer than the first plane, and midpoints
  inserted where the blend below misses ``depth_tolerance`` (:func:`choose_blur_planes`;
  the tilt's planes stay blur planes). Each pass is the
  flat plan's own blur stage (``turb_plan_render_stages`` with ``TURB_RENDER_BLUR`` only) on a
  cheap flat plan at R_q whose field is never drawn, so a pixel on a plane gets that plane's
  flat blur bit for bit.
- **Per pixel.** The output is sum_q w_q(x) B_q(x), B_q the warped frame blurred at R_q, with
  weights a partition of unity over the two blur planes around the pixel's range R (a constant
  image stays constant). The blend's OTF at the pixel is (1 - t) T(R_a) + t T(R_b). For a
  constant Cn^2 both exponents of T grow like R (r0^(-5/3) and sigma^2 are linear in the
  path length), so T is smooth in R but not linear in it. t(R) is the minimax fit, the t
  that minimises max_nu |T_blend - T_R| over the pixel band (|nu_x|, |nu_y| <= 1/2): by
  Parseval that maximum bounds the frame's rms error relative to the image's. It is
  tabulated at BLUR_NODES ranges per interval and linear in R between them; exactly 0 and 1
  on the planes. :func:`otf_interpolation_error` measures max |T_blend - T_R| against the
  exact OTF at ranges between the nodes (the frame error is at most that times the image's
  rms, by Parseval, for a constant depth between planes).
- **Beyond the path** (R >= L) a pixel takes the blur at L, as its tilt takes the field at L
  (docs/depth.md, "Rendering"): SE = LE / jitter(sigma) holds only with the sigma the tilt has.
- **Colour.** Each blur plane's plan has the scene's wavelengths, so channel c gets the band's
  OTF at R_q (docs/colour.md); the weights are fitted at ``params.wavelength``.
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np

from .params import Params

#: Range nodes of the weight table per interval between blur planes (uniform in R; t(R) is
#: linear between them). 17 puts the table's own error below 1e-4 at fig10 (docs/depth.md).
BLUR_NODES = 17
#: Field tolerance of the blur planes' flat plans: their field is never drawn, and the blur
#: stage does not depend on it; a loose one keeps the plans cheap (1.7 s at 1024² against 5.9 s
#: for method "paper").
BLUR_PLAN_TOLERANCE = 0.5
#: Frequencies per axis of the quadrant grid (|nu| <= 1/2 cycles/px) the weights are fitted on
#: and the interpolation error is measured on.
NU_SAMPLES = 65


def _scene_at(params: Params, R: float) -> Params:
    """The flat scene moved to range R (R >= L: at L; R = 0: no turbulence, diffraction only)."""
    L = float(params.distance)
    if R <= 0:
        return params.replace(cn2=0.0)
    return params if R >= L else params.replace(distance=float(R))


def _nu_grid() -> np.ndarray:
    g = np.linspace(0.0, 0.5, NU_SAMPLES)
    return np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)


def otf(params: Params, R: float, nu: "np.ndarray | None" = None) -> np.ndarray:
    """T(nu; R) of the flat ``blur="mean"`` at range R (turb.mtf kind "short"; R = 0:
    the diffraction OTF), on the quadrant grid unless ``nu`` (pairs) is given."""
    from .optics import mtf
    nu = _nu_grid() if nu is None else nu
    if R <= 0:
        return mtf(nu, params, "diffraction")
    return mtf(nu, _scene_at(params, R), "short")


def blur_planes(planes: Sequence[float], R: np.ndarray) -> np.ndarray:
    """The blur planes: the tilt's planes, with 0 in front where a pixel is nearer than the
    first (or 0 alone when every pixel is at the camera)."""
    p = sorted(float(r) for r in planes)
    if not p or float(np.min(R)) < p[0]:
        p = [0.0] + p
    return np.asarray(p)


class WeightTable:
    """t(R) per interval between blur planes: minimax over the pixel band, at
    BLUR_NODES uniform ranges per interval (exactly 0, 1 at the planes)."""

    def __init__(self, params: Params, ranges: Sequence[float]):
        self.params = params
        self.R = np.asarray(ranges, dtype=np.float64)
        self._T = [otf(params, r) for r in self.R]
        self.nodes, self.t = [], []
        for i in range(len(self.R) - 1):
            x = np.linspace(self.R[i], self.R[i + 1], BLUR_NODES)
            t = np.array([self.fit(i, r) for r in x])
            t[0], t[-1] = 0.0, 1.0
            self.nodes.append(x)
            self.t.append(t)

    def fit(self, i: int, R: float) -> float:
        """The minimax t of range R in interval i: argmin over [0, 1] of max_nu |T_a + t (T_b - T_a) - T_R|
        (convex in t: a maximum of |affine|), by golden-section search to 1e-9."""
        Ta, d = self._T[i], self._T[i + 1] - self._T[i]
        r = otf(self.params, R) - Ta
        f = lambda t: float(np.max(np.abs(t * d - r)))  # noqa: E731
        lo, hi, g = 0.0, 1.0, (np.sqrt(5.0) - 1) / 2
        x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
        f1, f2 = f(x1), f(x2)
        while hi - lo > 1e-9:
            if f1 <= f2:
                hi, x2, f2 = x2, x1, f1
                x1 = hi - g * (hi - lo)
                f1 = f(x1)
            else:
                lo, x1, f1 = x1, x2, f2
                x2 = lo + g * (hi - lo)
                f2 = f(x2)
        return 0.5 * (lo + hi)

    def weights(self, R: np.ndarray) -> "tuple[np.ndarray, np.ndarray]":
        """(interval index a, t) for ranges R in [R_0, R_last]: w_a = 1 - t, w_{a+1} = t."""
        R = np.asarray(R, dtype=np.float64)
        Q = len(self.R)
        if Q == 1:
            return np.zeros(R.shape, np.intp), np.zeros(R.shape)
        a = np.clip(np.searchsorted(self.R, R, side="right") - 1, 0, Q - 2)
        t = np.zeros(R.shape)
        for i in range(Q - 1):
            m = a == i
            if m.any():
                t[m] = np.interp(R[m], self.nodes[i], self.t[i])
        return a, t

    def pixel_weights(self, R: np.ndarray) -> np.ndarray:
        """(Q, H, W) float32 per-pixel weights (a partition of unity: 1 exactly on a plane)."""
        Q = len(self.R)
        W = np.zeros((Q,) + R.shape, np.float32)
        a, t = self.weights(R)
        for q in range(Q):
            W[q] += np.where(a == q, 1.0 - t, 0.0).astype(np.float32)
            if q > 0:
                W[q] += np.where(a == q - 1, t, 0.0).astype(np.float32)
        return W

    def blended_otf(self, R: float) -> np.ndarray:
        a, t = self.weights(np.array([float(R)]))
        a, t = int(a[0]), float(t[0])
        out = (1.0 - t) * self._T[a]
        return out + t * self._T[a + 1] if len(self.R) > 1 else out


def otf_interpolation_error(table: WeightTable, R_pixels: "np.ndarray | None" = None,
                            per_interval: int = 48) -> "tuple[float, float]":
    """(max |T_blend(R) - T(R)|, the range where it sits) over the quadrant grid and
    ``per_interval`` ranges strictly inside each interval between blur planes (between the
    table's nodes). With ``R_pixels`` only the span of the pixels' ranges inside each interval
    counts (pixels at the camera, R = 0, make a plane at 0 but no range between it and the next)."""
    errs = interval_errors(table, R_pixels, per_interval)
    i = int(np.argmax([e for e, _ in errs])) if errs else 0
    return errs[i] if errs else (0.0, float(table.R[0]))


def interval_errors(table: WeightTable, R_pixels: "np.ndarray | None" = None,
                    per_interval: int = 48) -> "list[tuple[float, float]]":
    """Per interval between blur planes: (max |T_blend(R) - T(R)|, where), as
    :func:`otf_interpolation_error`."""
    out = []
    for i in range(len(table.R) - 1):
        worst, at = 0.0, float(table.R[i])
        lo, hi = table.R[i], table.R[i + 1]
        if R_pixels is not None:
            inside = R_pixels[(R_pixels > lo) & (R_pixels < hi)]
            if inside.size == 0:
                out.append((0.0, float(lo)))
                continue
            lo, hi = float(inside.min()), float(inside.max())
            grid = np.linspace(lo, hi, per_interval)
        else:
            grid = np.linspace(lo, hi, per_interval + 2)[1:-1]
        for R in grid:
            e = float(np.max(np.abs(table.blended_otf(R) - otf(table.params, R))))
            if e > worst:
                worst, at = e, float(R)
        out.append((worst, at))
    return out


def choose_blur_planes(params: Params, planes: Sequence[float], R: np.ndarray, tolerance: float,
                       max_planes: int = 17) -> "tuple[WeightTable, float, float]":
    """The blur planes: the tilt's (:func:`blur_planes`), each interval whose OTF error exceeds
    ``tolerance`` split at its geometric midpoint (at its middle next to R = 0) until every
    interval meets it or ``max_planes`` is reached. The tilt's planes stay planes, so a pixel
    on one gets that plane's flat blur bit for bit. Returns (table, error, where)."""
    Rpix = np.unique(R)
    ranges = list(blur_planes(planes, R))
    while True:
        table = WeightTable(params, ranges)
        errs = interval_errors(table, Rpix)
        bad = [i for i, (e, _) in enumerate(errs) if e > tolerance]
        if not bad or len(ranges) + len(bad) > max_planes:
            worst = max(errs, default=(0.0, float(ranges[0])))
            return table, worst[0], worst[1]
        for i in reversed(bad):
            a, b = ranges[i], ranges[i + 1]
            ranges.insert(i + 1, 0.5 * b if a == 0 else float(np.sqrt(a * b)))


class DepthBlur:
    """The blur stage of a depth scene: one flat blur-only plan per blur plane and the
    per-pixel weights. ``mode``: "mean" or "auto" (mean where the flat auto rule picks mean
    at the farthest range, whose blur is the largest; else none). ``tolerance``: the flat
    plans' (the auto rule's); ``blur_tolerance``: the OTF interpolation error the blur planes
    are refined to (:func:`choose_blur_planes`)."""

    def __init__(self, params: Params, shape: "tuple[int, int]", R: np.ndarray, planes: Sequence[float], *,
                 mode: str, tolerance: float, blur_tolerance: float, wavelengths: Any, seed: int, context):
        from .simulator import Simulator
        t0 = time.perf_counter()
        self._sims: list = []
        self.ranges = blur_planes(planes, R)
        self.blur, self.reason = "mean", "requested"
        from . import _turb
        from .optics import _params_dict
        from .simulator import BLURS
        far_scene = _scene_at(params, float(self.ranges[-1]))
        if mode != "mean" and _turb.blur_choice(_params_dict(far_scene), float(tolerance),
                                                BLURS["auto"])["blur"] == BLURS["none"]:
            self.blur, self.reason = "none", (f"auto: the flat blur at the farthest range "
                                              f"{self.ranges[-1]:.4g} m is below the tolerance")
            self.ranges, self.W, self.used = np.zeros(0), None, []
            self.error, self.error_at = 0.0, float("nan")
            self.seconds = time.perf_counter() - t0
            return
        if mode != "mean":
            self.reason = f"auto: the flat blur at the farthest range {self.ranges[-1]:.4g} m picks mean"
        # The blur stage depends on the scene only (blur.c tabulates T from the params), not on
        # the plan's method, geometry or tolerance: the cheapest plan (two-scale at a loose
        # tolerance, its field never drawn) gives the flat blur="mean" stage bit for bit.
        kw = dict(method="exact", geometry="paper", tolerance=BLUR_PLAN_TOLERANCE, measure_error=False,
                  wavelengths=wavelengths, seed=seed, context=context, blur="mean")
        self.table, self.error, self.error_at = choose_blur_planes(params, self.ranges, R, blur_tolerance)
        self.ranges = self.table.R.copy()
        self.W = self.table.pixel_weights(R)
        self.used = [q for q in range(len(self.ranges)) if np.any(self.W[q] != 0)]
        try:
            for q, r in enumerate(self.ranges):
                self._sims.append(Simulator(_scene_at(params, float(r)), tuple(shape), **kw) if q in self.used
                                  else None)
        except BaseException:
            self.close()
            raise
        self.seconds = time.perf_counter() - t0

    def apply(self, frame: np.ndarray, seed: int, index: int) -> np.ndarray:
        """sum_q w_q(x) B_q(x) of a float32 (H, W, C) frame (planes in order; a pixel on a
        plane gets that plane's flat blur bit for bit)."""
        from .simulator import STAGES
        if self.blur == "none":
            return frame
        f = np.ascontiguousarray(frame, np.float32)
        out = None
        for q in self.used:
            b = self._sims[q]._live().render(seed, index, f, 0, STAGES["blur"])
            wb = self.W[q][..., None] * b
            out = wb if out is None else out + wb
        return out

    def report(self) -> str:
        if self.blur == "none":
            return f"blur none ({self.reason})"
        return (f"blur mean with depth ({self.reason}): {len(self.ranges)} blur plane(s) at "
                f"{', '.join(f'{r:.4g}' for r in self.ranges)} m, per pixel the minimax blend of the two "
                f"around its range; OTF interpolation error {self.error:.3g} (at {self.error_at:.4g} m)")

    def close(self) -> None:
        sims, self._sims = self._sims, []
        for s in sims:
            if s is not None:
                s.close()
