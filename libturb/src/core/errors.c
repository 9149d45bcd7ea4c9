/* Status codes, the thread-local last-error message and argument checks. */
#include "core/context.h"

#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static _Thread_local char last_error[2048];

const char *turb_strerror(turb_status status)
{
    switch (status) {
    case TURB_OK: return "success";
    case TURB_ERR_INVALID_ARG: return "invalid argument";
    case TURB_ERR_NO_MEMORY: return "out of host memory";
    case TURB_ERR_NO_DEVICE: return "no matching OpenCL device";
    case TURB_ERR_OPENCL: return "OpenCL error";
    case TURB_ERR_BUILD: return "OpenCL program build failed";
    case TURB_ERR_FFT: return "FFT backend error (clFFT or FFTW)";
    case TURB_ERR_NUMERIC: return "numerical method did not converge";
    case TURB_ERR_IO: return "file input/output error";
    case TURB_ERR_TOO_LARGE: return "request exceeds device or host limits";
    case TURB_ERR_UNSUPPORTED: return "unsupported request";
    case TURB_ERR_INTERNAL: return "internal error";
    }
    return "unknown status code";
}

const char *turb_last_error(void) { return last_error; }

void turb__clear_error(void) { last_error[0] = '\0'; }

turb_status turb__fail(turb_status status, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(last_error, sizeof last_error, fmt, ap);
    va_end(ap);
    return status;
}

turb_status turb__check_ptr(const void *p, const char *name)
{
    if (!p) return turb__fail(TURB_ERR_INVALID_ARG, "%s: must not be NULL", name);
    return TURB_OK;
}

turb_status turb__check_finite(double x, const char *name)
{
    if (!isfinite(x)) return turb__fail(TURB_ERR_INVALID_ARG, "%s = %g: must be finite", name, x);
    return TURB_OK;
}

turb_status turb__check_positive(double x, const char *name)
{
    if (!isfinite(x) || !(x > 0))
        return turb__fail(TURB_ERR_INVALID_ARG, "%s = %g: must be finite and > 0", name, x);
    return TURB_OK;
}

turb_status turb__check_nonnegative(double x, const char *name)
{
    if (!isfinite(x) || !(x >= 0))
        return turb__fail(TURB_ERR_INVALID_ARG, "%s = %g: must be finite and >= 0", name, x);
    return TURB_OK;
}

const char *turb_version_string(void) { return TURB_VERSION_STRING; }
int turb_version_number(void) { return TURB_VERSION_NUMBER; }

/* ---------------------------------------------------------- OpenCL errors */

const char *turb__cl_error_name(cl_int err)
{
    switch (err) {
#define E(x) case x: return #x;
        E(CL_SUCCESS) E(CL_DEVICE_NOT_FOUND) E(CL_DEVICE_NOT_AVAILABLE) E(CL_COMPILER_NOT_AVAILABLE)
        E(CL_MEM_OBJECT_ALLOCATION_FAILURE) E(CL_OUT_OF_RESOURCES) E(CL_OUT_OF_HOST_MEMORY)
        E(CL_BUILD_PROGRAM_FAILURE) E(CL_INVALID_VALUE) E(CL_INVALID_DEVICE_TYPE) E(CL_INVALID_PLATFORM)
        E(CL_INVALID_DEVICE) E(CL_INVALID_CONTEXT) E(CL_INVALID_COMMAND_QUEUE) E(CL_INVALID_MEM_OBJECT)
        E(CL_INVALID_BUILD_OPTIONS) E(CL_INVALID_PROGRAM) E(CL_INVALID_PROGRAM_EXECUTABLE)
        E(CL_INVALID_KERNEL_NAME) E(CL_INVALID_KERNEL) E(CL_INVALID_ARG_INDEX) E(CL_INVALID_ARG_VALUE)
        E(CL_INVALID_ARG_SIZE) E(CL_INVALID_KERNEL_ARGS) E(CL_INVALID_WORK_DIMENSION)
        E(CL_INVALID_WORK_GROUP_SIZE) E(CL_INVALID_WORK_ITEM_SIZE) E(CL_INVALID_GLOBAL_OFFSET)
        case -1001: return "CL_PLATFORM_NOT_FOUND_KHR";
        E(CL_INVALID_EVENT_WAIT_LIST) E(CL_INVALID_EVENT) E(CL_INVALID_OPERATION)
        E(CL_INVALID_BUFFER_SIZE) E(CL_INVALID_GLOBAL_WORK_SIZE)
#undef E
    default: return "unknown OpenCL error";
    }
}

turb_status turb__cl_fail(cl_int err, const char *what)
{
    turb_status st = TURB_ERR_OPENCL;
    if (err == CL_MEM_OBJECT_ALLOCATION_FAILURE || err == CL_OUT_OF_RESOURCES ||
        err == CL_INVALID_BUFFER_SIZE)
        st = TURB_ERR_TOO_LARGE;
    return turb__fail(st, "%s: %s (%d)", what, turb__cl_error_name(err), (int)err);
}
