/* blur = random, model "field" (libturb/src/imaging/blur_field.c; docs/blur.md "The breathing
 * field"): the Gaussian field c(x, t) = sum_j a_j g_j(x - s_j t) on a Gy x Gx grid and the frame
 * out = Kbar * I + c (psi * I).
 *
 * g_j = h_j * n_j: n_j white unit-variance noise keyed by (seed, layer j, epoch, lattice position X) in
 * Philox4x32-10 (Salmon et al., SC'11; turb_philox4x32_10 of noise.cl, built before this file). Two
 * layers share one complex grid (real, imaginary part), one forward FFT per pair (with wind the pair's
 * spectrum is drawn in frequency instead: blur_field_noise_spectrum). In frequency the two are taken apart by Hermitian
 * symmetry, filtered by their kernels' real, even transforms H_j, moved by the frame's Fourier shift
 * (host tables bx, by: e^{-2 pi i k' drift t / G} per axis, k' the signed frequency) and summed into
 * one spectrum, whose backward FFT is c (real part). With wind the noise spectra of epochs e and e + 1
 * are kept in two grids and crossfaded (amplitudes per epoch and layer); without wind one field per
 * frame (epoch = frame). */

/* A unit-variance noise value from the block's four words: Irwin-Hall of 4 uniforms,
 * (u0 + u1 + u2 + u3 - 2) sqrt(3) (mean 0, variance 1, excess kurtosis -0.3). The field only needs
 * white noise of unit variance: its covariance is the kernels' whatever the distribution, and each
 * g_j = h_j * n_j sums many of them (its excess kurtosis is -0.3 sum h_j^4: blur_field.c). No
 * logarithm or cosine (PoCL's scalar Sleef calls made Box-Muller the frame's largest cost). */
static float unit_noise(uint4 c)
{
    float s = (float)(c.x >> 8) + (float)(c.y >> 8) + (float)(c.z >> 8) + (float)(c.w >> 8);
    return (s * 0x1p-24f + 4 * 0x1p-25f - 2.0f) * 1.7320508075688772f;
}

/* grid[q][n] = n_{2q}(n + m_{2q}) + i n_{2q+1}(n + m_{2q+1}); m (x, y per layer) as int2, c2 the epoch's
 * low word, c3 (epoch's high word << 8) ^ tag, layer in the counter's last byte. */
__kernel void blur_field_noise(int gx, int gy, int layers, uint k0, uint k1, uint c2, uint c3,
                               __global const int2 *m, __global float2 *grid)
{
    int x = get_global_id(0), y = get_global_id(1), q = get_global_id(2);
    if (x >= gx || y >= gy) return;
    float2 v = (float2)(0.0f, 0.0f);
    for (int part = 0; part < 2; ++part) {
        int j = 2 * q + part;
        if (j >= layers) break;
        int2 o = m[j];
        uint4 c = turb_philox4x32_10((uint4)((uint)(x + o.x), (uint)(y + o.y), c2, c3 ^ (uint)j), (uint2)(k0, k1));
        float g = unit_noise(c);
        if (part) v.y = g;
        else v.x = g;
    }
    grid[((size_t)q * gy + y) * gx + x] = v;
}

/* With wind: an epoch's noise spectra drawn in frequency. The forward FFT of the pair's two real unit
 * white noises n_{2q} + i n_{2q+1} on N = gx gy cells is complex white noise, its real and imaginary parts
 * independent of variance N at every k (a unitary map of independent circular values, times sqrt(N)), and
 * layer_spectrum takes the two layers apart by Hermitian symmetry as it does for the FFT's output. So
 * grid[q][k] = scale (a + i b), scale = sqrt(N), a and b unit-variance Irwin-Hall sums of 2 of the cell's
 * block's 24-bit uniforms, keyed by (cell, epoch, pair), has the FFT's covariance without the FFT; c, a
 * sum over all k, is Gaussian by the central limit as before. */
static float pair_noise(uint a, uint b)
{
    float s = (float)(a >> 8) + (float)(b >> 8);
    return (s * 0x1p-24f + 2 * 0x1p-25f - 1.0f) * 2.449489742783178f; /* (u0 + u1 - 1) sqrt(6) */
}

__kernel void blur_field_noise_spectrum(int gx, int gy, uint k0, uint k1, uint c2, uint c3, float scale,
                                        __global float2 *grid)
{
    int x = get_global_id(0), y = get_global_id(1), q = get_global_id(2);
    if (x >= gx || y >= gy) return;
    uint4 c = turb_philox4x32_10((uint4)((uint)x, (uint)y, c2, c3 ^ (0x80u | (uint)q)), (uint2)(k0, k1));
    grid[((size_t)q * gy + y) * gx + x] = scale * (float2)(pair_noise(c.x, c.y), pair_noise(c.z, c.w));
}

/* X_j(k): layer j's own spectrum at cell i (its mirror -k at im) taken apart from its pair's in g:
 * A = (Z(k) + conj Z(-k)) / 2 (real part), B = (Z(k) - conj Z(-k)) / 2i (imaginary part). */
static float2 layer_spectrum(__global const float2 *g, size_t cells, size_t i, size_t im, int j)
{
    int q = j >> 1;
    float2 z = g[q * cells + i], zm = g[q * cells + im];
    zm.y = -zm.y; /* conj Z(-k) */
    return (j & 1) ? (float2)(0.5f * (z.y - zm.y), -0.5f * (z.x - zm.x)) : 0.5f * (z + zm);
}

static float2 cmul(float2 a, float2 b) { return (float2)(a.x * b.x - a.y * b.y, a.x * b.y + a.y * b.x); }

/* spec[k] = sum_j amp_j H_j(k) b_j(k) X_j(k), X_j the layer's own spectrum (layer_spectrum);
 * b_j(k) = bx_j(kx) by_j(ky) (complex, host tables per frame); amp_j includes 1 / (Gx Gy). */
__kernel void blur_field_spectrum(int gx, int gy, int layers, int epochs, __global const float2 *grid,
                                  __global const float2 *grid2, __global const float *H, __global const float2 *bx,
                                  __global const float2 *by, __global const float *amp, __global float2 *spec)
{
    int x = get_global_id(0), y = get_global_id(1);
    if (x >= gx || y >= gy) return;
    int xm = x ? gx - x : 0, ym = y ? gy - y : 0;
    size_t cells = (size_t)gx * gy, i = (size_t)y * gx + x, im = (size_t)ym * gx + xm;
    float2 acc = (float2)(0.0f, 0.0f);
    for (int j = 0; j < layers; ++j) {
        float2 b = cmul(bx[(size_t)j * gx + x], by[(size_t)j * gy + y]);
        float h = H[j * cells + i];
        /* the two epochs' noise spectra (slot 0: grid, slot 1: grid2), each with its crossfade amplitude */
        for (int e = 0; e < epochs; ++e) {
            float2 X = layer_spectrum(e ? grid2 : grid, cells, i, im, j);
            float s = amp[e * layers + j] * h;
            acc += s * cmul(b, X);
        }
    }
    spec[i] = acc;
}

/* An exposed frame's c (with wind): spec[k] (+)= sum_j H_j(k) sum_s b_sj(k) (amp_s0j X_0j(k) + amp_s1j X_1j(k))
 * over the nsub sub-frame times s of one epoch pair, X_ej layer j's spectrum in epoch slot e (as above), b_sj
 * the time's Fourier shift (tables [s][j][k]), amp_sej ([s][slot][j]) its crossfade amplitude with 1 / (Gx Gy)
 * and the sub-frame's weight 1 / K; added to spec where accumulate (the next epoch pair's sub-frames). */
__kernel void blur_field_spectrum_sum(int gx, int gy, int layers, int nsub, __global const float2 *grid,
                                      __global const float2 *grid2, __global const float *H,
                                      __global const float2 *bx, __global const float2 *by,
                                      __global const float *amp, int accumulate, __global float2 *spec)
{
    int x = get_global_id(0), y = get_global_id(1);
    if (x >= gx || y >= gy) return;
    int xm = x ? gx - x : 0, ym = y ? gy - y : 0;
    size_t cells = (size_t)gx * gy, i = (size_t)y * gx + x, im = (size_t)ym * gx + xm;
    float2 acc = (float2)(0.0f, 0.0f);
    for (int j = 0; j < layers; ++j) {
        float2 X0 = layer_spectrum(grid, cells, i, im, j), X1 = layer_spectrum(grid2, cells, i, im, j);
        float2 sum = (float2)(0.0f, 0.0f);
        for (int s = 0; s < nsub; ++s) {
            float2 b = cmul(bx[((size_t)s * layers + j) * gx + x], by[((size_t)s * layers + j) * gy + y]);
            sum += cmul(b, amp[(s * 2) * layers + j] * X0 + amp[(s * 2 + 1) * layers + j] * X1);
        }
        acc += H[j * cells + i] * sum;
    }
    spec[i] = accumulate ? spec[i] + acc : acc;
}

/* out(y, x, ch) = mean(y, x, ch) + c(y + r, x + r) psi(y, x, ch): frame = Kbar * I in place, psi = psi * I. */
__kernel void blur_field_apply(int w, int h, int channels, int gx, int r, __global const float2 *field,
                               __global const float *psi, __global float *frame)
{
    int x = get_global_id(0), y = get_global_id(1);
    if (x >= w || y >= h) return;
    float c = field[(size_t)(y + r) * gx + x + r].x;
    size_t i = ((size_t)y * w + x) * channels;
    for (int ch = 0; ch < channels; ++ch) frame[i + ch] += c * psi[i + ch];
}
