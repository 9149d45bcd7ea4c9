/* The polynomial Box-Muller parts of kernels/noise.cl (turb_log_unit8 and
 * turb_sincos2pi8, the depth pass's streams q >= 1) against double precision
 * libm, over all 2^24 uniforms u = (k + 1/2) 2^-24 that turb_u24x8 gives (rounded to
 * float32: the top ones are 1). Reference: log of that u in double, and cos and
 * sin in double of 2 pi times its exact remainder after whole quarter turns (so
 * the values at quarter turns are exactly 0 and +-1). Reported: the largest errors
 * in float32 ulps of the exact value, and of cos and sin also in absolute terms;
 * bounded by OpenCL 1.2's limits for the built-ins they replace (log 3 ulp,
 * cospi and sinpi 4 ulp). And turb_philox8 with either round against the scalar
 * Philox4x32-10, and that against Random123's known answers. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../check.h"
#include "core/launch.h"

/* float32 ulp at |x| (normal range) */
static double ulp32(double x) { return ldexp(1.0, ilogb(x) - 23); }

int main(void)
{
    turb_context *ctx;
    if (turb_context_create(NULL, &ctx) != TURB_OK) {
        fprintf(stderr, "no device: %s\n", turb_last_error());
        return 1;
    }
    cl_kernel k;
    CHECK(turb__kernel_create(ctx, "noise.cl", "noise_poly_check", NULL, &k) == TURB_OK, "%s", turb_last_error());
    const cl_uint chunk = 1u << 20; /* uniforms per launch */
    cl_int err;
    cl_mem buf = turb__create_buffer(ctx->context, CL_MEM_WRITE_ONLY, 3 * sizeof(float) * chunk, NULL, &err);
    CHECK(err == CL_SUCCESS, "buffer");
    float *h = malloc(3 * sizeof(float) * chunk);
    CHECK(h != NULL, "host memory");
    double ulp_log = 0, abs_cs = 0, ulp_cs = 0, u_log = 0, u_cs = 0;
    for (cl_uint k0 = 0; k0 < (1u << 24) && h; k0 += chunk) {
        cl_uint n = chunk / 8;
        size_t g = n;
        turb_status st = TURB_LAUNCH(ctx->queue, k, 1, &g, TURB_ARG(k0), TURB_ARG(n), TURB_ARG(buf));
        CHECK(st == TURB_OK, "launch: %s", turb_last_error());
        if (st != TURB_OK) break;
        clEnqueueReadBuffer(ctx->queue, buf, CL_TRUE, 0, 3 * sizeof(float) * chunk, h, 0, NULL, NULL);
        for (cl_uint i = 0; i < chunk; ++i) {
            /* turb_u24x8's float u (the top uniforms round to 1) */
            float uf = (float)(k0 + i) * 0x1p-24f + 0x1p-25f;
            double u = uf, l = log(u), e = l == 0 ? (h[3 * i] == 0 ? 0 : INFINITY) : fabs(h[3 * i] - l) / ulp32(l);
            if (e > ulp_log) ulp_log = e, u_log = u;
            /* cos, sin of 2 pi u from the exact quarter turns: 2 pi u = n pi/2 + 2 pi r (r exact
             * in double), so the values at whole quarters are exactly 0 and +-1 */
            double nq = rint(4 * u), r = u - nq / 4, cr = cos(6.283185307179586476925287 * r);
            double sr = sin(6.283185307179586476925287 * r), ref[2];
            switch ((int)nq & 3) {
            case 0: ref[0] = cr, ref[1] = sr; break;
            case 1: ref[0] = -sr, ref[1] = cr; break;
            case 2: ref[0] = -cr, ref[1] = -sr; break;
            default: ref[0] = sr, ref[1] = -cr;
            }
            for (int j = 0; j < 2; ++j) {
                double a = fabs(h[3 * i + 1 + j] - ref[j]);
                if (a > abs_cs) abs_cs = a, u_cs = u;
                if (ref[j] != 0 && a / ulp32(ref[j]) > ulp_cs) ulp_cs = a / ulp32(ref[j]);
                if (ref[j] == 0 && a > 0) ulp_cs = INFINITY;
            }
        }
    }
    printf("ln u: max %.2f ulp (at u = %.9g); cos, sin 2 pi u: max |error| %.3g = %.2f * 2^-24 (at u = %.9g), "
           "max %.2f ulp\n", ulp_log, u_log, abs_cs, abs_cs * 0x1p24, u_cs, ulp_cs);
    /* measured on PoCL's CPU device: 1.95 ulp, 1.54 * 2^-24 and 2.38 ulp */
    CHECK(ulp_log <= 3.0, "ln u within 3 ulp: %.2f", ulp_log);
    CHECK(abs_cs <= 4 * 0x1p-24, "cos, sin within 4 * 2^-24: %.3g", abs_cs);
    CHECK(ulp_cs <= 4.0, "cos, sin within 4 ulp: %.2f", ulp_cs);
    /* turb_philox8 with either round (mul_hi, or the even and odd 64-bit products) against
     * the scalar Philox4x32-10 (noise_philox_raw, whose known answers test_noise checks),
     * blocks across a carry into the counter's high word */
    enum { NB = 4096 };
    cl_ulong seed = 0x0123456789ABCDEFull, stream = 0xFEDCBA9876543210ull, block0 = 0xFFFFFFFFull - 2047;
    cl_uint4 *ctr = malloc(sizeof(cl_uint4) * NB), *want = malloc(sizeof(cl_uint4) * NB),
             *got = malloc(sizeof(cl_uint4) * NB);
    cl_uint2 *key = malloc(sizeof(cl_uint2) * NB);
    CHECK(ctr && want && got && key, "host memory");
    for (int i = 0; ctr && key && i < NB; ++i) {
        cl_ulong b = block0 + (cl_ulong)i;
        ctr[i] = (cl_uint4){{(cl_uint)b, (cl_uint)(b >> 32), (cl_uint)stream, (cl_uint)(stream >> 32)}};
        key[i] = (cl_uint2){{(cl_uint)seed, (cl_uint)(seed >> 32)}};
    }
    cl_kernel raw;
    cl_mem bc = turb__create_buffer(ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, sizeof(cl_uint4) * NB, ctr,
                                    &err);
    cl_mem bk = turb__create_buffer(ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, sizeof(cl_uint2) * NB, key,
                                    &err);
    cl_mem bo = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, sizeof(cl_uint4) * NB, NULL, &err);
    CHECK(turb__kernel_create(ctx, "noise.cl", "noise_philox_raw", NULL, &raw) == TURB_OK, "%s", turb_last_error());
    size_t g = NB;
    CHECK(TURB_LAUNCH(ctx->queue, raw, 1, &g, TURB_ARG(bc), TURB_ARG(bk), TURB_ARG(bo)) == TURB_OK, "raw Philox");
    clEnqueueReadBuffer(ctx->queue, bo, CL_TRUE, 0, sizeof(cl_uint4) * NB, want, 0, NULL, NULL);
    /* the scalar Philox itself: Random123's known answers (kat_vectors, philox4x32 10) */
    {
        cl_uint4 kc[3] = {{{0, 0, 0, 0}},
                          {{0xffffffffu, 0xffffffffu, 0xffffffffu, 0xffffffffu}},
                          {{0x243f6a88u, 0x85a308d3u, 0x13198a2eu, 0x03707344u}}};
        cl_uint2 kk[3] = {{{0, 0}}, {{0xffffffffu, 0xffffffffu}}, {{0xa4093822u, 0x299f31d0u}}};
        cl_uint4 ka[3] = {{{0x6627e8d5u, 0xe169c58du, 0xbc57ac4cu, 0x9b00dbd8u}},
                          {{0x408f276du, 0x41c83b0eu, 0xa20bc7c6u, 0x6d5451fdu}},
                          {{0xd16cfe09u, 0x94fdccebu, 0x5001e420u, 0x24126ea1u}}};
        cl_mem c3 = turb__create_buffer(ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, sizeof kc, kc, &err);
        cl_mem k3 = turb__create_buffer(ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, sizeof kk, kk, &err);
        size_t g3 = 3;
        cl_uint4 r3[3];
        CHECK(TURB_LAUNCH(ctx->queue, raw, 1, &g3, TURB_ARG(c3), TURB_ARG(k3), TURB_ARG(bo)) == TURB_OK, "raw Philox");
        clEnqueueReadBuffer(ctx->queue, bo, CL_TRUE, 0, sizeof r3, r3, 0, NULL, NULL);
        CHECK(memcmp(r3, ka, sizeof r3) == 0, "Philox4x32-10 known answers");
        clReleaseMemObject(c3), clReleaseMemObject(k3);
    }
    for (int eo = 0; eo < 2; ++eo) {
        cl_kernel k8;
        const char *opt = eo ? "-DTURB_PHILOX_EVEN_ODD=1" : "-DTURB_PHILOX_EVEN_ODD=0";
        CHECK(turb__kernel_create(ctx, "noise.cl", "noise_philox8_check", opt, &k8) == TURB_OK, "%s", turb_last_error());
        size_t g8 = NB / 8;
        CHECK(TURB_LAUNCH(ctx->queue, k8, 1, &g8, TURB_ARG(seed), TURB_ARG(stream), TURB_ARG(block0), TURB_ARG(bo)) ==
                  TURB_OK, "turb_philox8");
        clEnqueueReadBuffer(ctx->queue, bo, CL_TRUE, 0, sizeof(cl_uint4) * NB, got, 0, NULL, NULL);
        CHECK(memcmp(got, want, sizeof(cl_uint4) * NB) == 0, "turb_philox8 (even/odd %d) equals the scalar Philox", eo);
        clReleaseKernel(k8);
    }
    clReleaseKernel(raw);
    clReleaseMemObject(bc), clReleaseMemObject(bk), clReleaseMemObject(bo);
    free(ctr), free(want), free(got), free(key);
    free(h);
    clReleaseMemObject(buf);
    clReleaseKernel(k);
    turb_context_destroy(ctx);
    printf("%d checks, %d failures\n", checks, failures);
    return failures != 0;
}
