"""Rigid frozen flow (docs/frozen_flow.md, "Rigid fine part"): the frozen-flow frame against
the independent frame in the same run, and the rigidity it buys. Prints markdown; asserts
nothing.

- Cost: fig10, RGB, tilt only, the headline's flow case (4 layers, a 1 m/s crosswind at
  30 fps: the near layer moves ~27 px/frame), frames() streamed from frame 1000, the best
  of --repeat runs of --frames frames, independent and flow plans interleaved so that the
  load of a shared machine hits both alike. Run r streams frames 1000 + r·frames on, so
  that every run renews the rigid windows and coarse screens at their own rate (a rerun of
  the same frames would find its windows already drawn). Ratio = flow / independent (target <= 1.3x).
  With --baseline PYTHON, the same case timed by another install (e.g. a build of the previous
  main, or the system python3 with the crossfaded 0.3.0) in the same run, for the ratio
  before, per --baseline-geometry (its errors are not measured: "-"; the same geometry
  gives the same realised covariance).
- Rows per --geometry: "paper" (fig10 folds no alias: one noise per layer position) and
  "spherical" (14 alias rings: the rank-two rigid fine part, two noises and 2x2 screens, and
  the alias phase groups the default plan takes: pairs per layer),
  with the plans' host and device memory (their own estimates, info["memory_*"]) and the
  flow plan's set-up time (plan with its exact spatial error; the temporal error, computed
  on first use).
- Rigidity: one layer at 8 px/frame, the residual of frame t + 1 against frame t moved by
  the shift over the frame's rms (tests/python/test_rigidity.py), 8 pairs, per geometry.
"""
import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

CASE = r"""
import json, sys, time
import numpy as np
import turb
n, frames, repeat, geo, err = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4], sys.argv[5] == "1"
P = turb.preset("fig10")
img = np.random.default_rng(0).random((n, n, 3), dtype=np.float32)
kw = dict(geometry=geo) if geo != "-" else {}
if not err:
    kw["measure_error"] = False
ind = turb.Simulator(P, (n, n), blur="none", **kw)
t0 = time.perf_counter()
flo = turb.Simulator(P, (n, n), blur="none", wind=(1.0, 0.0), frame_rate=30.0, layers=4, **kw)
t_plan = time.perf_counter() - t0
def rate(sim, start):
    t0 = time.perf_counter()
    for _i, _f in sim.frames(img, frames, start=start):
        pass
    return (time.perf_counter() - t0) / frames
for s in (ind, flo):
    s.render(img, 0)
ti, tf = [], []
for r in range(repeat):
    ti.append(rate(ind, 1000 + r * frames)), tf.append(rate(flo, 1000 + r * frames))
L = flo.layers
t0 = time.perf_counter()
temporal = flo.temporal_error if err else float("nan")
t_temporal = time.perf_counter() - t0
print(json.dumps({"t_plan": t_plan, "t_temporal": t_temporal, "ind": min(ti), "flow": min(tf),
                  "grid": [flo.info["grid_height"], flo.info["grid_width"]], "coarse": flo.info["coarse_grid"],
                  "grid_ind": [ind.info["grid_height"], ind.info["grid_width"]], "coarse_ind": ind.info["coarse_grid"],
                  "err": flo.covariance_error if err else float("nan"), "temporal": temporal,
                  "rings": flo.info["alias_rings"],
                  "mem": [flo.info["memory_host"], flo.info["memory_device"], ind.info["memory_host"],
                          ind.info["memory_device"]],
                  "noises": [l.get("rigid_noises", 1 if l.get("rigid") else 0) for l in L],
                  "pairs": [l.get("alias_groups", 0) for l in L],
                  "shifts": [round(l["shift_px_per_frame"][0], 1) for l in L],
                  "rigid": [bool(l.get("rigid", False)) for l in L]}))
"""


def run(python, n, frames, repeat, geometry, err):
    r = subprocess.run([python, "-c", CASE, str(n), str(frames), str(repeat), geometry, "1" if err else "0"],
                       capture_output=True, text=True, timeout=1200)
    if r.returncode:
        raise SystemExit(r.stderr)
    return json.loads(r.stdout.strip().splitlines()[-1])


def rigidity(geometry, n=192, d=8, pairs=8):
    import turb
    P = turb.preset("fig10")
    u = turb.layers(P, 1, (1.0, 0.0), 30.0, geometry=geometry)[0]["shift"][0]
    s = turb.Simulator(P, (n, n), blur="none", wind=(d / u, 0.0), frame_rate=30.0, layers=1, measure_error=False,
                       geometry=geometry)
    m, out = 2 * d + 8, []
    for t in range(1000, 1000 + pairs):
        a, b = s.field(t), s.field(t + 1)
        r = b[m:n - m, m + d:n - m + d] - a[m:n - m, m:n - m]
        out.append(np.sqrt(np.mean(r ** 2) / np.mean(a[m:n - m, m:n - m] ** 2)))
    return float(np.max(out)), bool(s.layers[0].get("rigid", False))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", help="another Python whose turb to time in the same run")
    ap.add_argument("--geometry", nargs="+", default=["paper", "spherical"])
    ap.add_argument("--baseline-geometry", nargs="+", default=["spherical"],
                    help='the baseline\'s geometries ("-": its default, for an install without the option)')
    a = ap.parse_args()
    import turb
    dev = turb.Context().device_name
    runs = [(f"this install, {g}", sys.executable, g, True) for g in a.geometry]
    if a.baseline:
        runs += [(f"baseline ({a.baseline}), {g}", a.baseline, g, False) for g in a.baseline_geometry]
    load = os.getloadavg()
    print(f"# Rigid frozen flow ({a.size}^2 RGB fig10, tilt only; device: {dev}; {os.cpu_count()} CPUs, "
          f"load average {load[0]:.1f} at the start)\n")
    print("| install, geometry | independent frame | frozen-flow frame | ratio (target <= 1.3x) | grids flow "
          "(independent) | alias rings | memory host/device flow (independent) | spatial error; temporal "
          "| layers [px/frame], rigid noises | alias phase pairs per layer | flow plan; temporal error |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    mb = 2.0 ** -20
    for name, python, g, err in runs:  # each row as soon as it is measured
        m = run(python, a.size, a.frames, a.repeat, g, err)
        errs = f"{m['err']:.2e}; {m['temporal']:.1e}" if err else "-"
        setup = f"{m['t_plan']:.0f} s; {m['t_temporal']:.0f} s" if err else f"{m['t_plan']:.0f} s; -"
        me = m["mem"]
        print(f"| {name} | {1e3 * m['ind']:.1f} ms | {1e3 * m['flow']:.1f} ms | {m['flow'] / m['ind']:.2f}x | "
              f"{m['grid'][0]}x{m['grid'][1]} + {m['coarse']}^2 ({m['grid_ind'][0]}x{m['grid_ind'][1]} + "
              f"{m['coarse_ind']}^2) | {m['rings']} | {me[0] * mb:.0f}/{me[1] * mb:.0f} MiB ({me[2] * mb:.0f}/"
              f"{me[3] * mb:.0f}) | {errs} | {m['shifts']}, {m['noises']} | {m.get('pairs', '-')} | {setup} |", flush=True)
    for g in a.geometry:
        r, rig = rigidity(g)
        print(f"\nRigidity, this install, {g}: one layer at 8 px/frame on 192^2, max residual over 8 consecutive "
              f"pairs {r:.4f} (target <= 0.02; rigid fine part: {rig})")
    print(f"\nLoad average at the end: {os.getloadavg()[0]:.1f} (a shared machine: only each row's ratio compares)")


if __name__ == "__main__":
    main()
