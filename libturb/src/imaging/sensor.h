/* Camera sensor after the blur (sensor.c, kernels/sensor.cl): shot noise, full well,
 * read noise, dark current, ADC and tone curve. Declarations shared with plan.c / render.c. */
#ifndef TURB_SENSOR_H
#define TURB_SENSOR_H

#include "core/context.h"

typedef struct turb__sensor turb__sensor;

/* opts.sensor is valid (only checked when enabled); no device work. */
turb_status turb__sensor_check(const turb_sensor *s);
/* The stage for a plan: *out = NULL (nothing to do) when s->enabled == 0. */
turb_status turb__sensor_create(turb_context *ctx, const turb_sensor *s, turb__sensor **out);
void turb__sensor_destroy(turb__sensor *s);
/* The sensor applied in place to `frame` (n_values float32 on the device) of frame `index`
 * under `seed`; enqueued, no wait. A no-op for s == NULL. */
turb_status turb__sensor_enqueue(turb__sensor *s, uint64_t seed, int64_t index, cl_mem frame, size_t n_values);
/* "; sensor ..." to append to the plan report ("" for NULL). */
const char *turb__sensor_report(const turb__sensor *s);

#endif
