"""Patch-tile benchmark (docs/blur.md, "Convolution by patch tiles"): blur="random" at 1024^2 RGB
(or --size) by the direct sum against the FFT tiles (a tile per patch or per cell between 4 patch
centres, the cost model's choice), beside the tilt-only frame, all in
the same run. Scenes: fig10 and the long-focal scene (f = 1 m, f/8, 1 km, D/r0 3.07, f theta_D =
25 px), without wind (the pooled layout: the direct sum, the tiles do not apply) and with a
(0.5, 0) m/s wind at 30 frames/s (the patch layout).

Per row: frames/s of tilt only, of random blur by the direct sum and by the tiles (render(), field
+ warp + PSFs + convolution, read back), the ratios against tilt only, the PSF stage alone
(blur_psfs(t): phases, PSFs, read back) and the convolution's time = blur stage
(render(stages=("blur",))) - PSF stage, and the tiles' error max|tiles - direct| / max|direct|;
where the phases are made (blur_phases="auto": the device wherever the model allows), and the
memory: the plan's estimate info["memory_device"] and the process's resident growth over the
random simulator's life (on a CPU device its buffers are host memory).
Wall times, single frames after one warm-up (each direct frame takes tens of seconds on a 2-core
CPU). Asserts nothing.

Usage: python bench/bench_blur_tiles.py [--size 1024] [--scenes fig10,long_focal] [--repeat 1]
       [--no-direct]
"""

import argparse
import os
import platform
import time

import numpy as np

import turb


def long_focal():
    return turb.Params(cn2=1e-14, distance=1000.0, focal_length=1.0, f_number=8.0, wavelength=550e-9,
                       pixel_pitch=5e-6, height=4)


def rss_mib():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def timed(f, repeat):
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", default="1024")
    ap.add_argument("--scenes", default="fig10,long_focal")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--no-direct", action="store_true")
    ap.add_argument("--no-calm", action="store_true", help="skip the scenes without wind")
    a = ap.parse_args()
    ctx = turb.Context()
    w, h = (int(v) for v in a.size.split("x")) if "x" in a.size else (int(a.size), int(a.size))
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, device: {ctx.device_name}, "
          f"load {os.getloadavg()[0]:.1f}, {w}x{h} RGB")
    print("| scene | wind | layout, M, patches | tiles grid | tilt only [frames/s] | direct [frames/s] | ratio | "
          "tiles [frames/s] | ratio | PSF stage [ms] | convolution direct / tiles [ms] | max abs err / max | "
          "phases | memory: estimate / resident growth [MiB] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    img = np.random.default_rng(0).random((h, w, 3)).astype(np.float32)
    scenes = {"fig10": lambda: turb.preset("fig10"), "long_focal": long_focal}
    for name in a.scenes.split(","):
        p = scenes[name]()
        for wind in ([] if a.no_calm else [None]) + [(0.5, 0.0)]:
            kw = dict(context=ctx, seed=1, measure_error=False)
            if wind:
                kw.update(wind=wind, frame_rate=30.0)
            none = turb.Simulator(p, (h, w), blur="none", **kw)
            rss0 = rss_mib()
            til = turb.Simulator(p, (h, w), blur="random", blur_model="physical", blur_convolution="tiles", **kw)
            ri = til.blur_info["random"]
            none.render(img, 1000)
            t0 = timed(lambda: none.render(img, 3), max(3, a.repeat))
            til.render(img, 1000)
            tt = timed(lambda: til.render(img, 3), a.repeat)
            got = til.render(img, 3)
            tp = timed(lambda: til.blur_psfs(3), a.repeat)
            tbt = timed(lambda: til.render(img, 3, stages=("blur",)), a.repeat)
            grew = rss_mib() - rss0
            rep = til.plan_report()
            where = "device" if "phases on the device" in rep else "host"
            est = til.info["memory_device"] / 2**20
            td = tbd = err = float("nan")
            if not a.no_direct:
                d = turb.Simulator(p, (h, w), blur="random", blur_model="physical", blur_convolution="direct", **kw)
                t = time.perf_counter()
                want = d.render(img, 3)
                td = time.perf_counter() - t
                tbd = timed(lambda: d.render(img, 3, stages=("blur",)), 1)
                err = float(np.abs(got - want).max() / np.abs(want).max())
                d.close()
            t0b = timed(lambda: none.render(img, 3), max(3, a.repeat))
            tb = min(t0, t0b)
            conv = ("tiles, " + ("cells" if " cell tiles of " in rep else "patches")) if ri["convolution"] == "tiles" \
                else "direct (no tiles)"
            print(f"| {name} | {wind} | {ri['layout']}, {ri['support']}, {ri['patches'][0]}x{ri['patches'][1]} | "
                  f"{ri['tiles_grid'][0]}x{ri['tiles_grid'][1]} | {1 / tb:.2f} (again {1 / max(t0, t0b):.2f}) | "
                  f"{1 / td:.3f} | 1/{td / tb:.0f} | {1 / tt:.3f} ({conv}) | 1/{tt / tb:.0f} | {1e3 * tp:.0f} | "
                  f"{1e3 * (tbd - tp):.0f} / {1e3 * (tbt - tp):.0f} | {err:.2g} | {where} | {est:.0f} / {grew:.0f} |",
                  flush=True)
            none.close(), til.close()


if __name__ == "__main__":
    main()
