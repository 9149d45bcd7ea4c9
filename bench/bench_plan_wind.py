"""Plan creation with and without wind, 1024^2, fig10 and the long-focal scene, this install
against another (e.g. the previous commit's `pip install --target DIR`), in the same run. Prints
markdown; asserts nothing.

Each measurement is a new Python process: a 64^2 plan of the same options first (kernels compiled
or read from PoCL's cache, FFT plans), then the timed 1024^2 plan (its grids are new, so the
context's fold cache does not hold its spectra). The installs alternate, --repeat rounds; each
cell is the fastest of its rounds (the least disturbed by other load) and the median.

    python3 bench/bench_plan_wind.py [--baseline DIR] [--size 1024] [--repeat 3]
"""
import argparse
import json
import os
import subprocess
import sys

CHILD = r"""
import json, sys, time, turb
scene, kind, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
p = turb.preset("fig10") if scene == "fig10" else turb.Params(cn2=1e-14, distance=1000.0, focal_length=1.0,
    f_number=8, wavelength=550e-9, pixel_pitch=5e-6, height=4)
kw = {"none": dict(blur="none"), "wind": dict(blur="none", wind=(0.5, 0.0), frame_rate=30.0),
      "wind_random": dict(blur="random", wind=(0.5, 0.0), frame_rate=30.0)}[kind]
ctx = turb.Context()
turb.Simulator(p, (64, 64), context=ctx, **kw).close()
t0 = time.perf_counter()
s = turb.Simulator(p, (n, n), context=ctx, **kw)
dt = time.perf_counter() - t0
print(json.dumps({"s": dt, "error": s.covariance_error, "file": turb.__file__, "device": ctx.device_name}))
"""


def run(pythonpath, scene, kind, n):
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    out = subprocess.run([sys.executable, "-c", CHILD, scene, kind, str(n)], env=env, capture_output=True, text=True,
                         check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=None, help="a directory holding another turb install (PYTHONPATH)")
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    installs = [("this", None)] + ([("baseline", a.baseline)] if a.baseline else [])
    rows = []
    device = None
    for scene in ("fig10", "long focal"):
        for kind in ("none", "wind", "wind_random"):
            t = {name: [] for name, _ in installs}
            err = {}
            for _ in range(a.repeat):
                for name, path in installs:
                    r = run(path, scene, kind, a.size)
                    t[name].append(r["s"])
                    err[name] = r["error"]
                    device = r["device"]
            cells = []
            for name, _ in installs:
                v = sorted(t[name])
                cells.append(f"{v[0]:.2f} / {v[len(v) // 2]:.2f} s")
            ratio = f"{min(t['this']) / min(t['baseline']):.2f}" if a.baseline else ""
            rows.append((scene, kind.replace("_", " + "), *cells, ratio,
                         " / ".join(f"{err[name]:.3g}" for name, _ in installs)))
    load = os.getloadavg()[0]
    print(f"# Plan creation with wind (bench/bench_plan_wind.py)\n\n{a.size}^2, tolerance 1e-3, the exact error "
          f"measured; device {device}; {os.cpu_count()} cores; load average {load:.1f} at the end; fastest / median "
          f"of {a.repeat} processes per cell, the installs alternating.\n")
    head = ["scene", "options"] + [f"{name} (fastest / median)" for name, _ in installs]
    head += ["this / baseline (fastest)", "covariance error"] if a.baseline else ["", "covariance error"]
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for r in rows:
        print("| " + " | ".join(r) + " |")


if __name__ == "__main__":
    main()
