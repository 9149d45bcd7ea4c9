"""The frozen-flow combine kernels alone (kernels/flow.cl, docs/frozen_flow.md "Cost per frame"):
one frame pair's sum over 4 layers' screens on a pixel grid, on the first OpenCL device
(pyopencl), random screens and ramps. Prints markdown; asserts nothing.

- flow_combine: 2x2 float4 screens, one cell per work-item (the rank-two pixel grid's
  combine before flow_combine_r2; now the wave lattice's);
- flow_combine_r1: rank-one float2 screens, eight cells per work-item (the baseline: the
  rank-one grids' combine, the paper geometry at fig10);
- flow_combine_r2: the same 2x2 screens in blocks of eight cells of a row, eight cells per
  work-item.

Cases: a rigid pair (one screen per layer, the common case) and a crossfaded one (all three
slots active). Error: max |flow_combine_r2 - flow_combine| over the grid, on the same
screens, against the output's rms.
"""
import argparse
import os
import time

import numpy as np
import pyopencl as cl

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "kernels")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grid", type=int, nargs=2, default=[1280, 1536], help="ny nx (1024^2 fig10 flow: 1280 1536)")
    ap.add_argument("--layers", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=8)
    a = ap.parse_args()
    ny, nx, nl = a.grid[0], a.grid[1], a.layers
    src = "".join(open(os.path.join(ROOT, f)).read() for f in ("noise.cl", "flow.cl"))
    ctx = cl.create_some_context(interactive=False)
    q = cl.CommandQueue(ctx)
    prg = cl.Program(ctx, src).build("-cl-std=CL1.2 -cl-denorms-are-zero")
    k_r2old, k_r1, k_r2 = (cl.Kernel(prg, n) for n in ("flow_combine", "flow_combine_r1", "flow_combine_r2"))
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
    def ramps(n):  # unit complex values, as the host's e^{-i k d t}
        ph = rng.random((2 * nl, n)) * 2 * np.pi
        return cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                         hostbuf=np.stack([np.cos(ph), np.sin(ph)], -1).astype(np.float32))

    rx, ry = ramps(nx), ramps(ny)
    ox, oy = cl.Buffer(ctx, mf.READ_WRITE, cells * 8), cl.Buffer(ctx, mf.READ_WRITE, cells * 8)
    g1, g8 = (nx, ny), ((nx + 7) // 8, ny)
    runs = {
        "flow_combine (float4, 1 cell/item)": lambda lay: k_r2old(q, g1, None, U(ny), U(nx), U(nl), scr4, L(cells), lay,
                                                                   rx, ry, ox, oy, U(1), U(0), U(0)),
        "flow_combine_r1 (rank one, baseline)": lambda lay: k_r1(q, g8, None, U(ny), U(nx), U(nl), scr2, L(cells), lay,
                                                                  rx, ry, ox, oy, U(1)),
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
    print("| case | kernel | time per pair (best of %d) | ratio to flow_combine_r1 | max error r2 vs float4 / rms |"
          % a.repeat)
    print("|---|---|---|---|---|")
    for case, w in (("rigid (1 screen/layer)", [1, 0, 1, 0, 0]), ("crossfaded (3 slots)", [0.8, 0.6, 0.5, 0.7, 0.5])):
        lay = np.array([[3 * j, 3 * j + 1, 3 * j + 2] + w for j in range(nl)], np.float32)
        layb = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=lay)
        best = dict.fromkeys(runs, np.inf)
        for _ in range(a.repeat):  # interleaved, so that a shared machine's load hits all alike
            for name, f in runs.items():
                f(layb), q.finish()
                t0 = time.perf_counter()
                f(layb), q.finish()
                best[name] = min(best[name], time.perf_counter() - t0)
        runs[next(iter(runs))](layb), q.finish()
        ref = out()
        runs["flow_combine_r2 (blocks of 8)"](layb), q.finish()
        err = np.abs(out().astype(np.float64) - ref).max() / np.sqrt(np.mean(ref.astype(np.float64) ** 2))
        base = best["flow_combine_r1 (rank one, baseline)"]
        for name, t in best.items():
            e = f"{err:.1e}" if "r2" in name else ""
            print(f"| {case} | {name} | {1e3 * t:.1f} ms | {t / base:.2f}x | {e} |", flush=True)


if __name__ == "__main__":
    main()
