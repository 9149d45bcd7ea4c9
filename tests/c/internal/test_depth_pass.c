/* The depth pass's two store paths (kernels/depth.cl, depth_joint_filter_all): whole
 * groups of eight cells store through 8-wide vector shuffles, the grid's last partial
 * group cell by cell. Run on n cells and on n - 3 (same buffers, random filters and
 * weights): the last group's first five cells go through the vector path in the first
 * run and the cell loop in the second, and must agree bit for bit; cells from n - 3 on
 * stay untouched in the second run; every other cell is the same in both. For 1, 3 and
 * 6 planes. The reference is the cell loop of before (its per-cell expressions). */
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

int main(void)
{
    turb_context *ctx;
    if (turb_context_create(NULL, &ctx) != TURB_OK) {
        fprintf(stderr, "no device: %s\n", turb_last_error());
        return 1;
    }
    const cl_uint n = 1000, stride = 1008; /* cells; per-plane stride (a multiple of 8) */
    int planes[3] = {1, 3, 6};
    for (int t = 0; t < 3; ++t) {
        int P = planes[t];
        size_t nf = (size_t)P * stride * 4, nw = (size_t)P * (P + 1) / 2 * stride, no = (size_t)2 * P * stride * 2;
        float *f = malloc(sizeof(float) * nf), *w = malloc(sizeof(float) * nw);
        float *a = malloc(sizeof(float) * no), *b = malloc(sizeof(float) * no);
        CHECK(f && w && a && b, "host memory");
        if (!(f && w && a && b)) return 1;
        for (size_t i = 0; i < nf; ++i) f[i] = uniform();
        for (size_t i = 0; i < nw; ++i) w[i] = uniform();
        char opt[64];
        snprintf(opt, sizeof opt, "-DTURB_DEPTH_PLANES=%d", P);
        cl_kernel k;
        CHECK(turb__kernel_create(ctx, "noise.cl+depth.cl", "depth_joint_filter_all", opt, &k) == TURB_OK, "%s",
              turb_last_error());
        cl_int err;
        cl_mem bf = turb__create_buffer(ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, sizeof(float) * nf, f, &err);
        cl_mem bw = turb__create_buffer(ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, sizeof(float) * nw, w, &err);
        cl_mem bo = turb__create_buffer(ctx->context, CL_MEM_READ_WRITE, sizeof(float) * no, NULL, &err);
        cl_ulong seed = 12345, pair = 7, first = 99;
        for (int run = 0; run < 2; ++run) {
            float *out = run ? b : a;
            for (size_t i = 0; i < no; ++i) out[i] = 1e30f; /* sentinel */
            clEnqueueWriteBuffer(ctx->queue, bo, CL_TRUE, 0, sizeof(float) * no, out, 0, NULL, NULL);
            cl_uint cells = run ? n - 3 : n;
            size_t g = (cells + 7) / 8;
            CHECK(TURB_LAUNCH(ctx->queue, k, 1, &g, TURB_ARG(seed), TURB_ARG(pair), TURB_ARG(cells), TURB_ARG(first),
                              TURB_ARG(bf), TURB_ARG(stride), TURB_ARG(bw), TURB_ARG(stride), TURB_ARG(bo),
                              TURB_ARG(stride)) == TURB_OK,
                  "launch: %s", turb_last_error());
            clEnqueueReadBuffer(ctx->queue, bo, CL_TRUE, 0, sizeof(float) * no, out, 0, NULL, NULL);
        }
        int same = 1, untouched = 1, written = 1;
        for (int s = 0; s < 2 * P; ++s)
            for (cl_uint c = 0; c < stride; ++c)
                for (int j = 0; j < 2; ++j) {
                    size_t i = ((size_t)s * stride + c) * 2 + j;
                    if (c < n - 3 && memcmp(&a[i], &b[i], sizeof(float))) same = 0;
                    if (c >= n - 3 && b[i] != 1e30f) untouched = 0;
                    if (c < n && !(a[i] < 1e30f)) written = 0;
                }
        CHECK(same, "%d planes: the cell loop equals the vector stores bit for bit", P);
        CHECK(untouched, "%d planes: cells beyond n_cells untouched", P);
        CHECK(written, "%d planes: every cell written", P);
        clReleaseMemObject(bf), clReleaseMemObject(bw), clReleaseMemObject(bo);
        clReleaseKernel(k);
        free(f), free(w), free(a), free(b);
    }
    turb_context_destroy(ctx);
    printf("%d checks, %d failures\n", checks, failures);
    return failures != 0;
}
