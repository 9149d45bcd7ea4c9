"""Warp benchmark: time per frame of turb.warp against the numpy splat and the
device copy floor, next to each method's error against the griddata rendering
of Eq. 40. Prints tables; asserts nothing.

Per size and channel count, on a fig10 distortion field (turb.Simulator; a
synthetic field of the same amplitude and roughness if the package has none):
  - turb.warp end to end: host arrays in and out (validation, upload, kernels,
    read back), scatter and gather;
  - the kernels alone: kernels/warp.cl run through pyopencl on the same device
    with the enqueue sequence of libturb/src/warp.c (what a plan pays per frame
    when the field is already on the device);
  - the floors: clEnqueueCopyBuffer of the image's bytes on the device, and the
    host <-> device transfers turb.warp needs (write image and field, read out);
  - numpy: the Eq. 40 scatter of tests/reference (np.add.at splat, 4 taps x
    (C + 1) sums, and its hole filling), single-threaded; its output is also the
    reference the error columns compare turb.warp with.
Errors at 256^2: a smooth test image warped by (a) a smooth invertible field
(|e| <= 4 px), where griddata (Delaunay linear interpolation of the scattered
samples) is Eq. 40 rendered exactly, and (b) the fig10 field, which folds the
image at ~10 % of the pixels, where "exact" is ambiguous (griddata then mixes
the sheets of the fold): max and rms over the interior, image range 2.6.

Usage: python bench/bench_warp.py [--sizes 512,1024] [--repeat 10] [--numpy-repeat 1]
"""

import argparse
import os
import platform
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..")
sys.path.insert(0, os.path.join(ROOT, "tests"))

import turb  # noqa: E402
from reference import warp_reference as ref  # noqa: E402


def median_time(fn, repeat):
    fn()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def synthetic_field(n, sigma=3.36, f_theta=2.0, rho=30.0, seed=0):
    """Curl-free Gaussian field with a 1/k spectrum cut at 1/(f_theta rho) and
    rolled off at 1/f_theta: the amplitude and roughness of fig10's."""
    m = 2 * n
    k1 = np.fft.fftfreq(m) * 2 * np.pi
    kx, ky = np.meshgrid(k1, k1)
    k = np.hypot(kx, ky)
    k[0, 0] = 1.0
    s = np.exp(-(k * f_theta) ** 2 / 2) / np.sqrt(k ** 2 + (1 / (f_theta * rho)) ** 2)
    s[0, 0] = 0.0
    rng = np.random.default_rng(seed)
    a = np.sqrt(s) * (rng.standard_normal((m, m)) + 1j * rng.standard_normal((m, m)))
    f = np.stack([np.fft.ifft2(a * kx / k).real[:n, :n], np.fft.ifft2(a * ky / k).real[:n, :n]], axis=-1)
    return (f * (sigma / f.std())).astype(np.float32)


def fig10_field(n, ctx):
    try:
        sim = turb.Simulator(turb.preset("fig10"), (n, n), context=ctx, measure_error=False)
        return sim.field(0), "fig10 (turb.Simulator, exact)"
    except (AttributeError, TypeError, turb.TurbError):
        return synthetic_field(n), "synthetic (1/k spectrum, sigma 3.36 px)"


def smooth_image(n, channels):
    y, x = np.mgrid[0:n, 0:n].astype(np.float64)
    planes = [np.sin(x / 9.0 + c) * np.cos(y / 13.0 - 0.5 * c) + 0.3 * np.sin((x + 2 * y) / 7.0 + c)
              for c in range(channels)]
    return np.stack(planes, axis=-1).astype(np.float32)


class DeviceWarp:
    """kernels/warp.cl through pyopencl, mirroring turb__warp_create/enqueue."""

    CELL, SEG = 4, 8

    def __init__(self, cl, n, channels, turb_ctx, tile=16):
        self.cl = cl
        self.ctx, self.q = turb_ctx.to_pyopencl()  # the device and queue turb.warp uses
        with open(os.path.join(ROOT, "kernels", "warp.cl")) as fh:
            src = fh.read()
        opts = f"-cl-std=CL1.2 -cl-denorms-are-zero -DTURB_WARP_C={channels} -DTURB_WARP_TILE={tile}"
        prg = cl.Program(self.ctx, src).build(options=opts)
        self.k = {name: cl.Kernel(prg, name) for name in ("warp_cells", "warp_reduce", "warp_scatter", "warp_gather")}
        self.n, self.c, self.tile = n, channels, tile
        self.nc = -(-n // self.CELL)
        self.levels, off, nx = [], 0, self.nc
        while True:
            self.levels.append((nx, off))
            off += nx * nx
            if nx == 1:
                break
            nx = (nx + 1) // 2
        mf = cl.mem_flags
        self.erange = cl.Buffer(self.ctx, mf.READ_WRITE, self.nc * self.nc * 16)
        self.tree = cl.Buffer(self.ctx, mf.READ_WRITE, off * 16)
        self.counts = cl.Buffer(self.ctx, mf.READ_WRITE, 8)
        self.img = cl.Buffer(self.ctx, mf.READ_WRITE, n * n * channels * 4)
        self.out = cl.Buffer(self.ctx, mf.READ_WRITE, n * n * channels * 4)
        self.field = cl.Buffer(self.ctx, mf.READ_WRITE, n * n * 8)

    def upload(self, img, field):
        self.cl.enqueue_copy(self.q, self.img, np.ascontiguousarray(img, np.float32))
        self.cl.enqueue_copy(self.q, self.field, np.ascontiguousarray(field, np.float32))
        self.q.finish()

    def scatter(self):
        i32, n, nc, q = np.int32, self.n, self.nc, self.q
        self.cl.enqueue_fill_buffer(q, self.counts, np.int32(0), 0, 8)
        self.k["warp_cells"](q, (nc, nc), None, i32(n), i32(n), i32(nc), i32(nc), self.field, self.erange,
                             self.tree, self.counts)
        for (nxs, so), (nxd, do) in zip(self.levels, self.levels[1:]):
            self.k["warp_reduce"](q, (nxd, nxd), None, i32(nxs), i32(nxs), i32(nxd), i32(nxd), i32(so), i32(do),
                                  self.tree)
        self.k["warp_scatter"](q, (-(-n // self.SEG), -(-n // self.tile) * self.tile), (1, self.tile), i32(n), i32(n),
                               i32(nc), i32(nc), i32(len(self.levels)), self.img, self.field, self.erange,
                               self.tree, self.out, self.counts)
        q.finish()

    def gather(self):
        n = self.n
        self.k["warp_gather"](self.q, (n, n), None, np.int32(n), np.int32(n), self.img, self.field, self.out)
        self.q.finish()

    def copy(self):
        self.cl.enqueue_copy(self.q, self.out, self.img)
        self.q.finish()

    def transfers(self, img, field, out):
        self.cl.enqueue_copy(self.q, self.img, img)
        self.cl.enqueue_copy(self.q, self.field, field)
        self.cl.enqueue_copy(self.q, out, self.out)
        self.q.finish()


def errors_table(ctx):
    n = 256
    img = smooth_image(n, 1)[..., 0]
    rng = np.random.default_rng(1)
    from scipy import ndimage
    smooth = np.stack([ndimage.gaussian_filter(rng.standard_normal((n, n)), 8.0, mode="wrap") for _ in range(2)], -1)
    smooth = (smooth * (4.0 / np.abs(smooth).max())).astype(np.float32)
    rough, label = fig10_field(n, ctx)
    inner = np.zeros((n, n), bool)
    inner[16:-16, 16:-16] = True
    rows = []
    for fname, field in (("smooth, max 4 px", smooth), (f"{label}", rough)):
        t0 = time.perf_counter()
        exact = ref.griddata_reference(img, field)
        t_grid = time.perf_counter() - t0
        m = inner & np.isfinite(exact)
        acc, wsum = ref.splat(img, field)
        with np.errstate(invalid="ignore", divide="ignore"):
            bare = np.where(wsum > 0, acc[..., 0] / wsum, np.nan)
        cands = {
            "scatter": turb.warp(img, field, "scatter", context=ctx),
            "gather": turb.warp(img, field, "gather", context=ctx),
            "gather, first order (numpy)": ref.gather(img, field, refine=False),
            "splat without hole fill (numpy; holes skipped)": bare,
        }
        for name, out in cands.items():
            d = np.abs(out - exact)[m]
            d = d[np.isfinite(d)]
            holes = float((wsum < ref.HOLE_THRESHOLD).mean())
            rows.append((fname, f"{holes:.1%}", name, f"{d.max():.4f}", f"{np.sqrt(np.mean(d ** 2)):.5f}",
                         f"{t_grid:.1f}"))
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="512,1024")
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--numpy-repeat", type=int, default=1)
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]

    ctx = turb.Context()
    try:
        import pyopencl as cl
    except ImportError:
        cl = None
    print(f"Device: {ctx.device_name}; host: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
          f"numpy {np.__version__}; medians of {args.repeat} (numpy: {args.numpy_repeat}); times are this "
          f"machine's, in ms per frame.")
    if cl is None:
        print("pyopencl not installed: device-only times and floors are not measured.")
    print()
    print("Columns: *e2e* turb.warp with host arrays in and out; *kernels* kernels/warp.cl alone on the device "
          "(what a plan pays per frame); *copy floor* a device copy of the image's bytes; *transfer floor* the "
          "host <-> device transfers turb.warp needs; *numpy scatter* tests/reference warp_reference.scatter "
          "(np.add.at splat + hole filling: Eq. 40 as libturb renders it); *x numpy* numpy scatter / scatter "
          "e2e; */ copy floor* scatter kernels / copy floor; *max err vs numpy* max |turb - numpy reference| "
          "of scatter and gather on this frame (image values in 0..1).")
    print()
    hdr = ("size", "C", "field", "scatter e2e", "gather e2e", "scatter kernels", "gather kernel", "copy floor",
           "transfer floor", "numpy scatter", "x numpy", "/ copy floor", "scatter max err vs numpy",
           "gather max err vs numpy")
    print("| " + " | ".join(hdr) + " |")
    print("|" + "---|" * len(hdr))
    for n in sizes:
        field, label = fig10_field(n, ctx)
        for c in (1, 3):
            img = np.random.default_rng(c).random((n, n, c)).astype(np.float32)
            t_sc = median_time(lambda: turb.warp(img, field, "scatter", context=ctx), args.repeat)
            t_ga = median_time(lambda: turb.warp(img, field, "gather", context=ctx), args.repeat)
            ts, ref_sc = [], None
            for _ in range(max(1, args.numpy_repeat)):
                t0 = time.perf_counter()
                ref_sc = ref.scatter(img, field)
                ts.append(time.perf_counter() - t0)
            t_np = float(np.median(ts))
            e_sc = np.abs(turb.warp(img, field, "scatter", context=ctx) - ref_sc).max()
            e_ga = np.abs(turb.warp(img, field, "gather", context=ctx) - ref.gather(img, field)).max()
            dev, ratio = ["-"] * 4, "-"
            if cl is not None:
                d = DeviceWarp(cl, n, c, ctx)
                d.upload(img, field)
                out = np.empty_like(img)
                t_dev = [median_time(fn, args.repeat)
                         for fn in (d.scatter, d.gather, d.copy, lambda: d.transfers(img, field, out))]
                dev = [f"{1e3 * t:.2f}" for t in t_dev]
                ratio = f"{t_dev[0] / t_dev[2]:.0f}"
            print(f"| {n}^2 | {c} | {label.split(' (')[0]} | {1e3 * t_sc:.1f} | {1e3 * t_ga:.1f} | "
                  + " | ".join(dev) + f" | {1e3 * t_np:.0f} | {t_np / t_sc:.0f} | {ratio} | {e_sc:.1e} | "
                  f"{e_ga:.1e} |", flush=True)

    print()
    print("Error against griddata (Eq. 40 rendered by Delaunay linear interpolation), 256^2, interior:")
    print()
    hdr = ("field", "holes", "method", "max error", "rms error", "griddata [s]")
    print("| " + " | ".join(hdr) + " |")
    print("|" + "---|" * len(hdr))
    for row in errors_table(ctx):
        print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
