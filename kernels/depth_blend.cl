/* Per-pixel blend of the range planes' fields (docs/depth.md, "Rendering" and
 * "Cost"): alpha(x) = sum_p w_p(x) alpha_p(x), the weights w_p(x) of the pixel's
 * range set once per depth map, for both frames of a two-scale frame pair at once.
 *
 * Each plane's field is read where its synthesis left it: the high part from
 * its pixel grid (real part frame 2m, imaginary part 2m + 1) and the coarse
 * part from its spline rows, combined as synth_two_scale_field combines them
 * (kernels/synth.cl), so no plane's field is written out and read back.
 *
 * The helpers below repeat synth.cl's expressions in the same (default)
 * contraction state, so a plane's field is that of synth_two_scale_field bit
 * for bit: each float of a vector is one pixel's component of one frame, and
 * gets synth.cl's float2 operations on its own. The pixel grids hold per pixel
 * the pair (frame 2m, frame 2m + 1) of one component (ex: x, ey: y); the rows
 * are stored the same way, so that one load gives four pixels of both frames. */

/* synth_spline_rows for both parities: the real parts of the node pair (x, y)
 * go to .xy, the imaginary parts to .zw. */
inline float4 spline_row(float4 u, float4 q0, float4 q1, float4 q2, float4 q3)
{
    float4 a = (float4)(q0.x, q0.z, q0.y, q0.w), b = (float4)(q1.x, q1.z, q1.y, q1.w);
    float4 c = (float4)(q2.x, q2.z, q2.y, q2.w), d = (float4)(q3.x, q3.z, q3.y, q3.w);
    return u.x * a + u.y * b + u.z * c + u.w * d;
}

/* synth_two_scale_field: the high grid's cell plus the spline in y of the four
 * rows; one pixel (float4: frame 2m x, y, frame 2m + 1 x, y) or one component
 * of four pixels (float8: frames 2m, 2m + 1 per pixel). */
inline float4 plane_field(float4 hi, float4 v, float4 p0, float4 p1, float4 p2, float4 p3)
{
    return hi + v.x * p0 + v.y * p1 + v.z * p2 + v.w * p3;
}
inline float8 plane_field8(float8 hi, float4 v, float8 p0, float8 p1, float8 p2, float8 p3)
{
    return hi + v.x * p0 + v.y * p1 + v.z * p2 + v.w * p3;
}

/* Spline rows of one plane (synth_spline_rows' pass 1, both parities): row r is
 * 2 x width float2, the x component (frame 2m, 2m + 1) of each pixel, then the
 * y component. */
__kernel void depth_blend_rows(uint width, uint ncy, uint ncx, __global const float4 *nodes, __global const float4 *wx,
                               __global const int *ix0, __global float2 *rows)
{
    uint x = get_global_id(0), r = get_global_id(1);
    if (x >= width || r >= ncy) return;
    __global const float4 *p = nodes + (size_t)r * ncx + ix0[x];
    float4 s = spline_row(wx[x], p[0], p[1], p[2], p[3]);
    __global float2 *o = rows + (size_t)r * 2 * width + x;
    o[0] = s.xz;
    o[width] = s.yw;
}

/* The blend sums over p in order, each product rounded and then added
 * (FP_CONTRACT off: no fused multiply-add), so it is the host's float32 sum over
 * the planes. A plane whose weight is zero over a work-item's pixels is
 * skipped: c alpha = +-0 for a finite alpha, and the sums, started at +0, never
 * hold -0, so adding it would change nothing. */
#pragma OPENCL FP_CONTRACT OFF

#define BLOCK 8 /* pixels per work-item, along x */

/* Half h (pixels 4h .. 4h + 3 of the work-item's BLOCK) of one component of a
 * plane's field: its pixel grid from hi, its rows from r + o (o = 0: x, o = 2
 * width: y). */
#define FIELD(hi, o, h)                                                                                                \
    plane_field8(vload8(h, hi), v, vload8(h, r + (o)), vload8(h, r + (o) + 4 * width), vload8(h, r + (o) + 8 * width), \
                 vload8(h, r + (o) + 12 * width))

/* plane k of the launch for the pixels x0 .. x0 + BLOCK - 1: each weight twice
 * (frames 2m, 2m + 1), rows j at r + 4 j width (x) and r + (4 j + 2) width (y) */
#define PLANE8(k)                                                                                                      \
    if ((k) < n) {                                                                                                     \
        float8 c = vload8(0, w + (k0 + (k)) * n_pixels + i);                                                           \
        if (any(c != 0.0f)) {                                                                                          \
            float8 c0 = shuffle(c, (uint8)(0, 0, 1, 1, 2, 2, 3, 3)), c1 = shuffle(c, (uint8)(4, 4, 5, 5, 6, 6, 7, 7)); \
            __global const float *r = (__global const float *)rows##k + r0;                                            \
            __global const float *e = (__global const float *)(ex##k + g), *f = (__global const float *)(ey##k + g);   \
            ax0 = ax0 + c0 * FIELD(e, 0, 0), ax1 = ax1 + c1 * FIELD(e, 0, 1);                                          \
            ay0 = ay0 + c0 * FIELD(f, 2 * width, 0), ay1 = ay1 + c1 * FIELD(f, 2 * width, 1);                          \
        }                                                                                                              \
    }

/* plane k of the launch for the one pixel x (a row's last width % BLOCK pixels) */
#define PLANE1(k)                                                                                                      \
    if ((k) < n) {                                                                                                     \
        float c = w[(k0 + (k)) * n_pixels + j];                                                                        \
        if (c != 0.0f) {                                                                                               \
            __global const float2 *r = rows##k + r1;                                                                   \
            float2 e = ex##k[h], f = ey##k[h];                                                                         \
            float4 q[4];                                                                                               \
            for (int s = 0; s < 4; ++s) {                                                                              \
                float2 qx = r[2 * s * width], qy = r[(2 * s + 1) * width];                                             \
                q[s] = (float4)(qx.x, qy.x, qx.y, qy.y);                                                               \
            }                                                                                                          \
            acc = acc + c * plane_field((float4)(e.x, f.x, e.y, f.y), v, q[0], q[1], q[2], q[3]);                      \
        }                                                                                                              \
    }

#define ALL_PLANES(PLANE) PLANE(0) PLANE(1) PLANE(2) PLANE(3) PLANE(4) PLANE(5) PLANE(6) PLANE(7)

/* n <= 8 planes added to the pair's blended fields out0 (frame 2m) and out1
 * (2m + 1); first: the sums start at 0 (else out0, out1 hold the earlier planes'
 * sum). w: the used planes' weights, width x height each, the launch's from
 * plane k0 on. Argument set k: ex, ey the plane's transformed pixel grids
 * (grid_width wide), rows its depth_blend_rows. One work-item: BLOCK pixels of
 * one row (fewer at the row's end). */
__kernel void depth_blend_pair(uint width, uint height, uint grid_width, uint n, uint k0, uint first,
                               __global const float4 *wy, __global const int *iy0, __global const float *w,
                               __global const float2 *ex0, __global const float2 *ey0, __global const float2 *rows0,
                               __global const float2 *ex1, __global const float2 *ey1, __global const float2 *rows1,
                               __global const float2 *ex2, __global const float2 *ey2, __global const float2 *rows2,
                               __global const float2 *ex3, __global const float2 *ey3, __global const float2 *rows3,
                               __global const float2 *ex4, __global const float2 *ey4, __global const float2 *rows4,
                               __global const float2 *ex5, __global const float2 *ey5, __global const float2 *rows5,
                               __global const float2 *ex6, __global const float2 *ey6, __global const float2 *rows6,
                               __global const float2 *ex7, __global const float2 *ey7, __global const float2 *rows7,
                               __global float2 *out0, __global float2 *out1)
{
    uint x0 = get_global_id(0) * BLOCK, y = get_global_id(1);
    if (x0 >= width || y >= height) return;
    size_t n_pixels = (size_t)width * height;
    float4 v = wy[y];
    if (x0 + BLOCK <= width) {
        size_t i = (size_t)y * width + x0, g = (size_t)y * grid_width + x0;
        size_t r0 = (size_t)iy0[y] * 4 * width + 2 * x0; /* in floats */
        /* per pixel 4h .. 4h + 3 of the BLOCK: (frame 2m, frame 2m + 1) of x in axh, of y in ayh */
        float8 ax0 = 0.0f, ax1 = 0.0f, ay0 = 0.0f, ay1 = 0.0f;
        __global float *o0 = (__global float *)(out0 + i), *o1 = (__global float *)(out1 + i);
        const uint8 even = (uint8)(0, 8, 2, 10, 4, 12, 6, 14), odd = even + 1;
        if (!first) {
            float8 a = vload8(0, o0), b = vload8(0, o1), c = vload8(1, o0), d = vload8(1, o1);
            ax0 = shuffle2(a, b, even), ay0 = shuffle2(a, b, odd);
            ax1 = shuffle2(c, d, even), ay1 = shuffle2(c, d, odd);
        }
        ALL_PLANES(PLANE8)
        vstore8(shuffle2(ax0, ay0, even), 0, o0), vstore8(shuffle2(ax1, ay1, even), 1, o0);
        vstore8(shuffle2(ax0, ay0, odd), 0, o1), vstore8(shuffle2(ax1, ay1, odd), 1, o1);
        return;
    }
    for (uint x = x0; x < width; ++x) {
        size_t j = (size_t)y * width + x, h = (size_t)y * grid_width + x, r1 = (size_t)iy0[y] * 2 * width + x;
        float4 acc = first ? (float4)(0.0f) : (float4)(out0[j], out1[j]);
        ALL_PLANES(PLANE1)
        out0[j] = acc.xy;
        out1[j] = acc.zw;
    }
}
