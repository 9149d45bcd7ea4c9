/* blur = random, TURB_BLUR_LAYOUT_POOLED (libturb/src/imaging/blur_subpixel.c; docs/blur.md
 * "Spatial scales"). Built with the support M = RB_M and C = RB_C channels. The frame's patch
 * PSFs (psf, P of them, tap (v, u) of PSF p at psf[(p M + v) M + u] for the offset
 * (v - M/2, u - M/2)) are a pool of independent draws. Pixel (x, y) lies at (x / cell + ox,
 * y / cell + oy) on a lattice of nodes; node (i, j) takes pool entry
 *   node(i, j) = mix(mix(mix(k0 ^ i) ^ j) ^ k1) % P,
 * mix the 32-bit "lowbias32" integer hash (C. Wellons, 2018), and (k0, k1, ox, oy) come
 * from (seed, frame) on the host: frame t is a pure function of (seed, t). The pixel's PSF is
 *   K = (1 - a) mean + a sum_n w_n psf[node_n],   a = min(1, shrink / sqrt(sum_n w_n^2)),
 * w_n the bilinear weights of the 4 nearest nodes (a partition of unity): the deviation from
 * the mean PSF keeps the variance shrink^2 of one patch's (the pixel's average over n_eff
 * independent patches, shrink = n_eff^-1/2) wherever a < 1, and K is a convex combination of
 * PSFs (sums to 1, no negative taps). out(x) = sum_u K(u) img(x - u) over the padded copy
 * that blur_random_pad (kernels/blur.cl) makes: image index x - (u - M/2) is pad index
 * x - u + M. */
/* The pool's hash, outside RB_M: kernels/blur_basis.cl is built after this file and reads it. */
inline uint lowbias32(uint x)
{
    x ^= x >> 16;
    x *= 0x7feb352du;
    x ^= x >> 15;
    x *= 0x846ca68bu;
    x ^= x >> 16;
    return x;
}

inline uint pool_node(uint k0, uint k1, int i, int j, uint P)
{
    return lowbias32(lowbias32(lowbias32(k0 ^ (uint)i) ^ (uint)j) ^ k1) % P;
}

#ifdef RB_M
__kernel void blur_subpixel_pooled(uint W, uint H, uint P, uint k0, uint k1, float ox, float oy, float inv_cell,
                          float shrink, __global const float *pad, __global const float *psf,
                          __global const float *mean, __global float *out)
{
    int x = get_global_id(0), y = get_global_id(1);
    if (x >= (int)W || y >= (int)H) return;
    float gx = (float)x * inv_cell + ox, gy = (float)y * inv_cell + oy;
    int ix = (int)floor(gx), iy = (int)floor(gy);
    float fx = gx - (float)ix, fy = gy - (float)iy;
    float w00 = (1.0f - fx) * (1.0f - fy), w01 = fx * (1.0f - fy), w10 = (1.0f - fx) * fy, w11 = fx * fy;
    float a = fmin(1.0f, shrink * rsqrt(w00 * w00 + w01 * w01 + w10 * w10 + w11 * w11));
    float b = 1.0f - a;
    w00 *= a, w01 *= a, w10 *= a, w11 *= a;
    const size_t MM = (size_t)RB_M * RB_M;
    __global const float *p00 = psf + pool_node(k0, k1, ix, iy, P) * MM,
                         *p01 = psf + pool_node(k0, k1, ix + 1, iy, P) * MM,
                         *p10 = psf + pool_node(k0, k1, ix, iy + 1, P) * MM,
                         *p11 = psf + pool_node(k0, k1, ix + 1, iy + 1, P) * MM;
    float acc[RB_C];
    for (int c = 0; c < RB_C; ++c) acc[c] = 0.0f;
    const size_t PW = (size_t)W + RB_M;
    for (int v = 0; v < RB_M; ++v) {
        __global const float *row = pad + ((size_t)(y - v + RB_M) * PW + x + RB_M) * RB_C;
        int t0 = v * RB_M;
        for (int u = 0; u < RB_M; ++u) {
            float k = b * mean[t0 + u] + w00 * p00[t0 + u] + w01 * p01[t0 + u] + w10 * p10[t0 + u] +
                      w11 * p11[t0 + u];
            __global const float *s = row - u * RB_C;
            for (int c = 0; c < RB_C; ++c) acc[c] += k * s[c];
        }
    }
    __global float *o = out + ((size_t)y * W + x) * RB_C;
    for (int c = 0; c < RB_C; ++c) o[c] = acc[c];
}
#endif
