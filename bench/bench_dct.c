/* Where the DCT mean blur's time goes (libturb/src/fft/fft_fftw_dct.c, docs/blur.md "Cost"):
 * each of its three passes on one thread (thread CPU time, the minimum over the repeats), the
 * whole filter on the context's FFTW threads (wall and process CPU, minimum), and beside them
 * what FFTW itself takes for the transforms a pass runs (the same 1D plans, in L1) and a plain
 * read-and-write pass over the frame (memory). Asserts nothing.
 *
 *   bench_dct [repeats] [HxW ...]      (default 20; 1024x1024 1080x1920), 3 channels,
 *   BENCH_DCT_BAND=fraction of the columns filtered (default 0.667: fig10's band limit,
 *   683 of 1024)
 *
 * Built with the library's sources (as bench_fft); fft_fftw_dct.c is included here for its
 * static passes, its ops table renamed. */
#define _POSIX_C_SOURCE 200809L
#define turb__fftw_dct_ops bench_dct_ops
#include "fft/fft_fftw_dct.c"
#undef turb__fftw_dct_ops

#include "core/context.h"

#include <time.h>

static double clock_s(clockid_t c)
{
    struct timespec t;
    clock_gettime(c, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

static void bench(turb_context *ctx, int ny, int nx, int C, double band_fraction, int reps)
{
    int band = (int)(band_fraction * nx + 0.5);
    band = band < 1 ? 1 : band > nx ? nx : band;
    void *st;
    if (dct_create(ctx, ny, nx, &st) != TURB_OK) {
        fprintf(stderr, "dct_create: %s\n", turb_last_error());
        return;
    }
    dct_state *s = st;
    size_t need = scratch_floats(ny, nx, C), cells = (size_t)ny * nx * C;
    s->scratch = fftwf_malloc(sizeof(float) * need * (size_t)s->nthreads), s->per_thread = need;
    float *frame = fftwf_malloc(sizeof(float) * cells), *orig = malloc(sizeof(float) * cells);
    float *tab = malloc(sizeof(float) * (size_t)nx * ny);
    for (size_t i = 0; i < cells; ++i) orig[i] = (float)((i * 2654435761u) % 1000) / 1000.0f;
    for (int x = 0; x < nx; ++x) /* a Gaussian OTF, cut at the band */
        for (int y = 0; y < ny; ++y) {
            double u = x / (2.0 * nx), v = y / (2.0 * ny);
            tab[(size_t)x * ny + y] = x < band ? (float)(exp(-(u * u + v * v) / 0.005) / (4.0 * nx * ny)) : 0.0f;
        }
    const float *tables[16];
    for (int c = 0; c < C; ++c) tables[c] = tab;
    double pass[3] = {1e9, 1e9, 1e9}, wall = 1e9, cpu = 1e9;
    for (int r = 0; r < reps; ++r) {
        memcpy(frame, orig, sizeof(float) * cells);
        for (int p = 0; p < 3; ++p) { /* one thread: every part in turn */
            double t0 = clock_s(CLOCK_THREAD_CPUTIME_ID);
            for (int part = 0; part < s->nthreads; ++part) {
                work w = {.s = s, .frame = frame, .C = C, .pass = p, .part = part, .band = band, .tables = tables};
                run_part(&w);
            }
            double t = clock_s(CLOCK_THREAD_CPUTIME_ID) - t0;
            pass[p] = t < pass[p] ? t : pass[p];
        }
        memcpy(frame, orig, sizeof(float) * cells);
        double w0 = clock_s(CLOCK_MONOTONIC), c0 = clock_s(CLOCK_PROCESS_CPUTIME_ID);
        execute(s, frame, C, tables, band);
        double w = clock_s(CLOCK_MONOTONIC) - w0, c = clock_s(CLOCK_PROCESS_CPUTIME_ID) - c0;
        wall = w < wall ? w : wall, cpu = c < cpu ? c : cpu;
    }
    /* FFTW alone: the passes' transform counts with the same plans, out of place, in L1 */
    int pairs_rows = (ny * C + 1) / 2, nb = (band + COL_BLOCK - 1) / COL_BLOCK, pairs_cols = 0;
    for (int b = 0; b < nb; ++b) {
        int bw = nx - b * COL_BLOCK < COL_BLOCK ? nx - b * COL_BLOCK : COL_BLOCK;
        pairs_cols += (bw * C + 1) / 2;
    }
    fftwf_complex *a = fftwf_malloc(sizeof(fftwf_complex) * 2 * ((size_t)(nx > ny ? nx : ny) + 8));
    size_t half = (size_t)((nx > ny ? nx : ny) + 7) / 8 * 8;
    for (size_t i = 0; i < 2 * half; ++i) a[i][0] = 1e-3f * (float)(i % 17), a[i][1] = 0.0f;
    double fr = 1e9, fc = 1e9;
    for (int r = 0; r < 5; ++r) {
        double t0 = clock_s(CLOCK_THREAD_CPUTIME_ID);
        for (int i = 0; i < pairs_rows; ++i) fftwf_execute_dft(s->row[0], a, a + half);
        double t1 = clock_s(CLOCK_THREAD_CPUTIME_ID);
        for (int i = 0; i < pairs_cols; ++i) fftwf_execute_dft(s->col[0], a, a + half), fftwf_execute_dft(s->col[1], a + half, a);
        double t2 = clock_s(CLOCK_THREAD_CPUTIME_ID);
        fr = t1 - t0 < fr ? t1 - t0 : fr, fc = t2 - t1 < fc ? t2 - t1 : fc;
    }
    double mem = 1e9; /* a plain read-and-write pass over the frame */
    for (int r = 0; r < 5; ++r) {
        double t0 = clock_s(CLOCK_THREAD_CPUTIME_ID);
        for (size_t i = 0; i < cells; ++i) frame[i] = 0.5f * orig[i];
        double t = clock_s(CLOCK_THREAD_CPUTIME_ID) - t0;
        mem = t < mem ? t : mem;
    }
    printf("| %dx%dx%d | %d of %d | %.2f | %.2f | %.2f | %.2f | %.2f / %.2f / %.2f | %.2f | %.2f / %.2f (%d threads) |\n", ny,
           nx, C, band, nx, 1e3 * pass[0], 1e3 * pass[1], 1e3 * pass[2], 1e3 * (pass[0] + pass[1] + pass[2]),
           1e3 * fr, 1e3 * fc, 1e3 * fr, 1e3 * mem, 1e3 * wall, 1e3 * cpu, s->nthreads);
    fftwf_free(a), fftwf_free(frame), free(orig), free(tab);
    dct_destroy(s);
}

int main(int argc, char **argv)
{
    int reps = argc > 1 ? atoi(argv[1]) : 20;
    const char *e = getenv("BENCH_DCT_BAND");
    double band = e ? atof(e) : 0.667;
    turb_context *ctx;
    if (turb_context_create(NULL, &ctx) != TURB_OK) {
        fprintf(stderr, "turb_context_create: %s\n", turb_last_error());
        return 1;
    }
    printf("device: %s; FFTW threads %d; %d repeats; min thread CPU per pass (one thread), ms\n", ctx->name,
           ctx->opts.fftw_threads, reps > 0 ? reps : 1);
    printf("| frame | columns filtered | rows forward | columns | rows inverse | sum | FFTW alone: rows / "
           "columns / rows | memory pass | all threads: wall / process CPU |\n|---|---|---|---|---|---|---|---|---|\n");
    const char *def[] = {"1024x1024", "1080x1920"};
    int n = argc > 2 ? argc - 2 : 2;
    for (int i = 0; i < n; ++i) {
        int h, w;
        if (sscanf(argc > 2 ? argv[2 + i] : def[i], "%dx%d", &h, &w) != 2 || h < 1 || w < 1) continue;
        bench(ctx, h, w, 3, band, reps > 0 ? reps : 1);
    }
    turb_context_destroy(ctx);
    return 0;
}
