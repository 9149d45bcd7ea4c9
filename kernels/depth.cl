/* Joint draw of P range planes (docs/depth.md, "Joint draw").
 *
 * The planes' fields are jointly Gaussian with the cross-spectral matrix
 * S_pq(k) = a_p(k) a_q(k) C_pq(|k|), a_p the plane's own amplitude (its flat
 * two-scale filter F_p) and C the coherence. With C = M M^T per cell (M lower
 * triangular, unit rows), plane p's cell draws the mixed noise
 *     zeta_p = sum_{q <= p} M_pq(|k|) z_q,
 * z_q the white noise of stream seed_q = seed + q * 0x9E3779B97F4A7C15 (the
 * same Philox blocks as a flat plan of seed seed_q; for q >= 1 their Box-Muller
 * transform with noise.cl's polynomials, turb_gauss4x8_poly), and then applies its own
 * filter: cov(F_p zeta_p, F_q zeta_q) = C_pq F_p F_q, the cross-spectrum. So
 * every plane is marginally its flat field, and plane 0 is the flat field of
 * seed itself bit for bit (M_00 = 1).
 *
 * The P noises of a frame pair are drawn once for all planes, in one pass
 * over the cells that writes every plane's filtered spectra
 * (depth_joint_filter_all) and one over the waves that writes every plane's
 * coefficients (depth_joint_waves_all). So a depth frame draws P noises per cell
 * and per wave, not the P(P + 1)/2 of each plane drawing its own streams, and
 * stores none.
 *
 * M is tabulated on the host at a set of wavenumbers and interpolated there
 * to every cell (plan work): w[q * stride + c] is entry q of the cell's unit row
 * (stride: the cell count rounded up to 8). */

/* noise.cl is prepended by the host. */

#define TURB_DEPTH_GOLDEN 0x9E3779B97F4A7C15UL

#ifndef TURB_DEPTH_PLANES
#define TURB_DEPTH_PLANES 1 /* P: set by the host (-DTURB_DEPTH_PLANES=P), one program per plane count */
#endif

/* As synth_apply_filter (filt: Fxx, Fxy, Fyy per cell), for all P planes of a
 * frame pair in one pass over the cells: each work-item draws the P streams of
 * its eight cells once (the same Philox blocks as the flat plan of seed_q),
 * keeps them in private memory, and writes every plane's spectra
 *     ex_p = Fxx_p zeta_p,1 + Fxy_p zeta_p,2,  ey_p = Fxy_p zeta_p,1 + Fyy_p zeta_p,2,
 * zeta_p = sum_{q <= p} M_pq z_q summed over q in order. Plane p's filter is at
 * filt[p * filt_stride], row p of the unit factor at w[(p (p + 1) / 2 + q) * w_stride]
 * (eight cells' weights one float8), its ex at out[2 p * out_stride] and its ey at
 * out[(2 p + 1) * out_stride]. So a frame pair reads each cell's noise never and
 * draws it once, where planes that each mixed from a shared noise buffer wrote P
 * streams and read P (P - 1) / 2. */
__kernel void depth_joint_filter_all(ulong seed, ulong pair, uint n_cells, ulong first_block,
                                     __global const float4 *filt, uint filt_stride, __global const float *w,
                                     uint w_stride, __global float2 *out, uint out_stride)
{
    uint g = get_global_id(0), c0 = g * 8;
    if (c0 >= n_cells) return;
    float8 x[TURB_DEPTH_PLANES][4];
    /* stream 0 as the flat plan (plane 0 is the flat field of seed), the others with the
     * polynomial Box-Muller */
    turb_gauss4x8(seed, pair, first_block + c0, &x[0][0], &x[0][1], &x[0][2], &x[0][3]);
#pragma unroll
    for (uint q = 1; q < TURB_DEPTH_PLANES; ++q)
        turb_gauss4x8_poly(seed + (ulong)q * TURB_DEPTH_GOLDEN, pair, first_block + c0, &x[q][0], &x[q][1],
                           &x[q][2], &x[q][3]);
    if (c0 + 8 <= n_cells) {
        /* a whole group: noise.cl's turb_filter_cells8, the loops unrolled */
#pragma unroll
        for (uint p = 0; p < TURB_DEPTH_PLANES; ++p) {
            float8 y0 = (float8)(0.0f), y1 = y0, y2 = y0, y3 = y0;
            __global const float *wp = w + (size_t)(p * (p + 1) / 2) * w_stride + c0;
#pragma unroll
            for (uint q = 0; q <= p; ++q) {
                float8 m = vload8(0, wp + (size_t)q * w_stride);
                y0 += m * x[q][0], y1 += m * x[q][1], y2 += m * x[q][2], y3 += m * x[q][3];
            }
            turb_filter_cells8((__global const float *)(filt + (size_t)p * filt_stride + c0), y0, y1, y2, y3,
                               (__global float *)(out + (size_t)(2 * p) * out_stride + c0),
                               (__global float *)(out + (size_t)(2 * p + 1) * out_stride + c0));
        }
        return;
    }
    /* the grid's last, partial group: cell by cell */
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
        for (uint l = 0; c0 + l < n_cells; ++l) {
            uint k = c0 + l;
            float4 f = fp[k];
            float2 z1 = (float2)(a[l], b[l]), z2 = (float2)(c[l], d[l]);
            ex[k] = f.x * z1 + f.y * z2;
            ey[k] = f.y * z1 + f.z * z2;
        }
    }
}

/* As synth_wave_coefficients with the mixed noise, for all P planes of a frame pair
 * in one launch: work-item g takes the eight noise blocks b0 .. b0 + 7,
 * b0 = (first_block & ~7) + 8 g (the eight-block batch that turb_gauss4 of any of
 * them draws, so the values are its), draws the P streams there once and writes
 * every plane's coefficients of the waves i = b - first_block among them. Each
 * plane's mixing zeta_p = sum_{q <= p} M_pq z_q and filter are the per-plane
 * kernel's, the same products and sums in the same order, so the bits are too.
 * Plane p's wave filters are at wfilt[p * stride], its coefficients (ex, ey of wave
 * i at 2 i, 2 i + 1 as float2) at coef[p * stride], entry q of its unit row at
 * w[(p (p + 1) / 2 + q) * w_stride + (first_block & 7) + i] (the weights aligned
 * with the blocks: one float8 per work-item). So a frame pair draws P streams per
 * wave where the per-plane launches drew P (P + 1) / 2, each in a batch of eight
 * blocks of which it used one. */
__kernel void depth_joint_waves_all(ulong seed, ulong pair, uint first_block, uint n_waves,
                                    __global const float4 *wfilt, __global const float *w, uint w_stride,
                                    __global float4 *coef, uint stride)
{
    uint g = get_global_id(0), o = first_block & 7, j0 = 8 * g;
    if (j0 >= o + n_waves) return;
    ulong b0 = (ulong)(first_block - o) + j0;
    float8 x[TURB_DEPTH_PLANES][4];
    turb_gauss4x8(seed, pair, b0, &x[0][0], &x[0][1], &x[0][2], &x[0][3]);
#pragma unroll
    for (uint q = 1; q < TURB_DEPTH_PLANES; ++q)
        turb_gauss4x8_poly(seed + (ulong)q * TURB_DEPTH_GOLDEN, pair, b0, &x[q][0], &x[q][1], &x[q][2], &x[q][3]);
    /* the lanes that are waves: l in [l0, l1) */
    uint l0 = j0 < o ? o - j0 : 0, l1 = min(8u, o + n_waves - j0);
#pragma unroll
    for (uint p = 0; p < TURB_DEPTH_PLANES; ++p) {
        float8 y0 = (float8)(0.0f), y1 = y0, y2 = y0, y3 = y0;
        __global const float *wp = w + (size_t)(p * (p + 1) / 2) * w_stride + j0;
#pragma unroll
        for (uint q = 0; q <= p; ++q) {
            float8 m = vload8(0, wp + (size_t)q * w_stride);
            y0 += m * x[q][0], y1 += m * x[q][1], y2 += m * x[q][2], y3 += m * x[q][3];
        }
        float a[8], b[8], c[8], d[8];
        vstore8(y0, 0, a), vstore8(y1, 0, b), vstore8(y2, 0, c), vstore8(y3, 0, d);
        __global const float4 *fp = wfilt + (size_t)p * stride;
        __global float2 *cp = (__global float2 *)(coef + (size_t)p * stride);
        for (uint l = l0; l < l1; ++l) {
            uint i = j0 + l - o;
            float4 f = fp[i];
            float2 z1 = (float2)(a[l], b[l]), z2 = (float2)(c[l], d[l]);
            cp[2 * i] = f.x * z1 + f.y * z2;
            cp[2 * i + 1] = f.y * z1 + f.z * z2;
        }
    }
}

/* For tests of depth_joint_waves_all (tests/c/internal/test_depth_waves.c): the waves
 * of one plane as they were drawn before, one work-item per wave mixing streams
 * 0 .. plane by turb_gauss4(_poly), each from its own eight-block batch; plane's
 * weights at w[q * w_stride + lane + i] (lane = first_block & 7, as the shared
 * pass's), its filters at wfilt[i], its coefficients at coef[2 i], coef[2 i + 1]. */
__kernel void depth_joint_waves_check(ulong seed, ulong pair, uint first_block, uint n_waves,
                                      __global const float4 *wfilt, __global float2 *coef, uint plane,
                                      __global const float *w, uint w_stride)
{
    uint i = get_global_id(0), lane = first_block & 7;
    if (i >= n_waves) return;
    float2 z1 = (float2)(0.0f, 0.0f), z2 = z1;
    for (uint q = 0; q <= plane; ++q) {
        float4 g = q ? turb_gauss4_poly(seed + (ulong)q * TURB_DEPTH_GOLDEN, pair, (ulong)first_block + i)
                     : turb_gauss4(seed, pair, (ulong)first_block + i);
        float m = w[(size_t)q * w_stride + lane + i];
        z1 += m * (float2)(g.x, g.y);
        z2 += m * (float2)(g.z, g.w);
    }
    float4 f = wfilt[i];
    coef[2 * i] = f.x * z1 + f.y * z2;
    coef[2 * i + 1] = f.y * z1 + f.z * z2;
}
