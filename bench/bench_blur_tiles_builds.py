"""The random blur's tile convolution of this install against another (e.g. the previous commit's
`pip install --target DIR`), in the same run: 1024^2 RGB, wind (0.5, 0) m/s at 30 frames/s,
blur_model="physical", the long-focal scene and fig10 (docs/blur.md, "Convolution by patch tiles").
Prints markdown; asserts nothing.

Each measurement is a new Python process: one warm-up frame, then --reps rounds of the blur stage
(render(stages=("blur",)): PSFs and convolution) and of the PSF stage alone (blur_psfs) of the same
frame; the convolution is the fastest blur stage less the fastest PSF stage (the least disturbed
by other load), and the median of the rounds' differences. The installs alternate, --repeat
rounds. The error column: max |frame - baseline's frame| / max |frame| of the same frame (both
compute the direct sum's operator; float32 rounding).

    python3 bench/bench_blur_tiles_builds.py --baseline DIR [--reps 7] [--repeat 2]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

CHILD = r"""
import json, sys, time
import numpy as np, turb
scene, reps, save = sys.argv[1], int(sys.argv[2]), sys.argv[3]
p = turb.preset("fig10") if scene == "fig10" else turb.Params(cn2=1e-14, distance=1000.0, focal_length=1.0,
    f_number=8.0, wavelength=550e-9, pixel_pitch=5e-6, height=4)
img = np.random.default_rng(0).random((1024, 1024, 3)).astype(np.float32)
ctx = turb.Context()
s = turb.Simulator(p, (1024, 1024), context=ctx, blur="random", blur_model="physical", seed=1, measure_error=False,
                   wind=(0.5, 0.0), frame_rate=30.0)
np.save(save, s.render(img, 3))
b, q = [], []
for _ in range(reps):
    t = time.perf_counter(); s.render(img, 3, stages=("blur",)); b.append(time.perf_counter() - t)
    t = time.perf_counter(); s.blur_psfs(3); q.append(time.perf_counter() - t)
print(json.dumps({"conv": min(b) - min(q), "conv_med": float(np.median(np.array(b) - np.array(q))),
                  "psf": min(q), "grid": s.blur_info["random"]["tiles_grid"], "device": ctx.device_name}))
"""


def run(pythonpath, scene, reps, save):
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    out = subprocess.run([sys.executable, "-c", CHILD, scene, str(reps), save], env=env, capture_output=True,
                         text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline", required=True, help="PYTHONPATH of the install to compare against")
    ap.add_argument("--scenes", default="long_focal,fig10")
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--repeat", type=int, default=2)
    a = ap.parse_args()
    tmp = tempfile.mkdtemp()
    print(f"# {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}; baseline {a.baseline}")
    print("| scene | tiles grid (this / baseline) | PSF stage [ms] | convolution, fastest [ms] | median [ms] | "
          "this / baseline | max abs err / max |")
    print("|---|---|---|---|---|---|---|")
    for scene in a.scenes.split(","):
        runs = {"this": [], "base": []}
        for _ in range(a.repeat):
            for who, path in (("base", a.baseline), ("this", None)):
                runs[who].append(run(path, scene, a.reps, os.path.join(tmp, who + ".npy")))
        new, old = np.load(os.path.join(tmp, "this.npy")), np.load(os.path.join(tmp, "base.npy"))
        err = float(np.abs(new - old).max() / np.abs(old).max())
        c = {w: min(r["conv"] for r in runs[w]) for w in runs}
        m = {w: float(np.median([r["conv_med"] for r in runs[w]])) for w in runs}
        g = {w: "x".join(map(str, runs[w][0]["grid"])) for w in runs}
        psf = min(r["psf"] for r in runs["this"])
        print(f"| {scene} | {g['this']} / {g['base']} | {1e3 * psf:.0f} | {1e3 * c['this']:.0f} / {1e3 * c['base']:.0f} | "
              f"{1e3 * m['this']:.0f} / {1e3 * m['base']:.0f} | {c['this'] / c['base']:.2f} (median "
              f"{m['this'] / m['base']:.2f}) | {err:.1e} |", flush=True)
    print(f"# device: {runs['this'][0]['device']}")


if __name__ == "__main__":
    main()
