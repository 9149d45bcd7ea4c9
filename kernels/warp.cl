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
 *   1. warp_cells: per cell of CELL x CELL sources, the range of e (erange)
 *      and the bounding box of the displaced positions (quadtree level 0);
 *      warp_reduce: the upper levels (union of 2 x 2 children).
 *   2. warp_scatter, one work-group per output tile of SEG x TILE pixels.
 *      Work-item 0 walks the quadtree depth first (children in row-major
 *      order) down to the cells whose box comes within FILL_R px of the
 *      tile, so the search is local whatever the size of the displacement,
 *      and keeps the sources of those cells whose splat (of radius FILL_R)
 *      touches the tile, with their integer position i and weights
 *      (1 - f, f), bucketed by row i.y with a stable counting sort. The
 *      order of the kept sources is the quadtree's (Z) order of the cells
 *      whatever the tile: the sums do not depend on the tile size.
 *   3. Work-item j computes the row segment (tx0 .. tx0 + SEG - 1, ty0 + j),
 *      one pixel per vector lane, from the two buckets i.y = j - 1, j.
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
 * and keeps at most MAX_SRC sources. A tile that hits a bound (only for
 * fields whose displacement changes by tens of pixels from pixel to pixel,
 * e.g. noise of tens of pixels) keeps what it found so far, its missing
 * splats are filled like holes, and it is counted in *overflow.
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
#define TILE TURB_WARP_TILE /* rows of an output tile = work-group size (<= 64) */
#define SEG 8               /* pixels per row segment (work-item), one per vector lane */
#define floatS float8
#define intS int8
#define vstoreS vstore8
#define LANES ((int8)(0, 1, 2, 3, 4, 5, 6, 7))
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

/* ---- bilinear sampling with clamped coordinates ----
 * Samples are taken at an integer pixel o plus an offset d (d = -e), and the
 * fraction is computed from d: o + d alone would lose ulp(o) (6e-5 px at
 * 1000 px). floor() and ceil() are slow library calls on PoCL (they made the
 * gather 2.5x slower): the clamped, non-negative coordinate is truncated.
 * (Some equivalent forms of the fraction clamp, e.g. clamp() or ?:, are
 * 1.5-3x slower on PoCL 3.1 than fmin(fmax()).) */

inline float2 warp_sample_field(__global const float2 *field, int width, int height, int ox, int oy,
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

inline void warp_sample_image(__global const float *image, int width, int height, int ox, int oy, float dx,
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
inline void warp_gather_pixel(__global const float *image, __global const float2 *field, int width,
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

/* erange[c] = (min ex, max ex, min ey, max ey) over the cell's pixels;
 * box[c] = (x0, x1, y0, y1) bounding the displaced positions p + e(p). A cell
 * whose displacement varies by more than MAX_SPREAD px ("wild": the field
 * shreds the image there; a physical distortion varies by a few px) gets an
 * empty box (x0 > x1), so its sources are never splatted and its pixels are
 * filled as holes: this bounds the work for any field. It is counted in
 * counts[1]. All-NaN cells get an empty box too. */
__kernel void warp_cells(int width, int height, int ncx, int ncy, __global const float2 *field,
                         __global float4 *erange, __global float4 *box, __global int *counts)
{
    int cx = get_global_id(0), cy = get_global_id(1);
    if (cx >= ncx || cy >= ncy) return;
    int x0 = cx * CELL, y0 = cy * CELL;
    int x1 = min(x0 + CELL, width) - 1, y1 = min(y0 + CELL, height) - 1;
    float4 r = (float4)(INFINITY, -INFINITY, INFINITY, -INFINITY);
    for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) {
            float2 e = field[y * width + x];
            r = (float4)(fmin(r.x, e.x), fmax(r.y, e.x), fmin(r.z, e.y), fmax(r.w, e.y));
        }
    int c = cy * ncx + cx;
    erange[c] = r;
    float4 b = (float4)((float)x0 + r.x, (float)x1 + r.y, (float)y0 + r.z, (float)y1 + r.w);
    if (r.y - r.x > MAX_SPREAD || r.w - r.z > MAX_SPREAD) {
        b = (float4)(INFINITY, -INFINITY, INFINITY, -INFINITY);
        atomic_inc(counts + 1);
    }
    box[c] = b;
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

/* floor(e) and the splat weights (1 - f, f), f = e - floor(e), of a float4 of
 * displacements (|e| < 2^31), each weight with a relative error < 1e-7. */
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

__kernel __attribute__((reqd_work_group_size(1, TILE, 1)))
void warp_scatter(int width, int height, int ncx, int ncy, int nlevels, __global const float *image,
                  __global const float2 *field, __global const float4 *erange,
                  __global const float4 *tree, __global float *out, __global int *overflow)
{
    __local short2 si[MAX_SRC];      /* kept sources: floor(q) - (tx0, ty0) */
    __local float4 sw[MAX_SRC];      /* their weights (1 - fx, fx, 1 - fy, fy) */
    __local int sidx[MAX_SRC];       /* their pixel index y*W + x */
    __local ushort perm[MAX_SRC];    /* kept sources sorted by row bucket */
    __local int bstart[NBUCKET + 1];
    const int tx0 = (int)get_group_id(0) * SEG, ty0 = (int)get_group_id(1) * TILE;

    if (get_local_id(1) == 0) {
        /* tile pixels relative to (tx0, ty0): [0, tw) x [0, th) */
        const int tw = min(SEG, width - tx0), th = min(TILE, height - ty0);
        int off[MAX_LEVELS], nx[MAX_LEVELS], ny[MAX_LEVELS];
        off[0] = 0, nx[0] = ncx, ny[0] = ncy;
        for (int l = 1; l < nlevels; ++l) {
            off[l] = off[l - 1] + nx[l - 1] * ny[l - 1];
            nx[l] = (nx[l - 1] + 1) / 2, ny[l] = (ny[l - 1] + 1) / 2;
        }
        /* Cells whose displaced box comes within FILL_R of the tile (a splat of
         * radius 2 from q touches the pixels o with |q - o| < 2), depth first;
         * each leaf found contributes its sources whose splat touches the
         * tile: i - (tx0, ty0) in [-2, tw] x [-2, th] (radius 2 reaches
         * i - 1 .. i + 2). */
        const float bx0 = (float)tx0 - FILL_R, bx1 = (float)(tx0 + tw - 1) + FILL_R;
        const float by0 = (float)ty0 - FILL_R, by1 = (float)(ty0 + th - 1) + FILL_R;
        const float4 col = (float4)(0.0f, 1.0f, 2.0f, 3.0f);
        int count[NBUCKET];
        for (int b = 0; b < NBUCKET; ++b) count[b] = 0;
        uint stack[3 * MAX_LEVELS + 4];
        int sp = 0, ns = 0, visits = 0, full = 0;
        stack[sp++] = (uint)(nlevels - 1) << 27; /* the root: level nlevels-1, index 0 */
        while (sp > 0 && !full) {
            uint node = stack[--sp];
            int l = (int)(node >> 27), idx = (int)(node & 0x7FFFFFFu);
            if (++visits > MAX_VISIT) {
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
            const int cx0 = (idx % ncx) * CELL, cy0 = (idx / ncx) * CELL;
            const float4 er = erange[idx];
            const int cy1 = min(cy0 + CELL, height) - 1;
            /* rows that can land in (by0 - 1, by1 + 1), clamped to the cell */
            const int ly = max(cy0, warp_ceil_i(fmax(by0 - 1.0f - er.w, (float)cy0 - 1.0f)));
            const int hy = min(cy1, warp_floor_i(fmin(by1 + 1.0f - er.z, (float)cy1 + 1.0f)));
            const int ncol = min(CELL, width - cx0); /* 4, or fewer at the right edge */
            const float4 pxc = (float)cx0 + col;
            for (int py = ly; py <= hy && !full; ++py) {
                __global const float2 *fr = field + py * width + cx0;
                float4 ex, ey; /* one cell row of 4 sources */
                if (ncol == CELL) {
                    float8 d = vload8(0, (__global const float *)fr);
                    ex = d.even, ey = d.odd;
                } else {
                    ex = (float4)(fr[0].x, ncol > 1 ? fr[1].x : NAN, ncol > 2 ? fr[2].x : NAN, NAN);
                    ey = (float4)(fr[0].y, ncol > 1 ? fr[1].y : NAN, ncol > 2 ? fr[2].y : NAN, NAN);
                }
                /* coarse test in float (also bounds e before the int conversions) */
                float4 qx = pxc + ex, qy = (float)py + ey;
                int4 keep = (qx > bx0 - 1.0f) & (qx < bx1 + 1.0f) & (qy > by0 - 1.0f) & (qy < by1 + 1.0f);
                if (!any(keep)) continue;
                ex = select((float4)(0.0f), ex, keep), ey = select((float4)(0.0f), ey, keep);
                float4 wax, wbx, way, wby;
                int4 ix = convert_int4(pxc) - tx0 + warp_split4(ex, &wax, &wbx);
                int4 iy = (py - ty0) + warp_split4(ey, &way, &wby);
                keep &= (ix >= -2) & (ix <= tw) & (iy >= -2) & (iy <= th);
                int base = py * width + cx0;
#define WARP_KEEP(L, I)                                                               \
    if (keep.L) {                                                                     \
        if (ns == MAX_SRC) {                                                          \
            full = 1;                                                                 \
            break;                                                                    \
        }                                                                             \
        si[ns] = (short2)((short)ix.L, (short)iy.L);                                  \
        sw[ns] = (float4)(wax.L, wbx.L, way.L, wby.L);                                \
        sidx[ns] = base + I;                                                          \
        ++count[iy.L + 2];                                                            \
        ++ns;                                                                         \
    }
                do { /* a block that WARP_KEEP can break out of */
                    WARP_KEEP(s0, 0)
                    WARP_KEEP(s1, 1)
                    WARP_KEEP(s2, 2)
                    WARP_KEEP(s3, 3)
                } while (0);
#undef WARP_KEEP
            }
        }
        /* stable counting sort by row bucket i.y + 2 */
        int pos[NBUCKET];
        bstart[0] = 0;
        for (int b = 0; b < NBUCKET; ++b) pos[b] = bstart[b], bstart[b + 1] = bstart[b] + count[b];
        for (int k = 0; k < ns; ++k) perm[pos[si[k].y + 2]++] = (ushort)k;
        if (full) atomic_inc(overflow); /* overflow[0]; overflow[1] counts the wild cells */
    }
    barrier(CLK_LOCAL_MEM_FENCE);

    /* 3. the row segment of work-item j */
    const int j = (int)get_local_id(1), oy = ty0 + j;
    if (oy >= height) return;
    const intS lane = LANES;
    /* radius 1: rows i.y = j - 1 (weight f) and j (1 - f): buckets j + 1, j + 2 */
    floatS acc[CH], wsum = (floatS)(0.0f);
    for (int c = 0; c < CH; ++c) acc[c] = (floatS)(0.0f);
    for (int k = bstart[j + 1], end = bstart[j + 3]; k < end; ++k) {
        int s = perm[k];
        short2 i = si[s];
        float4 w4 = sw[s];
        float wy = i.y == j ? w4.z : w4.w;
        intS dx = lane - (int)i.x;
        floatS w = (select((floatS)(0.0f), (floatS)(w4.x), dx == 0) + select((floatS)(0.0f), (floatS)(w4.y), dx == 1)) * wy;
        __global const float *g = image + (size_t)sidx[s] * CH;
        wsum += w;
        for (int c = 0; c < CH; ++c) acc[c] += w * g[c];
    }
    float ws[SEG], v[SEG * CH], gv[CH];
    vstoreS(wsum, 0, ws);
    for (int c = 0; c < CH; ++c) vstoreS(acc[c], 0, v + c * SEG);
    int holes = 0;
    for (int i = 0; i < SEG; ++i) holes |= tx0 + i < width && !(ws[i] >= HOLE_T);
    if (holes) {
        /* radius 2 for the lanes that are holes: rows i.y = j - 2 .. j + 1, buckets j .. j + 3;
         * weights (1 - f)/2, (2 - f)/2, (1 + f)/2, f/2 at offsets -1, 0, 1, 2 from i */
        wsum = (floatS)(0.0f);
        for (int c = 0; c < CH; ++c) acc[c] = (floatS)(0.0f);
        for (int k = bstart[j], end = bstart[j + 4]; k < end; ++k) {
            int s = perm[k];
            short2 i = si[s];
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
            for (int c = 0; c < CH; ++c) acc[c] += w * g[c];
        }
        float ws2[SEG], v2[SEG * CH];
        vstoreS(wsum, 0, ws2);
        for (int c = 0; c < CH; ++c) vstoreS(acc[c], 0, v2 + c * SEG);
        for (int i = 0; i < SEG; ++i)
            if (!(ws[i] >= HOLE_T)) {
                ws[i] = ws2[i];
                for (int c = 0; c < CH; ++c) v[c * SEG + i] = v2[c * SEG + i];
            }
    }
    for (int i = 0; i < SEG && tx0 + i < width; ++i) {
        const int ox = tx0 + i;
        __global float *o = out + (size_t)(oy * width + ox) * CH;
        if (ws[i] >= HOLE_T) {
            for (int c = 0; c < CH; ++c) o[c] = v[c * SEG + i] / ws[i];
        } else { /* edge policy: the gather value, clamped coordinates */
            warp_gather_pixel(image, field, width, height, ox, oy, gv);
            for (int c = 0; c < CH; ++c) o[c] = gv[c];
        }
    }
}
