"""Would a linear streak within each sub-interval let an exposure use fewer sub-frames?
(docs/exposure.md, "Cost": measured, not built.) A numpy prototype on the bench's frame:
fig10 1024^2 RGB test chart, 4 layers, wind 1 m/s, 30 frames/s, 10 ms, frame 7, default
geometry. Each sub-frame k (fields from Simulator.field_at, warped by turb.warp) is either
taken as it is (the library's midpoint sum) or averaged along its local motion,
W_k(o - tau v(o)) for taps tau in [-h/2, h/2], h = E/K, v the displacement's velocity from
the pair's two fields, taken at the source o - u(o), interpolated by cubic splines. It
prints the error of each against the converged sub-frame sum (exposure_step 0.05), over
the exposure's effect (the bench's error column). Nothing is asserted.

    python3 bench/exposure_streak_error.py [--size 1024] [--subframes 2 3] [--taps 8]
"""
import argparse

import numpy as np
from scipy.ndimage import map_coordinates

import turb


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--subframes", type=int, nargs="+", default=[2, 3])
    ap.add_argument("--taps", type=int, default=8)
    a = ap.parse_args()
    n, t, exposure = a.size, 7, 0.01
    from turb.chart import test_chart
    img = test_chart(n, n)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    img = np.ascontiguousarray(img, dtype=np.float32)
    ctx = turb.Context()
    p = turb.preset("fig10")
    kw = dict(context=ctx, blur="none", wind=(1.0, 0.0), frame_rate=30.0, layers=4, measure_error=False)
    inst = turb.Simulator(p, (n, n), **kw)
    ref_sim = turb.Simulator(p, (n, n), exposure=exposure, exposure_step=0.05, **kw)
    ref = ref_sim.render(img, t).astype(np.float64)
    effect = np.sqrt(np.mean((inst.render(img, t) - ref) ** 2))
    dflt = turb.Simulator(p, (n, n), exposure=exposure, **kw)
    E = dflt.info["exposure_frames"]
    print(f"{n}^2 RGB fig10, 10 ms = {E:.3g} frames; reference: {ref_sim.exposure_subframes} sub-frames; "
          f"the planner's K = {dflt.exposure_subframes}: error "
          f"{np.sqrt(np.mean((dflt.render(img, t) - ref) ** 2)) / effect:.3f}")
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float64)
    taps = (np.arange(a.taps) + 0.5) / a.taps - 0.5

    def at(f, u):
        src = [yy - u[..., 1], xx - u[..., 0]]
        return np.stack([map_coordinates(f[..., c], src, order=1, mode="nearest") for c in range(f.shape[2])], -1)

    print("| K | midpoint sum error | streak error |\n|---|---|---|")
    for K in a.subframes:
        h = E / K
        s = [t + (k + 0.5) * h for k in range(K)]
        U = [inst.field_at(x).astype(np.float64) for x in s]
        W = [turb.warp(img, u.astype(np.float32), context=ctx).astype(np.float64) for u in U]
        plain = np.mean(W, axis=0)
        streak = 0
        for k in range(K):
            lo = k - k % 2 if k - k % 2 + 1 < K else k - 1  # the pair holding k (the last alone: its neighbour)
            v = (U[lo + 1] - U[lo]) / h
            u = U[k]
            for _ in range(2):  # the source o - u(o - u(o)) that lands at o
                u = at(U[k], u)
            v = at(v, u)
            acc = np.zeros_like(W[k])
            for tau in taps:
                cy, cx = yy - tau * h * v[..., 1], xx - tau * h * v[..., 0]
                for c in range(W[k].shape[2]):
                    acc[..., c] += map_coordinates(W[k][..., c], [cy, cx], order=3, mode="nearest")
            streak = streak + acc / a.taps
        streak = streak / K
        e0 = np.sqrt(np.mean((plain - ref) ** 2)) / effect
        e1 = np.sqrt(np.mean((streak - ref) ** 2)) / effect
        print(f"| {K} | {e0:.3f} | {e1:.3f} |", flush=True)


if __name__ == "__main__":
    main()
