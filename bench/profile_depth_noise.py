"""Where the depth frame's joint noise pass goes (docs/depth.md, "Cost"): the kernel
depth_joint_filter_all of kernels/depth.cl against variants with parts removed, on one
1024^2 frame's pixel grid (1280 x 1280 cells) and P planes, with random filters and
weights (the kernels' costs do not depend on the values).

Variants (each compiled from the library's own noise.cl and depth.cl plus the variant):
  pass            depth_joint_filter_all as built
  cell_loop_pass  the pass before: all P streams by turb_gauss4x8 (built-in log, cospi,
                  sinpi; Philox by mul_hi, -DTURB_PHILOX_EVEN_ODD=0, as it was then) and the
                  filters and spectra loaded and stored cell by cell
  normals_builtin the P streams by turb_gauss4x8 only (summed into one float8; mul_hi too)
  normals_poly    stream 0 by turb_gauss4x8, streams 1..P-1 by turb_gauss4x8_poly only
  philox_only     the P streams' Philox words only, by turb_philox8 (the host's choice of
                  round: -DTURB_PHILOX_EVEN_ODD=1 on CPU devices, as the library)
  philox_mul_hi   the same words by TURB_PHILOX_ROUND8 (mul_hi), as turb_gauss4x8 before
  mix_store       mixing, filter loads and spectra stores with normals from the cell index
  pass_no_weights the pass with its weights constants instead of loads (normals, filters,
                  stores as built): pass - pass_no_weights is what the weight rows cost
  mix_no_weights  mix_store with the weights constants: filter loads and stores only

Then the waves of one frame pair (61^2 = 3721 waves, the 1024^2 frame's lattice), the
variants interleaved as above:
  waves_per_plane the waves as drawn before: P launches of depth_joint_waves_check, plane p
                  mixing streams 0..p, each normal from its own eight-block batch (turb_gauss4)
  waves_all       depth_joint_waves_all: one launch, each batch of the P streams drawn once

Kernel times from OpenCL profiling events, the variants interleaved round by round (the
machine is shared: compare within a run); ratios are medians of per-round ratios to
cell_loop_pass. Needs pyopencl. Asserts nothing.

Usage: python bench/profile_depth_noise.py [--planes 6] [--cells 1638400] [--rounds 9] [--waves 3721]
"""

import argparse
import os
import statistics

import numpy as np

try:
    import pyopencl as cl
except ImportError:  # pragma: no cover
    raise SystemExit("bench/profile_depth_noise.py needs pyopencl")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

ARGS = ("ulong seed, ulong pair, uint n_cells, ulong first_block, __global const float4 *filt, uint filt_stride, "
        "__global const float *w, uint w_stride, __global float2 *out, uint out_stride")

VARIANTS = r"""
__kernel void cell_loop_pass(%(args)s)
{
    uint g = get_global_id(0), c0 = g * 8;
    if (c0 >= n_cells) return;
    float8 x[TURB_DEPTH_PLANES][4];
    for (uint q = 0; q < TURB_DEPTH_PLANES; ++q)
        turb_gauss4x8(seed + (ulong)q * TURB_DEPTH_GOLDEN, pair, first_block + c0, &x[q][0], &x[q][1], &x[q][2],
                      &x[q][3]);
    for (uint p = 0; p < TURB_DEPTH_PLANES; ++p) {
        float8 y0 = (float8)(0.0f), y1 = y0, y2 = y0, y3 = y0;
        __global const float *wp = w + (size_t)(p * (p + 1) / 2) * w_stride + c0;
        for (uint q = 0; q <= p; ++q) {
            float8 m = vload8(0, wp + (size_t)q * w_stride);
            y0 += m * x[q][0], y1 += m * x[q][1], y2 += m * x[q][2], y3 += m * x[q][3];
        }
        float a[8], b[8], c[8], d[8];
        vstore8(y0, 0, a), vstore8(y1, 0, b), vstore8(y2, 0, c), vstore8(y3, 0, d);
        __global const float4 *fp = filt + (size_t)p * filt_stride;
        __global float2 *ex = out + (size_t)(2 * p) * out_stride, *ey = out + (size_t)(2 * p + 1) * out_stride;
        for (uint l = 0; l < 8 && c0 + l < n_cells; ++l) {
            uint k = c0 + l;
            float4 f = fp[k];
            float2 z1 = (float2)(a[l], b[l]), z2 = (float2)(c[l], d[l]);
            ex[k] = f.x * z1 + f.y * z2;
            ey[k] = f.y * z1 + f.z * z2;
        }
    }
}

__kernel void normals_builtin(%(args)s)
{
    uint c0 = get_global_id(0) * 8;
    if (c0 >= n_cells) return;
    float8 s = 0;
    for (uint q = 0; q < TURB_DEPTH_PLANES; ++q) {
        float8 a, b, c, d;
        turb_gauss4x8(seed + (ulong)q * TURB_DEPTH_GOLDEN, pair, first_block + c0, &a, &b, &c, &d);
        s += a + b + c + d;
    }
    vstore8(s, 0, (__global float *)out + c0);
}

__kernel void normals_poly(%(args)s)
{
    uint c0 = get_global_id(0) * 8;
    if (c0 >= n_cells) return;
    float8 a, b, c, d;
    turb_gauss4x8(seed, pair, first_block + c0, &a, &b, &c, &d);
    float8 s = a + b + c + d;
    for (uint q = 1; q < TURB_DEPTH_PLANES; ++q) {
        turb_gauss4x8_poly(seed + (ulong)q * TURB_DEPTH_GOLDEN, pair, first_block + c0, &a, &b, &c, &d);
        s += a + b + c + d;
    }
    vstore8(s, 0, (__global float *)out + c0);
}

__kernel void philox_only(%(args)s)
{
    uint c0 = get_global_id(0) * 8;
    if (c0 >= n_cells) return;
    uint8 s = 0;
    for (uint q = 0; q < TURB_DEPTH_PLANES; ++q) {
        uint8 w0, w1, w2, w3;
        turb_philox8(seed + (ulong)q * TURB_DEPTH_GOLDEN, pair, first_block + c0, &w0, &w1, &w2, &w3);
        s += w0 ^ w1 ^ w2 ^ w3;
    }
    vstore8(convert_float8(s), 0, (__global float *)out + c0);
}

__kernel void philox_mul_hi(%(args)s)
{
    uint c0 = get_global_id(0) * 8;
    if (c0 >= n_cells) return;
    uint8 s = 0;
    for (uint q = 0; q < TURB_DEPTH_PLANES; ++q) {
        ulong sd = seed + (ulong)q * TURB_DEPTH_GOLDEN, block0 = first_block + c0;
        uint lo = (uint)block0;
        uint8 w0 = (uint8)(lo) + (uint8)(0, 1, 2, 3, 4, 5, 6, 7);
        uint8 w1 = (uint8)((uint)(block0 >> 32)) - as_uint8(w0 < (uint8)(lo));
        uint8 w2 = (uint8)((uint)pair), w3 = (uint8)((uint)(pair >> 32));
        uint k0 = (uint)sd, k1 = (uint)(sd >> 32);
        for (int r = 0; r < 10; ++r) {
            if (r) k0 += TURB_PHILOX_W0, k1 += TURB_PHILOX_W1;
            TURB_PHILOX_ROUND8(w0, w1, w2, w3, k0, k1)
        }
        s += w0 ^ w1 ^ w2 ^ w3;
    }
    vstore8(convert_float8(s), 0, (__global float *)out + c0);
}
"""


def mix_store_variant(src):
    """depth_joint_filter_all with its normals replaced by values from the cell index."""
    a = src.index("__kernel void depth_joint_filter_all(")
    body = src[a:src.index("/* As synth_wave_coefficients", a)]
    i = body.index("    /* stream 0 as the flat plan")
    j = body.index("    if (c0 + 8 <= n_cells) {")
    fake = ("    for (uint q = 0; q < TURB_DEPTH_PLANES; ++q) {\n"
            "        float8 b = (float8)((float)(g + q)) * (float8)(1, 2, 3, 4, 5, 6, 7, 8);\n"
            "        x[q][0] = b, x[q][1] = b + 1, x[q][2] = b + 2, x[q][3] = b + 3;\n    }\n")
    return (body[:i] + fake + body[j:]).replace("depth_joint_filter_all", "mix_store")


def no_weights(body, name):
    """body (a kernel of the pass's form) with its weight loads replaced by constants, renamed name."""
    a = body.index("__kernel void ")
    b = body.index("(", a)
    body = body[:a] + "__kernel void " + name + body[b:]
    return body.replace("vload8(0, wp + (size_t)q * w_stride)", "(float8)(0.5f + (float)q)")


def pass_source(src):
    a = src.index("__kernel void depth_joint_filter_all(")
    return src[a:src.index("/* As synth_wave_coefficients", a)]


def waves(ctx, q, prg, P, nw, rounds):
    """Kernel times [ms] of one frame pair's waves: the per-plane launches against the one launch."""
    first = 1280 * 1280 + 320 * 320  # the 1024^2 frame's: the waves' blocks follow both grids' cells
    lane, stride = first & 7, (nw + 7) // 8 * 8
    ws = (lane + nw + 7) // 8 * 8
    mf = cl.mem_flags
    rng = np.random.default_rng(1)
    f = rng.random(P * stride * 4, dtype=np.float32)
    w = rng.random(P * (P + 1) // 2 * ws, dtype=np.float32)
    bf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=f)
    bw = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=w)
    bo = cl.Buffer(ctx, mf.READ_WRITE, P * stride * 16)
    k_all = prg.depth_joint_waves_all
    k_all.set_args(np.uint64(7), np.uint64(3), np.uint32(first), np.uint32(nw), bf, bw, np.uint32(ws), bo,
                   np.uint32(stride))
    per = []
    for p in range(P):
        k = cl.Kernel(prg, "depth_joint_waves_check")
        pf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=f[p * stride * 4:(p + 1) * stride * 4])
        pw = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=w[p * (p + 1) // 2 * ws:(p + 1) * (p + 2) // 2 * ws])
        po = cl.Buffer(ctx, mf.READ_WRITE, stride * 16)
        k.set_args(np.uint64(7), np.uint64(3), np.uint32(first), np.uint32(nw), pf, po, np.uint32(p), pw, np.uint32(ws))
        per.append((k, (nw,), (pf, pw, po)))

    def run_per_plane():
        es = [cl.enqueue_nd_range_kernel(q, k, g, None) for k, g, _ in per]
        es[-1].wait()
        return sum(e.profile.end - e.profile.start for e in es) * 1e-6

    def run_all():
        e = cl.enqueue_nd_range_kernel(q, k_all, ((lane + nw + 7) // 8,), None)
        e.wait()
        return (e.profile.end - e.profile.start) * 1e-6
    run_per_plane(), run_all()  # warm-up
    ts = {"waves_per_plane": [], "waves_all": []}
    for _ in range(rounds):
        ts["waves_per_plane"].append(run_per_plane())
        ts["waves_all"].append(run_all())
    return ts


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--planes", type=int, default=6)
    ap.add_argument("--cells", type=int, default=1280 * 1280, help="pixel-grid cells (1024^2 frame: 1280^2)")
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--waves", type=int, default=61 * 61, help="waves (1024^2 frame: 61^2)")
    a = ap.parse_args()
    P, n = a.planes, a.cells
    src = "".join(open(os.path.join(ROOT, "kernels", f)).read() for f in ("noise.cl", "depth.cl"))
    src += VARIANTS % {"args": ARGS} + mix_store_variant(src)
    src += no_weights(pass_source(src), "pass_no_weights") + no_weights(mix_store_variant(src), "mix_no_weights")
    ctx = cl.create_some_context(interactive=False)
    dev = ctx.devices[0]
    q = cl.CommandQueue(ctx, properties=cl.command_queue_properties.PROFILING_ENABLE)
    eo = 1 if dev.type & cl.device_type.CPU else 0  # as libturb/src/core/context.c
    base = ["-cl-std=CL1.2", "-cl-denorms-are-zero", f"-DTURB_DEPTH_PLANES={P}"]
    prg = cl.Program(ctx, src).build(options=base + [f"-DTURB_PHILOX_EVEN_ODD={eo}"])
    # the pass before and its normals drew Philox by mul_hi on every device
    prg_before = cl.Program(ctx, src).build(options=base + ["-DTURB_PHILOX_EVEN_ODD=0"])
    before = ("cell_loop_pass", "normals_builtin")
    ws = (n + 7) // 8 * 8
    mf = cl.mem_flags
    rng = np.random.default_rng(0)
    filt = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=rng.random(P * ws * 4, dtype=np.float32))
    w = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=rng.random(P * (P + 1) // 2 * ws, dtype=np.float32))
    out = cl.Buffer(ctx, mf.READ_WRITE, 2 * P * ws * 8)
    names = ["cell_loop_pass", "pass", "normals_builtin", "normals_poly", "philox_only", "philox_mul_hi", "mix_store",
             "pass_no_weights", "mix_no_weights"]
    ks = {}
    for name in names:
        k = getattr(prg_before if name in before else prg, "depth_joint_filter_all" if name == "pass" else name)
        k.set_args(np.uint64(7), np.uint64(3), np.uint32(n), np.uint64(0), filt, np.uint32(ws), w, np.uint32(ws), out,
                   np.uint32(ws))
        cl.enqueue_nd_range_kernel(q, k, ((n + 7) // 8,), None).wait()  # warm-up
        ks[name] = k
    load0 = os.getloadavg()[0]
    ts = {k: [] for k in ks}
    for _ in range(a.rounds):
        for name, k in ks.items():
            e = cl.enqueue_nd_range_kernel(q, k, ((n + 7) // 8,), None)
            e.wait()
            ts[name].append((e.profile.end - e.profile.start) * 1e-6)
    print(f"device: {dev.platform.name} / {dev.name}; {os.cpu_count()} cpus, load {load0:.1f} .. "
          f"{os.getloadavg()[0]:.1f}; {n} cells, {P} planes, {a.rounds} rounds interleaved, TURB_PHILOX_EVEN_ODD={eo}")
    print("| variant | median [ms] | min [ms] | ratio to cell_loop_pass (median per round) |")
    print("|---|---|---|---|")
    for name in names:
        r = statistics.median(x / y for x, y in zip(ts[name], ts["cell_loop_pass"]))
        print(f"| {name} | {statistics.median(ts[name]):.1f} | {min(ts[name]):.1f} | {r:.2f} |")
    tw = waves(ctx, q, prg, P, a.waves, a.rounds)
    print(f"waves of one frame pair: {a.waves} waves, {P} planes, load {os.getloadavg()[0]:.1f}")
    print("| variant | median [ms] | min [ms] | ratio to waves_per_plane (median per round) |")
    print("|---|---|---|---|")
    for name, t in tw.items():
        r = statistics.median(x / y for x, y in zip(t, tw["waves_per_plane"]))
        print(f"| {name} | {statistics.median(t):.2f} | {min(t):.2f} | {r:.3f} |")


if __name__ == "__main__":
    main()
