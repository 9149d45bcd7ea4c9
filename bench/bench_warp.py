"""Warp benchmark: time per frame of turb.warp against the numpy splat and the
device copy floor, next to each method's error against the griddata rendering
of Eq. 40. Prints tables; asserts nothing.

Per size and channel count, on a fig10 distortion field (turb.Simulator; a
synthetic field of the same amplitude and roughness if the package has none):
  - turb.warp end to end: host arrays in and out (validation, upload, kernels,
    read back), scatter and gather;
  - the kernels alone: kernels/warp.cl run through pyopencl on the same device
    with the enqueue sequence of libturb/src/imaging/warp.c (what a plan pays per frame
    when the field is already on the device);
  - the floors: clEnqueueCopyBuffer of the image's bytes on the device, and the
    host <-> device transfers turb.warp needs (write image and field, read out);
  - numpy: the bilinear splat of Eq. 40 written sensibly (np.bincount, 4 taps x
    (C + 1) sums, normalised, no hole filling), single-threaded: the baseline;
    and the Eq. 40 scatter of tests/reference (np.add.at splat and its hole
    filling, float64), whose output is the reference the error columns compare
    turb.warp with;
  - with --compare-kernel OLD.cl (e.g. `git show 2296cc5:kernels/warp.cl`): the
    kernels of that file too, in the same run, alternating with the current
    ones, and whether their scatter output is bit-identical.
Errors at 256^2: a smooth test image warped by (a) a smooth invertible field
(|e| <= 4 px), where griddata (Delaunay linear interpolation of the scattered
samples) is Eq. 40 rendered exactly, and (b) the fig10 field, which folds the
image at ~10 % of the pixels, where "exact" is ambiguous (griddata then mixes
the sheets of the fold): max and rms over the interior, image range 2.6.

Usage: python bench/bench_warp.py [--sizes 256,1024,1920x1080] [--repeat 10] [--numpy-repeat 1]
                                 [--compare-kernel OLD.cl] [--skip-griddata]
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


def fig10_field(h, w, ctx):
    try:
        sim = turb.Simulator(turb.preset("fig10"), (h, w), context=ctx, measure_error=False)
        field = sim.field(0)
        sim.close()
        return field, "fig10 (turb.Simulator, exact)"
    except (AttributeError, TypeError, turb.TurbError):
        n = max(h, w)
        return np.ascontiguousarray(synthetic_field(n)[:h, :w]), "synthetic (1/k spectrum, sigma 3.36 px)"


def bincount_splat(img, field):
    """The bilinear splat of Eq. 40 in numpy with np.bincount (the sensible
    baseline): sum w g / sum w over the 4 taps, holes left at 0."""
    H, W, C = img.shape
    py, px = np.mgrid[0:H, 0:W]
    qx = (px + field[..., 0]).ravel()
    qy = (py + field[..., 1]).ravel()
    x0 = np.floor(qx).astype(np.int64)
    y0 = np.floor(qy).astype(np.int64)
    fx, fy = qx - x0, qy - y0
    vals = img.reshape(-1, C)
    acc = np.zeros((H * W, C))
    wsum = np.zeros(H * W)
    for dy, wy in ((0, 1 - fy), (1, fy)):
        for dx, wx in ((0, 1 - fx), (1, fx)):
            ox, oy = x0 + dx, y0 + dy
            ok = (ox >= 0) & (ox < W) & (oy >= 0) & (oy < H)
            idx = (oy * W + ox)[ok]
            w = (wx * wy)[ok]
            wsum += np.bincount(idx, w, H * W)
            for c in range(C):
                acc[:, c] += np.bincount(idx, w * vals[ok, c], H * W)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(wsum[:, None] > 0, acc / wsum[:, None], 0.0)
    return out.reshape(H, W, C)


def smooth_image(n, channels):
    y, x = np.mgrid[0:n, 0:n].astype(np.float64)
    planes = [np.sin(x / 9.0 + c) * np.cos(y / 13.0 - 0.5 * c) + 0.3 * np.sin((x + 2 * y) / 7.0 + c)
              for c in range(channels)]
    return np.stack(planes, axis=-1).astype(np.float32)


class DeviceWarp:
    """A kernels/warp.cl through pyopencl, mirroring turb__warp_create/enqueue.
    Also runs the warp.cl of commit 2296cc5 and earlier (per-cell e ranges,
    16 work-items per tile), told apart by their kernel signatures, so that a
    run can time the old and the new kernels side by side."""

    CELL = 4

    def __init__(self, cl, h, w, channels, turb_ctx, source=None, tile=16):
        self.cl = cl
        self.ctx, self.q = turb_ctx.to_pyopencl()  # the device and queue turb.warp uses
        with open(source or os.path.join(ROOT, "kernels", "warp.cl")) as fh:
            src = fh.read()
        self.legacy = "__global uint *pos" not in src
        # output pixels per work-item along x: 16 since the SUB-wide sub-tiles (SEG in warp.cl)
        self.SEG = 16 if "#define SUB " in src else 8
        opts = f"-cl-std=CL1.2 -cl-denorms-are-zero -DTURB_WARP_C={channels} -DTURB_WARP_TILE={tile}"
        prg = cl.Program(self.ctx, src).build(options=opts)
        names = ("warp_cells", "warp_reduce", "warp_scatter", "warp_gather") + (("warp_reduce2",) if "warp_reduce2" in src else ())
        self.k = {name: cl.Kernel(prg, name) for name in names}
        self.h, self.w, self.c, self.tile = h, w, channels, tile
        self.ncx, self.ncy = -(-w // self.CELL), -(-h // self.CELL)
        self.levels, off, nx, ny = [], 0, self.ncx, self.ncy
        while True:
            self.levels.append((nx, ny, off))
            off += nx * ny
            if nx == 1 and ny == 1:
                break
            nx, ny = (nx + 1) // 2, (ny + 1) // 2
        mf = cl.mem_flags
        ncells = self.ncx * self.ncy
        self.cellbuf = cl.Buffer(self.ctx, mf.READ_WRITE, ncells * (16 if self.legacy else 64))  # erange / pos
        self.tree = cl.Buffer(self.ctx, mf.READ_WRITE, off * 16)
        self.counts = cl.Buffer(self.ctx, mf.READ_WRITE, 8)
        self.img = cl.Buffer(self.ctx, mf.READ_WRITE, h * w * channels * 4)
        self.out = cl.Buffer(self.ctx, mf.READ_WRITE, h * w * channels * 4)
        self.field = cl.Buffer(self.ctx, mf.READ_WRITE, h * w * 8)

    def upload(self, img, field):
        self.cl.enqueue_copy(self.q, self.img, np.ascontiguousarray(img, np.float32))
        self.cl.enqueue_copy(self.q, self.field, np.ascontiguousarray(field, np.float32))
        self.q.finish()

    def scatter(self):
        i32, h, w, q = np.int32, self.h, self.w, self.q
        ncx, ncy, t = self.ncx, self.ncy, self.tile
        self.cl.enqueue_fill_buffer(q, self.counts, np.int32(0), 0, 8)
        bufs = (self.cellbuf, self.tree, self.counts) if self.legacy else (self.tree, self.counts, self.cellbuf)
        self.k["warp_cells"](q, (ncx, ncy), None, i32(w), i32(h), i32(ncx), i32(ncy), self.field, *bufs)
        lv, l = self.levels, 1
        while l < len(lv):  # as libturb/src/imaging/warp.c: two levels per launch where warp_reduce2 exists
            (nxs, nys, so), (nxd, nyd, do) = lv[l - 1], lv[l]
            if "warp_reduce2" in self.k and l + 1 < len(lv):
                nx2, ny2, do2 = lv[l + 1]
                self.k["warp_reduce2"](q, (nx2, ny2), None, i32(nxs), i32(nys), i32(nxd), i32(nyd), i32(nx2),
                                       i32(ny2), i32(so), i32(do), i32(do2), self.tree)
                l += 2
            else:
                self.k["warp_reduce"](q, (nxd, nyd), None, i32(nxs), i32(nys), i32(nxd), i32(nyd), i32(so), i32(do),
                                      self.tree)
                l += 1
        if self.legacy:
            gsize, lsize = (-(-w // self.SEG), -(-h // t) * t), (1, t)
        else:
            gsize, lsize = (-(-w // self.SEG), -(-h // t)), (1, 1)
        self.k["warp_scatter"](q, gsize, lsize, i32(w), i32(h), i32(ncx), i32(ncy), i32(len(self.levels)), self.img,
                               self.field, *((self.cellbuf, self.tree) if self.legacy else (self.tree, self.cellbuf)),
                               self.out, self.counts)
        q.finish()

    def gather(self):
        h, w = self.h, self.w
        self.k["warp_gather"](self.q, (w, h), None, np.int32(w), np.int32(h), self.img, self.field, self.out)
        self.q.finish()

    def copy(self):
        self.cl.enqueue_copy(self.q, self.out, self.img)
        self.q.finish()

    def result(self):
        out = np.empty((self.h, self.w, self.c), np.float32)
        self.cl.enqueue_copy(self.q, out, self.out)
        self.q.finish()
        return out

    def transfers(self, img, field, out):
        self.cl.enqueue_copy(self.q, self.img, img)
        self.cl.enqueue_copy(self.q, self.field, field)
        self.cl.enqueue_copy(self.q, out, self.out)
        self.q.finish()


def interleaved_medians(fns, repeat):
    """Median time of each function, the functions run in turn in every
    repetition (so that the machine's load affects them alike)."""
    for fn in fns:
        fn()
    ts = [[] for _ in fns]
    for _ in range(repeat):
        for k, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            ts[k].append(time.perf_counter() - t0)
    return [float(np.median(t)) for t in ts]


def errors_table(ctx):
    n = 256
    img = smooth_image(n, 1)[..., 0]
    rng = np.random.default_rng(1)
    from scipy import ndimage
    smooth = np.stack([ndimage.gaussian_filter(rng.standard_normal((n, n)), 8.0, mode="wrap") for _ in range(2)], -1)
    smooth = (smooth * (4.0 / np.abs(smooth).max())).astype(np.float32)
    rough, label = fig10_field(n, n, ctx)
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


def parse_size(text):
    """"1024" -> (1024, 1024); "1920x1080" (width x height) -> (1080, 1920)."""
    if "x" in text:
        w, h = text.split("x")
        return int(h), int(w)
    return int(text), int(text)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="256,1024,1920x1080", help="n (n x n) or WxH, comma separated")
    ap.add_argument("--channels", default="1,3")
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--numpy-repeat", type=int, default=1)
    ap.add_argument("--compare-kernel", help="another warp.cl (e.g. the one before a change) timed alongside")
    ap.add_argument("--skip-griddata", action="store_true", help="leave out the error table against griddata")
    args = ap.parse_args()
    sizes = [parse_size(s) for s in args.sizes.split(",")]
    channels = [int(c) for c in args.channels.split(",")]

    ctx = turb.Context()
    try:
        import pyopencl as cl
    except ImportError:
        cl = None
    print(f"Device: {ctx.device_name}; host: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.1f} at the start; numpy {np.__version__}; medians of {args.repeat} "
          f"(numpy: {args.numpy_repeat}), the timed functions of a row interleaved; times are this machine's, in ms "
          f"per frame.")
    if cl is None:
        print("pyopencl not installed: device-only times and floors are not measured.")
    print()
    print("Columns: *e2e* turb.warp with host arrays in and out; *kernels* kernels/warp.cl alone on the device "
          "(what a plan pays per frame: cells + quadtree + scatter, or the gather); *S/G* scatter / gather, kernels; "
          "*copy floor* a device copy of the image's bytes; *numpy bincount* the bilinear splat in numpy with "
          "np.bincount (no hole fill; the baseline); *numpy add.at ref* tests/reference warp_reference.scatter "
          "(np.add.at, float64, hole filling: Eq. 40 as libturb renders it); *x numpy* numpy bincount / scatter e2e; "
          "*max err vs ref* max |turb - numpy reference| of scatter and gather on this frame (image values in 0..1).")
    if args.compare_kernel:
        print(f"*old* columns: the kernels of {args.compare_kernel}, timed in the same repetitions; *same bits*: its "
              "scatter output equals the current one byte for byte.")
    print()
    hdr = ["size", "C", "field", "scatter e2e", "gather e2e", "scatter kernels", "gather kernel", "S/G"]
    if args.compare_kernel:
        hdr += ["old scatter kernels", "old S/G", "new / old", "same bits"]
    hdr += ["copy floor", "numpy bincount", "numpy add.at ref", "x numpy", "scatter max err vs ref",
            "gather max err vs ref"]
    print("| " + " | ".join(hdr) + " |")
    print("|" + "---|" * len(hdr))
    for h, w in sizes:
        field, label = fig10_field(h, w, ctx)
        for c in channels:
            img = np.random.default_rng(c).random((h, w, c)).astype(np.float32)
            t_sc, t_ga = interleaved_medians([lambda: turb.warp(img, field, "scatter", context=ctx),
                                              lambda: turb.warp(img, field, "gather", context=ctx)], args.repeat)
            ts_bc, ts_ref, ref_sc = [], [], None
            for _ in range(max(1, args.numpy_repeat)):
                t0 = time.perf_counter()
                bincount_splat(img, field)
                ts_bc.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                ref_sc = ref.scatter(img, field)
                ts_ref.append(time.perf_counter() - t0)
            t_bc, t_ref = float(np.median(ts_bc)), float(np.median(ts_ref))
            sc = turb.warp(img, field, "scatter", context=ctx)
            e_sc = np.abs(sc - ref_sc).max()
            e_ga = np.abs(turb.warp(img, field, "gather", context=ctx) - ref.gather(img, field)).max()
            row = [f"{w}x{h}", str(c), label.split(" (")[0], f"{1e3 * t_sc:.1f}", f"{1e3 * t_ga:.1f}"]
            if cl is not None:
                d = DeviceWarp(cl, h, w, c, ctx)
                d.upload(img, field)
                fns = [d.scatter, d.gather, d.copy]
                if args.compare_kernel:
                    old = DeviceWarp(cl, h, w, c, ctx, source=args.compare_kernel)
                    old.upload(img, field)
                    fns.append(old.scatter)
                t = interleaved_medians(fns, args.repeat)
                row += [f"{1e3 * t[0]:.2f}", f"{1e3 * t[1]:.2f}", f"{t[0] / t[1]:.2f}"]
                if args.compare_kernel:
                    d.scatter()
                    old.scatter()
                    same = d.result().tobytes() == old.result().tobytes() == sc.tobytes()
                    row += [f"{1e3 * t[3]:.2f}", f"{t[3] / t[1]:.2f}", f"{t[0] / t[3]:.2f}", "yes" if same else "NO"]
                row.append(f"{1e3 * t[2]:.2f}")
            else:
                row += ["-"] * (3 + 4 * bool(args.compare_kernel) + 1)
            row += [f"{1e3 * t_bc:.0f}", f"{1e3 * t_ref:.0f}", f"{t_bc / t_sc:.0f}", f"{e_sc:.1e}", f"{e_ga:.1e}"]
            print("| " + " | ".join(row) + " |", flush=True)

    if args.skip_griddata:
        return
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
