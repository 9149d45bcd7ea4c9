/* blur = TURB_BLUR_RANDOM's patch PSFs with an exposure (docs/exposure.md). A camera integrates the
 * image over its exposure E, and with it the PSF: the short-exposure PSF of a frame exposed over
 * [t, t + E] is the time average of the instantaneous ones while the layers move,
 *
 *     PSF_t = (1/E) \int_t^{t+E} PSF(., s) ds,
 *
 * taken by the midpoint rule at Kx times s_k = t + (k + 1/2) E / Kx. Kx is the smallest count for
 * which the point's pupil phase changes by at most RBX_PHASE_STEP rad rms between neighbouring times:
 * the model's temporal structure function of the point phase, each layer moving rigidly by d_j per
 * frame (blur_random_flow.c),
 *
 *     D(h) = 6.88 r0^(-5/3) sum_j share_j (|d_j| h dx)^(5/3) = h^(5/3) D(1),
 *
 * so Kx = ceil(E (D(1) / step^2)^(3/5)); and each crossfaded screen life T is sampled at T / per_life
 * or finer (the epochs' weights, as the tilt's sub-frames). A PSF decorrelates where the phase
 * changes by about a radian; at 1 rad the midpoint sum left 0.02-0.05 of the PSF's own rms
 * fluctuation against the exposure's converged mean (long focal, 0.25-2 frames; docs/exposure.md).
 * Kx is the blur's own, not the tilt's sub-frame count: the tilt's step is in image pixels. The frame
 * is warped over its sub-frames and blurred once with the mean PSFs (as the breathing field's
 * K + c-bar psi). Each time costs one frame's PSF stage. */
#define _POSIX_C_SOURCE 200809L
#include "imaging/blur_random_internal.h"
#include "imaging/blur_random.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/launch.h"

#define RBX_PHASE_STEP 1.0 /* rms change of the point phase between PSF times [rad] */
#define RBX_MAX_TIMES 64   /* PSF times per exposed frame (each costs a frame's PSF stage) */

turb_status turb__blur_random_set_exposure(turb__blur_random *r, double E, double per_life)
{
    if (!r || !(E > 0) || !r->wind) return TURB_OK;
    double motion = 0, D1 = 0, k_life = 0; /* the fastest layer's samples over E; D(1) [rad^2] */
    for (int j = 0; j < r->wl; ++j) {
        double dj = hypot(r->d[j][0], r->d[j][1]);
        motion = fmax(motion, dj * E);
        /* share_j = scale_j^2 / wl: the layers' screens have r0 wl^(3/5) (blur_random_flow.c) */
        D1 += C_688 * r->scale[j] * r->scale[j] / r->wl * pow(dj * r->dx / r->r0, 5.0 / 3.0);
    }
    for (int i = 0; i < r->n_screens; ++i)
        if (r->T[i] > 0) k_life = fmax(k_life, per_life * E / (double)r->T[i]);
    if (D1 == 0 && k_life == 0) return TURB_OK; /* nothing changes within the exposure */
    double k_phase = ceil(E * pow(D1 / (RBX_PHASE_STEP * RBX_PHASE_STEP), 0.6));
    double k = fmax(fmax(k_phase, ceil(k_life)), 1);
    int capped = k > RBX_MAX_TIMES;
    size_t n = (size_t)r->P * r->M * r->M;
    r->psf_sum = malloc(sizeof(double) * n), r->psf_one = malloc(sizeof(float) * n);
    if (!r->psf_sum || !r->psf_one) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur random exposure)");
    if (r->dev) {
        cl_int err;
        r->dev_psf_sum = turb__create_buffer(r->ctx->context, CL_MEM_READ_WRITE, sizeof(float) * n, NULL, &err);
        if (err != CL_SUCCESS) return turb__cl_fail(err, "clCreateBuffer (blur random exposure)");
        turb_status st = turb__kernel_create(r->ctx, "blur_psf.cl", "blur_psf_mean", NULL, &r->k_psf_mean);
        if (st != TURB_OK) return st;
    }
    r->Kx = capped ? RBX_MAX_TIMES : (int)k, r->Ex = E;
    double step = sqrt(D1 * pow(E / r->Kx, 5.0 / 3.0));
    r->info.exposure_times = r->Kx, r->info.exposure_phase_step = step;
    snprintf(r->xreport, sizeof r->xreport,
             "; exposed frames' PSFs: the mean over %d time%s in the exposure (%s; the point phase changes by %.3g "
             "rad rms over each 1/%d of it, the fastest layer moves %.3g pupil samples within it)",
             r->Kx, r->Kx == 1 ? "" : "s", capped ? "capped" : ceil(k_life) > k_phase ? "set by the screen lives" : "set by the phase step",
             step, r->Kx, motion);
    return TURB_OK;
}

const char *turb__blur_random_exposure_report(const turb__blur_random *r) { return r ? r->xreport : ""; }

void turb__rbx_free(turb__blur_random *r)
{
    free(r->psf_sum), free(r->psf_one);
    if (r->dev_psf_sum) clReleaseMemObject(r->dev_psf_sum);
    if (r->k_psf_mean) clReleaseKernel(r->k_psf_mean);
}

static double time_of(const turb__blur_random *r, int k) { return (k + 0.5) * r->Ex / r->Kx; }

turb_status turb__rbx_device(turb__blur_random *r, uint64_t seed, int64_t index)
{
    if (!r->Kx) return turb__rbd_psfs(r, seed, index, 0, 0, NULL);
    cl_int n = r->P * r->M * r->M;
    cl_float a = (cl_float)(1.0 / r->Kx);
    size_t g[1] = {(size_t)n};
    for (int k = 0; k < r->Kx; ++k) {
        turb_status st = turb__rbd_psfs(r, seed, index, time_of(r, k), 0, NULL);
        if (st != TURB_OK) return st;
        /* 0: sum = a psf; 1: sum += a psf; 2: psf = sum + a psf, what the convolution reads */
        cl_int stage = k == 0 ? 0 : k < r->Kx - 1 ? 1 : 2;
        if (r->Kx > 1 && (st = TURB_LAUNCH(r->ctx->queue, r->k_psf_mean, 1, g, TURB_ARG(n), TURB_ARG(a),
                                           TURB_ARG(stage), TURB_ARG(r->dev_psf), TURB_ARG(r->dev_psf_sum))))
            return st;
    }
    return TURB_OK;
}

turb_status turb__rbx_host(turb__blur_random *r, uint64_t seed, int64_t index, float *psfs)
{
    if (!r->Kx) return turb__rb_frame_psfs(r, seed, index, 0, 0, psfs, NULL);
    size_t n = (size_t)r->P * r->M * r->M;
    memset(r->psf_sum, 0, sizeof(double) * n);
    for (int k = 0; k < r->Kx; ++k) {
        turb_status st = turb__rb_frame_psfs(r, seed, index, time_of(r, k), 0, r->psf_one, NULL);
        if (st != TURB_OK) return st;
        for (size_t i = 0; i < n; ++i) r->psf_sum[i] += r->psf_one[i];
    }
    for (size_t i = 0; i < n; ++i) psfs[i] = (float)(r->psf_sum[i] / r->Kx);
    return TURB_OK;
}

/* turb__blur_random_sample of an exposed plan: the PSFs the render uses (the exposure's mean), the phases
 * those of the frame's own time index (a mean of phases is no phase of the PSFs). */
turb_status turb__rbx_sample(turb__blur_random *r, uint64_t seed, int64_t index, int raw, float *psfs, float *phases)
{
    turb_status st = TURB_OK;
    if (phases) {
        st = r->dev && turb__rbd_device_phases(r->dev) ? turb__rbd_psfs(r, seed, index, 0, raw, phases)
                                                       : turb__rb_frame_psfs(r, seed, index, 0, raw, NULL, phases);
        if (st != TURB_OK) return st;
    }
    if (!psfs) return TURB_OK;
    if (!r->dev) return turb__rbx_host(r, seed, index, psfs);
    if ((st = turb__rbx_device(r, seed, index)) != TURB_OK) return st;
    cl_int err = clEnqueueReadBuffer(r->ctx->queue, r->dev_psf, CL_TRUE, 0, sizeof(float) * (size_t)r->P * r->M * r->M,
                                     psfs, 0, NULL, NULL);
    return err == CL_SUCCESS ? TURB_OK : turb__cl_fail(err, "clEnqueueReadBuffer (blur random PSFs)");
}

/* The host's double path (blur_random_psf.c): the reference of the device PSFs, over the exposure as the
 * render's. */
turb_status turb__blur_random_reference_psfs(turb__blur_random *r, uint64_t seed, int64_t index, float *psfs)
{
    if (index < 0) return turb__fail(TURB_ERR_INVALID_ARG, "index = %lld: must be >= 0", (long long)index);
    return turb__rbx_host(r, seed, index, psfs);
}
