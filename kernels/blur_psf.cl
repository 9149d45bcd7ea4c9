/* blur = random: the patches' PSFs from their pupil phases, on the device
 * (libturb/src/imaging/blur_random_device.c; docs/blur.md "blur = random"). Float32 throughout;
 * the host's double path (blur_random_psf.c, patch_psf) is the reference the tests hold it to.
 *
 * Per patch p of a chunk of nb (z = p - p0), the stages between the batched FFTs:
 *   blur_psf_plane: piston and Z-tilt, the least-squares plane c0 + ax X + ay Y over the pupil
 *     samples, where 1, X, Y are orthogonal (symmetric pupil): c0 = sum phi / n_p,
 *     ax = sum phi X / sum X^2, ay = sum phi Y / sum Y^2, X = x - (B-1)/2. The sums are taken of
 *     phi - phi(centre), which the piston absorbs exactly, so that float32 sums do not carry a
 *     large piston (raw phases reach tens of rad);
 *   blur_psf_field: the field P exp(i (phi - plane)) in the corner of an N x N grid;
 *   (backward FFT, e^+i, as the host's: F)
 *   blur_psf_fold: H(v') = sum_{m, n < S} |F(v' + (m, n) Q)|^2 on the Q x Q grid, Q = N / S:
 *     decimating the autocorrelation to the lags S k is folding its spectrum, so the backward FFT
 *     of H is sum_v |F(v)|^2 e^(2 pi i v S k / N) = G(S k), the host's second transform at the
 *     lags it reads, with S^2 fewer points. N >= B + lagmax + 1 keeps the lags used free of
 *     wrap-around, on any such N (the host's power of two or this smooth multiple of S);
 *   (backward FFT: G(S k))
 *   blur_psf_otf: O(k) = C(k) G(S k) / G(0) on the M x M band, 0 where C = 0 or a lag |S k| >= B
 *     (beyond the autocorrelation's support), k wrapped;
 *   (forward FFT)
 *   blur_psf_out: the PSF, Re / M^2, centred: tap (v, u) at [(p M + v) M + u] is the offset
 *     (v - M/2, u - M/2). It sums to C(0) O(0) = 1 up to float32 rounding. */

#define PLANE_WG 64

__kernel __attribute__((reqd_work_group_size(PLANE_WG, 1, 1))) void
blur_psf_plane(int B, float cx, float inv_np, float inv_sx2, float inv_sy2, __global const float *phase,
               __global const uchar *mask, __global float4 *plane)
{
    __local float l0[PLANE_WG], l1[PLANE_WG], l2[PLANE_WG];
    int p = get_group_id(0), l = get_local_id(0), BB = B * B;
    const __global float *ph = phase + (size_t)p * BB;
    float ref = ph[(B / 2) * B + B / 2], a0 = 0, a1 = 0, a2 = 0;
    for (int i = l; i < BB; i += PLANE_WG)
        if (mask[i]) {
            int y = i / B, x = i - y * B;
            float v = ph[i] - ref;
            a0 += v, a1 += v * ((float)x - cx), a2 += v * ((float)y - cx);
        }
    l0[l] = a0, l1[l] = a1, l2[l] = a2;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int h = PLANE_WG / 2; h > 0; h >>= 1) {
        if (l < h) l0[l] += l0[l + h], l1[l] += l1[l + h], l2[l] += l2[l + h];
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    if (l == 0) plane[p] = (float4)(l0[0] * inv_np, l1[0] * inv_sx2, l2[0] * inv_sy2, ref);
}

__kernel void blur_psf_field(int B, int N, int P, int p0, float cx, __global const float *phase,
                             __global const uchar *mask, __global const float4 *plane, __global float2 *field)
{
    int x = get_global_id(0), y = get_global_id(1), z = get_global_id(2), p = p0 + z;
    if (x >= N || y >= N) return;
    float2 v = (float2)(0.0f, 0.0f);
    if (p < P && x < B && y < B && mask[y * B + x]) {
        float4 c = plane[p];
        float f = (phase[((size_t)p * B + y) * B + x] - c.w) - c.x - c.y * ((float)x - cx) - c.z * ((float)y - cx);
        float s, co;
        s = sincos(f, &co);
        v = (float2)(co, s);
    }
    field[((size_t)z * N + y) * N + x] = v;
}

__kernel void blur_psf_fold(int N, int Q, int S, __global const float2 *field, __global float2 *fold)
{
    int x = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
    if (x >= Q || y >= Q) return;
    const __global float2 *f = field + (size_t)z * N * N;
    float acc = 0;
    for (int m = 0; m < S; ++m)
        for (int n = 0; n < S; ++n) {
            float2 a = f[(size_t)(y + m * Q) * N + x + n * Q];
            acc += a.x * a.x + a.y * a.y;
        }
    fold[((size_t)z * Q + y) * Q + x] = (float2)(acc, 0.0f);
}

__kernel void blur_psf_otf(int M, int Q, int S, int B, __global const float *corr, __global const float2 *G,
                           __global float2 *otf)
{
    int kx = get_global_id(0), ky = get_global_id(1), z = get_global_id(2);
    if (kx >= M || ky >= M) return;
    int wx = kx < M / 2 ? kx : kx - M, wy = ky < M / 2 ? ky : ky - M;
    float C = corr[ky * M + kx];
    float2 v = (float2)(0.0f, 0.0f);
    if (C != 0.0f && abs(S * wx) < B && abs(S * wy) < B) {
        const __global float2 *g = G + (size_t)z * Q * Q;
        v = g[(size_t)((wy + Q) % Q) * Q + (wx + Q) % Q] * (C / g[0].x);
    }
    otf[((size_t)z * M + ky) * M + kx] = v;
}

__kernel void blur_psf_out(int M, int P, int p0, __global const float2 *otf, __global float *psf)
{
    int u = get_global_id(0), v = get_global_id(1), z = get_global_id(2), p = p0 + z;
    if (u >= M || v >= M || p >= P) return;
    int iu = (u - M / 2 + M) % M, iv = (v - M / 2 + M) % M;
    psf[((size_t)p * M + v) * M + u] = otf[((size_t)z * M + iv) * M + iu].x / (float)(M * M);
}

/* An exposed frame's PSFs, the mean over its n-element PSF sets at Kx times (blur_random_exposure.c):
 * stage 0 starts sum = a psf, 1 adds a psf, 2 writes sum + a psf into psf (what the convolution reads). */
__kernel void blur_psf_mean(int n, float a, int stage, __global float *psf, __global float *sum)
{
    int i = get_global_id(0);
    if (i >= n) return;
    float v = a * psf[i];
    if (stage == 0) sum[i] = v;
    else if (stage == 1) sum[i] += v;
    else psf[i] = sum[i] + v;
}
