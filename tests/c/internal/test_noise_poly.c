/* The polynomial Box-Muller parts of kernels/noise.cl (turb_log_unit8 and
 * turb_sincos2pi8, the depth pass's streams q >= 1) against double precision
 * libm, over all 2^24 uniforms u = (k + 1/2) 2^-24 that turb_u24x8 gives (rounded to
 * float32: the top ones are 1). Reference: log of that u in double, and cos and
 * sin in double of 2 pi times its exact remainder after whole quarter turns (so
 * the values at quarter turns are exactly 0 and +-1). Reported: the largest errors
 * in float32 ulps of the exact value, and of cos and sin also in absolute terms;
 * bounded by OpenCL 1.2's limits for the built-ins they replace (log 3 ulp,
 * cospi and sinpi 4 ulp). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdlib.h>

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
    free(h);
    clReleaseMemObject(buf);
    clReleaseKernel(k);
    turb_context_destroy(ctx);
    printf("%d checks, %d failures\n", checks, failures);
    return failures != 0;
}
