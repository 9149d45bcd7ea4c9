/* OpenEXR input/output of float images and fields through OpenEXR 3.1's C API
 * (OpenEXRCore, <openexr.h>).
 *
 * The public API and its contract are declared in turb.h.
 *
 * Implementation notes
 *   - All file access goes through our own read/write callbacks on a file
 *     descriptor we open, so that (a) the temporary file is ours: created
 *     with O_EXCL under a unique name next to the target, fsync'ed, renamed
 *     into place on success and unlinked on any failure, and (b) errno of a
 *     failed read/write is kept for the message.
 *   - OpenEXRCore reports messages through a callback on the calling thread,
 *     sometimes while holding the context's lock, so the callback only copies
 *     the message into a thread-local buffer (no library calls, no globals).
 *   - Float -> half conversion is done here (round to nearest, ties to even,
 *     overflow to Inf, subnormals, NaN kept), independent of the library's
 *     converter; half -> float on read is exact and left to the library.
 */
#define _POSIX_C_SOURCE 200809L
#define _FILE_OFFSET_BITS 64
#include "io/exr_internal.h"

#include <errno.h>
#include <fcntl.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

/* ---------------------------------------------------------------------------
 * OpenEXR message capture and I/O callbacks
 * ------------------------------------------------------------------------- */

/* First OpenEXR message of the current operation on this thread. */
_Thread_local char turb__exr_msg[512];

void turb__exr_on_error(exr_const_context_t ctxt, exr_result_t code, const char *msg)
{
    (void)ctxt;
    if (turb__exr_msg[0] == '\0')
        snprintf(turb__exr_msg, sizeof turb__exr_msg, "%s", msg && msg[0] ? msg : exr_get_error_code_as_string(code));
}


int64_t turb__exr_stream_write(exr_const_context_t ctxt, void *userdata, const void *buffer, uint64_t sz,
                            uint64_t offset, exr_stream_error_func_ptr_t error_cb)
{
    (void)ctxt;
    (void)error_cb;
    exr_stream *s = userdata;
    const unsigned char *p = buffer;
    if (offset > (uint64_t)INT64_MAX || sz > (uint64_t)INT64_MAX - offset) {
        if (!s->err) s->err = EFBIG;
        return -1;
    }
    uint64_t done = 0;
    while (done < sz) {
        uint64_t left = sz - done;
        size_t n = left > ((uint64_t)1 << 30) ? ((size_t)1 << 30) : (size_t)left;
        ssize_t w = pwrite(s->fd, p + done, n, (off_t)(offset + done));
        if (w < 0) {
            if (errno == EINTR) continue;
            if (!s->err) s->err = errno;
            return -1;
        }
        if (w == 0) {
            if (!s->err) s->err = ENOSPC;
            return -1;
        }
        done += (uint64_t)w;
    }
    return (int64_t)sz;
}

int64_t turb__exr_stream_read(exr_const_context_t ctxt, void *userdata, void *buffer, uint64_t sz,
                           uint64_t offset, exr_stream_error_func_ptr_t error_cb)
{
    (void)ctxt;
    (void)error_cb;
    exr_stream *s = userdata;
    unsigned char *p = buffer;
    if (offset > (uint64_t)INT64_MAX || sz > (uint64_t)INT64_MAX - offset) return -1;
    uint64_t done = 0;
    while (done < sz) {
        uint64_t left = sz - done;
        size_t n = left > ((uint64_t)1 << 30) ? ((size_t)1 << 30) : (size_t)left;
        ssize_t r = pread(s->fd, p + done, n, (off_t)(offset + done));
        if (r < 0) {
            if (errno == EINTR) continue;
            if (!s->err) s->err = errno;
            return -1;
        }
        if (r == 0) break; /* end of file: a short read, the library decides */
        done += (uint64_t)r;
    }
    return (int64_t)done;
}

int64_t turb__exr_stream_size(exr_const_context_t ctxt, void *userdata)
{
    (void)ctxt;
    exr_stream *s = userdata;
    struct stat st;
    if (fstat(s->fd, &st) != 0) {
        if (!s->err) s->err = errno;
        return -1;
    }
    return (int64_t)st.st_size;
}

/* The detail of an I/O failure: errno of our callbacks first, else the
 * OpenEXR message, else the OpenEXR code name. */
const char *turb__exr_io_detail(const exr_stream *s, exr_result_t rv)
{
    if (s && s->err) return strerror(s->err);
    if (turb__exr_msg[0]) return turb__exr_msg;
    return exr_get_error_code_as_string(rv);
}

/* libturb status for a failed OpenEXR call: I/O unless it is plainly memory or
 * a feature this OpenEXR build lacks (e.g. DWAA/DWAB decoding in 3.1). */
turb_status turb__exr_status_of(exr_result_t rv)
{
    if (rv == EXR_ERR_OUT_OF_MEMORY) return TURB_ERR_NO_MEMORY;
    if (rv == EXR_ERR_FEATURE_NOT_IMPLEMENTED) return TURB_ERR_UNSUPPORTED;
    return TURB_ERR_IO;
}

