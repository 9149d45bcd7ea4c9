"""Alias phase groups (docs/frozen_flow.md, "Alias phase groups"): what moving the folded
aliases with their own phase costs per frame. Prints markdown; asserts nothing.

fig10 under the spherical geometry (14 alias rings), RGB, tilt only, 4 layers, frames()
streamed from frame 1000, the best of --repeat runs of --frames frames, three plans
interleaved in one process so that a shared machine's load hits them alike:
- independent frames (no wind);
- frozen flow, lumped: the wind 1e-7 m/s off the x axis, where every alias keeps its
  cell's phase (nothing split: the construction before the groups, on the same grids);
- frozen flow with the groups (wind along x).
Ratios are to the independent frame. frames() from 1000 over a few frames mostly reuses the
layers' windows (the far layer's serves ~120 frames at 1 m/s), so the groups' window renewal
(per pair a draw of four normals per position, two inverse FFTs of the pixel grid and the
screen kernel) is timed apart: the frame that opens a new window of the layer with the most
pairs against the next frame, flow with groups less the lumped flow, and amortised over that
layer's window_frames. The groups' memory is counted from their buffers
(per pair and layer: a float4 filter per pixel-grid cell and two screen slots of U and V, 2 x 2
complex values per cell of half the rows, plus two complex noise scratch grids), which the plans' own estimates (info["memory_*"]) do
not include. --measure adds each flow plan's temporal error (slow at 1024^2).
"""
import argparse
import time

import numpy as np

import turb


def rate(sim, img, frames):
    t0 = time.perf_counter()
    for _i, _f in sim.frames(img, frames, start=1000):
        pass
    return (time.perf_counter() - t0) / frames


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--wind", type=float, default=0.15, help="m/s along x")
    ap.add_argument("--measure", action="store_true")
    a = ap.parse_args()
    n, P = a.size, turb.preset("fig10")
    img = np.random.default_rng(0).random((n, n, 3), dtype=np.float32)
    kw = dict(blur="none", geometry="spherical", measure_error=a.measure)
    fl = dict(frame_rate=30.0, layers=4, boiling=0.0)
    t0 = time.perf_counter()
    sims = {"independent": turb.Simulator(P, (n, n), **kw),
            "flow, lumped": turb.Simulator(P, (n, n), wind=(a.wind, 1e-7), **fl, **kw),
            "flow, groups": turb.Simulator(P, (n, n), wind=(a.wind, 0.0), **fl, **kw)}
    plans = time.perf_counter() - t0
    for s in sims.values():
        s.render(img, 0)
    best = {k: np.inf for k in sims}
    for _ in range(a.repeat):
        for k, s in sims.items():
            best[k] = min(best[k], rate(s, img, a.frames))
    g = sims["flow, groups"]
    jw = int(np.argmax([L["alias_groups"] for L in g.layers]))
    T = g.layers[jw].get("window_frames", 0)
    renew = {}
    if T > 0:  # the first window change of layer jw after frame 2000, both flow plans alike
        tw = -(-2000 // T) * T
        for k in ("flow, lumped", "flow, groups"):
            s = sims[k]
            s.render(img, tw - 2)
            t0 = time.perf_counter()
            s.render(img, tw)
            t1 = time.perf_counter()
            s.render(img, tw + 2)
            renew[k] = (t1 - t0) - (time.perf_counter() - t1)
    cells = g.info["grid_height"] * g.info["grid_width"]
    pairs = sum(L["alias_groups"] for L in g.layers)
    half = (g.info["grid_height"] // 2 + 1) * g.info["grid_width"]
    mem = pairs * (cells * 16 + 2 * 32 * half) + (2 * cells * 8 if pairs else 0)
    print(f"# Alias phase groups ({n}^2 RGB fig10 spherical, {a.wind} m/s along x, 4 layers; "
          f"device: {turb.Context().device_name}; plans built in {plans:.0f} s)\n")
    print(f"layers [px/frame]: {[round(L['shift_px_per_frame'][0], 2) for L in g.layers]}; pairs per layer "
          f"{[L['alias_groups'] for L in g.layers]}; lumped rest {[float('%.2g' % L['alias_rest']) for L in g.layers]}; "
          f"pixel grid {g.info['grid_height']}x{g.info['grid_width']}\n")
    print("| plan | frame | ratio to independent | temporal error | groups' memory |")
    print("|---|---|---|---|---|")
    for k, s in sims.items():
        te = f"{s.temporal_error:.1e}" if a.measure and k != "independent" else "-"
        gm = f"{mem / 2 ** 20:.0f} MiB ({pairs} pair-layers)" if k == "flow, groups" else "-"
        print(f"| {k} | {1e3 * best[k]:.1f} ms | {best[k] / best['independent']:.2f}x | {te} | {gm} |")
    if renew:
        extra = renew["flow, groups"] - renew["flow, lumped"]
        print(f"\nWindow renewal of layer {jw} ({g.layers[jw]['alias_groups']} pairs, window {T} frames): the "
              f"groups' part {1e3 * extra:.0f} ms (the renewing frame less the next, groups less lumped), amortised "
              f"{1e3 * extra / T:.1f} ms/frame = {extra / T / best['independent']:.3f} of the independent frame")


if __name__ == "__main__":
    main()
