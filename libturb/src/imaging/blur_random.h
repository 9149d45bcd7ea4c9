/* blur = TURB_BLUR_RANDOM (blur_random.c): per-frame random, spatially varying
 * short-exposure PSFs. Used by blur.c only. */
#ifndef TURB_BLUR_RANDOM_H
#define TURB_BLUR_RANDOM_H

#include "core/context.h"
#include "physics/physics.h"

typedef struct turb__blur_random turb__blur_random;

/* params derived, op their optics; o: the plan's options (with o->wind the screens move with
 * the flow's layers). Fails with nothing made. `report` receives the plan report's sentence. */
turb_status turb__blur_random_create(turb_context *ctx, const turb_params *params, const turb_optics *op,
                                     const turb_opts *o, int height, int width, turb__blur_random **out, char *report,
                                     size_t report_size);
void turb__blur_random_destroy(turb__blur_random *r);
/* Blur `frame` (H x W x channels on the device) in place with frame (seed, index)'s PSFs. */
turb_status turb__blur_random_enqueue(turb__blur_random *r, uint64_t seed, int64_t index, cl_mem frame, int channels);
turb_status turb__blur_random_sample(turb__blur_random *r, uint64_t seed, int64_t index, int raw, float *psfs,
                                     float *phases, float *pupil);
/* The host's double-precision PSFs of frame (seed, index): the reference of the device's. */
turb_status turb__blur_random_reference_psfs(turb__blur_random *r, uint64_t seed, int64_t index, float *psfs);
/* The host's double-precision phases of frame (seed, index) (raw: before piston and tilt removal). */
turb_status turb__blur_random_reference_phases(turb__blur_random *r, uint64_t seed, int64_t index, int raw,
                                               float *phases);
/* With an exposure of E frames (wind): each frame's PSFs become the mean over the exposure, at times that
 * sample the layers' motion at a pupil sample and each screen life T at T / per_life (blur_random_exposure.c);
 * r may be NULL. report: "" or the plan report's sentence. */
turb_status turb__blur_random_set_exposure(turb__blur_random *r, double E, double per_life);
const char *turb__blur_random_exposure_report(const turb__blur_random *r);
const turb_blur_random_info *turb__blur_random_info(const turb__blur_random *r);
/* The bytes r holds on the device and on the host, with the buffers its first frame of `channels`
 * channels adds (blur_random_memory.c); 0 for NULL. */
void turb__blur_random_bytes(const turb__blur_random *r, int channels, size_t *device, size_t *host);
/* The mean PSF's mass beyond the support (for turb_blur_info.tail_mass). */
double turb__blur_random_tail(const turb__blur_random *r);

#endif
