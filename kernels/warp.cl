/* Image warp (paper Sec. 7, Eq. 40): scatter (forward splat) and gather.
 *
 * Layouts: image and out are H x W x C float32 interleaved, image[(y*W + x)*C + c];
 * field is H x W float2, (dx, dy) = displacement along x (columns) and y (rows)
 * in pixels. Built with -DTURB_WARP_C=<channels> -DTURB_WARP_TILE=<rows>.
 *
 * Scatter (Eq. 40). Source pixel p carries g(p) to q = p + e(p) and splats it
 * bilinearly: with i = floor(q) and f = q - i per axis, output pixel i gets
 * the weight (1 - f) and i + 1 the weight f (per axis; the 2D weight is the
 * product). out(o) = sum w g / sum w. Sources whose splat falls outside the
 * frame lose those weights.
 *
 * It is computed as a gather, without atomics and in a fixed order, hence
 * bit-reproducible: every output tile collects the sources that land near it.
 *   1. warp_cells, one work-item per cell of CELL x CELL sources: the bounding
 *      box of the displaced positions (quadtree level 0), and per source its
 *      splat position i = p + floor(e) packed in a uint (cell-major, POS_NONE
 *      where no tile can keep it); warp_reduce: the upper levels (union of
 *      2 x 2 children).
 *   2. warp_scatter, one work-item per output tile of SEG x TILE pixels, walks
 *      the quadtree depth first (children in row-major order) down to the
 *      cells whose box comes within FILL_R px of the tile, so the search is
 *      local whatever the size of the displacement, and keeps those cells'
 *      sources whose splat (of radius FILL_R) touches the tile: i - (tx0, ty0)
 *      in [-2, tw] x [-2, th], one integer test per cell (two 8-lane halves). Their
 *      weights (1 - f, f) are stored with them, bucketed by row i.y with a
 *      stable counting sort. The order of the kept sources is the quadtree's
 *      (Z) order of the cells, then row, then column, whatever the tile: the
 *      sums do not depend on the tile size. (The integer test is exact; the
 *      float box tests of the walk only prune, they never drop a source that
 *      it keeps: rounding is monotone.)
 *   3. The same work-item sweeps the row buckets once: row j (one pixel per
 *      vector lane) sums bucket i.y = j - 1 and then i.y = j, so bucket j ends
 *      row j and starts row j + 1 and each kept source is read once.
 * The weights are computed without cancellation (1 - f is taken as -e when
 * e is in [-1, 0), where f = 1 + e rounds): each has a relative error below
 * 1e-7, also where it is tiny, so pixels covered only by the tails of splats
 * are accurate too.
 *
 * Holes: a pixel whose weight sum is below HOLE_T (the field stretches the
 * image there, or moved the content away from an edge) is filled by
 * normalised convolution with the tent of radius FILL_R = 2 over the same
 * sources (weights (1 - f)/2, (2 - f)/2, (1 + f)/2, f/2 at i - 1 .. i + 2);
 * if that weight sum is also below HOLE_T, by the gather value below with
 * clamped coordinates: the edge policy.
 *
 * Bounded work: cells where e varies by more than MAX_SPREAD px are not
 * splatted (see warp_cells); a tile tests at most MAX_VISIT quadtree nodes
 * and keeps at most MAX_SRC sources. These are the bounds of the earlier
 * SUB = 8 pixel wide tiles, whose frames are kept bit for bit: a SEG = 16
 * wide tile that would hit a bound is rendered as its two 8-wide halves,
 * each with its own search (see warp_tile); a half that hits a bound (only for fields whose
 * displacement changes by tens of pixels from pixel to pixel, e.g. noise of
 * tens of pixels) keeps what it found so far, its missing splats are filled
 * like holes, and it is counted in *overflow.
 *
 * Gather: out(o) = g(o - e(o - e(o))), the backward map with one fixed-point
 * step of the inverse (the first-order map is o - e(o)); e and g sampled
 * bilinearly, coordinates clamped to the frame. */

#ifndef TURB_WARP_C
#define TURB_WARP_C 1
#endif
#ifndef TURB_WARP_TILE
#define TURB_WARP_TILE 16
#endif
#define CH TURB_WARP_C
#define TILE TURB_WARP_TILE /* rows of an output tile (<= 64) */
/* SEG: pixels per row segment (work-item), one per vector lane: 16 where the
 * device's native float vectors are 16 wide (AVX-512: one register), else 8
 * (the host passes -DTURB_WARP_SEG). No call then passes a vector wider than
 * the target's registers, which clang flags on AVX2 (-Wpsabi: a 512-bit
 * argument without AVX-512 changes the ABI). The frames are the same either
 * way: both are those of SUB-wide tiles (see warp_tile). */
#ifndef TURB_WARP_SEG
#define TURB_WARP_SEG 16
#endif
#define SEG TURB_WARP_SEG
#define SUB 8  /* width of the reference tile: the search bounds hold per SUB x TILE sub-tile */
#if SEG == 16
#define floatS float16
#define intS int16
#define vstoreS vstore16
#define vloadS vload16
#define warp_maskS warp_mask16
#define LANES ((int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15))
#elif SEG == 8
#define floatS float8
#define intS int8
#define vstoreS vstore8
#define vloadS vload8
#define warp_maskS warp_mask8
#define LANES ((int8)(0, 1, 2, 3, 4, 5, 6, 7))
#else
#error "TURB_WARP_SEG must be 8 or 16"
#endif
/* The channel loops: unrolled, the sums stay in registers (PoCL 3.1 left the
 * loop rolled and the sums in memory: 1.2x slower at C = 3). Same operations. */
#define UNROLL _Pragma("unroll")
#define CELL 4 /* a cell row is read as one float8: CELL must be 4 */
#ifndef TURB_WARP_MAX_SRC
#define TURB_WARP_MAX_SRC (128 * TILE)
#endif
#define MAX_SRC TURB_WARP_MAX_SRC /* kept sources per tile (<= 65535) */
#define NBUCKET (TILE + 3)        /* row buckets i.y - ty0 in [-2, TILE] */
#define MAX_VISIT 16384 /* quadtree nodes tested per tile */
#define MAX_SPREAD 128.0f /* px: larger variation of e within a cell: a wild cell */
#define MAX_LEVELS 16
#define HOLE_T 1e-3f
#define FILL_R 2.0f
#define POS_NONE 0xFFFFFFFFu /* a source no tile keeps */

/* ---- bilinear sampling with clamped coordinates ----
 * Samples are taken at an integer pixel o plus an offset d (d = -e), and the
 * fraction is computed from d: o + d alone would lose ulp(o) (6e-5 px at
 * 1000 px). floor() and ceil() are slow library calls on PoCL (they made the
 * gather 2.5x slower): the clamped, non-negative coordinate is truncated.
 * (Some equivalent forms of the fraction clamp, e.g. clamp() or ?:, are
 * 1.5-3x slower on PoCL 3.1 than fmin(fmax()).) always_inline: PoCL 3.1 called
 * warp_sample_image out of line in warp_gather (0.86x the time inlined; the
 * same operations). */

inline __attribute__((always_inline)) float2 warp_sample_field(__global const float2 *field, int width, int height, int ox, int oy,
                                float dx, float dy)
{
    float x = fmin(fmax((float)ox + dx, 0.0f), (float)(width - 1)); /* fmax(NaN, 0) = 0 */
    float y = fmin(fmax((float)oy + dy, 0.0f), (float)(height - 1));
    int x0 = (int)x, y0 = (int)y;
    float fx = fmin(fmax(dx - (float)(x0 - ox), 0.0f), 1.0f), fy = fmin(fmax(dy - (float)(y0 - oy), 0.0f), 1.0f);
    int x1 = min(x0 + 1, width - 1), y1 = min(y0 + 1, height - 1);
    float2 a = field[y0 * width + x0], b = field[y0 * width + x1];
    float2 c = field[y1 * width + x0], d = field[y1 * width + x1];
    float2 top = a + fx * (b - a), bot = c + fx * (d - c); /* exact for a constant field */
    return top + fy * (bot - top);
}

inline __attribute__((always_inline)) void warp_sample_image(__global const float *image, int width, int height, int ox, int oy, float dx,
                              float dy, float *v)
{
    float x = fmin(fmax((float)ox + dx, 0.0f), (float)(width - 1));
    float y = fmin(fmax((float)oy + dy, 0.0f), (float)(height - 1));
    int x0 = (int)x, y0 = (int)y;
    float fx = fmin(fmax(dx - (float)(x0 - ox), 0.0f), 1.0f), fy = fmin(fmax(dy - (float)(y0 - oy), 0.0f), 1.0f);
    int x1 = min(x0 + 1, width - 1), y1 = min(y0 + 1, height - 1);
    __global const float *a = image + (size_t)(y0 * width + x0) * CH;
    __global const float *b = image + (size_t)(y0 * width + x1) * CH;
    __global const float *c = image + (size_t)(y1 * width + x0) * CH;
    __global const float *d = image + (size_t)(y1 * width + x1) * CH;
    for (int k = 0; k < CH; ++k) {
        float top = a[k] + fx * (b[k] - a[k]), bot = c[k] + fx * (d[k] - c[k]);
        v[k] = top + fy * (bot - top);
    }
}

/* g(o - e(o - e(o))) */
inline __attribute__((always_inline)) void warp_gather_pixel(__global const float *image, __global const float2 *field, int width,
                              int height, int ox, int oy, float *v)
{
    float2 e0 = field[oy * width + ox];
    float2 e1 = warp_sample_field(field, width, height, ox, oy, -e0.x, -e0.y);
    warp_sample_image(image, width, height, ox, oy, -e1.x, -e1.y, v);
}

__kernel void warp_gather(int width, int height, __global const float *image,
                          __global const float2 *field, __global float *out)
{
    int ox = get_global_id(0), oy = get_global_id(1);
    if (ox >= width || oy >= height) return;
    float v[CH];
    warp_gather_pixel(image, field, width, height, ox, oy, v);
    __global float *o = out + (size_t)(oy * width + ox) * CH;
    for (int k = 0; k < CH; ++k) o[k] = v[k];
}

/* ---- scatter ---- */

/* ceil(a) and floor(a) as int for |a| < 2^31 (truncation, then corrected). */
inline int warp_ceil_i(float a)
{
    int t = (int)a;
    return t + (a > (float)t);
}
inline int warp_floor_i(float a)
{
    int t = (int)a;
    return t - (a < (float)t);
}

/* box[c] = (x0, x1, y0, y1) bounding the displaced positions p + e(p), from
 * the range of e over the cell's pixels (min ex, max ex, min ey, max ey). A cell
 * whose displacement varies by more than MAX_SPREAD px ("wild": the field
 * shreds the image there; a physical distortion varies by a few px) gets an
 * empty box (x0 > x1), so its sources are never splatted and its pixels are
 * filled as holes: this bounds the work for any field. It is counted in
 * counts[1]. All-NaN cells get an empty box too. */
__kernel void warp_cells(int width, int height, int ncx, int ncy, __global const float2 *field,
                         __global float4 *box, __global int *counts, __global uint *pos)
{
    int cx = get_global_id(0), cy = get_global_id(1);
    if (cx >= ncx || cy >= ncy) return;
    int x0 = cx * CELL, y0 = cy * CELL;
    int x1 = min(x0 + CELL, width) - 1, y1 = min(y0 + CELL, height) - 1;
    float4 r = (float4)(INFINITY, -INFINITY, INFINITY, -INFINITY);
    if (x1 - x0 == CELL - 1 && y1 - y0 == CELL - 1) {
        /* a whole cell: its 4 rows as float8 (ex, ey interleaved) and a min/max
         * tree. fmin/fmax pick one of their arguments and skip NaN, so this is
         * the box of the loop below whatever the order (up to the sign of a
         * zero, which x0 + r and the comparisons do not see) */
        __global const float *f = (__global const float *)(field + y0 * width + x0);
        const float8 a = vload8(0, f), b = vload8(0, f + 2 * width), c = vload8(0, f + 4 * width),
                     d = vload8(0, f + 6 * width);
        const float8 mn8 = fmin(fmin(a, b), fmin(c, d)), mx8 = fmax(fmax(a, b), fmax(c, d));
        const float4 mn4 = fmin(mn8.lo, mn8.hi), mx4 = fmax(mx8.lo, mx8.hi);
        const float2 mn = fmin(mn4.lo, mn4.hi), mx = fmax(mx4.lo, mx4.hi); /* (ex, ey) */
        r = (float4)(fmin(r.x, mn.x), fmax(r.y, mx.x), fmin(r.z, mn.y), fmax(r.w, mx.y));
    } else {
        for (int y = y0; y <= y1; ++y)
            for (int x = x0; x <= x1; ++x) {
                float2 e = field[y * width + x];
                r = (float4)(fmin(r.x, e.x), fmax(r.y, e.x), fmin(r.z, e.y), fmax(r.w, e.y));
            }
    }
    int c = cy * ncx + cx;
    float4 b = (float4)((float)x0 + r.x, (float)x1 + r.y, (float)y0 + r.z, (float)y1 + r.w);
    const int wild = r.y - r.x > MAX_SPREAD || r.w - r.z > MAX_SPREAD;
    if (wild) {
        b = (float4)(INFINITY, -INFINITY, INFINITY, -INFINITY);
        atomic_inc(counts + 1);
    }
    box[c] = b;
    /* pos[16 c + 4 r + k], source (x0 + k, y0 + r): its splat position
     * i = p + floor(e) as (i.y + 2) << 16 | (i.x + 2) if i lies in
     * [-2, W] x [-2, H] (what any tile's window [-2, tw] x [-2, th] can
     * reach) and the cell is splatted, else POS_NONE (also for pixels beyond
     * the frame and NaN e). The float test bounds e before the int
     * conversions (it holds wherever the int test does); the int test is
     * exact. */
    const int ncol = x1 - x0 + 1;
    const float4 pxf = (float)x0 + (float4)(0.0f, 1.0f, 2.0f, 3.0f);
    const int4 pxi = x0 + (int4)(0, 1, 2, 3);
    for (int k = 0; k < CELL; ++k) {
        const int y = y0 + k;
        uint4 p = (uint4)(POS_NONE);
        if (!wild && y <= y1) {
            __global const float2 *fr = field + y * width + x0;
            float4 ex, ey;
            if (ncol == CELL) {
                float8 d = vload8(0, (__global const float *)fr);
                ex = d.even, ey = d.odd;
            } else {
                ex = (float4)(fr[0].x, ncol > 1 ? fr[1].x : NAN, ncol > 2 ? fr[2].x : NAN, NAN);
                ey = (float4)(fr[0].y, ncol > 1 ? fr[1].y : NAN, ncol > 2 ? fr[2].y : NAN, NAN);
            }
            const float4 qx = pxf + ex, qy = (float)y + ey;
            int4 ok = (qx > -3.0f) & (qx < (float)(width + 2)) & (qy > -3.0f) & (qy < (float)(height + 2));
            ex = select((float4)(0.0f), ex, ok), ey = select((float4)(0.0f), ey, ok);
            const int4 tx = convert_int4(ex), ty = convert_int4(ey); /* toward zero */
            const int4 ix = pxi + tx + (ex < convert_float4(tx)), iy = y + ty + (ey < convert_float4(ty)); /* floor */
            ok &= (ix >= -2) & (ix <= width) & (iy >= -2) & (iy <= height);
            p = select(p, (as_uint4(iy + 2) << 16) | as_uint4(ix + 2), as_uint4(ok));
        }
        vstore4(p, CELL * c + k, pos);
    }
}

/* One quadtree level: node (i, j) of the (nxd, nyd) level = union of the up to
 * 2 x 2 children (2i.., 2j..) of the (nxs, nys) level below. */
__kernel void warp_reduce(int nxs, int nys, int nxd, int nyd, int src_off, int dst_off,
                          __global float4 *tree)
{
    int i = get_global_id(0), j = get_global_id(1);
    if (i >= nxd || j >= nyd) return;
    float4 u = (float4)(INFINITY, -INFINITY, INFINITY, -INFINITY);
    for (int c = 0; c < 4; ++c) {
        int ci = 2 * i + (c & 1), cj = 2 * j + (c >> 1);
        if (ci < nxs && cj < nys) {
            float4 b = tree[src_off + cj * nxs + ci];
            u = (float4)(fmin(u.x, b.x), fmax(u.y, b.y), fmin(u.z, b.z), fmax(u.w, b.w));
        }
    }
    tree[dst_off + j * nxd + i] = u;
}

/* Two quadtree levels in one launch: node (i, j) of the (nxd, nyd) level and
 * its up to 2 x 2 children of the (nxm, nym) level, each the union of its
 * children in warp_reduce's order, so the nodes are those of two warp_reduce
 * launches bit for bit (half the launches: each costs tens of microseconds on
 * PoCL, more than these nodes' work). */
__kernel void warp_reduce2(int nxs, int nys, int nxm, int nym, int nxd, int nyd, int src_off, int mid_off,
                           int dst_off, __global float4 *tree)
{
    int i = get_global_id(0), j = get_global_id(1);
    if (i >= nxd || j >= nyd) return;
    float4 u = (float4)(INFINITY, -INFINITY, INFINITY, -INFINITY);
    for (int c = 0; c < 4; ++c) {
        int mi = 2 * i + (c & 1), mj = 2 * j + (c >> 1);
        if (mi < nxm && mj < nym) {
            float4 v = (float4)(INFINITY, -INFINITY, INFINITY, -INFINITY);
            for (int d = 0; d < 4; ++d) {
                int ci = 2 * mi + (d & 1), cj = 2 * mj + (d >> 1);
                if (ci < nxs && cj < nys) {
                    float4 b = tree[src_off + cj * nxs + ci];
                    v = (float4)(fmin(v.x, b.x), fmax(v.y, b.y), fmin(v.z, b.z), fmax(v.w, b.w));
                }
            }
            tree[mid_off + mj * nxm + mi] = v;
            u = (float4)(fmin(u.x, v.x), fmax(u.y, v.y), fmin(u.z, v.z), fmax(u.w, v.w));
        }
    }
    tree[dst_off + j * nxd + i] = u;
}

/* floor(e) and the splat weights (1 - f, f), f = e - floor(e), of a float4 of
 * displacements (|e| < 2^31), each weight with a relative error < 1e-7. */
/* The quadtree's levels (warp_cells, warp_reduce): level l has nx[l] x ny[l] nodes
 * from tree[off[l]] on, each the union of its 2 x 2 children. */
inline void warp_tree_levels(int ncx, int ncy, int nlevels, int *off, int *nx, int *ny)
{
    off[0] = 0, nx[0] = ncx, ny[0] = ncy;
    for (int l = 1; l < nlevels; ++l) {
        off[l] = off[l - 1] + nx[l - 1] * ny[l - 1];
        nx[l] = (nx[l - 1] + 1) / 2, ny[l] = (ny[l - 1] + 1) / 2;
    }
}

inline int4 warp_split4(float4 e, float4 *wa, float4 *wb)
{
    int4 t = convert_int4(e);                        /* toward zero */
    int4 fl = t + (e < convert_float4(t));           /* true is -1: floor */
    float4 flf = convert_float4(fl);
    float4 f = e - flf;                              /* exact, except 1 + e for e in (-1, 0) */
    *wb = f;
    *wa = select(1.0f - f, -e, fl == -1);            /* 1 - f = -e exactly there */
    return fl;
}

/* The 8 lanes of a mask as the bits of a uint. */
inline uint warp_mask8(int8 t)
{
    const uint8 bit = as_uint8(t) & (uint8)(1u << 0, 1u << 1, 1u << 2, 1u << 3, 1u << 4, 1u << 5, 1u << 6, 1u << 7);
    const uint4 m4 = bit.lo | bit.hi;
    const uint2 m2 = m4.lo | m4.hi;
    return m2.x | m2.y;
}

#if SEG == 16
/* The 16 lanes of a mask as the bits of a uint. */
inline uint warp_mask16(int16 t)
{
    const uint16 bit = as_uint16(t) & (uint16)(1u << 0, 1u << 1, 1u << 2, 1u << 3, 1u << 4, 1u << 5, 1u << 6, 1u << 7,
                                               1u << 8, 1u << 9, 1u << 10, 1u << 11, 1u << 12, 1u << 13, 1u << 14,
                                               1u << 15);
    const uint8 m8 = bit.lo | bit.hi;
    const uint4 m4 = m8.lo | m8.hi;
    const uint2 m2 = m4.lo | m4.hi;
    return m2.x | m2.y;
}
#endif

/* The sources of a cell (CELL x CELL, row-major) whose packed splat position
 * lies in [-2, tw] x [-2, th] from (tx0, ty0), as the bits of a uint; two
 * 8-lane halves, so that it needs no 16-wide vector. */
inline uint warp_cell_mask(__global const uint *pc, int tx0, int ty0, int tw, int th)
{
    uint m = 0;
    for (int h = 0; h < 2; ++h) {
        const int8 pk = as_int8(vload8(h, pc));
        const int8 rx = (pk & 0xFFFF) - (tx0 + 2), ry = as_int8(as_uint8(pk) >> 16) - (ty0 + 2);
        m |= warp_mask8((rx >= -2) & (rx <= tw) & (ry >= -2) & (ry <= th)) << (8 * h);
    }
    return m;
}

/* A leaf of the search: cell idx's sources whose splat position i lies in
 * [-2, tw] x [-2, th] from (tx0, ty0), in the cell's row-major order, appended to the
 * tile's kept sources (si, sw, sidx; count per row bucket). Returns 1 when MAX_SRC
 * sources are kept and another one reaches the tile (it is not kept), else 0. */
inline __attribute__((always_inline)) int warp_leaf(int width, int height, int ncx, __global const float2 *field,
                                                    __global const uint *pos, const int idx, const int tx0,
                                                    const int ty0, const int tw, const int th, __local short2 *si,
                                                    __local float4 *sw, __local int *sidx, int *count, int *ns)
{
    uint m = warp_cell_mask(pos + CELL * CELL * idx, tx0, ty0, tw, th);
    if (!m) return 0;
    const int cx0 = (idx % ncx) * CELL, cy0 = (idx / ncx) * CELL;
    /* the weights of the cell's 16 sources at once (a whole cell; at
     * the right and bottom edges per source) */
    float wa[CELL * CELL], wb[CELL * CELL], wc[CELL * CELL], wd[CELL * CELL];
    const int wholecell = cx0 + CELL <= width && cy0 + CELL <= height;
    if (wholecell) {
        __global const float *fr = (__global const float *)(field + cy0 * width + cx0);
        const float8 r0 = vload8(0, fr), r1 = vload8(0, fr + 2 * width), r2 = vload8(0, fr + 4 * width),
                     r3 = vload8(0, fr + 6 * width);
        const float8 rows[CELL] = {r0, r1, r2, r3};
        for (int r = 0; r < CELL; ++r) {
            float4 a, b;
            warp_split4(rows[r].even, &a, &b);
            vstore4(a, r, wa), vstore4(b, r, wb);
            warp_split4(rows[r].odd, &a, &b);
            vstore4(a, r, wc), vstore4(b, r, wd);
        }
    }
    __global const uint *pc = pos + CELL * CELL * idx;
    while (m) {
        if (*ns == MAX_SRC) return 1;
        const int k = 31 - clz(m & (0u - m)); /* the lowest set bit */
        m &= m - 1u;
        const uint p = pc[k];
        const int px = cx0 + (k & 3), py = cy0 + (k >> 2);
        const int iy = (int)(p >> 16) - (ty0 + 2);
        float4 w4;
        if (wholecell) {
            w4 = (float4)(wa[k], wb[k], wc[k], wd[k]);
        } else {
            const float2 e = field[py * width + px];
            float4 wax, wbx, way, wby;
            warp_split4((float4)(e.x), &wax, &wbx);
            warp_split4((float4)(e.y), &way, &wby);
            w4 = (float4)(wax.x, wbx.x, way.x, wby.x);
        }
        si[*ns] = (short2)((short)((int)(p & 0xFFFFu) - (tx0 + 2)), (short)iy);
        sw[*ns] = w4;
        sidx[*ns] = py * width + px;
        ++count[iy + 2];
        ++*ns;
    }
    return 0;
}

/* The tile of tw x th pixels at (tx0, ty0), tw <= SEG: steps 2 and 3 above.
 * whole = 1 (a SEG-wide tile): the search is abandoned, nothing written and 1
 * returned, as soon as it hits a bound (more than MAX_VISIT nodes tested or
 * MAX_SRC sources kept); the caller then renders each SUB-wide half with
 * whole = 0, where a tile that hits a bound keeps what it found before
 * (counted in *overflow). A half tests a subset of the nodes that the whole
 * tile tests and keeps a subset of its sources, so where the whole tile hits
 * no bound neither would a half: every SUB x TILE sub-tile is rendered as a
 * SUB-wide tile would render it. Where no bound is hit, a tile keeps all the
 * sources that reach it: the kept sources of a wider tile add only terms
 * with weight exactly 0 to a pixel's sums (x + 0 = x, and the sums start at
 * +0), in the same tree order, so the frame is that of SUB-wide tiles bit for
 * bit. Lanes tw .. SEG - 1 are computed and not written. */
inline int warp_tile(int width, int height, int ncx, int ncy, int nlevels, __global const float *image,
                     __global const float2 *field, __global const float4 *tree, __global const uint *pos,
                     __global float *out, __global int *overflow, __local short2 *si, __local float4 *sw,
                     __local int *sidx, __local ushort *perm, __local int *bstart, const int tx0, const int ty0,
                     const int tw, const int th, const int whole, const int accum, const float scale,
                     __global const int *list)
{
    {
        int off[MAX_LEVELS], nx[MAX_LEVELS], ny[MAX_LEVELS];
        warp_tree_levels(ncx, ncy, nlevels, off, nx, ny);
        /* Cells whose displaced box comes within FILL_R of the tile (a splat of
         * radius 2 from q touches the pixels o with |q - o| < 2), depth first;
         * each leaf found contributes its sources whose splat touches the
         * tile: i - (tx0, ty0) in [-2, tw] x [-2, th] (radius 2 reaches
         * i - 1 .. i + 2). */
        const float bx0 = (float)tx0 - FILL_R, bx1 = (float)(tx0 + tw - 1) + FILL_R;
        const float by0 = (float)ty0 - FILL_R, by1 = (float)(ty0 + th - 1) + FILL_R;
        int count[NBUCKET];
        for (int b = 0; b < NBUCKET; ++b) count[b] = 0;
        uint stack[3 * MAX_LEVELS + 4];
        int sp = 0, ns = 0, visits = 0, full = 0;
        if (list && list[0] >= 0) {
            /* the leaves found by a search of a batch's union boxes (warp_tile_cells), in
             * the tree order: a superset of the leaves of this field's own search, whose
             * extra cells keep no source (their own boxes fail the test, which never drops
             * a source the integer test keeps), and which tests more nodes than this
             * field's search would: the kept sources and the bounds are the search's */
            for (int c = 1; c <= list[0] && !full; ++c)
                if (warp_leaf(width, height, ncx, field, pos, list[c], tx0, ty0, tw, th, si, sw, sidx, count, &ns)) {
                    if (whole) return 1;
                    full = 1;
                }
        } else {
            stack[sp++] = (uint)(nlevels - 1) << 27; /* the root: level nlevels-1, index 0 */
        }
        while (sp > 0 && !full) {
            uint node = stack[--sp];
            int l = (int)(node >> 27), idx = (int)(node & 0x7FFFFFFu);
            if (++visits > MAX_VISIT) {
                if (whole) return 1;
                full = 1;
                break;
            }
            float4 bb = tree[off[l] + idx];
            if (!(bb.y >= bx0 && bb.x <= bx1 && bb.w >= by0 && bb.z <= by1)) continue;
            if (l > 0) {
                int i = idx % nx[l], j = idx / nx[l];
                for (int c = 3; c >= 0; --c) { /* pushed in reverse: popped in row-major order */
                    int ci = 2 * i + (c & 1), cj = 2 * j + (c >> 1);
                    if (ci < nx[l - 1] && cj < ny[l - 1])
                        stack[sp++] = ((uint)(l - 1) << 27) | (uint)(cj * nx[l - 1] + ci);
                }
                continue;
            }
            /* a leaf: cell idx */
            if (warp_leaf(width, height, ncx, field, pos, idx, tx0, ty0, tw, th, si, sw, sidx, count, &ns)) {
                if (whole) return 1;
                full = 1;
            }
        }
        /* stable counting sort by row bucket i.y + 2 */
        int put[NBUCKET];
        bstart[0] = 0;
        for (int b = 0; b < NBUCKET; ++b) put[b] = bstart[b], bstart[b + 1] = bstart[b] + count[b];
        for (int k = 0; k < ns; ++k) perm[put[si[k].y + 2]++] = (ushort)k;
        if (full) atomic_inc(overflow); /* overflow[0]; overflow[1] counts the wild cells */
    }

    /* 3. The rows j of the tile, one pixel per vector lane. Radius 1: row j
     * sums bucket j + 1 (i.y = j - 1, weight fy) and then bucket j + 2
     * (i.y = j, weight 1 - fy), each in the tree order. One sweep over the
     * buckets: bucket j + 2 ends row j and starts row j + 1 (acc1), so each
     * kept source is read once for both rows; every pixel's sum has the same
     * terms in the same order as a row-by-row pass. */
    const intS lane = LANES;
    floatS acc0[CH], acc1[CH], wsum0 = (floatS)(0.0f), wsum1;
    UNROLL for (int c = 0; c < CH; ++c) acc0[c] = (floatS)(0.0f);
    for (int k = bstart[1], end = bstart[2]; k < end; ++k) { /* i.y = -1: row 0, weight fy */
        int s = perm[k];
        short2 i = si[s];
        float4 w4 = sw[s];
        intS dx = lane - (int)i.x;
        floatS w = (select((floatS)(0.0f), (floatS)(w4.x), dx == 0) + select((floatS)(0.0f), (floatS)(w4.y), dx == 1)) * w4.w;
        __global const float *g = image + (size_t)sidx[s] * CH;
        wsum0 += w;
        UNROLL for (int c = 0; c < CH; ++c) acc0[c] += w * g[c];
    }
    for (int j = 0; j < th; ++j) {
        const int oy = ty0 + j;
        wsum1 = (floatS)(0.0f);
        UNROLL for (int c = 0; c < CH; ++c) acc1[c] = (floatS)(0.0f);
        for (int k = bstart[j + 2], end = bstart[j + 3]; k < end; ++k) { /* i.y = j */
            int s = perm[k];
            short2 i = si[s];
            float4 w4 = sw[s];
            intS dx = lane - (int)i.x;
            floatS wx = select((floatS)(0.0f), (floatS)(w4.x), dx == 0) + select((floatS)(0.0f), (floatS)(w4.y), dx == 1);
            floatS w = wx * w4.z, wn = wx * w4.w; /* rows j (1 - fy) and j + 1 (fy) */
            __global const float *g = image + (size_t)sidx[s] * CH;
            wsum0 += w;
            UNROLL for (int c = 0; c < CH; ++c) acc0[c] += w * g[c];
            wsum1 += wn;
            UNROLL for (int c = 0; c < CH; ++c) acc1[c] += wn * g[c];
        }
        /* row j is complete: acc0, wsum0; row j + 1 continues in acc0 */
        floatS ws = wsum0, v[CH];
        UNROLL for (int c = 0; c < CH; ++c) v[c] = acc0[c], acc0[c] = acc1[c];
        wsum0 = wsum1;
        const intS hole = (ws >= HOLE_T) == (intS)(0);
        const uint holes = warp_maskS(hole & (lane < tw));
        if (holes) {
            /* radius 2 for the lanes that are holes: rows i.y = j - 2 .. j + 1, buckets j .. j + 3;
             * weights (1 - f)/2, (2 - f)/2, (1 + f)/2, f/2 at offsets -1, 0, 1, 2 from i.
             * A source reaches lanes i.x - 1 .. i.x + 2 only; one that reaches no
             * hole adds terms of weight exactly 0 to the hole lanes (and the other
             * lanes are not used): it is skipped, the sums are the same. */
            floatS wsum = (floatS)(0.0f), acc[CH];
            UNROLL for (int c = 0; c < CH; ++c) acc[c] = (floatS)(0.0f);
            for (int k = bstart[j], end = bstart[j + 4]; k < end; ++k) {
                int s = perm[k];
                short2 i = si[s];
                const int lo = (int)i.x - 1; /* in [-3, SEG - 1] */
                if (!(holes & (lo >= 0 ? 0xFu << lo : 0xFu >> -lo))) continue;
                float4 w4 = 0.5f * sw[s];
                float4 h4 = 0.5f + w4; /* (1 + w)/2 */
                int oyr = j - i.y;
                float wy = oyr == -1 ? w4.z : oyr == 0 ? h4.z : oyr == 1 ? h4.w : w4.w;
                intS dx = lane - (int)i.x;
                floatS w = select((floatS)(0.0f), (floatS)(w4.x), dx == -1) + select((floatS)(0.0f), (floatS)(h4.x), dx == 0) +
                           select((floatS)(0.0f), (floatS)(h4.y), dx == 1) + select((floatS)(0.0f), (floatS)(w4.y), dx == 2);
                w *= wy;
                __global const float *g = image + (size_t)sidx[s] * CH;
                wsum += w;
                UNROLL for (int c = 0; c < CH; ++c) acc[c] += w * g[c];
            }
            ws = select(ws, wsum, hole);
            UNROLL for (int c = 0; c < CH; ++c) v[c] = select(v[c], acc[c], hole);
        }
        /* out = sum w g / sum w where sum w >= HOLE_T, else the gather value
         * (edge policy, clamped coordinates) */
        __global float *o = out + (size_t)(oy * width + tx0) * CH;
#if CH == 1 || CH == 3
        if (tw == SEG && all(ws >= HOLE_T)) { /* the common case: whole vectors, interleaved */
#if CH == 1
            if (accum)
                vstoreS((vloadS(0, o) + v[0] / ws) * scale, 0, o);
            else
                vstoreS(v[0] / ws, 0, o);
#else
            const floatS q0 = v[0] / ws, q1 = v[1] / ws, q2 = v[2] / ws;
#if SEG == 8
            float8 r0 = (float8)(q0.s0, q1.s0, q2.s0, q0.s1, q1.s1, q2.s1, q0.s2, q1.s2);
            float8 r1 = (float8)(q2.s2, q0.s3, q1.s3, q2.s3, q0.s4, q1.s4, q2.s4, q0.s5);
            float8 r2 = (float8)(q1.s5, q2.s5, q0.s6, q1.s6, q2.s6, q0.s7, q1.s7, q2.s7);
            if (accum) {
                r0 = (vload8(0, o) + r0) * scale, r1 = (vload8(0, o + 8) + r1) * scale;
                r2 = (vload8(0, o + 16) + r2) * scale;
            }
            vstore8(r0, 0, o), vstore8(r1, 0, o + 8), vstore8(r2, 0, o + 16);
#else
            float16 r0 = (float16)(q0.s0, q1.s0, q2.s0, q0.s1, q1.s1, q2.s1, q0.s2, q1.s2, q2.s2, q0.s3, q1.s3, q2.s3,
                                   q0.s4, q1.s4, q2.s4, q0.s5);
            float16 r1 = (float16)(q1.s5, q2.s5, q0.s6, q1.s6, q2.s6, q0.s7, q1.s7, q2.s7, q0.s8, q1.s8, q2.s8, q0.s9,
                                   q1.s9, q2.s9, q0.sa, q1.sa);
            float16 r2 = (float16)(q2.sa, q0.sb, q1.sb, q2.sb, q0.sc, q1.sc, q2.sc, q0.sd, q1.sd, q2.sd, q0.se, q1.se,
                                   q2.se, q0.sf, q1.sf, q2.sf);
            if (accum) {
                r0 = (vload16(0, o) + r0) * scale, r1 = (vload16(0, o + 16) + r1) * scale;
                r2 = (vload16(0, o + 32) + r2) * scale;
            }
            vstore16(r0, 0, o), vstore16(r1, 0, o + 16), vstore16(r2, 0, o + 32);
#endif
#endif
            continue;
        }
#endif
        float q[SEG * CH], wl[SEG];
        UNROLL for (int c = 0; c < CH; ++c) vstoreS(v[c] / ws, 0, q + c * SEG);
        vstoreS(ws, 0, wl);
        for (int i = 0; i < tw; ++i) {
            float gv[CH];
            if (wl[i] >= HOLE_T) {
                UNROLL for (int c = 0; c < CH; ++c) gv[c] = q[c * SEG + i];
            } else {
                warp_gather_pixel(image, field, width, height, tx0 + i, oy, gv);
            }
            if (accum) {
                UNROLL for (int c = 0; c < CH; ++c) o[i * CH + c] = (o[i * CH + c] + gv[c]) * scale;
            } else {
                UNROLL for (int c = 0; c < CH; ++c) o[i * CH + c] = gv[c];
            }
        }
    }
    return 0;
}

/* One scatter tile into out (accum = 0), or added to what out holds: out = (out + warp) * scale
 * (accum = 1; the exposure's running sum of sub-frames, docs/exposure.md: the same
 * float operations as warping into a scratch frame and adding it). */
inline void warp_scatter_tile(int width, int height, int ncx, int ncy, int nlevels, __global const float *image,
                              __global const float2 *field, __global const float4 *tree, __global const uint *pos,
                              __global float *out, __global int *overflow, __local short2 *si, __local float4 *sw,
                              __local int *sidx, __local ushort *perm, __local int *bstart, const int accum,
                              const float scale, __global const int *list)
{
    const int tx0 = (int)get_group_id(0) * SEG, ty0 = (int)get_group_id(1) * TILE;
    /* tile pixels relative to (tx0, ty0): [0, tw) x [0, th) */
    const int tw = min(SEG, width - tx0), th = min(TILE, height - ty0);
    /* a whole tile that hits a search bound returns before it writes anything */
    if (!warp_tile(width, height, ncx, ncy, nlevels, image, field, tree, pos, out, overflow, si, sw, sidx, perm, bstart,
                   tx0, ty0, tw, th, 1, accum, scale, list))
        return;
    /* a search bound: the SUB-wide halves one by one, each with its own bounds */
    warp_tile(width, height, ncx, ncy, nlevels, image, field, tree, pos, out, overflow, si, sw, sidx, perm, bstart, tx0,
              ty0, min(SUB, tw), th, 0, accum, scale, list);
    if (tw > SUB)
        warp_tile(width, height, ncx, ncy, nlevels, image, field, tree, pos, out, overflow, si, sw, sidx, perm, bstart,
                  tx0 + SUB, ty0, tw - SUB, th, 0, accum, scale, list);
}

__kernel __attribute__((reqd_work_group_size(1, 1, 1)))
void warp_scatter(int width, int height, int ncx, int ncy, int nlevels, __global const float *image,
                  __global const float2 *field, __global const float4 *tree, __global const uint *pos, __global float *out,
                  __global int *overflow)
{
    __local short2 si[MAX_SRC];   /* kept sources: floor(q) - (tx0, ty0) */
    __local float4 sw[MAX_SRC];   /* their weights (1 - fx, fx, 1 - fy, fy) */
    __local int sidx[MAX_SRC];    /* their pixel index y*W + x */
    __local ushort perm[MAX_SRC]; /* kept sources sorted by row bucket */
    __local int bstart[NBUCKET + 1];
    warp_scatter_tile(width, height, ncx, ncy, nlevels, image, field, tree, pos, out, overflow, si, sw, sidx, perm,
                      bstart, 0, 1.0f, (__global const int *)0);
}

__kernel __attribute__((reqd_work_group_size(1, 1, 1)))
void warp_scatter_acc(int width, int height, int ncx, int ncy, int nlevels, __global const float *image,
                      __global const float2 *field, __global const float4 *tree, __global const uint *pos,
                      __global float *out, __global int *overflow, const float scale)
{
    __local short2 si[MAX_SRC];   /* kept sources: floor(q) - (tx0, ty0) */
    __local float4 sw[MAX_SRC];   /* their weights (1 - fx, fx, 1 - fy, fy) */
    __local int sidx[MAX_SRC];    /* their pixel index y*W + x */
    __local ushort perm[MAX_SRC]; /* kept sources sorted by row bucket */
    __local int bstart[NBUCKET + 1];
    warp_scatter_tile(width, height, ncx, ncy, nlevels, image, field, tree, pos, out, overflow, si, sw, sidx, perm,
                      bstart, 1, scale, (__global const int *)0);
}

/* ---- one search for a batch of fields (the sub-frames of an exposure) ----
 * The sub-frames of one frame move the image by a pixel or so between them, so their
 * tiles find nearly the same cells. warp_box_union makes the quadtree's level 0 the
 * union of the batch's cell boxes (upper levels: warp_reduce), warp_tile_cells walks it
 * once per tile as warp_tile does and lists the leaves it reaches (tree order), and
 * warp_scatter_listed scatters each field of the batch through its tile's list instead
 * of walking its own tree. Each field's frame is that of warp_scatter_acc bit for bit
 * (see warp_tile). A tile whose union search tests more than MAX_VISIT nodes or reaches
 * more than LIST_MAX leaves gets list[0] = -1: each field then walks its own tree. */
#define LIST_MAX 127
#define LIST_STRIDE (LIST_MAX + 1) /* ints per tile: the count, then the cells */

__kernel void warp_box_union(int n, __global float4 *acc, __global const float4 *box)
{
    int c = get_global_id(0);
    if (c >= n) return;
    float4 a = acc[c], b = box[c];
    acc[c] = (float4)(fmin(a.x, b.x), fmax(a.y, b.y), fmin(a.z, b.z), fmax(a.w, b.w));
}

__kernel void warp_tile_cells(int width, int height, int ncx, int ncy, int nlevels, __global const float4 *tree,
                              __global int *lists)
{
    const int gx = get_global_id(0), gy = get_global_id(1);
    const int tx0 = gx * SEG, ty0 = gy * TILE;
    if (tx0 >= width || ty0 >= height) return;
    const int tw = min(SEG, width - tx0), th = min(TILE, height - ty0);
    /* the tile's list by its place in the frame: the launch's ranges are rounded up */
    __global int *list = lists + (size_t)(gy * ((width + SEG - 1) / SEG) + gx) * LIST_STRIDE;
    int off[MAX_LEVELS], nx[MAX_LEVELS], ny[MAX_LEVELS];
    warp_tree_levels(ncx, ncy, nlevels, off, nx, ny);
    /* warp_tile's test of the whole SEG-wide tile: its halves test within it */
    const float bx0 = (float)tx0 - FILL_R, bx1 = (float)(tx0 + tw - 1) + FILL_R;
    const float by0 = (float)ty0 - FILL_R, by1 = (float)(ty0 + th - 1) + FILL_R;
    uint stack[3 * MAX_LEVELS + 4];
    int sp = 0, nc = 0, visits = 0;
    stack[sp++] = (uint)(nlevels - 1) << 27;
    while (sp > 0) {
        uint node = stack[--sp];
        int l = (int)(node >> 27), idx = (int)(node & 0x7FFFFFFu);
        if (++visits > MAX_VISIT) {
            list[0] = -1;
            return;
        }
        float4 bb = tree[off[l] + idx];
        if (!(bb.y >= bx0 && bb.x <= bx1 && bb.w >= by0 && bb.z <= by1)) continue;
        if (l > 0) {
            int i = idx % nx[l], j = idx / nx[l];
            for (int c = 3; c >= 0; --c) {
                int ci = 2 * i + (c & 1), cj = 2 * j + (c >> 1);
                if (ci < nx[l - 1] && cj < ny[l - 1]) stack[sp++] = ((uint)(l - 1) << 27) | (uint)(cj * nx[l - 1] + ci);
            }
            continue;
        }
        if (nc == LIST_MAX) {
            list[0] = -1;
            return;
        }
        list[++nc] = idx;
    }
    list[0] = nc;
}

/* warp_scatter (accum = 0) or warp_scatter_acc (accum = 1) of one field of the batch,
 * its tile's leaves from lists (warp_tile_cells) */
__kernel __attribute__((reqd_work_group_size(1, 1, 1)))
void warp_scatter_listed(int width, int height, int ncx, int ncy, int nlevels, __global const float *image,
                         __global const float2 *field, __global const float4 *tree, __global const uint *pos,
                         __global float *out, __global int *overflow, __global const int *lists, const int accum,
                         const float scale)
{
    __local short2 si[MAX_SRC];
    __local float4 sw[MAX_SRC];
    __local int sidx[MAX_SRC];
    __local ushort perm[MAX_SRC];
    __local int bstart[NBUCKET + 1];
    __global const int *list =
        lists + (size_t)((int)get_group_id(1) * ((width + SEG - 1) / SEG) + (int)get_group_id(0)) * LIST_STRIDE;
    if (accum)
        warp_scatter_tile(width, height, ncx, ncy, nlevels, image, field, tree, pos, out, overflow, si, sw, sidx, perm,
                          bstart, 1, scale, list);
    else
        warp_scatter_tile(width, height, ncx, ncy, nlevels, image, field, tree, pos, out, overflow, si, sw, sidx, perm,
                          bstart, 0, 1.0f, list);
}
