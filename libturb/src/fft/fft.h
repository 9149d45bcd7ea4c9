/* The FFT layer: everything the synthesis methods know about FFTs.
 *
 * A backend (struct turb__fft_backend) implements one FFT library; fft.c picks
 * the backend for a context's device on first use and dispatches to it. The
 * methods see only turb__fft (a planned in-place single-precision complex 2D
 * inverse transform of a device buffer, unnormalised), the plan-time
 * double-precision transforms on host arrays, and the backend's cost model for
 * the planner. Backends: clFFT (fft_clfft.c, every device) and, built with
 * TURB_WITH_FFTW, FFTW on the host for CPU devices (fft_fftw.c); the choice and
 * the fallback to clFFT live in fft.c. */
#ifndef TURB_FFT_H
#define TURB_FFT_H

#include "core/context.h"

typedef enum { TURB_FFT_FORWARD = -1, TURB_FFT_BACKWARD = 1 } turb__fft_direction;

/* The FFTW backend's mirror filter (fft_fftw_dct.c; fft.c hands it out for that backend only): a real, even filter applied in place to
 * each channel of an ny x nx x C float frame under its half-sample mirror extension, i.e. the
 * filter on the 2ny x 2nx grid of the full mirror, by DCTs. tables[c] (C pointers, host
 * memory that outlives the queued work) holds channel c's factors T(kx / 2nx, ky / 2ny)
 * / (4 nx ny) at [kx * ny + ky]. band_x in 1..nx: the filter is taken as 0 at every kx >= band_x
 * (those columns are skipped); nx: every column. */
typedef struct {
    turb_status (*create)(turb_context *ctx, int ny, int nx, void **state);
    turb_status (*enqueue)(void *state, turb_context *ctx, cl_mem frame, int channels, const float *const *tables,
                           int band_x);
    void (*destroy)(void *state);
} turb__fft_dct_ops;

typedef struct turb__fft_backend {
    const char *name;
    /* Plan an in-place, unnormalised, single-precision complex inverse 2D
     * transform of ny x nx (x fastest) on the context's queue. */
    turb_status (*create)(turb_context *ctx, int ny, int nx, void **state);
    /* Enqueue it on buf (ny * nx interleaved complex floats); no wait. */
    turb_status (*enqueue_backward)(void *state, turb_context *ctx, cl_mem buf);
    void (*destroy)(void *state);
    /* In-place unnormalised 2D complex transforms of `batch` consecutive
     * ny x nx grids of host doubles (plan time). */
    turb_status (*fft2_double)(turb_context *ctx, int ny, int nx, int batch, double *data, turb__fft_direction dir);
    /* Relative cost per point of an n x n transform (comparable within one
     * backend only), for the planner's choice of grid sides. */
    double (*cost)(int n);
    /* Plan `batch` in-place, unnormalised, single-precision complex 2D
     * transforms of consecutive ny x nx grids (x fastest) of one device buffer,
     * either direction; enqueue on the context's queue, no wait. */
    turb_status (*create_many)(turb_context *ctx, int ny, int nx, int batch, void **state);
    turb_status (*enqueue_many)(void *state, turb_context *ctx, cl_mem buf, turb__fft_direction dir);
    void (*destroy_many)(void *state);
    /* Optional (NULL: enqueue_backward): the transform of which only columns
     * [0, ncols) are read afterwards; those columns' values are enqueue_backward's
     * bit for bit, the others may be left half transformed. */
    turb_status (*enqueue_backward_cols)(void *state, turb_context *ctx, cl_mem buf, int ncols);
} turb__fft_backend;

extern const turb__fft_backend turb__fft_backend_clfft;

/* The backend serving ctx's device (chosen once per context). */
const turb__fft_backend *turb__fft_backend_of(turb_context *ctx);

typedef struct turb__fft turb__fft;
turb_status turb__fft_create(turb_context *ctx, int ny, int nx, turb__fft **out);
turb_status turb__fft_enqueue_backward(turb__fft *f, cl_mem buf);
void turb__fft_destroy(turb__fft *f);
/* The transform of which only columns [0, ncols) are read afterwards (a crop;
 * ncols <= 0: all): the FFTW backend skips the other columns' transforms, the
 * kept ones bit for bit those of turb__fft_enqueue_backward; other backends
 * transform everything. */
turb_status turb__fft_enqueue_backward_cols(turb__fft *f, cl_mem buf, int ncols);

/* A batched plan (create_many above): `batch` consecutive ny x nx grids of interleaved complex
 * floats, in place, unnormalised, TURB_FFT_FORWARD (e^-i) or TURB_FFT_BACKWARD (e^+i). The bits
 * do not depend on the thread count. */
typedef struct turb__fft_many turb__fft_many;
turb_status turb__fft_many_create(turb_context *ctx, int ny, int nx, int batch, turb__fft_many **out);
turb_status turb__fft_many_enqueue(turb__fft_many *f, cl_mem buf, turb__fft_direction dir);
void turb__fft_many_destroy(turb__fft_many *f);

/* The mirror filter of ctx's backend (turb__fft_dct_ops); TURB_ERR_UNSUPPORTED, with nothing
 * made and no error message set, where the backend has none. */
typedef struct turb__fft_dct turb__fft_dct;
turb_status turb__fft_dct_create(turb_context *ctx, int ny, int nx, turb__fft_dct **out);
turb_status turb__fft_dct_enqueue(turb__fft_dct *d, cl_mem frame, int channels, const float *const *tables,
                                  int band_x);
void turb__fft_dct_destroy(turb__fft_dct *d);

turb_status turb__fft2_double(turb_context *ctx, int ny, int nx, int batch, double *data, turb__fft_direction dir);
/* A backend's measured cost table: (side, relative cost per point), sorted by side. */
typedef struct {
    unsigned short n;
    float cost;
} turb__fft_cost_entry;
/* The table's cost of side n: the first entry below the table, 1.5 (a typical smooth
 * side) beyond it, 2.0 for a side the table lacks (not 2-3-5-7-smooth or unmeasured). */
double turb__fft_cost_lookup(const turb__fft_cost_entry *table, int count, int n);
/* Predicted relative time of one ny x nx transform with ctx's backend. */
double turb__fft_time(turb_context *ctx, int ny, int nx);
/* Smallest n' >= n whose prime factors are 2, 3, 5, 7 (every backend's fast sizes;
 * the only ones clFFT implements). */
int turb__smooth_size(int n);

#endif
