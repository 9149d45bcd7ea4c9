/* blur = TURB_BLUR_RANDOM: the patches' PSFs made on the device from their pupil phases
 * (kernels/blur_psf.cl; docs/blur.md "blur = random"), into r->dev_psf, which the convolution
 * reads. The phases still come from the host (blur_random_psf.c, raw: before piston and tilt
 * removal), written straight into a mapped device buffer (zero copy on a CPU device). Then per
 * chunk of patches: the plane fit, the pupil field, one batched FFT of N x N, |F|^2 folded to
 * Q x Q = (N / S)^2, one batched FFT (the autocorrelation at the lags S k), x C(k), one batched
 * FFT of M x M, the centred PSF. The directions are the host's (blur_random_psf.c: its fft1 with
 * sign -1 multiplies by e^(+i), so backward, backward, forward), which fixes the PSF's orientation
 * against the phase. The FFTs go through the FFT layer
 * (fft.h: FFTW on a CPU device, clFFT elsewhere). Float32; the host's double path stays the
 * reference (turb_plan_blur_random_reference_psfs) and serves where this one cannot: a lag step
 * S with a prime factor above 7 (no smooth grid is a multiple of it). */
#define _POSIX_C_SOURCE 200809L
#include "imaging/blur_random_internal.h"
#include "imaging/blur_phase_device.h"
#include "fft/fft.h"

#define RBD_CHUNK_BYTES ((size_t)64 << 20) /* the pupil fields of one chunk: at most this much */
/* The largest screen side for which blur_phases auto takes the device's phase kernels on a CPU device
 * (measured: turb__rbd_create's comment) */
#define RBD_CPU_PHASE_SIDE 256

struct turb__rb_device {
    int N, Q, S, nb, nchunks;
    cl_mem phase, mask, plane, corr, field, fold, otf;
    turb__fft_many *f_field, *f_fold, *f_otf;
    cl_kernel k_plane, k_field, k_fold, k_otf, k_out;
    turb__rb_phase_device *ph; /* the phases on the device (blur_phase_device.c); NULL: the host's */
    char ph_note[160];
};

static int smooth(int n)
{
    for (int p = 2; p <= 7; ++p)
        while (n % p == 0) n /= p;
    return n == 1;
}

void turb__rbd_destroy(turb__rb_device *d)
{
    if (!d) return;
    turb__fft_many_destroy(d->f_field), turb__fft_many_destroy(d->f_fold), turb__fft_many_destroy(d->f_otf);
    turb__rbp_destroy(d->ph);
    cl_mem m[] = {d->phase, d->mask, d->plane, d->corr, d->field, d->fold, d->otf};
    for (size_t i = 0; i < sizeof m / sizeof *m; ++i)
        if (m[i]) clReleaseMemObject(m[i]);
    cl_kernel k[] = {d->k_plane, d->k_field, d->k_fold, d->k_otf, d->k_out};
    for (size_t i = 0; i < sizeof k / sizeof *k; ++i)
        if (k[i]) clReleaseKernel(k[i]);
    free(d);
}

static cl_mem buffer(turb__blur_random *r, cl_mem_flags flags, size_t bytes, void *host, turb_status *st,
                     const char *what)
{
    if (*st != TURB_OK) return NULL;
    cl_int err;
    cl_mem m = turb__create_buffer(r->ctx->context, flags, bytes, host, &err);
    if (err != CL_SUCCESS) *st = turb__cl_fail(err, what);
    return m;
}

turb_status turb__rbd_create(turb__blur_random *r, char *why, size_t why_size)
{
    why[0] = 0;
    int B = r->B, M = r->M, S = r->s, P = r->P;
    if (!smooth(S)) {
        snprintf(why, why_size, "lag step %d has a prime factor above 7", S);
        return TURB_ERR_UNSUPPORTED;
    }
    /* N: the smallest side >= B + lagmax + 1 (no wrap-around at the lags used) that is a multiple of
     * S, with N and N / S 2-3-5-7-smooth (clFFT's sizes) */
    int N = B + r->lagmax + 1;
    while (N % S || !smooth(N) || !smooth(N / S)) ++N;
    turb__rb_device *d = calloc(1, sizeof *d);
    if (!d) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur random: device PSFs)");
    d->N = N, d->S = S, d->Q = N / S;
    size_t grid = sizeof(float) * 2 * (size_t)N * N;
    size_t cap = RBD_CHUNK_BYTES < r->ctx->max_alloc ? RBD_CHUNK_BYTES : (size_t)r->ctx->max_alloc;
    int most = (int)(cap / grid) < 1 ? 1 : (int)(cap / grid);
    d->nchunks = (P + most - 1) / most;
    d->nb = (P + d->nchunks - 1) / d->nchunks; /* even chunks: the last one's spare grids are ignored */
    turb_status st = TURB_OK;
    /* the phases: on the device where asked and the model allows (blur_phase_device.c), else the
     * host's. AUTO takes the kernels on non-CPU devices, and on a CPU device for screens of at
     * most RBD_CPU_PHASE_SIDE^2: with the normals drawn four Philox blocks per work item as vectors
     * they beat the host's threads there (PoCL, docs/blur.md "Phases on the device": 128^2 long
     * focal 2.1-2.2x, 256^2 fig10 1.3x without wind and on par with wind), while at 512^2 (D/r0 = 50)
     * the device's full batched FFTs took 1.3x the host's, which skip the rows and columns unused */
    char pwhy[96];
    cl_device_type type = 0;
    clGetDeviceInfo(r->ctx->device, CL_DEVICE_TYPE, sizeof type, &type, NULL);
    int side = r->n_screens > 0 ? r->scr[0].side : 0;
    int cpu = (type & CL_DEVICE_TYPE_CPU) != 0;
    int want = r->phases_at == TURB_BLUR_PHASES_DEVICE ||
               (r->phases_at == TURB_BLUR_PHASES_AUTO && (!cpu || side <= RBD_CPU_PHASE_SIDE));
    if (want) st = turb__rbp_create(r, &d->ph, pwhy, sizeof pwhy);
    else {
        if (r->phases_at == TURB_BLUR_PHASES_HOST) snprintf(pwhy, sizeof pwhy, "opts.blur_phases host");
        else
            snprintf(pwhy, sizeof pwhy, "a CPU device with %d^2 screens (opts.blur_phases auto: the host's above %d^2)",
                     side, RBD_CPU_PHASE_SIDE);
        st = TURB_ERR_UNSUPPORTED;
    }
    if (st == TURB_ERR_UNSUPPORTED) {
        snprintf(d->ph_note, sizeof d->ph_note, "phases on the host: %s", pwhy);
        st = TURB_OK;
    } else if (st == TURB_OK) {
        char g[96];
        turb__rbp_describe(d->ph, g, sizeof g);
        snprintf(d->ph_note, sizeof d->ph_note, "phases on the device (%s, %.0f MiB)", g,
                 turb__rbp_bytes(d->ph) / 1048576.0);
    }
    float *corr = st == TURB_OK ? malloc(sizeof(float) * (size_t)M * M) : NULL;
    if (st == TURB_OK && !corr) st = turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur random: device PSFs)");
    for (int i = 0; corr && i < M * M; ++i) corr[i] = (float)r->corr[i];
    cl_mem_flags pf = (d->ph ? CL_MEM_READ_WRITE : CL_MEM_READ_ONLY) | CL_MEM_ALLOC_HOST_PTR;
    d->phase = buffer(r, pf, sizeof(float) * (size_t)P * B * B, NULL, &st, "clCreateBuffer (blur random phases)");
    d->mask = buffer(r, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, (size_t)B * B, r->mask, &st,
                     "clCreateBuffer (blur random pupil)");
    d->corr = buffer(r, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, sizeof(float) * (size_t)M * M, corr, &st,
                     "clCreateBuffer (blur random correction)");
    d->plane = buffer(r, CL_MEM_READ_WRITE, sizeof(cl_float4) * (size_t)P, NULL, &st, "clCreateBuffer (blur random planes)");
    d->field = buffer(r, CL_MEM_READ_WRITE, grid * d->nb, NULL, &st, "clCreateBuffer (blur random pupil fields)");
    d->fold = buffer(r, CL_MEM_READ_WRITE, sizeof(float) * 2 * (size_t)d->Q * d->Q * d->nb, NULL, &st,
                     "clCreateBuffer (blur random autocorrelations)");
    d->otf = buffer(r, CL_MEM_READ_WRITE, sizeof(float) * 2 * (size_t)M * M * d->nb, NULL, &st,
                    "clCreateBuffer (blur random OTFs)");
    free(corr);
    if (st == TURB_OK) st = turb__fft_many_create(r->ctx, N, N, d->nb, &d->f_field);
    if (st == TURB_OK) st = turb__fft_many_create(r->ctx, d->Q, d->Q, d->nb, &d->f_fold);
    if (st == TURB_OK) st = turb__fft_many_create(r->ctx, M, M, d->nb, &d->f_otf);
    const char *names[] = {"blur_psf_plane", "blur_psf_field", "blur_psf_fold", "blur_psf_otf", "blur_psf_out"};
    cl_kernel *ks[] = {&d->k_plane, &d->k_field, &d->k_fold, &d->k_otf, &d->k_out};
    for (int i = 0; i < 5 && st == TURB_OK; ++i) st = turb__kernel_create(r->ctx, "blur_psf.cl", names[i], "", ks[i]);
    if (st != TURB_OK) {
        turb__rbd_destroy(d);
        return st;
    }
    r->dev = d;
    return TURB_OK;
}

/* The caller's copy of the device's phases: raw, or less the plane blur_psf_plane fitted
 * (c.w + c.x + c.y X + c.z Y, as blur_psf_field subtracts it). */
static turb_status read_phases(turb__blur_random *r, int raw, float *phases)
{
    turb__rb_device *d = r->dev;
    int B = r->B, P = r->P;
    cl_float4 *pl = malloc(sizeof(cl_float4) * (size_t)P);
    if (!pl) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur random: phases)");
    cl_int err = clEnqueueReadBuffer(r->ctx->queue, d->phase, CL_TRUE, 0, sizeof(float) * (size_t)P * B * B, phases, 0,
                                     NULL, NULL);
    if (err == CL_SUCCESS)
        err = clEnqueueReadBuffer(r->ctx->queue, d->plane, CL_TRUE, 0, sizeof(cl_float4) * (size_t)P, pl, 0, NULL, NULL);
    if (err != CL_SUCCESS) {
        free(pl);
        return turb__cl_fail(err, "clEnqueueReadBuffer (blur random phases)");
    }
    float cx = (float)(0.5 * (B - 1));
    for (int p = 0; !raw && p < P; ++p)
        for (int y = 0; y < B; ++y)
            for (int x = 0; x < B; ++x) {
                float *o = phases + ((size_t)p * B + y) * B + x;
                const cl_float *c = pl[p].s;
                if (r->mask[y * B + x])
                    *o = (*o - c[3]) - c[0] - c[1] * ((float)x - cx) - c[2] * ((float)y - cx);
            }
    free(pl);
    return TURB_OK;
}

int turb__rbd_device_phases(const turb__rb_device *d) { return d && d->ph; }

size_t turb__rbd_bytes(const turb__blur_random *r, const turb__rb_device *d)
{
    if (!d) return 0;
    size_t B = (size_t)r->B, M = (size_t)r->M, P = (size_t)r->P, nb = (size_t)d->nb;
    size_t grid = sizeof(float) * 2 * (size_t)d->N * d->N;
    return sizeof(float) * P * B * B + B * B + sizeof(float) * M * M + sizeof(cl_float4) * P + grid * nb +
           sizeof(float) * 2 * (size_t)d->Q * d->Q * nb + sizeof(float) * 2 * M * M * nb +
           (d->ph ? turb__rbp_bytes(d->ph) : 0);
}

/* Frame (seed, index) at time index + u: the raw phases into the mapped buffer (and the caller's
 * phases, if asked), then the PSFs into r->dev_psf (queued, no wait). */
turb_status turb__rbd_psfs(turb__blur_random *r, uint64_t seed, int64_t index, double u, int raw, float *phases)
{
    turb__rb_device *d = r->dev;
    cl_command_queue q = r->ctx->queue;
    int B = r->B, M = r->M, P = r->P, N = d->N, Q = d->Q, S = d->S, nb = d->nb;
    size_t pbytes = sizeof(float) * (size_t)P * B * B;
    cl_int err;
    turb_status st;
    if (d->ph) {
        if ((st = turb__rbp_enqueue(r, d->ph, seed, index, u, d->mask, d->phase)) != TURB_OK) return st;
    } else {
        float *ph = clEnqueueMapBuffer(q, d->phase, CL_TRUE, CL_MAP_WRITE_INVALIDATE_REGION, 0, pbytes, 0, NULL, NULL, &err);
        if (err != CL_SUCCESS) return turb__cl_fail(err, "clEnqueueMapBuffer (blur random phases)");
        r->raw_out = ph; /* one pass of the host's phases: the device's raw input and the caller's */
        st = turb__rb_frame_psfs(r, seed, index, u, raw, NULL, phases);
        r->raw_out = NULL;
        err = clEnqueueUnmapMemObject(q, d->phase, ph, 0, NULL, NULL);
        if (st != TURB_OK) return st;
        if (err != CL_SUCCESS) return turb__cl_fail(err, "clEnqueueUnmapMemObject (blur random phases)");
    }
    cl_int cB = B, cN = N, cQ = Q, cS = S, cM = M, cP = P;
    float cx = (float)(0.5 * (B - 1)), inv_np = (float)(1.0 / r->np), inv_sx2 = (float)(1.0 / r->sx2),
          inv_sy2 = (float)(1.0 / r->sy2);
    size_t gp[1] = {(size_t)P * 64}, lp[1] = {64};
    if ((st = TURB_LAUNCH_LOCAL(q, d->k_plane, 1, gp, lp, TURB_ARG(cB), TURB_ARG(cx), TURB_ARG(inv_np),
                                TURB_ARG(inv_sx2), TURB_ARG(inv_sy2), TURB_ARG(d->phase), TURB_ARG(d->mask),
                                TURB_ARG(d->plane))))
        return st;
    if (d->ph && phases && (st = read_phases(r, raw, phases)) != TURB_OK) return st;
    for (int c = 0; c < d->nchunks; ++c) {
        cl_int p0 = c * nb;
        size_t gf[3] = {(size_t)N, (size_t)N, (size_t)nb}, gq[3] = {(size_t)Q, (size_t)Q, (size_t)nb},
               gm[3] = {(size_t)M, (size_t)M, (size_t)nb};
        if ((st = TURB_LAUNCH(q, d->k_field, 3, gf, TURB_ARG(cB), TURB_ARG(cN), TURB_ARG(cP), TURB_ARG(p0), TURB_ARG(cx),
                              TURB_ARG(d->phase), TURB_ARG(d->mask), TURB_ARG(d->plane), TURB_ARG(d->field))) ||
            (st = turb__fft_many_enqueue(d->f_field, d->field, TURB_FFT_BACKWARD)) ||
            (st = TURB_LAUNCH(q, d->k_fold, 3, gq, TURB_ARG(cN), TURB_ARG(cQ), TURB_ARG(cS), TURB_ARG(d->field),
                              TURB_ARG(d->fold))) ||
            (st = turb__fft_many_enqueue(d->f_fold, d->fold, TURB_FFT_BACKWARD)) ||
            (st = TURB_LAUNCH(q, d->k_otf, 3, gm, TURB_ARG(cM), TURB_ARG(cQ), TURB_ARG(cS), TURB_ARG(cB),
                              TURB_ARG(d->corr), TURB_ARG(d->fold), TURB_ARG(d->otf))) ||
            (st = turb__fft_many_enqueue(d->f_otf, d->otf, TURB_FFT_FORWARD)) ||
            (st = TURB_LAUNCH(q, d->k_out, 3, gm, TURB_ARG(cM), TURB_ARG(cP), TURB_ARG(p0), TURB_ARG(d->otf),
                              TURB_ARG(r->dev_psf))))
            return st;
    }
    return TURB_OK;
}

/* "FFT 240 (fold 120), 1 chunk of 289 patches" for the report. */
void turb__rbd_describe(const turb__rb_device *d, char *buf, size_t n)
{
    snprintf(buf, n, "field FFT %d, lags folded to %d, %d chunk%s of %d patches; %s", d->N, d->Q, d->nchunks,
             d->nchunks == 1 ? "" : "s", d->nb, d->ph_note);
}

/* The host's double path (blur_random_psf.c): the reference of the device phases. */
turb_status turb__blur_random_reference_phases(turb__blur_random *r, uint64_t seed, int64_t index, int raw,
                                               float *phases)
{
    if (index < 0) return turb__fail(TURB_ERR_INVALID_ARG, "index = %lld: must be >= 0", (long long)index);
    if (raw != 0 && raw != 1) return turb__fail(TURB_ERR_INVALID_ARG, "raw = %d: must be 0 or 1", raw);
    return turb__rb_frame_psfs(r, seed, index, 0, raw, NULL, phases);
}
