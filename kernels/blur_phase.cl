/* blur = random: the patches' raw pupil phases made on the device
 * (libturb/src/imaging/blur_phase_device.c; docs/blur.md "Phases on the device"), float32, into
 * the phase buffer kernels/blur_psf.cl reads (P x B x B, 0 outside the pupil). The host's double
 * path (blur_random_psf.c, blur_random_keyed.c) is the reference the tests hold it to; the normals
 * are the host's (the same Philox4x32-10 keys and counters, Box-Muller of the same 24-bit
 * uniforms), so both paths draw one screen up to float rounding.
 *
 * Independent screens without wind ("pairs", blur_random_psf.c make_screen): pair m of patches
 * (2m, 2m + 1) shares one complex n x n screen, z(i) = A(i) (g_2i + i g_2i+1) under stream
 * "Blur" ^ frame, unit m, then a forward FFT, then 3 levels of 3 x 3 subharmonics
 * c_ab exp(2 pi i (a x + b y) / (n 3^p)) over the B x B corner (normals 2 n^2 .. 2 n^2 + 47);
 * patch 2m + part reads the real (part 0) or imaginary part.
 *
 * Position-keyed screens with wind ("keyed", blur_random_keyed.c): layer j of patch p is
 * sum_u k(u) n(X - u), n keyed by (seed, p, j, epoch, X); the noise of the window
 * X = x - round(d_j t) - R on w = B + 2R samples per axis in a G x G grid (two layers in the
 * real and imaginary parts), a backward FFT, x K, a forward FFT, the B x B window at (R, R). */

/* Philox4x32-10 (Salmon et al., SC'11): noise.cl's turb_philox4x32_10 and its TURB_PHILOX_* constants
 * (noise.cl is built before this file), the generator of blur_random_rng.c too. */

/* Box-Muller of the block's pair h (words 2h, 2h + 1) as turb__rb_gauss: u in (0, 1) exact in float. */
static float2 box_muller(uint4 c, int h)
{
    uint a = h ? c.z : c.x, b = h ? c.w : c.y;
    float u1 = (float)(a >> 8) * 0x1p-24f + 0x1p-25f, u2 = (float)(b >> 8) * 0x1p-24f + 0x1p-25f;
    float rr = sqrt(-2.0f * log(u1)), ang = 6.28318530717958648f * u2, co, s = sincos(ang, &co);
    return (float2)(rr * co, rr * s);
}

/* Normal q (0..3) of block (c0, c1, c2, c3) under key (k0, k1). */
static float normal_of(uint c0, uint c1, uint c2, uint c3, uint k0, uint k1, int q)
{
    float2 g = box_muller(turb_philox4x32_10((uint4)(c0, c1, c2, c3), (uint2)(k0, k1)), q >> 1);
    return (q & 1) ? g.y : g.x;
}

/* Philox4x32-10 of four blocks at once, lane k = block k (counter words in x, y, z, w): the rounds
 * of turb_philox4x32_10 on vectors, so that the compiler need not vectorise across work items (PoCL's
 * work-group loop did not: the scalar normals were half of a CPU device's phase frame). */
static void philox_x4(uint4 *x, uint4 *y, uint4 *z, uint4 *w, uint k0, uint k1)
{
    for (int r = 0; r < 10; ++r) {
        if (r) k0 += TURB_PHILOX_W0, k1 += TURB_PHILOX_W1;
        uint4 hi0 = mul_hi((uint4)TURB_PHILOX_M0, *x), lo0 = (uint4)TURB_PHILOX_M0 * *x;
        uint4 hi1 = mul_hi((uint4)TURB_PHILOX_M1, *z), lo1 = (uint4)TURB_PHILOX_M1 * *z;
        *x = hi1 ^ *y ^ k0, *y = lo1, *z = hi0 ^ *w ^ k1, *w = lo0;
    }
}

/* The 16 normals of four blocks, block k's four (box_muller pairs 0 and 1) at v[4k .. 4k + 3]:
 * Box-Muller as box_muller(), one float8 log and sincos for the eight pairs. */
static void normals_x4(uint4 x, uint4 y, uint4 z, uint4 w, uint k0, uint k1, float v[16])
{
    philox_x4(&x, &y, &z, &w, k0, k1);
    float8 u1 = convert_float8((uint8)(x, z) >> 8) * 0x1p-24f + 0x1p-25f;
    float8 u2 = convert_float8((uint8)(y, w) >> 8) * 0x1p-24f + 0x1p-25f;
    float8 rr = sqrt(-2.0f * log(u1)), co, sn = sincos(6.28318530717958648f * u2, &co);
    float8 gc = rr * co, gs = rr * sn;
    v[0] = gc.s0, v[1] = gs.s0, v[2] = gc.s4, v[3] = gs.s4, v[4] = gc.s1, v[5] = gs.s1, v[6] = gc.s5, v[7] = gs.s5;
    v[8] = gc.s2, v[9] = gs.s2, v[10] = gc.s6, v[11] = gs.s6, v[12] = gc.s3, v[13] = gs.s3, v[14] = gc.s7, v[15] = gs.s7;
}

/* ------------------------------------------------------------ pairs (no wind) */

/* z(i) = A(i) (g_2i, g_2i+1): block (unit << 40) + i / 2 holds cells 2j, 2j + 1 (its pairs 0, 1),
 * one work item per four blocks (cells 8 q .. 8 q + 7 of a row; n % 8 == 0, and the blocks' low
 * word (i / 2 + k < 2^31) never carries into the unit's). */
__kernel void blur_phase_pairs_noise(int n, int pairs, int m0, uint k0, uint k1, uint s0, uint s1,
                                     __global const float *amp, __global float2 *grid)
{
    int jq = get_global_id(0), y = get_global_id(1), z = get_global_id(2), m = m0 + z;
    if (8 * jq >= n || y >= n) return;
    size_t i = (size_t)y * n + 8 * jq;
    __global float2 *o = grid + (size_t)z * n * n + i;
    if (m >= pairs) {
        for (int k = 0; k < 8; ++k) o[k] = (float2)(0.0f, 0.0f);
        return;
    }
    ulong blk = ((ulong)(uint)m << 40) + (ulong)(i >> 1);
    float v[16];
    normals_x4((uint4)((uint)blk) + (uint4)(0, 1, 2, 3), (uint4)((uint)(blk >> 32)), (uint4)s0, (uint4)s1, k0, k1, v);
    for (int k = 0; k < 8; ++k) o[k] = amp[i + k] * (float2)(v[2 * k], v[2 * k + 1]);
}

/* The 24 subharmonic coefficients (cr, ci) of pair m: normals 2 n^2 + 2q, + 1, q = 0..23 in
 * make_screen's order (level, b, a; (0, 0) skipped), times their amplitudes sh[q], turned by
 * rot[q] = exp(2 pi i (a + b) c / (n 3^p)), their phase at the pupil's centre c = (B - 1) / 2. */
__kernel void blur_phase_pairs_sub(int n, int pairs, int m0, int nb, uint k0, uint k1, uint s0, uint s1,
                                   __global const float *sh, __global const float2 *rot, __global float2 *coef)
{
    int g = get_global_id(0), q = g % 24, z = g / 24, m = m0 + z;
    if (z >= nb) return;
    float2 c = (float2)(0.0f, 0.0f);
    if (m < pairs) {
        ulong base = ((ulong)(uint)m << 40), idx = 2 * (ulong)n * n + 2 * (ulong)q; /* even: one pair */
        ulong blk = base + (idx >> 2);
        uint4 words = turb_philox4x32_10((uint4)((uint)blk, (uint)(blk >> 32), s0, s1), (uint2)(k0, k1));
        float2 v = sh[q] * box_muller(words, (int)((idx >> 1) & 1));
        float2 e = rot[q];
        c = (float2)(v.x * e.x - v.y * e.y, v.x * e.y + v.y * e.x);
    }
    coef[(size_t)z * 24 + q] = c;
}

/* Patch 2m + part's raw phase: the screen's part at (y, x) < B plus the subharmonics
 * sum_q c_q ex_a(x) ey_b(y), e_p(k) = exp(2 pi i k / (n 3^p)). They reach hundreds of rad of
 * nearly constant phase over the pupil, so they are summed as sum_q c'_q + sum_q c'_q (E_q - 1)
 * (c' the coefficients at the centre, E_q = exp(2 pi i (a (x - c) + b (y - c)) / (n 3^p))), with
 * E - 1 from the table of d_p(k) = exp(2 pi i (k - c) / (n 3^p)) - 1 (3 x B, exact in double before
 * the float rounding): the small part accurate to float rounding of itself, the constant added last. */
__kernel void blur_phase_pairs_cut(int n, int B, int P, int m0, __global const float2 *grid,
                                   __global const float2 *coef, __global const float2 *dtab,
                                   __global const uchar *mask, __global float *phase)
{
    int x = get_global_id(0), y = get_global_id(1), zz = get_global_id(2), z = zz >> 1, part = zz & 1;
    int p = 2 * (m0 + z) + part;
    if (x >= B || y >= B || p >= P) return;
    const __global float2 *c = coef + (size_t)z * 24;
    float2 v = grid[((size_t)z * n + y) * n + x], c0 = (float2)(0.0f, 0.0f);
    for (int lev = 0, q = 0; lev < 3; ++lev) {
        float2 dx = dtab[lev * B + x], dy = dtab[lev * B + y];
        for (int b = -1; b <= 1; ++b)
            for (int a = -1; a <= 1; ++a) {
                if (!a && !b) continue;
                float2 cq = c[q++], da = (float2)(dx.x, a * dx.y), db = (float2)(dy.x, b * dy.y), e;
                /* E - 1 = da, db, or (1 + da)(1 + db) - 1 = da + db + da db */
                if (!b) e = da;
                else if (!a) e = db;
                else e = da + db + (float2)(da.x * db.x - da.y * db.y, da.x * db.y + da.y * db.x);
                v += (float2)(cq.x * e.x - cq.y * e.y, cq.x * e.y + cq.y * e.x);
                c0 += cq;
            }
    }
    v += c0;
    int i = y * B + x;
    phase[(size_t)p * B * B + i] = mask[i] ? (part ? v.y : v.x) : 0.0f;
}

/* ------------------------------------------------------------ keyed (wind) */

/* The normals of blocks b .. b + 3 of row Y (block X >> 2 holds X = 4 b .. 4 b + 3) into the
 * component (part) of grid row `row` at x = 4 b - X0 + 0..15, the noise where x, y < w, else 0. */
static void keyed_blocks(__global float *row, int G, int w, int y, long X0, long b, uint Y, uint c2, uint c3,
                         uint k0, uint k1)
{
    long x0 = 4 * b - X0;
    float v[16];
    if (y < w && x0 < w && x0 + 15 >= 0)
        normals_x4((uint4)((uint)(ulong)b) + (uint4)(0, 1, 2, 3), (uint4)Y, (uint4)c2, (uint4)c3, k0, k1, v);
    else
        for (int k = 0; k < 16; ++k) v[k] = 0.0f;
    for (int k = 0; k < 16; ++k) {
        long x = x0 + k;
        if (x >= 0 && x < G) row[2 * x] = x < w ? v[k] : 0.0f;
    }
}

/* The noise of the window, layer ja (real part) and jb (imaginary, if hb) of patch p, zero
 * beyond w. Counter (X >> 2, Y, c2, c3 ^ (p & pm)), X = X0 + o_x + x, Y = Y0 + o_y + y: normal
 * X & 3 of the block. Patch screens (wind): pm = ~0, nl = 0, o = 0. Layer screens shared by the
 * patches (no wind): pm = 0 and o = off[p][j] (nl layers), the patch's footprint offset.
 * One work item per four blocks of each part: blocks floor(X / 4) + 4 bq + 0..3, 4 bq <= G / 4,
 * cover x in [0, G) once (blocks partition X). */
__kernel void blur_phase_keyed_noise(int G, int w, int P, int p0, uint k0, uint k1, uint c2, uint c3a, uint c3b,
                                     int hb, long Y0a, long X0a, long Y0b, long X0b, uint pm, int nl, int ja, int jb,
                                     __global const int *off, __global float2 *grid)
{
    int bq = get_global_id(0), y = get_global_id(1), z = get_global_id(2), p = p0 + z;
    if (4 * bq > G / 4 || y >= G) return;
    __global float *row = (__global float *)(grid + ((size_t)z * G + y) * G);
    int live = p < P;
    if (nl && live) {
        Y0a += off[2 * (p * nl + ja)], X0a += off[2 * (p * nl + ja) + 1];
        if (hb) Y0b += off[2 * (p * nl + jb)], X0b += off[2 * (p * nl + jb) + 1];
    }
    /* floor division of X0 by 4 (X0 may be negative) */
    long ba = (X0a >> 2) + 4 * bq, bb = (X0b >> 2) + 4 * bq;
    uint q = (uint)p & pm;
    keyed_blocks(row, G, live ? w : 0, y, X0a, ba, (uint)(ulong)(Y0a + y), c2, c3a ^ q, k0, k1);
    keyed_blocks(row + 1, G, live && hb ? w : 0, y, X0b, bb, (uint)(ulong)(Y0b + y), c2, c3b ^ q, k0, k1);
}

/* x K (the kernel's real spectrum, G x G). */
__kernel void blur_phase_keyed_filter(int G, __global const float *kern, __global float2 *grid)
{
    int x = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
    if (x >= G || y >= G) return;
    size_t i = (size_t)y * G + x;
    grid[(size_t)z * G * G + i] *= kern[i];
}

/* phase (=, first, or +=) wa Re + wb Im of the window at (R, R); 0 outside the pupil. */
__kernel void blur_phase_keyed_add(int G, int B, int R, int P, int p0, int first, float wa, float wb,
                                   __global const float2 *grid, __global const uchar *mask, __global float *phase)
{
    int x = get_global_id(0), y = get_global_id(1), z = get_global_id(2), p = p0 + z;
    if (x >= B || y >= B || p >= P) return;
    int i = y * B + x;
    __global float *o = phase + (size_t)p * B * B + i;
    float2 v = grid[((size_t)z * G + R + y) * G + R + x];
    float acc = (first ? 0.0f : *o) + wa * v.x + wb * v.y;
    *o = mask[i] ? acc : 0.0f;
}
