/* Per-pixel blend of the range planes' fields (docs/depth.md, "Rendering" and
 * "Cost"): alpha(x) = sum_p w_p(x) alpha_p(x), the weights w_p(x) of the pixel's
 * range set once per depth map, for both frames of a two-scale frame pair at once.
 *
 * Each plane's field is read where its synthesis left it: the high part from
 * its pixel grid (real part frame 2m, imaginary part 2m + 1) and the coarse
 * part from its spline rows, combined as synth_two_scale_field combines them
 * (kernels/synth.cl), so no plane's field is written out and read back.
 *
 * The two helpers below repeat synth.cl's expressions in the same (default)
 * contraction state, so a plane's field is that of synth_two_scale_field bit
 * for bit; the float4 lanes (frame 2m: .xy, frame 2m + 1: .zw) are the float2
 * operations of synth.cl lane by lane. */

/* synth_spline_rows for both parities: the real parts of the node pair (x, y)
 * go to .xy, the imaginary parts to .zw. */
inline float4 spline_row(float4 u, float4 q0, float4 q1, float4 q2, float4 q3)
{
    float4 a = (float4)(q0.x, q0.z, q0.y, q0.w), b = (float4)(q1.x, q1.z, q1.y, q1.w);
    float4 c = (float4)(q2.x, q2.z, q2.y, q2.w), d = (float4)(q3.x, q3.z, q3.y, q3.w);
    return u.x * a + u.y * b + u.z * c + u.w * d;
}

/* synth_two_scale_field for both parities: the high grid's cell plus the
 * spline in y of the four rows. */
inline float4 plane_field(float2 ex, float2 ey, float4 v, float4 p0, float4 p1, float4 p2, float4 p3)
{
    float4 hi = (float4)(ex.x, ey.x, ex.y, ey.y);
    return hi + v.x * p0 + v.y * p1 + v.z * p2 + v.w * p3;
}

/* rows[r][x] of one plane, both parities (synth_spline_rows' pass 1). */
__kernel void depth_blend_rows(uint width, uint ncy, uint ncx, __global const float4 *nodes, __global const float4 *wx,
                               __global const int *ix0, __global float4 *rows)
{
    uint x = get_global_id(0), r = get_global_id(1);
    if (x >= width || r >= ncy) return;
    __global const float4 *p = nodes + (size_t)r * ncx + ix0[x];
    rows[(size_t)r * width + x] = spline_row(wx[x], p[0], p[1], p[2], p[3]);
}

/* The blend sums over p in order, each product rounded and then added
 * (FP_CONTRACT off: no fused multiply-add), so it is the host's float32 sum over
 * the planes. A zero weight skips its plane. */
#pragma OPENCL FP_CONTRACT OFF

#define PLANE(k)                                                                                                      \
    if ((k) < n) {                                                                                                    \
        float c = w[(size_t)planes.s##k * n_pixels + i];                                                              \
        if (c != 0.0f) {                                                                                              \
            __global const float4 *r = rows##k + (size_t)iy0[y] * width + x;                                          \
            acc = acc + c * plane_field(ex##k[g], ey##k[g], v, r[0], r[width], r[2 * width], r[3 * width]);           \
        }                                                                                                             \
    }

/* n <= 4 planes added to the pair's blended fields out0 (frame 2m) and out1
 * (2m + 1); first: the sums start at 0 (else out0, out1 hold the earlier planes'
 * sum). Argument set k: ex, ey the plane's transformed pixel grids (grid_width
 * wide), rows its depth_blend_rows, planes.sk its plane in w (n_planes x
 * n_pixels weights). */
__kernel void depth_blend_pair(uint width, uint height, uint grid_width, uint n, uint4 planes, uint first,
                               __global const float4 *wy, __global const int *iy0, __global const float *w,
                               __global const float2 *ex0, __global const float2 *ey0, __global const float4 *rows0,
                               __global const float2 *ex1, __global const float2 *ey1, __global const float4 *rows1,
                               __global const float2 *ex2, __global const float2 *ey2, __global const float4 *rows2,
                               __global const float2 *ex3, __global const float2 *ey3, __global const float4 *rows3,
                               __global float2 *out0, __global float2 *out1)
{
    uint x = get_global_id(0), y = get_global_id(1);
    if (x >= width || y >= height) return;
    size_t i = (size_t)y * width + x, g = (size_t)y * grid_width + x, n_pixels = (size_t)width * height;
    float4 acc = first ? (float4)(0.0f) : (float4)(out0[i], out1[i]);
    float4 v = wy[y];
    PLANE(0)
    PLANE(1)
    PLANE(2)
    PLANE(3)
    out0[i] = acc.xy;
    out1[i] = acc.zw;
}
