"""Plan creation under the default spherical geometry against the paper geometry, in the
same run (docs/geometry.md, "Plan creation"). Prints markdown; asserts nothing.

  cold    a new Python process with an empty POCL_CACHE_DIR: the first Simulator of the
          scene (kernels compiled, FFT plans made, correlation table and model built)
  cached  a second Simulator of the same scene and size in that process and context
          (programs, FFT plans and the context's scene cache reused)
  ratio   spherical / paper, same row
  error   the plan's exactly measured covariance error (units of sigma^2)

  --repeat R  R processes per geometry, alternating paper and spherical; each column
          is the fastest of the R (the least disturbed by other load on the machine)

Usage: python bench/bench_geometry_plan.py [--size 512] [--presets fig10,fig12] [--repeat 1]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

CHILD = r"""
import json, sys, time, turb
name, n, g = sys.argv[1], int(sys.argv[2]), sys.argv[3]
ctx = turb.Context()
out = {"device": ctx.device_name}
for key in ("cold", "cached"):
    t0 = time.perf_counter()
    s = turb.Simulator(turb.preset(name), (n, n), geometry=g, context=ctx)
    out[key] = time.perf_counter() - t0
    out["error"], out["aliases"] = s.covariance_error, s.info["alias_terms"]
    s.close()
print(json.dumps(out))
"""


def one(name, n, g):
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, POCL_CACHE_DIR=d)
        r = subprocess.run([sys.executable, "-c", CHILD, name, str(n), g], env=env, capture_output=True,
                           text=True, timeout=1800)
    if r.returncode:
        raise RuntimeError(r.stderr)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--presets", default="fig10,fig12")
    ap.add_argument("--repeat", type=int, default=1)
    a = ap.parse_args()
    rows = []
    for name in a.presets.split(","):
        runs = {"paper": [], "spherical": []}
        for _ in range(max(1, a.repeat)):
            for g in runs:
                runs[g].append(one(name, a.size, g))
        best = {g: dict(r[0], cold=min(x["cold"] for x in r), cached=min(x["cached"] for x in r))
                for g, r in runs.items()}
        rows.append((name, best["paper"], best["spherical"]))
    print(f"device: {rows[0][1]['device']}; {a.size}^2, tolerance 1e-3, fastest of {max(1, a.repeat)}; "
          f"load average {os.getloadavg()[0]:.2f}\n")
    print("| preset | paper cold / cached [s] | spherical cold / cached [s] | ratio cold / cached "
          "| alias terms paper / spherical | error paper / spherical |")
    print("|---|---|---|---|---|---|")
    for name, p, s in rows:
        print(f"| {name} | {p['cold']:.2f} / {p['cached']:.2f} | {s['cold']:.2f} / {s['cached']:.2f} "
              f"| {s['cold'] / p['cold']:.2f} / {s['cached'] / p['cached']:.2f} | {p['aliases']} / {s['aliases']} "
              f"| {p['error']:.2e} / {s['error']:.2e} |")


if __name__ == "__main__":
    main()
