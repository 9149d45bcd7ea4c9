/* blur = TURB_BLUR_RANDOM: the patches' raw pupil phases on the device (blur_phase_device.c,
 * kernels/blur_phase.cl), used by blur_random_device.c. */
#ifndef TURB_BLUR_PHASE_DEVICE_H
#define TURB_BLUR_PHASE_DEVICE_H

#include "imaging/blur_random_internal.h"

typedef struct turb__rb_phase_device turb__rb_phase_device;

/* The device phases of r's model, or TURB_ERR_UNSUPPORTED (nothing made, no error set) with the
 * reason in why: the layered screens shared by the patches and Cn^2 = 0 stay on the host. */
turb_status turb__rbp_create(turb__blur_random *r, turb__rb_phase_device **out, char *why, size_t why_size);
/* The raw phases (P x B x B, 0 outside the pupil) of frame (seed, index) at time index + u into phase
 * (queued). */
turb_status turb__rbp_enqueue(turb__blur_random *r, turb__rb_phase_device *d, uint64_t seed, int64_t index,
                              double u, cl_mem mask, cl_mem phase);
/* "position-keyed patch screens, 256^2 grids in 3 chunks of 97" for the report. */
void turb__rbp_describe(const turb__rb_phase_device *d, char *buf, size_t n);
/* The device memory it holds [bytes]. */
size_t turb__rbp_bytes(const turb__rb_phase_device *d);
void turb__rbp_destroy(turb__rb_phase_device *d);

#endif
