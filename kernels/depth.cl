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
 * M is tabulated on the host at n_tab wavenumbers; pos[c] is the cell's
 * fractional table index (plan work), mix the plane's rows (p + 1 entries per
 * node). Between nodes the row is interpolated linearly and rescaled to unit
 * norm, so the plane's variance stays exact. */

/* noise.cl is prepended by the host. */

#define TURB_DEPTH_GOLDEN 0x9E3779B97F4A7C15UL

/* Entry q of the plane's row of M at fractional table index u (linear between nodes). */
inline float turb_depth_weight(__global const float *mix, uint np, float u, uint q)
{
    uint i = (uint)u;
    float f = u - (float)i;
    return (1.0f - f) * mix[i * np + q] + f * mix[(i + 1) * np + q];
}

/* The factor that rescales a row of squared norm n to unit norm: exactly 1 on
 * the nodes' unit rows (plane 0 stays bit for bit the flat field), 0 for an
 * all-zero row. */
inline float turb_depth_unit(float n)
{
    return n == 1.0f ? 1.0f : n > 0.0f ? rsqrt(n) : 0.0f;
}

/* As synth_apply_filter (filt: Fxx, Fxy, Fyy per cell), with the mixed noise. */
__kernel void depth_joint_filter(ulong seed, ulong pair, uint n_cells, __global const float4 *filt,
                                 __global float2 *ex, __global float2 *ey, ulong first_block, uint plane,
                                 __global const float *pos, __global const float *mix)
{
    uint c0 = get_global_id(0) * 8;
    if (c0 >= n_cells) return;
    uint np = plane + 1;
    float2 z1[8], z2[8];
    float nrm[8], u[8];
    for (uint l = 0; l < 8; ++l) {
        z1[l] = z2[l] = (float2)(0.0f, 0.0f);
        nrm[l] = 0.0f;
        u[l] = c0 + l < n_cells ? pos[c0 + l] : 0.0f;
    }
    for (uint q = 0; q < np; ++q) {
        float8 x0, x1, x2, x3;
        turb_gauss4x8(seed + (ulong)q * TURB_DEPTH_GOLDEN, pair, first_block + c0, &x0, &x1, &x2, &x3);
        float a[8], b[8], c[8], d[8];
        vstore8(x0, 0, a), vstore8(x1, 0, b), vstore8(x2, 0, c), vstore8(x3, 0, d);
        for (uint l = 0; l < 8; ++l) {
            float w = turb_depth_weight(mix, np, u[l], q);
            z1[l] += w * (float2)(a[l], b[l]);
            z2[l] += w * (float2)(c[l], d[l]);
            nrm[l] += w * w;
        }
    }
    for (uint l = 0; l < 8 && c0 + l < n_cells; ++l) {
        uint k = c0 + l;
        float g = turb_depth_unit(nrm[l]);
        float4 f = filt[k];
        float2 a = g * z1[l], b = g * z2[l];
        ex[k] = f.x * a + f.y * b;
        ey[k] = f.y * a + f.z * b;
    }
}

/* As synth_wave_coefficients, with the mixed noise. */
__kernel void depth_joint_waves(ulong seed, ulong pair, uint first_block, uint n_waves,
                                __global const float4 *wfilt, __global float2 *coef, uint plane,
                                __global const float *pos, __global const float *mix)
{
    uint w = get_global_id(0);
    if (w >= n_waves) return;
    uint np = plane + 1;
    float u = pos[w], nrm = 0.0f;
    float2 z1 = (float2)(0.0f, 0.0f), z2 = z1;
    for (uint q = 0; q < np; ++q) {
        float4 g = turb_gauss4(seed + (ulong)q * TURB_DEPTH_GOLDEN, pair, (ulong)first_block + w);
        float m = turb_depth_weight(mix, np, u, q);
        z1 += m * (float2)(g.x, g.y);
        z2 += m * (float2)(g.z, g.w);
        nrm += m * m;
    }
    float s = turb_depth_unit(nrm);
    z1 *= s, z2 *= s;
    float4 f = wfilt[w];
    coef[2 * w] = f.x * z1 + f.y * z2;
    coef[2 * w + 1] = f.y * z1 + f.z * z2;
}
