/* Joint draw of P range planes (docs/depth.md, "Joint draw").
 *
 * The planes' fields are jointly Gaussian with the cross-spectral matrix
 * S_pq(k) = a_p(k) a_q(k) C_pq(|k|), a_p the plane's own amplitude (its flat
 * two-scale filter F_p) and C the coherence. With C = M M^T per cell (M lower
 * triangular, unit rows), plane p's cell draws the mixed noise
 *     zeta_p = sum_{q <= p} M_pq(|k|) z_q,
 * z_q the white noise of stream seed_q = seed + q * 0x9E3779B97F4A7C15 (the
 * same Philox blocks as a flat plan of seed seed_q), and then applies its own
 * filter: cov(F_p zeta_p, F_q zeta_q) = C_pq F_p F_q, the cross-spectrum. So
 * every plane is marginally its flat field, and plane 0 is the flat field of
 * seed itself bit for bit (M_00 = 1).
 *
 * The P noises of a frame pair are drawn once for all planes into a buffer the
 * planes share: plane p draws its own stream p (and stores it for the farther
 * planes) and reads streams 0 .. p - 1, which the nearer planes of the pair
 * stored (or depth_joint_draw, when plane p comes first). So a depth frame draws
 * P noises per cell, not the P(P + 1)/2 of each plane drawing its own streams.
 *
 * M is tabulated on the host at a set of wavenumbers and interpolated there
 * to every cell (plan work): w[q * stride + c] is entry q of the cell's unit row
 * (stride: the cell count rounded up to 8). */

/* noise.cl is prepended by the host. */

#define TURB_DEPTH_GOLDEN 0x9E3779B97F4A7C15UL

/* The white noises z_q of streams q0 .. q1 - 1 for the
 * cells of one grid, drawn once per frame pair for all planes (plane p reads
 * streams 0 .. p): the same Philox blocks as the flat plan of seed_q, eight cells
 * per work-item, stored as that work-item's four float8 at
 * z[(q * n_groups + g) * 4 + 0..3]. */
__kernel void depth_joint_draw(ulong seed, ulong pair, uint n_cells, ulong first_block, uint q0, uint q1,
                               uint n_groups, __global float8 *z)
{
    uint g = get_global_id(0), q = q0 + get_global_id(1);
    if (g >= n_groups || q >= q1 || (size_t)g * 8 >= n_cells) return;
    float8 x0, x1, x2, x3;
    turb_gauss4x8(seed + (ulong)q * TURB_DEPTH_GOLDEN, pair, first_block + (ulong)g * 8, &x0, &x1, &x2, &x3);
    size_t o = ((size_t)q * n_groups + g) * 4;
    z[o] = x0, z[o + 1] = x1, z[o + 2] = x2, z[o + 3] = x3;
}

/* As synth_apply_filter (filt: Fxx, Fxy, Fyy per cell), with the mixed noise:
 * streams 0 .. plane - 1 read from z (drawn by nearer planes of the same frame
 * pair, or by depth_joint_draw), the plane's own stream drawn here and, with
 * store, written to z for the farther planes. Eight cells per work-item, their
 * weights one float8 per stream; the sum runs over q in order. */
__kernel void depth_joint_filter(ulong seed, ulong pair, uint n_cells, __global const float4 *filt,
                                 __global float2 *ex, __global float2 *ey, ulong first_block, uint plane,
                                 __global const float *w, uint stride, __global float8 *z, uint n_groups, uint store)
{
    uint g = get_global_id(0), c0 = g * 8;
    if (c0 >= n_cells) return;
    float8 y0 = (float8)(0.0f), y1 = y0, y2 = y0, y3 = y0;
    for (uint q = 0; q <= plane; ++q) {
        float8 x0, x1, x2, x3;
        size_t o = ((size_t)q * n_groups + g) * 4;
        if (q < plane) {
            x0 = z[o], x1 = z[o + 1], x2 = z[o + 2], x3 = z[o + 3];
        } else {
            turb_gauss4x8(seed + (ulong)q * TURB_DEPTH_GOLDEN, pair, first_block + c0, &x0, &x1, &x2, &x3);
            if (store) z[o] = x0, z[o + 1] = x1, z[o + 2] = x2, z[o + 3] = x3;
        }
        float8 m = vload8(0, w + (size_t)q * stride + c0);
        y0 += m * x0, y1 += m * x1, y2 += m * x2, y3 += m * x3;
    }
    float a[8], b[8], c[8], d[8];
    vstore8(y0, 0, a), vstore8(y1, 0, b), vstore8(y2, 0, c), vstore8(y3, 0, d);
    for (uint l = 0; l < 8 && c0 + l < n_cells; ++l) {
        uint k = c0 + l;
        float4 f = filt[k];
        float2 z1 = (float2)(a[l], b[l]), z2 = (float2)(c[l], d[l]);
        ex[k] = f.x * z1 + f.y * z2;
        ey[k] = f.y * z1 + f.z * z2;
    }
}

/* As synth_wave_coefficients, with the mixed noise. */
__kernel void depth_joint_waves(ulong seed, ulong pair, uint first_block, uint n_waves,
                                __global const float4 *wfilt, __global float2 *coef, uint plane,
                                __global const float *w, uint stride)
{
    uint i = get_global_id(0);
    if (i >= n_waves) return;
    float2 z1 = (float2)(0.0f, 0.0f), z2 = z1;
    for (uint q = 0; q <= plane; ++q) {
        float4 g = turb_gauss4(seed + (ulong)q * TURB_DEPTH_GOLDEN, pair, (ulong)first_block + i);
        float m = w[(size_t)q * stride + i];
        z1 += m * (float2)(g.x, g.y);
        z2 += m * (float2)(g.z, g.w);
    }
    float4 f = wfilt[i];
    coef[2 * i] = f.x * z1 + f.y * z2;
    coef[2 * i + 1] = f.y * z1 + f.z * z2;
}
