"""Where a depth frame's time goes: plan creation and per-frame stages of a depth scene
against the flat frame (docs/depth.md, "Cost").

fig10 over the ground plane of bench/bench_depth.py (ranges 200-2000 m), RGB, the default
(spherical) geometry, depth_noise="joint", tilt only (blur="none", as the flat frame). Plan creation is split into the error model's
plane choice (Python, turb.depth_render.choose_planes: Hankel transforms and two-range
spectra), the C depth plan (P two-scale plans and the coherence table: the two-range
table per plane pair), the error model's realised coherence, and the error against the
physics (measure_error). Per frame: the C plans' stage times (profile=True, printed by
libturb to stderr when the plans are destroyed) and wall times of field and render.
The depth plans' noise + filter row is the joint pass of all planes, charged to plane 0;
its parts (normals, Philox, stores) are timed by bench/profile_depth_noise.py.
Asserts nothing.

Usage: python bench/profile_depth.py [--size 1024] [--planes 3] [--repeat 5]
"""

import argparse
import math
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import turb  # noqa: E402
from turb import _turb  # noqa: E402
from turb import depth_render as dr  # noqa: E402
from bench_depth import depth_map  # noqa: E402


def clock(f, *a, **k):
    t = time.perf_counter()
    r = f(*a, **k)
    return r, time.perf_counter() - t


def per_frame(f, repeat):
    f(0), f(1)
    ts = []
    for i in range(repeat):
        t = time.perf_counter()
        f(2 + i)
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--planes", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--measure-error", action="store_true", help="also the plans' realised covariance (default off)")
    a = ap.parse_args()
    n, P = a.size, a.planes
    ctx = turb.Context()
    p = turb.preset("fig10")
    d = depth_map(p, n)
    img = np.random.default_rng(0).random((n, n, 3)).astype(np.float32)
    print(f"device: {ctx.device_name}; {os.cpu_count()} cpus, load {os.getloadavg()[0]:.1f}; fig10 {n}x{n} RGB, "
          f"{P} planes, measure_error={a.measure_error}")
    flat, t = clock(turb.Simulator, p, (n, n), context=ctx, geometry="spherical", blur="none", seed=1,
                    measure_error=a.measure_error, profile=True)
    print(f"flat plan: {t:.1f} s")
    L = p.distance
    R = np.minimum(d, L)
    lo, hi = max(float(R[R > 0].min()), dr.PLANE_FLOOR * L), float(R.max())
    model = dr.RangeModel(p, dr.ERROR_LAGS)
    (rp, err, met), t = clock(dr.choose_planes, model, lo, hi, 1e-2, P, P, False, True, "blup")
    print(f"plane choice (Python error model, {P} planes, interpolation error {err:.3g}): {t:.1f} s")
    dd = dict(p._inputs)
    dd["cn2_profile"] = None
    dp, t = clock(_turb.DepthPlan, ctx._ctx, dd, n, n, 1e-3, a.measure_error, True, [float(r) for r in rp.R])
    print(f"C depth plan ({P} two-scale plans + coherence table): {t:.1f} s")
    _, t = clock(rp.set_coherence, dp.coherence, 0.99 * 2 * math.pi / dp.info(0)["wave_lattice_period"])
    print(f"error model with the plan's coherence: {t:.1f} s")
    _, t = clock(rp.physics_error)
    print(f"error against the physics (measure_error): {t:.1f} s")
    dp.close()
    for label, kw in (("depth_planes", {"depth_planes": P}),):
        sim, t = clock(turb.Simulator, p, (n, n), depth=d, context=ctx, seed=1, measure_error=a.measure_error, blur="none",
                       profile=True, **kw)
        print(f"Simulator(depth=..., {label}={P}, measure_error={a.measure_error}): {t:.1f} s")
    t0 = per_frame(lambda i: flat.render(img, i), a.repeat)
    tf0 = per_frame(lambda i: flat.field(i), a.repeat)
    t1 = per_frame(lambda i: sim.render(img, i), a.repeat)
    tf1 = per_frame(lambda i: sim.field(i), a.repeat)
    tpf = per_frame(lambda i: sim.plane_fields(i), a.repeat)
    W = sim._W

    def host_blend(i):
        f = sim.plane_fields(i)
        out = np.zeros(f.shape[1:], np.float32)
        for q in range(W.shape[0]):
            out += W[q][..., None] * f[q]
        return turb.warp(img, out, context=ctx)
    th = per_frame(host_blend, a.repeat)
    print(f"per frame [ms], medians of {a.repeat} after 2 warm-up frames (frames 2p, 2p+1 share one synthesis):")
    print(f"  flat render {t0 * 1e3:.1f}, flat field (host read) {tf0 * 1e3:.1f}")
    print(f"  depth render (device blend) {t1 * 1e3:.1f} = {t1 / t0:.2f}x flat; depth field {tf1 * 1e3:.1f}")
    print(f"  planes' fields to the host {tpf * 1e3:.1f}; host blend + host warp (the previous path) {th * 1e3:.1f} = "
          f"{th / t0:.2f}x flat")
    print("stage times of the plans follow (libturb, at destroy):", flush=True)
    flat.close()
    sim.close()


if __name__ == "__main__":
    main()
