"""The frozen-flow combine kernels alone (kernels/flow.cl, docs/frozen_flow.md "Cost per frame"):
one frame pair's sum over 4 layers' screens on a pixel grid, on the first OpenCL device
(pyopencl), random screens and ramps. Prints markdown; asserts nothing.

- flow_combine: 2x2 float4 screens, one cell per work-item (the rank-two pixel grid's
  combine before flow_combine_r2; now the wave lattice's);
- flow_combine_r1 before: rank-one float2 screens, eight cells per work-item, each cell's
  direction (a hypot and two divisions) computed per pair (R1_BEFORE below: the kernel of
  the previous main, kept here as the baseline);
- flow_combine_r1: the rank-one screens and x ramps in blocks of eight cells of a row and the
  directions from a table computed once per plan (flow_direction_r1): the rank-one grids'
  combine (the paper geometry at fig10, and every coarse grid);
- flow_combine_r2: the 2x2 screens in blocks of eight cells of a row, eight cells per
  work-item.
- With --alias N: flow_alias_add (kernels/flow_alias.cl), the alias phase groups' pass after
  flow_combine_r2 on the same grid, N pairs on the last layer, both frames of the pair in one
  window (one slot per pair, the common case) and in two (a window change), against the rigid
  flow_combine_r2 of the same run and the add before its mirror cells were one reversed vector
  add (ALIAS_ADD_BEFORE: the previous kernel, kept here as the baseline; random screens, ramps
  and phases; max |now - before| after the combine, 0: the same bits).

Cases: a rigid pair (one screen per layer, the pixel grid's common case), a coarse-grid pair
(two slots per layer, the crossfade's steady state) and a crossfaded one (all three slots
active). Errors on the same screens: max |flow_combine_r1 - before| (0: the same bits) and
max |flow_combine_r2 - flow_combine| against the output's rms.
"""
import argparse
import os
import time

import numpy as np
import pyopencl as cl

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "kernels")

ALIAS_ADD_BEFORE = r"""
__kernel void flow_alias_add_before(uint ny, uint nx, uint n_pairs, __global const float *scr, ulong slot,
                             __global const uint4 *idx, __global const float4 *ph, __global const float2 *rx,
                             __global const float2 *ry, __global float2 *ox, __global float2 *oy)
{
    uint x0 = get_global_id(0) * 8, iy = get_global_id(1);
    if (x0 >= nx || iy > ny / 2) return;
    uint n = nx - x0 < 8 ? nx - x0 : 8;
    size_t b0 = 8 * ((size_t)iy * ((nx + 7u) & ~7u) + x0);
    float8 t0[4] = {0.0f, 0.0f, 0.0f, 0.0f}, t1[4] = {0.0f, 0.0f, 0.0f, 0.0f};
    float8 s0[4] = {0.0f, 0.0f, 0.0f, 0.0f}, s1[4] = {0.0f, 0.0f, 0.0f, 0.0f}, r[4];
    uint j = idx[0].z;
    for (uint q = 0; q < n_pairs; ++q) {
        uint4 I = idx[q];
        if (I.z != j) { /* the previous layer's sums times its ramps */
            alias_ramps(rx, ry, nx, ny, x0, iy, n, j, r);
            alias_ramp(r[0], r[1], s0, t0), alias_ramp(r[2], r[3], s1, t1);
            for (uint k = 0; k < 4; ++k) s0[k] = s1[k] = 0.0f;
            j = I.z;
        }
        float4 g = ph[q];
        alias_acc(scr + (size_t)I.x * slot + b0, g.x, g.y, s0);
        alias_acc(scr + (size_t)I.y * slot + b0, g.z, g.w, s1);
    }
    alias_ramps(rx, ry, nx, ny, x0, iy, n, j, r);
    alias_ramp(r[0], r[1], s0, t0), alias_ramp(r[2], r[3], s1, t1);
    size_t c0 = (size_t)iy * nx + x0;
    float8 xr = t0[0] - t1[1], xi = t0[1] + t1[0], yr = t0[2] - t1[3], yi = t0[3] + t1[2], re, im;
    alias_load8c(ox + c0, n, &re, &im);
    alias_store8c(re + xr, im + xi, n, ox + c0);
    alias_load8c(oy + c0, n, &re, &im);
    alias_store8c(re + yr, im + yi, n, oy + c0);
    uint my = ny - iy;
    if (iy == 0 || my == iy) return;
    /* the mirror cells (my, (nx - x) mod nx): conj G_0 + i conj G_1 */
    float8 mxr = t0[0] + t1[1], mxi = t1[0] - t0[1], myr = t0[2] + t1[3], myi = t1[2] - t0[3];
    float a[8], b[8], c[8], d[8];
    vstore8(mxr, 0, a), vstore8(mxi, 0, b), vstore8(myr, 0, c), vstore8(myi, 0, d);
    __global float2 *px = ox + (size_t)my * nx, *py = oy + (size_t)my * nx;
    for (uint l = 0; l < n; ++l) {
        uint m = (nx - x0 - l) % nx;
        px[m] += (float2)(a[l], b[l]), py[m] += (float2)(c[l], d[l]);
    }
}
"""

R1_BEFORE = r"""
__kernel void flow_combine_r1_before(uint ny, uint nx, uint n_layers, __global const float2 *scr, ulong cells,
                              __global const float8 *lay, __global const float2 *rx, __global const float2 *ry,
                              __global float2 *ox, __global float2 *oy, uint odd)
{
    uint x0 = get_global_id(0) * 8, iy = get_global_id(1);
    if (x0 >= nx || iy >= ny) return;
    size_t c0 = (size_t)iy * nx + x0;
    if (x0 + 8 > nx) { /* the row's tail, one cell at a time */
        for (uint ix = x0; ix < nx; ++ix) {
            size_t c = (size_t)iy * nx + ix;
            float2 Q0 = (float2)(0.0f), Q1 = (float2)(0.0f);
            for (uint j = 0; j < n_layers; ++j) {
                float8 L = lay[j];
                float2 a = scr[(size_t)L.s0 * cells + c], h0 = L.s3 * a, h1 = L.s5 * a;
                if (L.s4 != 0.0f || L.s6 != 0.0f) {
                    float2 b = scr[(size_t)L.s1 * cells + c];
                    h0 += L.s4 * b, h1 += L.s6 * b;
                }
                if (L.s7 != 0.0f) h1 += L.s7 * scr[(size_t)L.s2 * cells + c];
                Q0 += flow_cmul(flow_cmul(rx[(size_t)(2 * j) * nx + ix], ry[(size_t)(2 * j) * ny + iy]), h0);
                Q1 += flow_cmul(flow_cmul(rx[(size_t)(2 * j + 1) * nx + ix], ry[(size_t)(2 * j + 1) * ny + iy]), h1);
            }
            int mx = ix < (nx + 1) / 2 ? (int)ix : (int)ix - (int)nx, my = iy < (ny + 1) / 2 ? (int)iy : (int)iy - (int)ny;
            float kx = (float)mx / (float)nx, ky = (float)my / (float)ny, k = hypot(kx, ky);
            float sgn = (odd || my > 0 || (my == 0 && mx > 0)) ? 1.0f : -1.0f;
            float ex = k > 0 ? sgn * kx / k : 0.0f, ey = k > 0 ? sgn * ky / k : 0.0f;
            float2 W = (float2)(Q0.x - Q1.y, Q0.y + Q1.x);
            ox[c] = ex * W;
            oy[c] = ey * W;
        }
        return;
    }
    float8 q0r = 0.0f, q0i = 0.0f, q1r = 0.0f, q1i = 0.0f;
    for (uint j = 0; j < n_layers; ++j) {
        float8 L = lay[j];
        float8 ar, ai;
        flow_load8c(scr + (size_t)L.s0 * cells + c0, &ar, &ai);
        float8 h0r = L.s3 * ar, h0i = L.s3 * ai, h1r = L.s5 * ar, h1i = L.s5 * ai;
        if (L.s4 != 0.0f || L.s6 != 0.0f) {
            float8 br, bi;
            flow_load8c(scr + (size_t)L.s1 * cells + c0, &br, &bi);
            h0r += L.s4 * br, h0i += L.s4 * bi, h1r += L.s6 * br, h1i += L.s6 * bi;
        }
        if (L.s7 != 0.0f) {
            float8 cr, ci;
            flow_load8c(scr + (size_t)L.s2 * cells + c0, &cr, &ci);
            h1r += L.s7 * cr, h1i += L.s7 * ci;
        }
        for (uint f = 0; f < 2; ++f) {
            float8 r_re, r_im;
            flow_load8c(rx + (size_t)(2 * j + f) * nx + x0, &r_re, &r_im);
            float2 y = ry[(size_t)(2 * j + f) * ny + iy];
            float8 rr = r_re * y.x - r_im * y.y, ri = r_re * y.y + r_im * y.x;
            float8 hr = f ? h1r : h0r, hi = f ? h1i : h0i;
            float8 pr = rr * hr - ri * hi, pi = rr * hi + ri * hr;
            if (f) q1r += pr, q1i += pi;
            else q0r += pr, q0i += pi;
        }
    }
    int my = iy < (ny + 1) / 2 ? (int)iy : (int)iy - (int)ny;
    int8 mx = convert_int8((uint8)(x0) + (uint8)(0, 1, 2, 3, 4, 5, 6, 7));
    mx = select(mx, mx - (int)nx, mx >= (int8)((int)(nx + 1) / 2));
    float8 kx = convert_float8(mx) / (float)nx, ky = (float8)((float)my / (float)ny);
    float8 k = hypot(kx, ky);
    float8 sgn = (odd || my > 0) ? (float8)(1.0f)
                                 : (my < 0 ? (float8)(-1.0f) : select((float8)(-1.0f), (float8)(1.0f), mx > 0));
    float8 inv = select((float8)(0.0f), sgn / k, k > 0.0f);
    float8 ex = kx * inv, ey = ky * inv;
    float8 wr = q0r - q1i, wi = q0i + q1r;
    flow_store8c(ex * wr, ex * wi, ox + c0);
    flow_store8c(ey * wr, ey * wi, oy + c0);
}
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grid", type=int, nargs=2, default=[1280, 1536], help="ny nx (1024^2 fig10 flow: 1280 1536)")
    ap.add_argument("--layers", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=8)
    ap.add_argument("--alias", type=int, default=0, help="also time flow_alias_add with this many pairs")
    a = ap.parse_args()
    ny, nx, nl = a.grid[0], a.grid[1], a.layers
    src = "".join(open(os.path.join(ROOT, f)).read() for f in ("noise.cl", "flow.cl")) + R1_BEFORE
    ctx = cl.create_some_context(interactive=False)
    q = cl.CommandQueue(ctx)
    prg = cl.Program(ctx, src).build("-cl-std=CL1.2 -cl-denorms-are-zero")
    k_r2old, k_r1old, k_r1, k_r2, k_dir = (cl.Kernel(prg, n) for n in (
        "flow_combine", "flow_combine_r1_before", "flow_combine_r1", "flow_combine_r2", "flow_direction_r1"))
    cells, nxp = nx * ny, (nx + 7) // 8 * 8
    mf, U, L = cl.mem_flags, np.uint32, np.uint64
    rng = np.random.default_rng(0)
    s4 = rng.standard_normal((3 * nl, ny, nx, 4)).astype(np.float32)
    blocks = np.zeros((3 * nl, ny, nxp, 4), np.float32)
    blocks[:, :, :nx] = s4
    blocks = blocks.reshape(3 * nl, ny, nxp // 8, 8, 4).transpose(0, 1, 2, 4, 3).copy()
    scr4 = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=s4)
    scrb = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=blocks)
    scr2 = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=s4[..., :2].copy())
    b2 = np.zeros((3 * nl, ny, nxp, 2), np.float32)  # rank one in blocks: re[8], im[8]
    b2[:, :, :nx] = s4[..., :2]
    scr2b = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                      hostbuf=b2.reshape(3 * nl, ny, nxp // 8, 8, 2).transpose(0, 1, 2, 4, 3).copy())
    dirs = cl.Buffer(ctx, mf.READ_WRITE, ny * nxp * 8)
    k_dir(q, ((nx + 7) // 8, ny), None, U(ny), U(nx), U(1), dirs)  # odd: the rigid pixel grid
    def ramps(n):  # unit complex values, as the host's e^{-i k d t}
        ph = rng.random((2 * nl, n)) * 2 * np.pi
        return cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                         hostbuf=np.stack([np.cos(ph), np.sin(ph)], -1).astype(np.float32))

    rx, ry = ramps(nx), ramps(ny)
    rxh = np.empty((2 * nl, nx, 2), np.float32)
    cl.enqueue_copy(q, rxh, rx)
    rxb = np.zeros((2 * nl, nxp, 2), np.float32)  # flow_combine_r1's x ramps in blocks: re[8], im[8]
    rxb[:, :nx] = rxh
    rxb = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                    hostbuf=rxb.reshape(2 * nl, nxp // 8, 8, 2).transpose(0, 1, 3, 2).copy())
    ox, oy = cl.Buffer(ctx, mf.READ_WRITE, cells * 8), cl.Buffer(ctx, mf.READ_WRITE, cells * 8)
    g1, g8 = (nx, ny), ((nx + 7) // 8, ny)
    runs = {
        "flow_combine (float4, 1 cell/item)": lambda lay: k_r2old(q, g1, None, U(ny), U(nx), U(nl), scr4, L(cells), lay,
                                                                   rx, ry, ox, oy, U(1), U(0), U(0)),
        "flow_combine_r1 before (per-cell direction)": lambda lay: k_r1old(q, g8, None, U(ny), U(nx), U(nl), scr2,
                                                                        L(cells), lay, rx, ry, ox, oy, U(1)),
        "flow_combine_r1 (blocks of 8, direction table)": lambda lay: k_r1(q, g8, None, U(ny), U(nx), U(nl), scr2b,
                                                                           L(ny * nxp), lay, rxb, ry, ox, oy, dirs),
        "flow_combine_r2 (blocks of 8)": lambda lay: k_r2(q, g8, None, U(ny), U(nx), U(nl), scrb, L(ny * nxp), lay, rx,
                                                           ry, ox, oy),
    }

    def out():
        x, y = np.empty((ny, nx, 2), np.float32), np.empty((ny, nx, 2), np.float32)
        cl.enqueue_copy(q, x, ox), cl.enqueue_copy(q, y, oy)
        return np.stack([x, y])

    load = os.getloadavg()[0]
    print(f"# Frozen-flow combine, one pair, {nl} layers on {ny}x{nx} ({ctx.devices[0].name}; "
          f"{os.cpu_count()} CPUs, load average {load:.1f})\n")
    print("| case | kernel | time per pair (best of %d) | ratio to flow_combine_r1 before | max error (r1: vs before, "
          "r2: vs float4) / rms |" % a.repeat)
    print("|---|---|---|---|---|")
    for case, w in (("rigid (1 screen/layer)", [1, 0, 1, 0, 0]), ("coarse (2 slots)", [0.8, 0.6, 0.7, 0.7, 0]),
                    ("crossfaded (3 slots)", [0.8, 0.6, 0.5, 0.7, 0.5])):
        lay = np.array([[3 * j, 3 * j + 1, 3 * j + 2] + w for j in range(nl)], np.float32)
        layb = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=lay)
        best = dict.fromkeys(runs, np.inf)
        for _ in range(a.repeat):  # interleaved, so that a shared machine's load hits all alike
            for name, f in runs.items():
                f(layb), q.finish()
                t0 = time.perf_counter()
                f(layb), q.finish()
                best[name] = min(best[name], time.perf_counter() - t0)
        errs = {}
        for a_, b_ in (("flow_combine (float4, 1 cell/item)", "flow_combine_r2 (blocks of 8)"),
                       ("flow_combine_r1 before (per-cell direction)", "flow_combine_r1 (blocks of 8, direction table)")):
            runs[a_](layb), q.finish()
            ref = out()
            runs[b_](layb), q.finish()
            errs[b_] = np.abs(out().astype(np.float64) - ref).max() / np.sqrt(np.mean(ref.astype(np.float64) ** 2))
        base = best["flow_combine_r1 before (per-cell direction)"]
        for name, t in best.items():
            e = f"{errs[name]:.1e}" if name in errs else ""
            print(f"| {case} | {name} | {1e3 * t:.1f} ms | {t / base:.2f}x | {e} |", flush=True)


    if a.alias:
        alias(ctx, q, a, runs["flow_combine_r2 (blocks of 8)"], ox, oy, rx, ry, rng)


def alias(ctx, q, a, r2, ox, oy, rx, ry, rng):
    ny, nx, nl, npairs = a.grid[0], a.grid[1], a.layers, a.alias
    src = "".join(open(os.path.join(ROOT, f)).read() for f in ("noise.cl", "flow_alias.cl")) + ALIAS_ADD_BEFORE
    prg = cl.Program(ctx, src).build("-cl-std=CL1.2 -cl-denorms-are-zero")
    k_add, k_before = cl.Kernel(prg, "flow_alias_add"), cl.Kernel(prg, "flow_alias_add_before")
    mf, U, L = cl.mem_flags, np.uint32, np.uint64
    slot = 8 * (ny // 2 + 1) * ((nx + 7) // 8 * 8)  # rows 0 .. ny/2 of U, V in blocks of eight cells
    scr = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                    hostbuf=rng.standard_normal(2 * npairs * slot).astype(np.float32))
    lay = np.array([[3 * j, 3 * j + 1, 3 * j + 2, 1, 0, 1, 0, 0] for j in range(nl)], np.float32)
    layb = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=lay)
    ph = np.exp(-2j * np.pi * rng.random((npairs, 2)))
    phb = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                    hostbuf=np.stack([ph.real, ph.imag], -1).reshape(npairs, 4).astype(np.float32))
    print(f"\n| alias pairs on {ny}x{nx} | flow_combine_r2 (rigid, {nl} layers) | flow_alias_add before | "
          "flow_alias_add | add / combine | now / before | max difference |")
    print("|---|---|---|---|---|---|---|")
    for case, second in (("one window", 0), ("window change", 1)):
        idx = np.array([[2 * p, 2 * p + second, nl - 1, 0] for p in range(npairs)], np.uint32)
        idxb = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=idx)
        g = ((nx + 7) // 8, ny // 2 + 1)
        runs = {"r2": lambda: r2(layb),
                "before": lambda: k_before(q, g, None, U(ny), U(nx), U(npairs), scr, L(slot), idxb, phb, rx, ry, ox,
                                           oy),
                "add": lambda: k_add(q, g, None, U(ny), U(nx), U(npairs), scr, L(slot), idxb, phb, rx, ry, ox, oy)}
        best = dict.fromkeys(runs, np.inf)
        for _ in range(a.repeat):
            for name, f in runs.items():
                f(), q.finish()
                t0 = time.perf_counter()
                f(), q.finish()
                best[name] = min(best[name], time.perf_counter() - t0)
        res = []
        for name in ("before", "add"):
            runs["r2"](), runs[name](), q.finish()
            x, y = np.empty((ny, nx, 2), np.float32), np.empty((ny, nx, 2), np.float32)
            cl.enqueue_copy(q, x, ox), cl.enqueue_copy(q, y, oy)
            res.append(np.stack([x, y]))
        print(f"| {npairs}, {case} | {1e3 * best['r2']:.1f} ms | {1e3 * best['before']:.1f} ms | "
              f"{1e3 * best['add']:.1f} ms | {best['add'] / best['r2']:.2f} | {best['add'] / best['before']:.2f} | "
              f"{np.abs(res[1] - res[0]).max():.1e} |", flush=True)


if __name__ == "__main__":
    main()
