"""Throughput of `turb dataset`: samples/s in a plain loop (no Dask) and on a
dask.distributed LocalCluster of 1 and 2 worker processes, per image size; the
per-sample breakdown (plan, frame, encode, write); the scaling efficiency; the Dask
overhead against the plain loop; and the measurement behind the plan-keying choice
(what a plan costs with and without the error measurement, and whether rescaling one
plan's field by sigma would give the same bits as a direct render). Prints markdown;
asserts nothing.

Every dataset here is the chart, 3 outputs as EXR (zip), tar shards of one scene each,
Cn^2 loguniform [1e-15, 1e-13] and distance uniform [1000, 3000] m over fig10 (so every
scene needs its own plan: the worst case for plan reuse), frames_per_scene frames per
scene. Each run is warm: the worker processes (or this process, for the plain loop)
have rendered one sample of the size before the clock starts; the cluster start-up is
reported on its own row. The "what a user runs" table times generate(workers=1) with its
own LocalCluster, start-up and warm-up included and separately.

Columns:
  samples/s        samples / wall time of generate() (render, encode, write, manifest)
  vs plain         samples/s / samples/s of the plain loop in the same run (zip EXR; the
                   "EXR uncompressed" row is the plain loop with "compression": "none")
  plan, frame, encode, write
                   seconds per sample summed over the workers' shards (plan creation,
                   field + warp, EXR/npy encoding) and the client's shard writes
  efficiency       (samples/s with 2 workers) / (2 x samples/s with 1 worker)
  error reached    the largest realised covariance error in the manifest (units of sigma^2)

Usage: python bench/bench_dataset.py [--quick] [--sizes 256,1024] [--samples 32] [--fps 4] [--repeat 3]
       python bench/bench_dataset.py --clips [--quick] [--sizes 256] [--clips-n 4] [--frames 16]

--clips: clip samples (docs/dataset.md, "Clips"): one fig10 scene with wind 1 m/s at 30
frames/s, outputs clean, distorted and field as zip-EXR, one shard per 2 clips; clip
samples/s and frames/s of generate() in a plain loop and on 1 and 2 LocalCluster workers,
against the fastest sensible baseline in the same run: a plain loop over
Simulator.frames (the simulator's video stream) of the same frames with the same encodes
and the same tar writes, and, for the video rate itself, Simulator.frames with no encode
or write.
"""

import argparse
import logging
import os
import shutil
import tempfile
import time

import numpy as np

import turb
import turb.dataset as td
from turb.dataset.worker import _state


def config(size, samples, fps, seed=11):
    return {"images": ["chart"], "size": [size, size], "samples": samples, "frames_per_scene": fps,
            "seed": seed, "samples_per_shard": fps,
            "scene": {"preset": "fig10", "cn2": {"loguniform": [1e-15, 1e-13]},
                      "distance": {"uniform": [1000, 3000]}},
            "outputs": ["clean", "distorted", "field"], "format": "exr"}


def warm(size):
    """Render one sample of `size` in this process (compiles the device programs)."""
    td.render_shard(td.validate_config(config(size, 1, 1, seed=999)), 0)
    return os.getpid()


def cold_caches():
    """Empty this process's plan and error caches (the kernels stay compiled)."""
    st = _state()
    st["plans"].clear()
    st["errors"].clear()


def run(cfg, client, workers, cold=True):
    """One generate() into a temporary folder: (wall s, result, worst covariance error). With
    `cold`, the plan caches are emptied first, wherever the run's workers are."""
    if cold and client is None:
        cold_caches()
    elif cold:
        client.run(cold_caches)
    d = tempfile.mkdtemp(prefix="turb-bench-ds-")
    try:
        t0 = time.perf_counter()
        res = td.generate(cfg, d, client=client, workers=workers, progress=False)
        wall = time.perf_counter() - t0
        err = max(r["covariance_error"] for r in td.open(d).manifest)
    finally:
        shutil.rmtree(d, ignore_errors=True)
    return wall, res, err


def _blob(n):
    return {"members": [("x", bytes(n))]}


def task_overhead(client, nbytes, reps=5):
    """Median round trip of a task that returns nbytes (a shard's encoded outputs): what
    Dask adds per shard on top of the work, measured without the work."""
    ts = []
    for i in range(reps):
        t = time.perf_counter()
        client.submit(_blob, nbytes, pure=False).result()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def plan_keying(size, ctx, reps=3):
    """Plan cost with / without the error measurement, frame cost, and the bits of a
    sigma-rescaled field against a direct one (same f theta_D, rho, size)."""
    p = turb.preset("fig10")
    t_meas, t_nomeas = [], []
    for i in range(reps):
        q = p.replace(cn2=p.cn2 * (1.1 + i))
        t = time.perf_counter()
        turb.Simulator(q, (size, size), context=ctx).close()
        t_meas.append(time.perf_counter() - t)
        t = time.perf_counter()
        turb.Simulator(q, (size, size), context=ctx, measure_error=False).close()
        t_nomeas.append(time.perf_counter() - t)
    a = turb.Simulator(p, (size, size), seed=5, context=ctx)
    b = turb.Simulator(p.replace(cn2=p.cn2 * 2.7), (size, size), seed=5, context=ctx)
    t = time.perf_counter()
    fb = b.field(3)
    t_field = time.perf_counter() - t
    fa = a.field(3)
    scaled = (fa.astype(np.float64) * (b.sigma_px / a.sigma_px)).astype(np.float32)
    differ = float(np.mean(scaled != fb))
    maxdiff = float(np.max(np.abs(scaled - fb)) / np.max(np.abs(fb)))
    return (float(np.median(t_meas)), float(np.median(t_nomeas)), t_field, differ, maxdiff,
            a.covariance_error == b.covariance_error)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="few samples (about a minute on 2 cores)")
    ap.add_argument("--sizes", default="256,1024")
    ap.add_argument("--samples", type=int, default=None, help="samples per run (default 32; quick 8, 4 at 1024)")
    ap.add_argument("--fps", type=int, default=None, help="frames per scene (default 4; quick 4, 2 at 1024)")
    ap.add_argument("--repeat", type=int, default=None,
                    help="runs of each row, interleaved; the fastest is kept (default 3; quick 1)")
    args = ap.parse_args()
    from distributed import Client, LocalCluster
    logging.getLogger("distributed").setLevel(logging.ERROR)

    ctx = turb.Context()
    print(f"# turb dataset throughput\n\ndevice: {ctx.device_name}; host: {os.cpu_count()} CPU cores; "
          f"dask {__import__('dask').__version__}, distributed {__import__('distributed').__version__}\n")
    sizes = [int(s) for s in args.sizes.split(",")]
    rows, keying, overhead, cold = [], [], [], []
    clusters = {}
    try:
        for n in (1, 2):
            t = time.perf_counter()
            cl = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                              silence_logs=logging.ERROR)
            c = Client(cl)
            c.wait_for_workers(n)
            clusters[n] = (cl, c, time.perf_counter() - t)
        for size in sizes:
            big = size >= 1024
            samples = args.samples or ((4 if big else 8) if args.quick else 32)
            fps = args.fps or ((2 if big else 4) if args.quick else 4)
            cfg = config(size, samples, fps)
            warm(size)
            for n in (1, 2):
                clusters[n][1].run(warm, size)
            res = {}
            for _ in range(args.repeat or (1 if args.quick else 3)):  # interleaved: load drifts
                for name, c, w, cf in (("plain", None, 0, cfg), (1, clusters[1][1], None, cfg),
                                       (2, clusters[2][1], None, cfg),
                                       ("plain-none", None, 0, dict(cfg, compression="none")),
                                       ("own1", None, 1, cfg)):
                    r = run(cf, c, w)
                    if name not in res or r[0] < res[name][0]:
                        res[name] = r
            base = samples / res["plain"][0]
            wall, r, _ = res["own1"]
            cold.append((size, samples, wall, r["timing"]["startup"], base))
            for name in ("plain", "plain-none", 1, 2):
                wall, r, err = res[name]
                t = r["timing"]
                rows.append((size, samples, fps, name, samples / wall, samples / wall / base,
                             t["plan"] / samples, t["frame"] / samples, t["encode"] / samples,
                             t["write"] / samples, err, wall))
            eff = (samples / res[2][0]) / (2 * samples / res[1][0])
            rows.append((size, "efficiency", eff))
            shard_bytes = int(res["plain"][1]["bytes"] / res["plain"][1]["shards"])
            overhead.append((size, shard_bytes, task_overhead(clusters[1][1], shard_bytes),
                             res["plain"][0] / res["plain"][1]["shards"]))
            keying.append((size,) + plan_keying(size, ctx))
    finally:
        for cl, c, _ in clusters.values():
            c.close()
            cl.close()

    print("| size | samples | frames/scene | run | samples/s | vs plain | plan s/sample | frame s/sample "
          "| encode s/sample | write s/sample | error reached | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if r[1] == "efficiency":
            print(f"| {r[0]}² | | | scaling efficiency 2 workers / (2 x 1 worker) | **{r[2]:.2f}** | | | | | | | |")
            continue
        size, samples, fps, name, rate, rel, pl, fr, en, wr, err, wall = r
        label = {"plain": "plain loop (no Dask)", "plain-none": "plain loop, EXR uncompressed"}.get(
            name) or f"LocalCluster, {name} worker{'s' * (name > 1)}"
        print(f"| {size}² | {samples} | {fps} | {label} | {rate:.2f} | {rel:.2f} | {pl:.3f} | {fr:.3f} | "
              f"{en:.3f} | {wr:.3f} | {err:.2g} | {wall:.1f} |")
    print()
    for n, (_, _, t) in clusters.items():
        print(f"- LocalCluster start-up, {n} worker{'s' * (n > 1)}: {t:.1f} s (not in the rows above)")
    print("\n## What a user runs: generate(workers=1), its own LocalCluster started inside\n")
    print("generate() starts the cluster and warms every worker (context, programs) before the first "
          "shard; the start-up is reported in timing['startup']. Ratios against the plain loop above.\n")
    print("| size | samples | wall s | start-up s | vs plain, wall | vs plain, without start-up |")
    print("|---|---|---|---|---|---|")
    for size, samples, wall, up, base in cold:
        print(f"| {size}² | {samples} | {wall:.1f} | {up:.1f} | {samples / wall / base:.2f} | "
              f"{samples / (wall - up) / base:.2f} |")
    print("\n## Dask's own cost per shard task\n")
    print("| size | shard bytes | task round trip returning them (1 worker) s | plain-loop time per shard s | ratio |")
    print("|---|---|---|---|---|")
    for size, nb, t, per in overhead:
        print(f"| {size}² | {nb / 2**20:.1f} MiB | {t:.3f} | {per:.2f} | {t / per:.3f} |")
    print("\n## Plan keying: what a plan costs, and would rescaling sigma pay?\n")
    print("| size | plan, error measured s | plan, no measurement s | one field s | rescaled field: values "
          "differing from direct | max rel. difference | error equal across Cn² |")
    print("|---|---|---|---|---|---|---|")
    for size, tm, tn, tf, differ, maxd, same in keying:
        print(f"| {size}² | {tm:.3f} | {tn:.3f} | {tf:.4f} | {differ:.1%} | {maxd:.1e} | {same} |")
    print("\nA plan keyed by (f theta_D, rho, size) with the field rescaled by sigma would cost one "
          "multiply per frame instead of a plan per Cn² draw, but its bits differ from a direct "
          "render (column 5), so the engine does not rescale; it keys the measured error by "
          "geometry instead and skips the measurement for Cn²-only draws (columns 2 vs 3).")


def clip_config(size, clips, frames):
    return {"images": ["chart"], "size": [size, size], "samples": clips, "frames_per_scene": clips,
            "seed": 13, "samples_per_shard": 2, "scene": {"preset": "fig10"},
            "outputs": ["clean", "distorted", "field"], "format": "exr",
            "clip": {"frames": frames, "fps": 30, "wind": [1.0, 0.0]}}


def warm_clip(size):
    """One clip of `size` in this process, so the plan is cached and the programs compiled."""
    cfg = td.validate_config(clip_config(size, 1, 2))
    td.render_shard(cfg, 0)
    return os.getpid()


def plain_clips(cfg, sim):
    """The baseline: the same frames through Simulator.frames with the same EXR encodes and
    the same tar shards (no manifest, no checksums, no Dask). Returns seconds."""
    from turb.chart import test_chart
    from turb.dataset.shards import _write_shard
    from turb.dataset.worker import _encode
    h, w = cfg["size"]
    n = cfg["clip"]["frames"]
    clean = test_chart(max(h, 64), max(w, 64))
    d = tempfile.mkdtemp(prefix="turb-bench-clip-")
    try:
        t0 = time.perf_counter()
        for j in range(-(-cfg["samples"] // cfg["samples_per_shard"])):
            members = []
            for k in range(j * cfg["samples_per_shard"], min(cfg["samples"], (j + 1) * cfg["samples_per_shard"])):
                key = f"{k:09d}"
                members.append((f"{key}.clean.exr", _encode(clean, "exr", "clean")))
                for t, frame in sim.frames(clean, n, start=n * k):
                    f = t - n * k
                    members.append((f"{key}.distorted.{f:05d}.exr", _encode(frame, "exr", "distorted")))
                    members.append((f"{key}.field.{f:05d}.exr", _encode(sim.field(t), "exr", "field")))
            _write_shard(os.path.join(d, f"shard-{j:06d}.tar"), members, "tar")
        return time.perf_counter() - t0
    finally:
        shutil.rmtree(d, ignore_errors=True)


def video_rate(cfg, sim):
    from turb.chart import test_chart
    h, w = cfg["size"]
    n = cfg["clip"]["frames"]
    clean = test_chart(max(h, 64), max(w, 64))
    t0 = time.perf_counter()
    for k in range(cfg["samples"]):
        for _ in sim.frames(clean, n, start=n * k):
            pass
    return time.perf_counter() - t0


def clips_main(args):
    from distributed import Client, LocalCluster
    logging.getLogger("distributed").setLevel(logging.ERROR)
    ctx = turb.Context()
    print(f"# turb dataset clip throughput\n\ndevice: {ctx.device_name}; host: {os.cpu_count()} CPU cores; "
          f"load average {os.getloadavg()[0]:.1f}; dask {__import__('dask').__version__}\n")
    sizes = [int(s) for s in (args.sizes if args.sizes != "256,1024" else "256").split(",")]
    nclips = args.clips_n or 4
    frames = args.frames or (8 if args.quick else 16)
    clusters = {}
    rows = []
    try:
        for n in (1, 2):
            cl = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                              silence_logs=logging.ERROR)
            c = Client(cl)
            c.wait_for_workers(n)
            clusters[n] = (cl, c)
        for size in sizes:
            cfg = td.validate_config(clip_config(size, nclips, frames))
            warm_clip(size)
            for n in (1, 2):
                clusters[n][1].run(warm_clip, size)
            from turb.dataset.sampling import scene_of
            from turb.dataset.worker import _plan
            inputs, opts = scene_of(cfg, 0)
            sim = _plan(inputs, cfg, opts)[0]  # the cached plan generate() uses: no plan in the timings
            best = {}
            for _ in range(args.repeat or (1 if args.quick else 3)):  # interleaved: load drifts
                for name in ("video", "baseline", "plain", 1, 2):
                    if name == "video":
                        t, err = video_rate(cfg, sim), sim.covariance_error
                    elif name == "baseline":
                        t, err = plain_clips(cfg, sim), sim.covariance_error
                    else:
                        c = None if name == "plain" else clusters[name][1]
                        t, _, err = run(cfg, c, 0 if name == "plain" else None, cold=False)
                    if name not in best or t < best[name][0]:
                        best[name] = (t, err)
            base = nclips / best["baseline"][0]
            for name in ("video", "baseline", "plain", 1, 2):
                t, err = best[name]
                rows.append((size, name, nclips / t, nclips * frames / t, nclips / t / base, err, t))
            rows.append((size, "efficiency", (nclips / best[2][0]) / (2 * nclips / best[1][0])))
    finally:
        for cl, c in clusters.values():
            c.close()
            cl.close()
    print(f"{nclips} clips of {frames} frames per row, fig10, wind 1 m/s, 30 frames/s, "
          f"clean + distorted + field as zip-EXR; the fastest of the repeats\n")
    print("| size | run | clips/s | frames/s | vs baseline | error reached | wall s |")
    print("|---|---|---|---|---|---|---|")
    labels = {"video": "Simulator.frames alone (video rate, no encode, no write)",
              "baseline": "baseline: Simulator.frames + the same encodes and tar writes",
              "plain": "turb dataset, plain loop (workers=0)"}
    for r in rows:
        if r[1] == "efficiency":
            print(f"| {r[0]}² | scaling efficiency 2 workers / (2 x 1 worker) | **{r[2]:.2f}** | | | | |")
            continue
        size, name, cps, fps, rel, err, t = r
        label = labels.get(name) or f"turb dataset, LocalCluster {name} worker{'s' * (name > 1)}"
        print(f"| {size}² | {label} | {cps:.3f} | {fps:.1f} | {rel:.2f} | {err:.2g} | {t:.1f} |")


if __name__ == "__main__":
    import sys
    if "--clips" in sys.argv:
        ap = argparse.ArgumentParser(description="clip throughput of turb dataset")
        ap.add_argument("--clips", action="store_true")
        ap.add_argument("--quick", action="store_true")
        ap.add_argument("--sizes", default="256,1024")
        ap.add_argument("--clips-n", type=int, default=None, help="clips per run (default 4)")
        ap.add_argument("--frames", type=int, default=None, help="frames per clip (default 16; quick 8)")
        ap.add_argument("--repeat", type=int, default=None)
        clips_main(ap.parse_args())
    else:
        main()
