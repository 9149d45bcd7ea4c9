"""Where the scatter's time goes on an exposure's sub-frames, and what one search per
tile for a batch of sub-frames saves (kernels/warp.cl, docs/exposure.md "Cost").

fig10 at SIZE^2 RGB (test chart), wind 1 m/s, 4 layers, 30 frames/s, the default
geometry; the K sub-frame fields of one 10 ms frame from Simulator.field_at. The kernels
of kernels/warp.cl run through pyopencl on the default OpenCL device:
- the parts of one sub-frame's scatter: cells + quadtree, the whole tile kernel, and
  variants built from the same source that stop after the search (walk + leaf masks +
  weights + bucket sort), after the walk and masks, after the walk alone (the sweep is
  the difference);
- one frame's warps, (a) per sub-frame (cells, tree, warp_scatter / warp_scatter_acc, what
  exposure.c did before) against (b) the batch (cells and trees, the union tree,
  warp_tile_cells, warp_scatter_listed per sub-frame), interleaved in one process; the
  frames are compared bit for bit.
Nothing is asserted.

    python3 bench/bench_exposure_scatter.py [--size 1024] [--exposure 0.01] [--reps 5]
"""
import argparse
import os
import time

import numpy as np
import pyopencl as cl

import turb
from turb.chart import test_chart

HERE = os.path.dirname(os.path.abspath(__file__))


def batch_max(h, w, most=8, budget=96 << 20):
    """turb__warp_batch_max (libturb/src/imaging/warp.c): the largest batch whose extra
    fields, splat positions, quadtrees, union tree and lists fit TURB_WARP_BATCH_BYTES."""
    ncx, ncy = -(-w // 4), -(-h // 4)
    nodes, nx, ny = 0, ncx, ncy
    while True:
        nodes += nx * ny
        if nx == 1 and ny == 1:
            break
        nx, ny = -(-nx // 2), -(-ny // 2)
    slot, tiles = ncx * ncy * 64 + nodes * 16, -(-w // 8) * -(-h // 16)
    n = most
    while n > 1 and (n - 1) * (h * w * 8 + slot) + nodes * 16 + tiles * 128 * 4 > budget:
        n -= 1
    return n


def variants(src):
    """warp.cl with optional early exits: SEARCH_ONLY (no sweep), WALK_ONLY (no leaf
    weights), NOMASK (no leaf masks either)."""
    mark = "    /* 3. The rows j of the tile"
    src = src.replace(mark, "#if SEARCH_ONLY\n    out[(size_t)(ty0 * width + tx0) * CH] = (float)bstart[NBUCKET] + "
                      "(float)perm[0];\n    return 0;\n#endif\n" + mark, 1)
    leaf = "    uint m = warp_cell_mask(pos + CELL * CELL * idx, tx0, ty0, tw, th);\n    if (!m) return 0;\n"
    assert leaf in src
    return src.replace(leaf, "#if NOMASK\n    ++*ns;\n    return 0;\n#endif\n" + leaf +
                       "#if WALK_ONLY\n    *ns += popcount(m);\n    return 0;\n#endif\n", 1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--exposure", type=float, default=0.01)
    ap.add_argument("--reps", type=int, default=5)
    a = ap.parse_args()
    n = a.size
    sim = turb.Simulator(turb.preset("fig10"), (n, n), blur="none", wind=(1.0, 0.0), frame_rate=30.0, layers=4,
                         measure_error=False, geometry="spherical", exposure=a.exposure)
    K, E = sim.exposure_subframes, sim.info["exposure_frames"]
    flds = [np.ascontiguousarray(sim.field_at(1000 + (k + 0.5) * E / K), dtype=np.float32) for k in range(K)]
    sim.close()
    img = test_chart(n, n)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    img = np.ascontiguousarray(img, dtype=np.float32)

    ctx = cl.create_some_context(interactive=False)
    q = cl.CommandQueue(ctx)
    dev = ctx.devices[0]
    seg = 16 if dev.native_vector_width_float >= 16 else 8
    src = variants(open(os.path.join(HERE, "..", "kernels", "warp.cl")).read())
    base = f"-DTURB_WARP_C=3 -DTURB_WARP_TILE=16 -DTURB_WARP_SEG={seg} "
    progs = {k: cl.Program(ctx, src).build(base + d) for k, d in
             [("full", ""), ("search", "-DSEARCH_ONLY=1"), ("walk+masks", "-DSEARCH_ONLY=1 -DWALK_ONLY=1"),
              ("walk", "-DSEARCH_ONLY=1 -DNOMASK=1")]}
    P = progs["full"]
    kc, kr, ks, ka = (cl.Kernel(P, k) for k in ("warp_cells", "warp_reduce", "warp_scatter", "warp_scatter_acc"))
    ku, kt, kl = (cl.Kernel(P, k) for k in ("warp_box_union", "warp_tile_cells", "warp_scatter_listed"))
    kvar = {k: cl.Kernel(p, "warp_scatter") for k, p in progs.items()}
    mf = cl.mem_flags
    bimg = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=img)
    bf = [cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=f) for f in flds]
    outa, outb = cl.Buffer(ctx, mf.READ_WRITE, img.nbytes), cl.Buffer(ctx, mf.READ_WRITE, img.nbytes)
    ncx = ncy = (n + 3) // 4
    lv, (nx, ny, off) = [], (ncx, ncy, 0)
    while True:
        lv.append((nx, ny, off))
        off += nx * ny
        if nx == 1 and ny == 1:
            break
        nx, ny = (nx + 1) // 2, (ny + 1) // 2
    trees = [cl.Buffer(ctx, mf.READ_WRITE, off * 16) for _ in range(K)]
    poss = [cl.Buffer(ctx, mf.READ_WRITE, ncx * ncy * 64) for _ in range(K)]
    utree = cl.Buffer(ctx, mf.READ_WRITE, off * 16)
    ngx, ngy = (n + seg - 1) // seg, (n + 15) // 16
    lists = cl.Buffer(ctx, mf.READ_WRITE, ngx * ngy * 128 * 4)
    ovf = cl.Buffer(ctx, mf.READ_WRITE, 8)
    i32, f32 = np.int32, np.float32
    G, dims = (ngx, ngy), (i32(n), i32(n), i32(ncx), i32(ncy), i32(len(lv)))

    def reduce(t):
        for lo, hi in zip(lv, lv[1:]):
            kr(q, hi[:2], None, i32(lo[0]), i32(lo[1]), i32(hi[0]), i32(hi[1]), i32(lo[2]), i32(hi[2]), t)

    def tree(f, t, p):
        kc(q, (ncx, ncy), None, i32(n), i32(n), i32(ncx), i32(ncy), f, t, ovf, p)
        reduce(t)

    def scale(k):
        return f32(1.0 / K if k == K - 1 else 1.0)

    def per_subframe():
        for k in range(K):
            tree(bf[k], trees[0], poss[0])
            if k == 0:
                ks(q, G, (1, 1), *dims, bimg, bf[k], trees[0], poss[0], outa, ovf)
            else:
                ka(q, G, (1, 1), *dims, bimg, bf[k], trees[0], poss[0], outa, ovf, scale(k))

    # batches as plan/exposure.c takes them: at most batch_max, K split evenly
    batches = -(-K // batch_max(n, n))
    B = -(-K // batches)

    def batch():
        for k0 in range(0, K, B):
            ks_ = range(k0, min(K, k0 + B))
            for k in ks_:
                tree(bf[k], trees[k], poss[k])
            cl.enqueue_copy(q, utree, trees[k0], byte_count=ncx * ncy * 16)
            for k in ks_[1:]:
                ku(q, (ncx * ncy,), None, i32(ncx * ncy), utree, trees[k])
            reduce(utree)
            kt(q, G, None, *dims, utree, lists)
            for k in ks_:
                kl(q, G, (1, 1), *dims, bimg, bf[k], trees[k], poss[k], outb, ovf, lists, i32(k > 0), scale(k))

    def tm(f):
        f()
        q.finish()
        ts = []
        for _ in range(a.reps):
            t0 = time.perf_counter()
            f()
            q.finish()
            ts.append(time.perf_counter() - t0)
        return 1e3 * np.median(ts)

    print(f"# The scatter on exposure sub-frames (bench/bench_exposure_scatter.py)\n\n{n}^2 RGB fig10, wind 1 m/s, "
          f"4 layers, 30 frames/s, spherical; exposure {1e3 * a.exposure:g} ms = {E:.3g} frames, K = {K} sub-frames. "
          f"Device: {dev.name} (SEG {seg}); {os.cpu_count()} cores; {time.strftime('%Y-%m-%d %H:%M')}.\n")
    t_tree = tm(lambda: tree(bf[0], trees[0], poss[0]))
    parts = {k: tm(lambda k=k: kvar[k](q, G, (1, 1), *dims, bimg, bf[0], trees[0], poss[0], outa, ovf))
             for k in progs}
    print("| part of one sub-frame's scatter | ms (median) |\n|---|---|")
    print(f"| cells + quadtree | {t_tree:.1f} |")
    print(f"| tile kernel, whole | {parts['full']:.1f} |")
    print(f"| search: walk + leaf masks + weights + bucket sort | {parts['search']:.1f} |")
    print(f"| walk + leaf masks | {parts['walk+masks']:.1f} |")
    print(f"| walk alone | {parts['walk']:.1f} |")
    print(f"| sweep (whole - search) | {parts['full'] - parts['search']:.1f} |")
    per_subframe()
    batch()
    q.finish()
    fa, fb = np.empty_like(img), np.empty_like(img)
    cl.enqueue_copy(q, fa, outa)
    cl.enqueue_copy(q, fb, outb)
    L = np.empty(ngx * ngy * 128, np.int32)
    cl.enqueue_copy(q, L, lists)
    L = L.reshape(-1, 128)[:, 0]
    ta, tb = [], []
    for _ in range(a.reps):
        ta.append(tm(per_subframe))
        tb.append(tm(batch))
    ta, tb = np.array(ta), np.array(tb)
    print(f"\nOne frame's {K} warps (batches of {B}): per sub-frame {np.median(ta):.1f} ms ({np.median(ta) / K:.1f} per sub-frame), "
          f"batch {np.median(tb):.1f} ms ({np.median(tb) / K:.1f}); batch / per sub-frame {np.median(tb / ta):.3f} "
          f"(median of {a.reps} interleaved pairs); frames bit for bit: {np.array_equal(fa.view(np.uint32), fb.view(np.uint32))}; "
          f"leaves per tile list: mean {L[L >= 0].mean():.1f}, max {L.max()}, lists overflowed {(L < 0).sum()} of "
          f"{L.size}. Load average {os.getloadavg()[0]:.1f} at the end.")


if __name__ == "__main__":
    main()
