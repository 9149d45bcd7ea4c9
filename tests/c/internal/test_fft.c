/* The FFT layer's backends (fft.h) against a direct double-precision DFT, and
 * the backend choice, fallback and reproducibility rules (turb.h,
 * turb_context_set_fft). Built with the library's sources so it can call the
 * internal layer (CMakeLists.txt). The FFTW parts are skipped, with a line
 * saying so, when libturb is built without FFTW.
 *
 * Reference: the separable 2D DFT summed directly in double with twiddles
 * exp(+-2 pi i (jk mod n)/n) -- O(N (nx + ny)), no FFT involved. */
#define _POSIX_C_SOURCE 200809L
#include "fft/fft.h"

#include <pthread.h>

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../check.h"

static void direct_1d(int n, int stride, double *a, int sign, double *tmp)
{
    for (int k = 0; k < n; ++k) {
        double re = 0, im = 0;
        for (int j = 0; j < n; ++j) {
            double ang = sign * TURB_TWO_PI * (double)(((long)j * k) % n) / n;
            double c = cos(ang), s = sin(ang), xr = a[2 * (size_t)j * stride], xi = a[2 * (size_t)j * stride + 1];
            re += xr * c - xi * s;
            im += xr * s + xi * c;
        }
        tmp[2 * k] = re, tmp[2 * k + 1] = im;
    }
    for (int k = 0; k < n; ++k) a[2 * (size_t)k * stride] = tmp[2 * k], a[2 * (size_t)k * stride + 1] = tmp[2 * k + 1];
}

/* In place, unnormalised, sign +1 = backward (as clFFT and FFTW). */
static void direct_2d(int ny, int nx, double *a, int sign)
{
    double *tmp = malloc(sizeof(double) * 2 * (ny > nx ? ny : nx));
    for (int y = 0; y < ny; ++y) direct_1d(nx, 1, a + 2 * (size_t)y * nx, sign, tmp);
    for (int x = 0; x < nx; ++x) direct_1d(ny, nx, a + 2 * (size_t)x, sign, tmp);
    free(tmp);
}

static void fill(float *f, double *d, size_t n, unsigned seed)
{
    unsigned long long s = 0x9E3779B97F4A7C15ull * (seed + 1);
    for (size_t i = 0; i < n; ++i) {
        s = s * 6364136223846793005ull + 1442695040888963407ull;
        float v = (float)((s >> 40) / 16777216.0 - 0.5);
        if (f) f[i] = v;
        if (d) d[i] = v;
    }
}

/* max |a - b| / rms(b) over n doubles */
static double rel_err(const float *a, const double *b, size_t n)
{
    double e = 0, r = 0;
    for (size_t i = 0; i < n; ++i) {
        double d = fabs(a[i] - b[i]);
        if (d > e) e = d;
        r += b[i] * b[i];
    }
    return e / sqrt(r / n);
}

static const int SIZES[][2] = {{7, 5}, {36, 35}, {64, 64}, {80, 72}, {48, 48}, {125, 96}, {81, 250}};
enum { NSIZES = sizeof SIZES / sizeof *SIZES };

/* Every size through ctx's backend: one transform against the direct DFT, and
 * two in a row (queue order) against N x(-r). out[i] receives size i's result. */
static void check_frames(turb_context *ctx, const char *label, float **out)
{
    for (int i = 0; i < NSIZES; ++i) {
        int ny = SIZES[i][0], nx = SIZES[i][1];
        size_t n = 2 * (size_t)ny * nx, bytes = n * sizeof(float);
        float *h = malloc(bytes), *twice = malloc(bytes);
        double *ref = malloc(n * sizeof(double));
        fill(h, ref, n, (unsigned)i);
        direct_2d(ny, nx, ref, +1);
        cl_int err;
        cl_mem buf = clCreateBuffer(ctx->context, CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR, bytes, h, &err);
        turb__fft *f = NULL;
        turb_status st = turb__fft_create(ctx, ny, nx, &f);
        CHECK(st == TURB_OK, "%s %dx%d: create: %s", label, ny, nx, turb_last_error());
        if (st != TURB_OK) {
            clReleaseMemObject(buf), free(h), free(twice), free(ref);
            continue;
        }
        CHECK(turb__fft_enqueue_backward(f, buf) == TURB_OK, "%s: enqueue", label);
        clEnqueueReadBuffer(ctx->queue, buf, CL_TRUE, 0, bytes, out[i], 0, NULL, NULL);
        double e = rel_err(out[i], ref, n);
        CHECK(e < 2e-6, "%s %dx%d: max error / rms %.3g against the direct DFT", label, ny, nx, e);
        if (getenv("TEST_FFT_VERBOSE")) printf("%s %dx%d: max error / rms %.3g\n", label, ny, nx, e);
        /* backward twice: N x[(-y) mod ny, (-x) mod nx]; nothing waits between them */
        fill(h, ref, n, (unsigned)i);
        clEnqueueWriteBuffer(ctx->queue, buf, CL_FALSE, 0, bytes, h, 0, NULL, NULL);
        turb__fft_enqueue_backward(f, buf);
        turb__fft_enqueue_backward(f, buf);
        clEnqueueReadBuffer(ctx->queue, buf, CL_TRUE, 0, bytes, twice, 0, NULL, NULL);
        double *flip = malloc(n * sizeof(double));
        for (int y = 0; y < ny; ++y)
            for (int x = 0; x < nx; ++x)
                for (int c = 0; c < 2; ++c)
                    flip[2 * ((size_t)y * nx + x) + c] =
                        (double)ny * nx * ref[2 * ((size_t)((ny - y) % ny) * nx + (nx - x) % nx) + c];
        e = rel_err(twice, flip, n);
        CHECK(e < 4e-6, "%s %dx%d: two transforms in a row: error %.3g", label, ny, nx, e);
        turb__fft_destroy(f);
        clReleaseMemObject(buf);
        free(h), free(twice), free(ref), free(flip);
    }
}

static void check_double_size(turb_context *ctx, const char *label, int ny, int nx)
{
    int batch = 3;
    size_t n = 2 * (size_t)ny * nx;
    double *a = malloc(n * batch * sizeof(double)), *ref = malloc(n * batch * sizeof(double));
    for (int dir = -1; dir <= 1; dir += 2) {
        fill(NULL, a, n * batch, 7u + (unsigned)dir);
        memcpy(ref, a, n * batch * sizeof(double));
        for (int b = 0; b < batch; ++b) direct_2d(ny, nx, ref + n * b, dir);
        turb_status st = turb__fft2_double(ctx, ny, nx, batch, a, dir < 0 ? TURB_FFT_FORWARD : TURB_FFT_BACKWARD);
        CHECK(st == TURB_OK, "%s: fft2_double: %s", label, turb_last_error());
        double e = 0, r = 0;
        for (size_t i = 0; i < n * batch; ++i) e = fmax(e, fabs(a[i] - ref[i])), r += ref[i] * ref[i];
        e /= sqrt(r / (n * batch));
        CHECK(e < 1e-12, "%s: double %s batch of %d %dx%d: error %.3g", label, dir < 0 ? "forward" : "backward",
              batch, ny, nx, e);
        if (getenv("TEST_FFT_VERBOSE")) printf("%s double %dx%d x%d: error %.3g\n", label, ny, nx, batch, e);
    }
    free(a), free(ref);
}

static void check_double(turb_context *ctx, const char *label)
{
    for (int i = 0; i < 3; ++i)
        check_double_size(ctx, label, (int[]){45, 80, 48}[i], (int[]){36, 72, 48}[i]);
}

static turb_context *context_with(const char *backend)
{
    turb_context *ctx = NULL;
    if (turb_context_create(NULL, &ctx) != TURB_OK) {
        fprintf(stderr, "no context: %s\n", turb_last_error());
        exit(1);
    }
    turb_status st = turb_context_set_fft(ctx, backend);
    CHECK(st == TURB_OK, "set_fft(%s): %s", backend, turb_last_error());
    return ctx;
}

#ifdef TURB_WITH_FFTW
/* A caller's FFTW planner lock (turb_context_opts.fftw_lock): counts its
 * entries, and the depth must come back to 0. */
static int lock_depth, lock_entries;
static pthread_mutex_t caller_lock = PTHREAD_MUTEX_INITIALIZER;
static void count_lock(void *d)
{
    pthread_mutex_lock(&caller_lock);
    ++*(int *)d;
    ++lock_entries;
}
static void count_unlock(void *d)
{
    --*(int *)d;
    pthread_mutex_unlock(&caller_lock);
}
#endif

static float **alloc_out(void)
{
    float **o = calloc(NSIZES, sizeof *o);
    for (int i = 0; i < NSIZES; ++i) o[i] = malloc(sizeof(float) * 2 * SIZES[i][0] * SIZES[i][1]);
    return o;
}

static int same_bits(float **a, float **b)
{
    for (int i = 0; i < NSIZES; ++i)
        if (memcmp(a[i], b[i], sizeof(float) * 2 * SIZES[i][0] * SIZES[i][1])) return 0;
    return 1;
}

int main(void)
{
#ifdef TURB_WITH_FFTW
    /* Fallback first: the process's first FFT planning (FFTW's) fails by
     * injection; the context must go on with clFFT and still be right. */
    setenv("TURB_FAIL_INJECT", "fft:1", 1);
    {
        turb_context *ctx = context_with("fftw");
        CHECK(!strcmp(turb_context_fft(ctx), "FFTW"), "before the failure: %s", turb_context_fft(ctx));
        float **o = alloc_out();
        check_frames(ctx, "after FFTW's injected failure", o);
        CHECK(!strcmp(turb_context_fft(ctx), "clFFT"), "after the failure: %s, expected clFFT", turb_context_fft(ctx));
        for (int i = 0; i < NSIZES; ++i) free(o[i]);
        free(o);
        turb_context_destroy(ctx);
    }
#endif
    /* The selection API. */
    {
        turb_context *ctx = NULL;
        turb_context_create(NULL, &ctx);
        CHECK_INVALID(turb_context_set_fft(ctx, "vkfft"), "backend");
        CHECK_INVALID(turb_context_set_fft(ctx, NULL), "backend");
        CHECK_INVALID(turb_context_set_fft(NULL, "auto"), "ctx");
#ifdef TURB_WITH_FFTW
        CHECK(!strcmp(turb_context_fft(ctx), getenv("TURB_FFT") ? turb_context_fft(ctx) : "FFTW"),
              "auto on a CPU device: %s", turb_context_fft(ctx));
        CHECK(turb_context_set_fft(ctx, "FFTW") == TURB_OK, "set fftw: %s", turb_last_error());
        CHECK(turb_context_set_fft(ctx, "fftw") == TURB_OK, "set fftw again: %s", turb_last_error());
        CHECK_INVALID(turb_context_set_fft(ctx, "clfft"), "already uses FFTW");
#else
        CHECK(turb_context_set_fft(ctx, "fftw") == TURB_ERR_UNSUPPORTED, "fftw without FFTW: %s", turb_last_error());
        CHECK(strstr(turb_last_error(), "TURB_WITH_FFTW") != NULL, "message: %s", turb_last_error());
        CHECK(turb_context_set_fft(ctx, "auto") == TURB_OK && !strcmp(turb_context_fft(ctx), "clFFT"), "auto");
#endif
        turb_context_destroy(ctx);
    }
    /* Each backend against the direct DFT; each against itself. */
    float **cl = alloc_out(), **cl2 = alloc_out();
    turb_context *ctx = context_with("clfft");
    check_frames(ctx, "clFFT", cl);
    check_frames(ctx, "clFFT again", cl2);
    CHECK(same_bits(cl, cl2), "clFFT: two runs differ in their bits");
    check_double(ctx, "clFFT");
    turb_context_destroy(ctx);
#ifdef TURB_WITH_FFTW
    /* native kernel, map/unmap, 1 and 3 threads (turb_context_opts.fftw_threads,
     * and the planner lock given as an option): the same plans, the same bits */
    const struct { const char *mode; int threads; int own_lock; } modes[] = {
        {"native", 2, 0}, {"native", 1, 0}, {"native", 3, 1}, {"map", 2, 0}};
    float **first = alloc_out(), **o = alloc_out();
    for (int m = 0; m < 4; ++m) {
        char label[64];
        snprintf(label, sizeof label, "FFTW %s, %d threads%s", modes[m].mode, modes[m].threads,
                 modes[m].own_lock ? ", caller's lock" : "");
        turb_context_opts co;
        turb_context_opts_default(&co);
        co.fft = "fftw";
        co.fftw_threads = modes[m].threads;
        if (modes[m].own_lock) co.fftw_lock = count_lock, co.fftw_unlock = count_unlock, co.fftw_lock_data = &lock_depth;
        ctx = NULL;
        CHECK(turb_context_create_opts(&co, &ctx) == TURB_OK, "%s: %s", label, turb_last_error());
        ctx->fftw_map = !strcmp(modes[m].mode, "map");
        check_frames(ctx, label, m ? o : first);
        CHECK(!strcmp(turb_context_fft(ctx), "FFTW"), "%s: backend %s", label, turb_context_fft(ctx));
        if (m) CHECK(same_bits(first, o), "%s: bits differ from FFTW native, 2 threads", label);
        if (m == 0 || modes[m].own_lock) check_double(ctx, "FFTW");
        turb_context_destroy(ctx);
        if (modes[m].own_lock)
            CHECK(lock_entries > 0 && lock_depth == 0, "%s: the caller's lock was taken %d times, depth %d", label,
                  lock_entries, lock_depth);
        else
            CHECK(lock_entries == 0, "%s: the caller's lock was taken without being given", label);
        lock_entries = 0;
    }
    CHECK(!same_bits(first, cl), "FFTW and clFFT agree to the bit on every size (expected rounding differences)");
    for (int i = 0; i < NSIZES; ++i) free(first[i]), free(o[i]);
    free(first), free(o);
#else
    printf("SKIP the FFTW backend checks: built without FFTW (-DTURB_WITH_FFTW=OFF)\n");
#endif
    for (int i = 0; i < NSIZES; ++i) free(cl[i]), free(cl2[i]);
    free(cl), free(cl2);
    printf("test_fft: %d checks, %d failures\n", checks, failures);
    return failures != 0;
}
