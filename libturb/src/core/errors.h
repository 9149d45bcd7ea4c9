/* Error reporting and argument checks, shared by every layer of the library
 * (errors.c). Host only: no OpenCL header, so physics/ may include it. */
#ifndef TURB_CORE_ERRORS_H
#define TURB_CORE_ERRORS_H

#include "turb.h"

#include <math.h>
#include <stddef.h>

#define TURB_PI 3.141592653589793238463
#define TURB_TWO_PI 6.283185307179586476925

/* Record a message for turb_last_error() and return status (printf-style). */
turb_status turb__fail(turb_status status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
/* Clear the thread's last-error message. */
void turb__clear_error(void);

/* Argument checks: each returns TURB_OK or records a message naming `name`. */
turb_status turb__check_ptr(const void *p, const char *name);
turb_status turb__check_finite(double x, const char *name);
turb_status turb__check_positive(double x, const char *name);     /* finite and > 0 */
turb_status turb__check_nonnegative(double x, const char *name);  /* finite and >= 0 */

#endif
