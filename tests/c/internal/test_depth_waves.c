/* The waves of all planes in one launch (kernels/depth.cl, depth_joint_waves_all)
 * against the per-plane kernel they replace (depth_joint_waves_check: one work-item
 * per wave, each stream's normals from turb_gauss4(_poly), the mixing and filter of
 * before), bit for bit: for 1, 3 and 6 planes, wave counts that end inside and at the
 * end of an eight-block group, and first blocks at every lane of a group (the weights
 * start at that lane). Random filters and weights; coefficients beyond each plane's
 * waves stay untouched. */
#include <stdlib.h>
#include <string.h>

#include "../check.h"
#include "core/launch.h"

static unsigned long long rng_state = 88172645463325252ull;
static float uniform(void)
{
    rng_state ^= rng_state << 13, rng_state ^= rng_state >> 7, rng_state ^= rng_state << 17;
    return (float)(rng_state >> 40) * 0x1p-24f - 0.5f;
}

static cl_mem upload(turb_context *ctx, const float *x, size_t n)
{
    cl_int err;
    return turb__create_buffer(ctx->context, CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR, sizeof(float) * n, (void *)x,
                               &err);
}

int main(void)
{
    turb_context *ctx;
    if (turb_context_create(NULL, &ctx) != TURB_OK) {
        fprintf(stderr, "no device: %s\n", turb_last_error());
        return 1;
    }
    const int planes[3] = {1, 3, 6};
    const cl_uint counts[2] = {3721, 1000}; /* 61^2 waves (the 1024^2 frame's); a multiple of 8 */
    const cl_uint firsts[4] = {1740800, 99, 5, 1740807};
    for (int t = 0; t < 3; ++t)
        for (int u = 0; u < 2; ++u)
            for (int v = 0; v < 4; ++v) {
                int P = planes[t];
                cl_uint nw = counts[u], first = firsts[v], lane = first & 7;
                cl_uint stride = (nw + 7) / 8 * 8, ws = (lane + nw + 7) / 8 * 8; /* float4s; floats */
                size_t np = (size_t)P * (P + 1) / 2, nf = (size_t)P * stride * 4, nwt = np * ws;
                float *f = malloc(sizeof(float) * nf), *w = malloc(sizeof(float) * nwt);
                float *a = malloc(sizeof(float) * nf), *b = malloc(sizeof(float) * nf);
                CHECK(f && w && a && b, "host memory");
                if (!(f && w && a && b)) return 1;
                for (size_t i = 0; i < nf; ++i) f[i] = uniform();
                for (size_t i = 0; i < nwt; ++i) w[i] = uniform();
                for (size_t i = 0; i < nf; ++i) a[i] = b[i] = 1e30f; /* sentinels */
                char opt[64];
                snprintf(opt, sizeof opt, "-DTURB_DEPTH_PLANES=%d", P);
                cl_kernel k_all, k_one;
                CHECK(turb__kernel_create(ctx, "noise.cl+depth.cl", "depth_joint_waves_all", opt, &k_all) == TURB_OK &&
                          turb__kernel_create(ctx, "noise.cl+depth.cl", "depth_joint_waves_check", opt, &k_one) ==
                              TURB_OK,
                      "%s", turb_last_error());
                cl_mem bf = upload(ctx, f, nf), bw = upload(ctx, w, nwt), bo = upload(ctx, a, nf);
                cl_ulong seed = 12345, pair = 7;
                size_t g = (lane + nw + 7) / 8;
                CHECK(TURB_LAUNCH(ctx->queue, k_all, 1, &g, TURB_ARG(seed), TURB_ARG(pair), TURB_ARG(first),
                                  TURB_ARG(nw), TURB_ARG(bf), TURB_ARG(bw), TURB_ARG(ws), TURB_ARG(bo),
                                  TURB_ARG(stride)) == TURB_OK,
                      "launch: %s", turb_last_error());
                clEnqueueReadBuffer(ctx->queue, bo, CL_TRUE, 0, sizeof(float) * nf, a, 0, NULL, NULL);
                /* the reference, plane by plane: its filters, weights and coefficients in their own buffers */
                for (int p = 0; p < P; ++p) {
                    cl_mem pf = upload(ctx, f + (size_t)p * stride * 4, (size_t)stride * 4);
                    cl_mem pw = upload(ctx, w + (size_t)p * (p + 1) / 2 * ws, (size_t)(p + 1) * ws);
                    cl_mem po = upload(ctx, b + (size_t)p * stride * 4, (size_t)stride * 4);
                    size_t gw = nw;
                    cl_uint plane = (cl_uint)p;
                    CHECK(TURB_LAUNCH(ctx->queue, k_one, 1, &gw, TURB_ARG(seed), TURB_ARG(pair), TURB_ARG(first),
                                      TURB_ARG(nw), TURB_ARG(pf), TURB_ARG(po), TURB_ARG(plane), TURB_ARG(pw),
                                      TURB_ARG(ws)) == TURB_OK,
                          "launch: %s", turb_last_error());
                    clEnqueueReadBuffer(ctx->queue, po, CL_TRUE, 0, sizeof(float) * stride * 4,
                                        b + (size_t)p * stride * 4, 0, NULL, NULL);
                    clReleaseMemObject(pf), clReleaseMemObject(pw), clReleaseMemObject(po);
                }
                int same = 1, untouched = 1, written = 1;
                for (int p = 0; p < P; ++p)
                    for (cl_uint i = 0; i < stride * 4; ++i) {
                        size_t j = (size_t)p * stride * 4 + i;
                        if (memcmp(&a[j], &b[j], sizeof(float))) same = 0;
                        if (i >= 4 * nw && a[j] != 1e30f) untouched = 0;
                        if (i < 4 * nw && !(a[j] < 1e30f)) written = 0;
                    }
                CHECK(same, "%d planes, %u waves from block %u: one launch equals the per-plane kernel bit for bit",
                      P, nw, first);
                CHECK(untouched, "%d planes, %u waves from block %u: coefficients beyond the waves untouched", P, nw,
                      first);
                CHECK(written, "%d planes, %u waves from block %u: every wave written", P, nw, first);
                clReleaseMemObject(bf), clReleaseMemObject(bw), clReleaseMemObject(bo);
                clReleaseKernel(k_all), clReleaseKernel(k_one);
                free(f), free(w), free(a), free(b);
            }
    turb_context_destroy(ctx);
    printf("%d checks, %d failures\n", checks, failures);
    return failures != 0;
}
