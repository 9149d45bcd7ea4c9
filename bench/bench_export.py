"""Throughput of `turb dataset export` against the dataset writer in the same run.

A dataset of the chart (Cn^2 loguniform over fig10, outputs clean, distorted, tilt, blur,
zip EXR, tar shards) is generated in this process (`workers=0`, the plain loop: the
writer's fastest path on one device), then exported to each layout. Rows:

  writer            turb.dataset.generate: render + encode + write, samples/s
  read only         iterating turb.dataset.open (tar read, sha256, EXR decode): the floor
                    of any exporter, which must decode every member
  tmt / datum / pairs
                    turb.dataset.export, frames/s (a frame = one sample's outputs)

"vs writer" is frames/s / the writer's samples/s. "error" is what the export reached,
read back as the training codes read it: the largest |code value - round(clip(v,0,1)*255)|
over every frame and output (0 = exact; for tmt with crf > 0 also the mean PSNR).

The read-only and export rows are the best of --repeat runs (the machine is shared); the
writer runs once (it dominates the time).

Usage: python bench/bench_export.py [--quick] [--size 256] [--samples 16] [--fps 4] [--crf 18] [--repeat 2]
"""

import argparse
import json
import math
import os
import platform
import shutil
import tempfile
import time

import numpy as np

import turb
import turb.dataset as td

OUTS = {"tmt": {"gt": "clean", "turb": "distorted", "blur": "blur"},
        "datum": {"gt": "clean", "turb": "distorted", "tilt": "tilt", "blur": "blur"},
        "pairs": {"clean": "clean", "distorted": "distorted", "tilt": "tilt", "blur": "blur"}}


def config(size, samples, fps):
    return {"images": ["chart"], "size": [size, size], "samples": samples, "frames_per_scene": fps, "seed": 21,
            "samples_per_shard": fps, "scene": {"preset": "fig10", "cn2": {"loguniform": [2e-15, 8e-15]}},
            "outputs": ["clean", "distorted", "tilt", "blur"], "simulator_options": {"blur": "mean"}}


def codes(v):
    return np.rint(np.clip(v, 0, 1) * 255).astype(np.int16)


def read_back(layout, out, src):
    """(largest code-value error, mean PSNR in dB) of an export against the dataset's floats."""
    worst, psnr = 0, []
    if layout == "pairs":
        from PIL import Image
        for k, s in src.items():
            for sub, o in OUTS[layout].items():
                a = np.asarray(Image.open(os.path.join(out, sub, k + ".png"))).astype(np.int16)
                worst = max(worst, int(np.abs(a - codes(s[o])).max()))
    elif layout == "datum":
        import lmdb
        info = json.load(open(os.path.join(out, "train_info.json")))
        for sub, o in OUTS[layout].items():
            env = lmdb.open(os.path.join(out, f"train_{sub}"), readonly=True, lock=False)
            with env.begin() as txn:
                for v in (x for x in info.values() if type(x) is dict):
                    for fi, idx in enumerate(v["samples"]):
                        b = np.frombuffer(txn.get(f"{v['video_name']}_{fi:05d}".encode()), np.uint8)
                        a = b.reshape(v["h"], v["w"], 3)[:, :, ::-1].astype(np.int16)
                        worst = max(worst, int(np.abs(a - codes(src[f"{idx:09d}"][o])).max()))
            env.close()
    else:
        import av
        for sub, o in OUTS[layout].items():
            for name in sorted(os.listdir(os.path.join(out, sub))):
                meta = json.load(open(os.path.join(out, "meta", name[:-4] + ".json")))
                with av.open(os.path.join(out, sub, name)) as c:
                    for f, idx in zip(c.decode(video=0), meta["samples"]):
                        a = f.to_ndarray(format="rgb24").astype(np.int16)
                        e = a - codes(src[f"{idx:09d}"][o])
                        worst = max(worst, int(np.abs(e).max()))
                        mse = float(np.mean(e.astype(np.float64) ** 2))
                        psnr.append(10 * math.log10(255 ** 2 / mse) if mse > 0 else float("inf"))
    return worst, (float(np.mean(psnr)) if psnr else None)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="128^2, 8 samples")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--fps", type=int, default=4, help="frames_per_scene (a TMT/DATUM video per scene)")
    ap.add_argument("--crf", type=int, default=None, help="tmt h264 crf (default 18)")
    ap.add_argument("--repeat", type=int, default=2, help="best of this many read/export runs")
    a = ap.parse_args()
    if a.quick:
        a.size, a.samples = 128, 8
    dev = turb.Context().device_name
    print(f"# bench_export: {a.size}^2, {a.samples} samples, {a.fps} frames/scene, 4 outputs (zip EXR)")
    print(f"# machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs; device: {dev}\n")
    root = tempfile.mkdtemp(prefix="bench-export-")
    try:
        ds = os.path.join(root, "ds")
        td.generate(config(a.size, 1, 1), os.path.join(root, "warm"), workers=0, progress=False)
        t = time.perf_counter()
        td.generate(config(a.size, a.samples, a.fps), ds, workers=0, progress=False)
        t_w = time.perf_counter() - t
        w_rate = a.samples / t_w
        src = {s["meta"]["key"]: s for s in td.open(ds)}  # the reference of the error column
        print("| run | frames | seconds | frames/s | vs writer | error (code values) |")
        print("|---|---|---|---|---|---|")
        print(f"| writer (generate, plain loop) | {a.samples} | {t_w:.2f} | {w_rate:.2f} | 1.00 | (float32 EXR) |")
        for layout in ("tmt", "datum", "pairs"):
            kw = {"crf": a.crf} if layout == "tmt" else {}
            dt = math.inf
            for r in range(a.repeat):
                out = os.path.join(root, f"{layout}{r}")
                t = time.perf_counter()
                res = td.export(ds, out, layout, **kw)
                dt = min(dt, time.perf_counter() - t)
            worst, psnr = read_back(layout, out, src)
            err = f"max {worst}" + (f", PSNR {psnr:.1f} dB" if psnr is not None else "")
            name = layout + (f" (h264 crf {18 if a.crf is None else a.crf})" if layout == "tmt" else "")
            print(f"| {name} | {res['frames']} | {dt:.2f} | {res['frames'] / dt:.2f} | "
                  f"{res['frames'] / dt / w_rate:.2f} | {err} |")
        # last: right after the writer, PoCL's worker threads still held the cores for a while
        t_r = math.inf
        for _ in range(a.repeat):
            t = time.perf_counter()
            n = sum(1 for _ in td.open(ds))
            t_r = min(t_r, time.perf_counter() - t)
        print(f"| read only (turb.dataset.open) | {n} | {t_r:.2f} | {n / t_r:.2f} | {n / t_r / w_rate:.2f} | |")
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
