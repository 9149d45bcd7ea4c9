"""Whole tilt-only frames of two libturb installs (e.g. main's and a branch's venv),
compared on a busy machine: one worker process per install, the workers taking
turns batch by batch, so that both see the same load. Prints per install the
median ms/frame of Simulator.frames() and Simulator.render() (1024^2 RGB fig10,
tolerance 1e-3, blur none), the ratio to the first install (of the medians, and
the median of the per-round ratios), the device, and whether both installs gave
the same bytes (render(7) and two streamed frames). Asserts nothing.

    python3 bench/bench_ab_installs.py /work/venv/main/bin/python /work/venv/speed/bin/python [--rounds 10] [--batch 5]
"""
import argparse
import os
import subprocess
import sys

import numpy as np

WORKER = r"""
import hashlib, os, sys, time
import numpy as np, turb
from turb.chart import test_chart
n = int(sys.argv[1])
img = test_chart(n, n)
if img.ndim == 2:
    img = np.repeat(img[..., None], 3, axis=2)
img = np.ascontiguousarray(img, np.float32)
sim = turb.Simulator(turb.preset("fig10"), (n, n), blur="none")
sim.render(img, 0)
for _ in sim.frames(img, 4, start=10):
    pass
h = hashlib.sha1(sim.render(img, 7).tobytes() + b"".join(f.tobytes() for _, f in sim.frames(img, 2, start=30)))
print(h.hexdigest(), sim.covariance_error, turb.__file__, "|", sim.context.device_name, flush=True)
for line in sys.stdin:
    mode, k = line.split()
    k = int(k)
    t0 = time.perf_counter()
    if mode == "frames":
        for _ in sim.frames(img, k, start=1000):
            pass
    else:
        for i in range(k):
            sim.render(img, 1000 + i)
    print((time.perf_counter() - t0) / k, flush=True)
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("pythons", nargs=2, help="the python executables of the two installs (baseline first)")
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--batch", type=int, default=5, help="frames per turn")
    ap.add_argument("--size", type=int, default=1024)
    a = ap.parse_args()
    ws, info = [], []
    for py in a.pythons:
        p = subprocess.Popen([py, "-c", WORKER, str(a.size)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             text=True, cwd="/")
        ws.append(p)
    for p in ws:
        head, dev = p.stdout.readline().rsplit("|", 1)
        digest, err, path = head.split()
        info.append((digest, float(err), path, dev.strip()))
    res = [{"frames": [], "render": []} for _ in ws]
    for r in range(a.rounds):
        for mode in ("frames", "render"):
            order = range(len(ws)) if r % 2 == 0 else reversed(range(len(ws)))
            for i in order:
                ws[i].stdin.write(f"{mode} {a.batch}\n")
                ws[i].stdin.flush()
                res[i][mode].append(float(ws[i].stdout.readline()))
    for p in ws:
        p.stdin.close()
        p.wait()
    print(f"Device: {info[0][3]}; {os.cpu_count()} CPUs; {a.size}^2 RGB fig10, tolerance 1e-3, blur none; "
          f"{a.rounds} rounds of {a.batch} frames per install and mode, the installs in turn; load average "
          f"{os.getloadavg()[0]:.1f} at the end.\n")
    print("| install | mode | median ms/frame | / baseline (medians) | / baseline (per-round median) | cov. error |")
    print("|---|---|---|---|---|---|")
    for mode in ("frames", "render"):
        base = np.array(res[0][mode])
        for i, py in enumerate(a.pythons):
            t = np.array(res[i][mode])
            print(f"| {info[i][2]} | {mode} | {1e3 * np.median(t):.2f} | {np.median(t) / np.median(base):.3f} | "
                  f"{np.median(t / base):.3f} | {info[i][1]:.2e} |")
    print(f"\nsame bytes (render(7) and two streamed frames): {'yes' if info[0][0] == info[1][0] else 'NO'}")


if __name__ == "__main__":
    main()
