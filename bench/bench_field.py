"""Field synthesis benchmark: time per field against the error reached, with the
baseline and the floors measured in the same run. Prints markdown; asserts nothing.

For every preset and image size, one row per configuration:
  - "numpy recipe (baseline)": the paper's recipe in numpy (tests/reference/
    paper_recipe.py), on the same grid as libturb's "paper" plan: the code a user
    would otherwise write;
  - "paper": the same recipe on the OpenCL device;
  - "exact, tol X": the default two-scale method, grids picked by the tolerance;
  - "single_grid": the older one-grid closed-form method (for reference).

Columns (times are this machine's: medians over frame pairs, a shared 2-core box):
  FFT grids       the complex FFT grids the plan transforms, width x height; exact:
                  pixel grid + square coarse grid (one inverse FFT of each per field)
  plan cold [s]   first Simulator of this configuration in this process (clFFT
                  kernels of sizes an earlier row baked are reused; PoCL also keeps
                  compiled kernels on disk between runs); numpy: building its filter
  plan warm [s]   a second identical Simulator (measure_error=True, as a user pays)
  ms/field        time of Simulator.field(i) (device work + readback of the H x W x 2
                  field), median over pairs of frames / 2; numpy: draw_fields / 2
  x numpy         numpy recipe time / this time (speed-up over the baseline)
  / clFFT floor   this time / the device clFFT time of this row's transforms (one
                  complex single-precision inverse FFT of each grid per field, same
                  device and context, measured through clFFT's C API); 1 = nothing
                  but the FFTs
  / scipy floor   this time / scipy.fft (2 workers, complex64) of the same grids
  cov. error      realised covariance error: max over every lag inside the image of
                  |realised - target| (parallel and perpendicular parts, units of
                  sigma^2), measured exactly by the plan (sim.covariance_error); numpy:
                  the same definition evaluated in numpy from the recipe's spectrum
  var. error      max |realised variance / sigma^2 - 1| over the two components

Usage: python bench/bench_field.py [--presets fig10,fig11,fig12] [--sizes 256,512,1024,1920x1080]
                                    [--pairs 5] [--numpy-pairs 2] [--repeat 5] [--json out.json]
Sizes are N (N x N) or WxH (1920x1080 = 1920 wide, 1080 high). Other scripts of
bench/ import the helpers below (sizes, timing, floors, the numpy recipe).
"""

import argparse
import ctypes
import ctypes.util
import json
import os
import re
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, ".."))
sys.path.insert(0, os.path.join(ROOT, "tests"))

import turb  # noqa: E402
from reference import paper_recipe as ref  # noqa: E402

# libturb rows in table order: (label, method, tolerance). "paper" and "single_grid"
# do not adapt to the tolerance (they get the default).
CONFIGS = [
    ("paper", "paper", 1e-3),
    ("exact, tol 1e-2", "exact", 1e-2),
    ("exact, tol 1e-3 (default)", "exact", 1e-3),
    ("exact, tol 1e-4", "exact", 1e-4),
    ("single_grid", "single_grid", 1e-3),
]
BASELINE = "numpy recipe (baseline)"


# ------------------------------------------------------------------ helpers

def parse_sizes(text):
    """"256,1920x1080" -> [(256, 256), (1080, 1920)] as (H, W)."""
    out = []
    for s in text.split(","):
        s = s.strip().lower()
        if not s:
            continue
        if "x" in s:
            w, h = (int(v) for v in s.split("x"))
        else:
            w = h = int(s)
        out.append((h, w))
    return out


def size_label(h, w):
    return f"{w}x{h}"


def grid_label(shape):
    """(rows, cols) grid -> "cols x rows" (width x height, like the sizes)."""
    return f"{shape[1]}x{shape[0]}"


def median_time(fn, repeat, warmup=1):
    """Median wall time of fn() over `repeat` calls after `warmup` untimed calls."""
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def fmt_ms(seconds):
    """Seconds -> "12.3" ms with 3 significant digits ("-" for None)."""
    if seconds is None or not np.isfinite(seconds):
        return "-"
    ms = 1e3 * seconds
    return f"{ms:.3g}" if ms < 100 else f"{ms:.0f}"


def fmt_ratio(r):
    if r is None or not np.isfinite(r):
        return "-"
    return f"{r:.2g}" if r < 10 else f"{r:.0f}"


def fmt_err(e):
    return "-" if e is None or not np.isfinite(e) else f"{e:.2g}"


def plan_grids(sim):
    """The FFT grids one field of this plan transforms (once each), as (rows, cols)."""
    info = sim.info
    grids = [(info["grid_height"], info["grid_width"])]
    if sim.method == "exact" and info.get("coarse_grid", 0):
        grids.append((info["coarse_grid"], info["coarse_grid"]))
    return grids


def grids_text(grids):
    return " + ".join(grid_label(g) for g in grids)


# ----------------------------------------------------------- the numpy recipe

def correlation_fn(p):
    """b(eta) -> (b_par, b_perp) through a libturb table: what the recipe needs."""
    return lambda eta: turb.correlation_table(p.rho, float(np.max(eta)) + 1, profile=p.cn2_profile).eval(eta)


class NumpyRecipe:
    """The paper's recipe in numpy, as tests/reference/paper_recipe.py writes it, split
    into the stages libturb profiles. "Plan" = ref.paper_power (steps 1-3 and 7) and
    the filter root that ref.draw_fields computes, done once; pair() is the loop body
    of ref.draw_fields (steps 4-8: noise, filter, inverse FFTs, crop): two fields."""

    STAGES = ("noise", "filter", "inverse FFT", "crop")

    def __init__(self, p, grid, h, w):
        t0 = time.perf_counter()
        self.P = ref.paper_power(grid[0], grid[1], p.f_theta_d_px, correlation_fn(p))
        Pxx, Pxy, Pyy = self.P[:3]
        s = np.sqrt(np.maximum(Pxx * Pyy - Pxy**2, 0))
        t = np.sqrt(np.maximum(Pxx + Pyy + 2 * s, 0))
        with np.errstate(invalid="ignore", divide="ignore"):
            self.F = tuple(np.where(t > 0, x / t, 0) for x in (Pxx + s, Pxy, Pyy + s))
        self.plan_seconds = time.perf_counter() - t0
        self.grid, self.h, self.w, self.sigma = grid, h, w, p.sigma_px
        self.rng = np.random.default_rng(0)
        self.stage_seconds = dict.fromkeys(self.STAGES, 0.0)
        self.pairs_done = 0

    def pair(self):
        """Two fields (2, H, W, 2), float32; accumulates the stage times."""
        (My, Mx), h, w, rng = self.grid, self.h, self.w, self.rng
        Fxx, Fxy, Fyy = self.F
        t0 = time.perf_counter()
        z1 = rng.standard_normal((My, Mx)) + 1j * rng.standard_normal((My, Mx))
        z2 = rng.standard_normal((My, Mx)) + 1j * rng.standard_normal((My, Mx))
        t1 = time.perf_counter()
        ax, ay = self.sigma * (Fxx * z1 + Fxy * z2), self.sigma * (Fxy * z1 + Fyy * z2)
        t2 = time.perf_counter()
        ex, ey = np.fft.ifft2(ax) * (Mx * My), np.fft.ifft2(ay) * (Mx * My)
        t3 = time.perf_counter()
        out = np.empty((2, h, w, 2), np.float32)
        out[0, ..., 0], out[0, ..., 1] = ex.real[:h, :w], ey.real[:h, :w]
        out[1, ..., 0], out[1, ..., 1] = ex.imag[:h, :w], ey.imag[:h, :w]
        t4 = time.perf_counter()
        for name, dt in zip(self.STAGES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
            self.stage_seconds[name] += dt
        self.pairs_done += 1
        return out

    def field_time(self, pairs):
        """Median seconds per field over `pairs` pairs (numpy has no warm-up to skip)."""
        return median_time(self.pair, pairs, warmup=0) / 2

    def stage_per_field(self):
        """Mean seconds per field of each stage over the pairs drawn so far."""
        n = max(1, 2 * self.pairs_done)
        return {k: v / n for k, v in self.stage_seconds.items()}


def numpy_recipe_error(P, h, w, p, rows_per_chunk=128):
    """(covariance error, variance error) of the recipe's spectrum P, by libturb's
    definition (plan.c measure()): every lag (vx, vy), |vx| < W, 0 <= vy < H, max of
    |c_par - b_par| and |c_perp - b_perp|; the zero lag gives the variance error."""
    Cxx, Cxy, Cyy = ref.realised_cov(*P[:3])
    My, Mx = Cxx.shape
    table = turb.correlation_table(p.rho, np.hypot(h, w) / p.f_theta_d_px + 2, profile=p.cn2_profile)
    vx = np.arange(-(w - 1), w)
    ix = vx % Mx
    var_err = max(abs(Cxx[0, 0] - 1), abs(Cyy[0, 0] - 1))
    cov_err = var_err
    for y0 in range(0, h, rows_per_chunk):
        vy = np.arange(y0, min(h, y0 + rows_per_chunk))[:, None]
        iy = vy % My
        cxx, cxy, cyy = Cxx[iy, ix], Cxy[iy, ix], Cyy[iy, ix]
        r = np.hypot(vx[None, :], vy)
        bp, bq = table.eval(r / p.f_theta_d_px)
        with np.errstate(invalid="ignore", divide="ignore"):
            ux, uy = vx[None, :] / r, vy / r
        cpar = ux * ux * cxx + 2 * ux * uy * cxy + uy * uy * cyy
        cperp = uy * uy * cxx - 2 * ux * uy * cxy + ux * ux * cyy
        e = np.maximum(np.abs(cpar - bp), np.abs(cperp - bq))
        e[r == 0] = 0.0
        cov_err = max(cov_err, float(np.max(e)))
    return float(cov_err), float(var_err)


# ------------------------------------------------------------------- floors

class ClFFT:
    """clFFT's C API through ctypes on a turb.Context's own OpenCL context and queue:
    the device FFT floor for any grid shape (build/c/bench_fft does square sides only).
    Plans as libturb makes them: 2D, single precision, complex interleaved, in place,
    backward. clFFT is set up once per process (libturb shares it; never torn down
    here)."""

    def __init__(self, ctx):
        import pyopencl as cl
        self.cl = cl
        name = ctypes.util.find_library("clFFT") or "libclFFT.so.2"
        self.lib = ctypes.CDLL(name)
        maj, mi, pa = ctypes.c_uint(), ctypes.c_uint(), ctypes.c_uint()
        self.lib.clfftGetVersion(ctypes.byref(maj), ctypes.byref(mi), ctypes.byref(pa))
        self.version = f"{maj.value}.{mi.value}.{pa.value}"

        class Setup(ctypes.Structure):
            _fields_ = [("major", ctypes.c_uint), ("minor", ctypes.c_uint), ("patch", ctypes.c_uint),
                        ("debugFlags", ctypes.c_ulong)]

        st = self.lib.clfftSetup(ctypes.byref(Setup(maj.value, mi.value, pa.value, 0)))
        if st != 0:
            raise RuntimeError(f"clfftSetup: {st}")
        c, _, q = ctx._ctx.cl_handles
        self.c_ctx, self.c_queue = ctypes.c_void_p(c), ctypes.c_void_p(q)
        self.pctx, self.pq = ctx.to_pyopencl()

    def time(self, shape, repeat):
        """Median seconds of one inverse transform of a (rows, cols) complex64 grid."""
        lib, cl = self.lib, self.cl
        rows, cols = shape
        h = ctypes.c_size_t()
        lens = (ctypes.c_size_t * 2)(cols, rows)  # clFFT: fastest-varying length first
        check = self._check
        check(lib.clfftCreateDefaultPlan(ctypes.byref(h), self.c_ctx, 2, lens), "clfftCreateDefaultPlan")
        try:
            check(lib.clfftSetPlanPrecision(h, 1), "precision")             # CLFFT_SINGLE
            check(lib.clfftSetLayout(h, 1, 1), "layout")                    # CLFFT_COMPLEX_INTERLEAVED
            check(lib.clfftSetResultLocation(h, 1), "location")             # CLFFT_INPLACE
            check(lib.clfftSetPlanScale(h, 1, ctypes.c_float(1.0 / (rows * cols))), "scale")  # values stay O(1)
            check(lib.clfftBakePlan(h, 1, ctypes.byref(self.c_queue), None, None), "clfftBakePlan")
            tmp = ctypes.c_size_t()
            check(lib.clfftGetTmpBufSize(h, ctypes.byref(tmp)), "tmp size")
            rng = np.random.default_rng(0)
            a = (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)).astype(np.complex64)
            mf = cl.mem_flags
            buf = cl.Buffer(self.pctx, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=a)
            tbuf = cl.Buffer(self.pctx, mf.READ_WRITE, tmp.value) if tmp.value else None
            bp = ctypes.c_void_p(buf.int_ptr)
            tp = ctypes.c_void_p(tbuf.int_ptr if tbuf is not None else 0)

            def run():
                check(lib.clfftEnqueueTransform(h, 1, 1, ctypes.byref(self.c_queue), 0, None, None,
                                                ctypes.byref(bp), None, tp), "clfftEnqueueTransform")
                self.pq.finish()

            return median_time(run, repeat)
        finally:
            lib.clfftDestroyPlan(ctypes.byref(h))

    @staticmethod
    def _check(st, what):
        if st != 0:
            raise RuntimeError(f"{what}: clFFT status {st}")


def bench_fft_binary():
    path = os.path.join(ROOT, "build", "c", "bench_fft")
    return path if os.access(path, os.X_OK) else None


class Floors:
    """Floors measured in this run, cached by shape / byte count:
    scipy.fft (host, 2 workers), clFFT (device), a device-to-device copy and a
    device-to-host read of n bytes (pyopencl on the turb context's device)."""

    def __init__(self, ctx, repeat=5):
        self.ctx, self.repeat = ctx, repeat
        self._cache = {}
        self.notes = []
        try:
            self.clfft = ClFFT(ctx)
        except Exception as e:  # no pyopencl / libclFFT: fall back to bench_fft (square sides)
            self.clfft = None
            self.notes.append(f"clFFT through ctypes unavailable ({e}); device FFT floor from "
                              f"build/c/bench_fft, square grids only")
        try:
            import pyopencl as cl
            self._cl = cl
            self._pctx, self._pq = ctx.to_pyopencl()
        except Exception as e:
            self._cl = None
            self.notes.append(f"pyopencl unavailable ({e}): no copy floors")

    def _cached(self, key, fn):
        if key not in self._cache:
            try:
                self._cache[key] = fn()
            except Exception as e:
                self.notes.append(f"{key}: {e}")
                self._cache[key] = None
        return self._cache[key]

    def scipy_fft(self, shape):
        """Seconds of one complex64 inverse 2D FFT of `shape` with scipy.fft, 2 workers."""
        def run():
            import scipy.fft
            rng = np.random.default_rng(0)
            a = (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)).astype(np.complex64)
            return median_time(lambda: scipy.fft.ifft2(a, workers=2), self.repeat)
        return self._cached(("scipy", shape), run)

    def device_fft(self, shape):
        """Seconds of one clFFT single-precision complex inverse 2D FFT of `shape` on the device."""
        def run():
            if self.clfft is not None:
                return self.clfft.time(shape, self.repeat)
            exe = bench_fft_binary()
            if exe is None or shape[0] != shape[1]:
                return None
            out = subprocess.run([exe, str(self.repeat), str(shape[0])], capture_output=True, text=True,
                                 check=True).stdout
            m = re.search(rf"^\| {shape[0]} \| ([0-9.]+) \|", out, re.M)
            return float(m.group(1)) / 1e3 if m else None
        return self._cached(("clfft", shape), run)

    def device_copy(self, nbytes):
        """Seconds of clEnqueueCopyBuffer of n bytes between two device buffers."""
        def run():
            cl = self._cl
            a = cl.Buffer(self._pctx, cl.mem_flags.READ_WRITE, nbytes)
            b = cl.Buffer(self._pctx, cl.mem_flags.READ_WRITE, nbytes)
            cl.enqueue_fill_buffer(self._pq, a, np.float32(0.5), 0, nbytes)

            def copy():
                cl.enqueue_copy(self._pq, b, a)
                self._pq.finish()
            return median_time(copy, self.repeat)
        return self._cached(("copy", nbytes), run) if self._cl else None

    def device_read(self, nbytes):
        """Seconds of a blocking device-to-host read of n bytes into a numpy array."""
        def run():
            cl = self._cl
            a = cl.Buffer(self._pctx, cl.mem_flags.READ_WRITE, nbytes)
            cl.enqueue_fill_buffer(self._pq, a, np.float32(0.5), 0, nbytes)
            host = np.empty(nbytes // 4, np.float32)

            def read():
                cl.enqueue_copy(self._pq, host, a)
                self._pq.finish()
            return median_time(read, self.repeat)
        return self._cached(("read", nbytes), run) if self._cl else None

    def fft_sum(self, grids, which):
        """Floor of one transform of each grid: which = "device" or "scipy"."""
        f = self.device_fft if which == "device" else self.scipy_fft
        ts = [f(g) for g in grids]
        return None if any(t is None for t in ts) else float(sum(ts))


# ------------------------------------------------------------------ the table

def time_fields(sim, pairs):
    """Median seconds per field of sim.field over `pairs` frame pairs (the pair's
    first field runs the FFTs, the second only crops), after one warm-up pair."""
    k = [0]

    def pair():
        sim.field(2 * k[0])
        sim.field(2 * k[0] + 1)
        k[0] += 1
    return median_time(pair, pairs) / 2


def bench_size(p, preset, h, w, ctx, floors, args, reports):
    """Rows (dicts) of one preset and size."""
    rows = []
    paper_grid = None
    for label, method, tol in CONFIGS:
        row = dict(preset=preset, H=h, W=w, size=size_label(h, w), label=label, method=method, tolerance=tol)
        try:
            t0 = time.perf_counter()
            sim = turb.Simulator(p, (h, w), tolerance=tol, method=method, context=ctx, blur="none")
            row["plan_cold"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            warm = turb.Simulator(p, (h, w), tolerance=tol, method=method, context=ctx, blur="none")
            row["plan_warm"] = time.perf_counter() - t0
            warm.close()
            row["field"] = time_fields(sim, args.pairs)
            grids = plan_grids(sim)
            row.update(grids=grids, cov_err=sim.covariance_error, var_err=sim.variance_error,
                       tier=sim.info.get("tier"), n_waves=sim.info.get("n_waves"))
            if method == "paper":
                paper_grid = grids[0]
            if method == "exact":
                reports.append(f"{preset} {size_label(h, w)} {label}: {sim.plan_report()}")
            sim.close()
        except turb.TurbError as e:
            row["failed"] = f"{type(e).__name__}: {e}"
        rows.append(row)

    # the baseline on the paper plan's grid (what libturb's smooth-size rule picks)
    if paper_grid is None:
        paper_grid = (turb_smooth(2 * h), turb_smooth(2 * w))
    pairs = numpy_pairs(args.numpy_pairs, h, w)
    recipe = NumpyRecipe(p, paper_grid, h, w)
    t_np = recipe.field_time(pairs)
    e_cov, e_var = numpy_recipe_error(recipe.P, h, w, p)
    rows.insert(0, dict(preset=preset, H=h, W=w, size=size_label(h, w), label=BASELINE, method="numpy",
                        plan_cold=recipe.plan_seconds, plan_warm=None, field=t_np, grids=[paper_grid],
                        cov_err=e_cov, var_err=e_var, numpy_pairs=pairs))
    del recipe
    for r in rows:
        if "failed" in r:
            continue
        r["x_numpy"] = t_np / r["field"]
        r["floor_device"] = floors.fft_sum(r["grids"], "device")
        r["floor_scipy"] = floors.fft_sum(r["grids"], "scipy")
    return rows


def numpy_pairs(n, h, w):
    """Pairs of numpy frames to time: n, halved (at least 1) above 1.5 Mpixel."""
    return n if h * w < 1_500_000 else max(1, n // 2)


def turb_smooth(n):
    """Smallest n' >= n with prime factors 2, 3, 5, 7 (libturb's turb__smooth_size)."""
    m = n
    while True:
        k = m
        for f in (2, 3, 5, 7):
            while k % f == 0:
                k //= f
        if k == 1:
            return m
        m += 1


HEADER = ("preset", "size", "method", "x numpy", "/ clFFT floor", "/ scipy floor", "cov. error", "var. error",
          "ms/field (this machine)", "clFFT floor [ms]", "scipy floor [ms]", "FFT grids", "plan cold [s]",
          "plan warm [s]")


def row_cells(r):
    """Table cells of one row, in HEADER order."""
    if "failed" in r:
        return [r["preset"], r["size"], r["label"], "failed: " + r["failed"]] + ["-"] * (len(HEADER) - 4)
    ratio = lambda floor: None if floor is None else r["field"] / floor  # noqa: E731
    warm = "-" if r.get("plan_warm") is None else f"{r['plan_warm']:.2f}"
    label = f"numpy recipe (baseline, {2 * r['numpy_pairs']} fields)" if "numpy_pairs" in r else r["label"]
    return [r["preset"], r["size"], label, "1" if r["method"] == "numpy" else fmt_ratio(r["x_numpy"]),
            fmt_ratio(ratio(r["floor_device"])), fmt_ratio(ratio(r["floor_scipy"])), fmt_err(r["cov_err"]),
            "-" if r["var_err"] is None else f"{r['var_err']:.1e}", fmt_ms(r["field"]), fmt_ms(r["floor_device"]),
            fmt_ms(r["floor_scipy"]), grids_text(r["grids"]), f"{r['plan_cold']:.2f}", warm]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--presets", default="fig10,fig11,fig12")
    ap.add_argument("--sizes", default="256,512,1024,1920x1080")
    ap.add_argument("--pairs", type=int, default=5, help="timed frame pairs per libturb row (median)")
    ap.add_argument("--numpy-pairs", type=int, default=2,
                    help="timed pairs of the numpy recipe (halved, at least 1, above 1.5 Mpixel)")
    ap.add_argument("--repeat", type=int, default=5, help="repeats of each floor measurement (median)")
    ap.add_argument("--json", help="also write the rows to this JSON file (speed_vs_error.py plots it)")
    args = ap.parse_args()
    presets = [s.strip() for s in args.presets.split(",") if s.strip()]
    sizes = parse_sizes(args.sizes)

    t0 = time.perf_counter()
    ctx = turb.Context()
    t_ctx = time.perf_counter() - t0
    floors = Floors(ctx, args.repeat)
    print(f"Device: {ctx.device_name} (context created in {t_ctx:.2f} s); libturb {turb.__version__}; "
          f"clFFT {floors.clfft.version if floors.clfft else '?'}; numpy {np.__version__}. "
          f"Times are this machine's: libturb rows are medians of {args.pairs} frame pairs, the numpy "
          f"recipe of {args.numpy_pairs} ({max(1, args.numpy_pairs // 2)} above 1.5 Mpixel), floors of "
          f"{args.repeat} runs.")
    print()
    print("Columns: *x numpy* numpy recipe time / this time (speed-up over the baseline); */ clFFT floor*, "
          "*/ scipy floor* this time / one inverse complex FFT of each of the row's grids on the device "
          "(clFFT, same context) or on the host (scipy.fft, 2 workers, complex64); *cov. error* max over all "
          "lags inside the image of |realised - target| correlation (units of sigma^2, exact); *var. error* "
          "max |variance/sigma^2 - 1|; *ms/field* `Simulator.field(i)` including the readback; *FFT grids* "
          "width x height of the complex grids transformed per field (exact: pixel grid + coarse grid); "
          "*plan cold* the first plan of this configuration in the process (FFT kernels baked by earlier "
          "rows are reused), *plan warm* a second identical one (both measure the error); numpy: building "
          "its filter.")
    print()
    print("| " + " | ".join(HEADER) + " |")
    print("|" + "---|" * len(HEADER))
    all_rows, reports = [], []
    for preset in presets:
        p = turb.preset(preset)
        for h, w in sizes:
            rows = bench_size(p, preset, h, w, ctx, floors, args, reports)
            for r in rows:
                print("| " + " | ".join(row_cells(r)) + " |", flush=True)
            all_rows += rows
    for note in floors.notes:
        print(f"\nNote: {note}")
    print()
    print("<details><summary>What the planner chose (Simulator.plan_report() of the exact rows)</summary>")
    print()
    for line in reports:
        print(f"- {line}")
    print()
    print("</details>")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(dict(device=ctx.device_name, version=turb.__version__, rows=all_rows), fh, indent=1)


if __name__ == "__main__":
    main()
