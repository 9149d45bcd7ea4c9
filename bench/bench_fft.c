/* Time of one single-precision complex 2D inverse FFT (in place) for the grid
 * sides the planner can choose between (2-3-5-7-smooth). Prints ms per
 * transform (median of the repeats), ns per point, the per-point cost relative
 * to the first size, and the plan-creation time of a side not planned before in
 * this process; asserts nothing. The input is rewritten (untimed) before every
 * repeat, so unnormalised transforms never overflow.
 *
 *   BENCH_FFT=clfft|fftw|fftw2d|fftw-measure|kiss bench_fft [repeats] [side ...]
 *   (default clfft; sides default: 1024 1120 1176 1200 1225 1250 1260 1280 1296 1344 1350 1400 1440 1458 1500 1536 2048)
 *
 * clfft: clFFT on the library's device, as fft_clfft.c plans it. fftw: the
 * library's FFTW backend through the FFT layer, exactly as a frame runs it (a
 * native kernel on the device's queue, then clFinish); the bench is built with
 * the library's sources for that. fftw2d: FFTW's own in-place 2D plan,
 * FFTW_ESTIMATE, FFTW's threads (one per online CPU; BENCH_FFTW_THREADS);
 * fftw-measure: the same with FFTW_MEASURE (BENCH_FFTW_TIMELIMIT=seconds sets
 * fftwf_set_timelimit). kiss: KissFFT's kiss_fftnd (one thread, out of place),
 * evaluated as a permissive host option. */
#define _POSIX_C_SOURCE 200809L
#include "core/context.h"
#include "physics/physics.h"

#include <clFFT.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>
#ifdef TURB_WITH_FFTW
#include <fftw3.h>
#endif
#ifdef TURB_WITH_KISSFFT
#include <kiss_fftnd.h>
#endif

#include "bench_common.h"

static void fill(float *a, size_t n)
{
    for (size_t k = 0; k < n; ++k) a[k] = (float)((k * 2654435761u) % 1000) / 1000.0f - 0.5f;
}

/* Median ms per transform over reps, plan time in *plan_ms; -1 when the mode is not built. */
static double time_clfft(turb_context *ctx, int side, int reps, double *plan_ms)
{
    size_t len[2] = {(size_t)side, (size_t)side}, n = (size_t)side * side * 2, bytes = n * sizeof(float);
    cl_int err;
    float *host = malloc(bytes);
    fill(host, n);
    cl_mem buf = clCreateBuffer(ctx->context, CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR, bytes, host, &err);
    clfftPlanHandle h;
    double t0 = bench_now();
    clfftCreateDefaultPlan(&h, ctx->context, CLFFT_2D, len);
    clfftSetPlanPrecision(h, CLFFT_SINGLE);
    clfftSetLayout(h, CLFFT_COMPLEX_INTERLEAVED, CLFFT_COMPLEX_INTERLEAVED);
    clfftSetResultLocation(h, CLFFT_INPLACE);
    clfftSetPlanScale(h, CLFFT_BACKWARD, 1.0f);
    clfftBakePlan(h, 1, &ctx->queue, NULL, NULL);
    size_t tmp = 0;
    clfftGetTmpBufSize(h, &tmp);
    cl_mem tbuf = tmp ? clCreateBuffer(ctx->context, CL_MEM_READ_WRITE, tmp, NULL, &err) : NULL;
    clfftEnqueueTransform(h, CLFFT_BACKWARD, 1, &ctx->queue, 0, NULL, NULL, &buf, NULL, tbuf);
    clFinish(ctx->queue);
    *plan_ms = 1e3 * (bench_now() - t0);
    double *t = malloc(sizeof(double) * reps);
    for (int r = 0; r < reps; ++r) {
        clEnqueueWriteBuffer(ctx->queue, buf, CL_TRUE, 0, bytes, host, 0, NULL, NULL);
        double t1 = bench_now();
        clfftEnqueueTransform(h, CLFFT_BACKWARD, 1, &ctx->queue, 0, NULL, NULL, &buf, NULL, tbuf);
        clFinish(ctx->queue);
        t[r] = bench_now() - t1;
    }
    qsort(t, reps, sizeof *t, bench_cmp_double);
    double ms = 1e3 * t[reps / 2];
    free(t), free(host);
    clfftDestroyPlan(&h);
    clReleaseMemObject(buf);
    if (tbuf) clReleaseMemObject(tbuf);
    return ms;
}

#include "fft/fft.h"

/* The frame path: turb__fft_create / enqueue_backward on ctx's backend. */
static double time_layer(turb_context *ctx, int side, int reps, double *plan_ms)
{
    size_t n = (size_t)side * side * 2, bytes = n * sizeof(float);
    cl_int err;
    float *host = malloc(bytes);
    fill(host, n);
    cl_mem buf = clCreateBuffer(ctx->context, CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR, bytes, host, &err);
    turb__fft *f;
    double t0 = bench_now();
    if (turb__fft_create(ctx, side, side, &f) != TURB_OK) {
        fprintf(stderr, "%s\n", turb_last_error());
        exit(1);
    }
    turb__fft_enqueue_backward(f, buf);
    clFinish(ctx->queue);
    *plan_ms = 1e3 * (bench_now() - t0);
    double *t = malloc(sizeof(double) * reps);
    for (int r = 0; r < reps; ++r) {
        clEnqueueWriteBuffer(ctx->queue, buf, CL_TRUE, 0, bytes, host, 0, NULL, NULL);
        double t1 = bench_now();
        turb__fft_enqueue_backward(f, buf);
        clFinish(ctx->queue);
        t[r] = bench_now() - t1;
    }
    qsort(t, reps, sizeof *t, bench_cmp_double);
    double ms = 1e3 * t[reps / 2];
    turb__fft_destroy(f);
    clReleaseMemObject(buf);
    free(t), free(host);
    return ms;
}

static double time_fftw(int side, int reps, int measure, double *plan_ms)
{
#ifdef TURB_WITH_FFTW
    size_t n = (size_t)side * side * 2;
    float *a = fftwf_malloc(n * sizeof(float)), *src = malloc(n * sizeof(float));
    fill(src, n);
    double t0 = bench_now();
    fftwf_plan p = fftwf_plan_dft_2d(side, side, (fftwf_complex *)a, (fftwf_complex *)a, FFTW_BACKWARD,
                                     measure ? FFTW_MEASURE : FFTW_ESTIMATE);
    *plan_ms = 1e3 * (bench_now() - t0);
    double *t = malloc(sizeof(double) * reps);
    for (int r = 0; r < reps; ++r) {
        memcpy(a, src, n * sizeof(float));
        double t1 = bench_now();
        fftwf_execute(p);
        t[r] = bench_now() - t1;
    }
    qsort(t, reps, sizeof *t, bench_cmp_double);
    double ms = 1e3 * t[reps / 2];
    fftwf_destroy_plan(p);
    fftwf_free(a), free(src), free(t);
    return ms;
#else
    (void)side, (void)reps, (void)measure, (void)plan_ms;
    return -1;
#endif
}

static double time_kiss(int side, int reps, double *plan_ms)
{
#ifdef TURB_WITH_KISSFFT
    size_t n = (size_t)side * side * 2;
    float *a = malloc(n * sizeof(float)), *b = malloc(n * sizeof(float));
    fill(a, n);
    int dims[2] = {side, side};
    double t0 = bench_now();
    kiss_fftnd_cfg cfg = kiss_fftnd_alloc(dims, 2, 1, NULL, NULL);
    *plan_ms = 1e3 * (bench_now() - t0);
    double *t = malloc(sizeof(double) * reps);
    for (int r = 0; r < reps; ++r) {
        double t1 = bench_now();
        kiss_fftnd(cfg, (kiss_fft_cpx *)a, (kiss_fft_cpx *)b);
        t[r] = bench_now() - t1;
    }
    qsort(t, reps, sizeof *t, bench_cmp_double);
    double ms = 1e3 * t[reps / 2];
    free(cfg), free(a), free(b), free(t);
    return ms;
#else
    (void)side, (void)reps, (void)plan_ms;
    return -1;
#endif
}

int main(int argc, char **argv)
{
    setvbuf(stdout, NULL, _IOLBF, 0);
    const char *mode = getenv("BENCH_FFT");
    if (!mode || !*mode) mode = "clfft";
    int reps = argc > 1 ? atoi(argv[1]) : 5;
    if (reps < 1) reps = 1;
    int def[] = {1024, 1120, 1176, 1200, 1225, 1250, 1260, 1280, 1296, 1344, 1350, 1400, 1440, 1458, 1500, 1536, 2048};
    int n = argc > 2 ? argc - 2 : (int)(sizeof def / sizeof *def);
    int is_clfft = !strcmp(mode, "clfft");
    turb_context *ctx = NULL;
    if (is_clfft) {
        if (turb_context_create(NULL, &ctx) != TURB_OK) {
            fprintf(stderr, "%s\n", turb_last_error());
            return 1;
        }
        clfftSetupData sd;
        memset(&sd, 0, sizeof sd);
        sd.major = clfftVersionMajor, sd.minor = clfftVersionMinor, sd.patch = clfftVersionPatch;
        clfftSetup(&sd);
        printf("# clFFT %d.%d.%d single complex 2D backward, in place; device %s; median of %d\n",
               clfftVersionMajor, clfftVersionMinor, clfftVersionPatch, ctx->name, reps);
    } else if (!strcmp(mode, "fftw")) {
        if (turb_context_create(NULL, &ctx) != TURB_OK || turb_context_set_fft(ctx, "fftw") != TURB_OK) {
            fprintf(stderr, "%s\n", turb_last_error());
            return 2;
        }
#ifdef TURB_WITH_FFTW
        const char *turb__fftw_mode(turb_context *ctx); /* fft_fftw.c */
        printf("# libturb FFTW backend through the FFT layer (%s + clFinish); device %s; median of %d\n",
               !strcmp(turb__fftw_mode(ctx), "native") ? "native kernel" : "map/unmap", ctx->name, reps);
#endif
    } else if (!strcmp(mode, "fftw2d") || !strcmp(mode, "fftw-measure")) {
#ifdef TURB_WITH_FFTW
        long nt = getenv("BENCH_FFTW_THREADS") ? atol(getenv("BENCH_FFTW_THREADS")) : sysconf(_SC_NPROCESSORS_ONLN);
        fftwf_init_threads();
        fftwf_plan_with_nthreads((int)nt);
        /* BENCH_FFTW_TIMELIMIT=seconds: fftwf_set_timelimit for the MEASURE planner */
        const char *tl = getenv("BENCH_FFTW_TIMELIMIT");
        if (tl && *tl) fftwf_set_timelimit(atof(tl)), printf("# fftwf_set_timelimit(%s)\n", tl);
        printf("# FFTW %s single complex 2D backward, in place, %s, %ld threads (host); median of %d\n",
               fftwf_version, mode[4] == '-' ? "FFTW_MEASURE" : "FFTW_ESTIMATE", nt, reps);
#else
        fprintf(stderr, "bench_fft: built without FFTW (TURB_WITH_FFTW=OFF)\n");
        return 2;
#endif
    } else if (!strcmp(mode, "kiss")) {
#ifndef TURB_WITH_KISSFFT
        fprintf(stderr, "bench_fft: built without KissFFT (libkissfft-dev)\n");
        return 2;
#endif
        printf("# KissFFT kiss_fftnd single complex 2D inverse, out of place, 1 thread (host); median of %d\n", reps);
    } else {
        fprintf(stderr, "BENCH_FFT=%s: unknown (valid: clfft, fftw, fftw2d, fftw-measure, kiss)\n", mode);
        return 2;
    }
    printf("| side | ms / transform | ns / point | per point vs first | plan ms |\n|---|---|---|---|---|\n");
    double first = 0;
    for (int i = 0; i < n; ++i) {
        int side = argc > 2 ? atoi(argv[2 + i]) : def[i];
        double plan_ms = 0, ms;
        if (is_clfft) ms = time_clfft(ctx, side, reps, &plan_ms);
        else if (!strcmp(mode, "kiss")) ms = time_kiss(side, reps, &plan_ms);
        else if (!strcmp(mode, "fftw")) ms = time_layer(ctx, side, reps, &plan_ms);
        else ms = time_fftw(side, reps, mode[4] == '-', &plan_ms);
        double ns = 1e6 * ms / ((double)side * side);
        if (i == 0) first = ns;
        printf("| %d | %.2f | %.2f | %.2f | %.1f |\n", side, ms, ns, ns / first, plan_ms);
    }
    if (is_clfft) clfftTeardown();
    turb_context_destroy(ctx);
    return 0;
}
