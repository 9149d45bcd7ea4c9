"""The frozen-flow layer count against its error: how far the layered space-time covariance of N
layers (each interval of the path one screen moving at its centre's image speed) lies from the
continuous path, and what N costs per frame (docs/frozen_flow.md, "The cut's own error").

Error: max |B_N - B_128| (units of sigma^2, the 2 x 2 entries) of turb.space_time_correlation over
the lags Simulator.temporal_error uses (frame lags 1, 2, 4, 8; the x and y axes and the diagonal to
16 px every 2 px; each layer's own shift), 128 layers standing for the continuum
(tests/python/test_layers.py holds the 128-layer cut to the continuous-path quadrature). Also the
same pixel's B_xx(0, 8). Cost: tilt-only frozen-flow frames of a 512^2 RGB image (scatter warp),
the median of 6 after 2 warm-ups, beside the independent frame (wind=None) in the same run.

    python bench/flow_layer_error.py [--size 512]

fig10, 30 frames/s. About 3 min on the 2-core AMD EPYC (the 128-layer references dominate)."""

import argparse
import time

import numpy as np

import turb

PROFILES = {
    "uniform 0.5 m/s": np.array([[0.0, 0.5, 0.0]]),
    "reversing, linear 0.5 -> -0.5 m/s": np.array([[0.0, 0.5, 0.0], [1.0, -0.5, 0.0]]),
    "reversing, step at xi = 0.31": np.array([[0.0, 0.5, 0.0], [0.3, 0.5, 0.0], [0.32, -0.5, 0.0], [1.0, -0.5, 0.0]]),
}
COUNTS = (1, 2, 4, 8, 16)


def lag_set(p, n, wind, shape):
    """temporal_error's lags for the n-layer cut (Simulator.temporal_error)."""
    h, w = shape
    lx, ly, dts = [], [], []
    layers = turb.layers(p, n, wind, 30.0)
    for dt in (1, 2, 4, 8):
        for step in range(-16, 17, 2):
            for vx, vy in ((step, 0), (0, step), (step, step)):
                lx.append(vx), ly.append(vy), dts.append(dt)
        for L in layers:
            vx, vy = (int(round(c * dt)) for c in L["shift"])
            if abs(vx) < w and abs(vy) < h:
                lx.append(vx), ly.append(vy), dts.append(dt)
    return np.stack([lx, ly], 1).astype(float), np.array(dts, float)


def frame_ms(sim, img, frames=6):
    for t in range(2):
        sim.render(img, t)
    times = []
    for t in range(2, 2 + frames):
        t0 = time.perf_counter()
        sim.render(img, t)
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    a = ap.parse_args()
    p = turb.preset("fig10")
    ctx = turb.Context()
    shape = (a.size, a.size)
    print(f"device: {ctx.device_name}; fig10, 30 frames/s, errors against 128 layers")
    for name, wind in PROFILES.items():
        print(f"\n{name}")
        for n in COUNTS:
            lags, dts = lag_set(p, n, wind, shape)
            e = np.abs(turb.space_time_correlation(p, lags, dts, n, wind, 30.0)
                       - turb.space_time_correlation(p, lags, dts, 128, wind, 30.0)).max()
            b0 = turb.space_time_correlation(p, np.zeros((1, 2)), 8.0, n, wind, 30.0)[0, 0, 0]
            print(f"  {n:2d} layers: max |B_N - B_128| {e:.4f} over {len(dts)} lags; B_xx(0, 8) {b0:.4f}")
        print(f"  128 layers: B_xx(0, 8) {turb.space_time_correlation(p, np.zeros((1, 2)), 8.0, 128, wind, 30.0)[0, 0, 0]:.4f}")
    img = np.random.default_rng(0).random(shape + (3,)).astype(np.float32)
    wind = PROFILES["uniform 0.5 m/s"]
    base = frame_ms(turb.Simulator(p, shape, context=ctx, blur="none", seed=1), img)
    print(f"\ncost, {a.size}^2 RGB, blur none, scatter: independent frame (wind=None) {base:.1f} ms")
    for n in COUNTS:
        t0 = time.perf_counter()
        sim = turb.Simulator(p, shape, context=ctx, blur="none", seed=1, wind=wind, frame_rate=30.0, layers=n)
        plan_s = time.perf_counter() - t0
        ms = frame_ms(sim, img)
        print(f"  {n:2d} layers: {ms:.1f} ms/frame ({ms / base:.2f}x the independent frame), plan {plan_s:.1f} s, "
              f"temporal_error {sim.temporal_error:.1e}")


if __name__ == "__main__":
    main()
