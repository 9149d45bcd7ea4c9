/* Shared by exr_common.c, exr_write.c and exr_read.c: OpenEXRCore's message
 * capture, our file-descriptor I/O callbacks and the status of a failed call. */
#ifndef TURB_EXR_INTERNAL_H
#define TURB_EXR_INTERNAL_H

#include "core/context.h"

#include <openexr.h>

#define EXR_MAX_DIM 65536
#define EXR_MAX_CHANNELS 64
#define EXR_MAX_NAME 63      /* bytes, without the NUL */
#define EXR_SHORT_NAME 31    /* longer names need the "long names" flag */

typedef struct exr_stream {
    int fd;
    int err; /* errno of the first failed read / write / stat, 0 if none */
} exr_stream;

/* First OpenEXR message of the current operation on this thread. */
extern _Thread_local char turb__exr_msg[512];
void turb__exr_on_error(exr_const_context_t ctxt, exr_result_t code, const char *msg);
int64_t turb__exr_stream_write(exr_const_context_t ctxt, void *userdata, const void *buffer, uint64_t sz,
                            uint64_t offset, exr_stream_error_func_ptr_t error_cb);
int64_t turb__exr_stream_read(exr_const_context_t ctxt, void *userdata, void *buffer, uint64_t sz,
                           uint64_t offset, exr_stream_error_func_ptr_t error_cb);
int64_t turb__exr_stream_size(exr_const_context_t ctxt, void *userdata);
const char *turb__exr_io_detail(const exr_stream *s, exr_result_t rv);
turb_status turb__exr_status_of(exr_result_t rv);

#endif
