/* Reading OpenEXR files (turb_read_exr): see exr_common.c. */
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
 * Read
 * ------------------------------------------------------------------------- */

turb_status turb_read_exr(const char *path, int *height, int *width, int *n_channels, float **data,
                          char (*names_out)[64], int max_channels)
{
    turb_status st;
    if ((st = turb__check_ptr(height, "height")) != TURB_OK) return st;
    if ((st = turb__check_ptr(width, "width")) != TURB_OK) return st;
    if ((st = turb__check_ptr(n_channels, "n_channels")) != TURB_OK) return st;
    if ((st = turb__check_ptr(data, "data")) != TURB_OK) return st;
    *height = *width = *n_channels = 0;
    *data = NULL;
    if ((st = turb__check_ptr(path, "path")) != TURB_OK) return st;
    if (path[0] == '\0') return turb__fail(TURB_ERR_INVALID_ARG, "path = \"\": must be a file name");
    if (names_out && max_channels < 0)
        return turb__fail(TURB_ERR_INVALID_ARG, "max_channels = %d: must be >= 0", max_channels);

    exr_stream stream = {-1, 0};
    /* O_NONBLOCK: opening a FIFO must not hang; it is rejected below. No effect on regular files. */
    stream.fd = open(path, O_RDONLY | O_CLOEXEC | O_NONBLOCK);
    if (stream.fd < 0)
        return turb__fail(TURB_ERR_IO, "turb_read_exr: cannot open \"%s\": %s", path, strerror(errno));
    struct stat sb;
    if (fstat(stream.fd, &sb) != 0 || !S_ISREG(sb.st_mode)) {
        close(stream.fd);
        return turb__fail(TURB_ERR_IO, "turb_read_exr: \"%s\" is not a regular file", path);
    }

    turb__exr_msg[0] = '\0';
    exr_context_t ctx = NULL;
    exr_decode_pipeline_t dec;
    memset(&dec, 0, sizeof dec);
    int dec_ready = 0;
    float *out = NULL;
    st = TURB_OK;

    exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
    init.error_handler_fn = turb__exr_on_error;
    init.user_data = &stream;
    init.read_fn = turb__exr_stream_read;
    init.size_fn = turb__exr_stream_size;
    init.flags = EXR_CONTEXT_FLAG_DISABLE_CHUNK_RECONSTRUCTION;
    exr_result_t rv = exr_start_read(&ctx, path, &init);
    if (rv != EXR_ERR_SUCCESS) {
        st = turb__fail(TURB_ERR_IO, "turb_read_exr: \"%s\": not a readable OpenEXR file: %s", path,
                        turb__exr_io_detail(&stream, rv));
        goto done;
    }

    int parts = 0;
    exr_storage_t storage;
    const exr_attr_chlist_t *chl = NULL;
    exr_attr_box2i_t dw;
    int lines = 0;
    if ((rv = exr_get_count(ctx, &parts)) != EXR_ERR_SUCCESS) goto exr_fail;
    if (parts != 1) {
        st = turb__fail(TURB_ERR_UNSUPPORTED, "turb_read_exr: \"%s\" has %d parts: only single-part files "
                        "are supported", path, parts);
        goto done;
    }
    if ((rv = exr_get_storage(ctx, 0, &storage)) != EXR_ERR_SUCCESS) goto exr_fail;
    if (storage != EXR_STORAGE_SCANLINE) {
        st = turb__fail(TURB_ERR_UNSUPPORTED, "turb_read_exr: \"%s\" is a %s file: only scanline files are "
                        "supported", path, storage == EXR_STORAGE_TILED ? "tiled" : "deep");
        goto done;
    }
    if ((rv = exr_get_channels(ctx, 0, &chl)) != EXR_ERR_SUCCESS) goto exr_fail;
    if ((rv = exr_get_data_window(ctx, 0, &dw)) != EXR_ERR_SUCCESS) goto exr_fail;
    if ((rv = exr_get_scanlines_per_chunk(ctx, 0, &lines)) != EXR_ERR_SUCCESS) goto exr_fail;

    int64_t H = (int64_t)dw.max.y - dw.min.y + 1, Wd = (int64_t)dw.max.x - dw.min.x + 1;
    if (H < 1 || Wd < 1) {
        st = turb__fail(TURB_ERR_IO, "turb_read_exr: \"%s\": empty data window", path);
        goto done;
    }
    if (H > EXR_MAX_DIM || Wd > EXR_MAX_DIM) {
        st = turb__fail(TURB_ERR_TOO_LARGE, "turb_read_exr: \"%s\" is %lld x %lld pixels: at most %d x %d are "
                        "supported", path, (long long)H, (long long)Wd, EXR_MAX_DIM, EXR_MAX_DIM);
        goto done;
    }
    int nch = chl ? chl->num_channels : 0;
    if (nch < 1 || nch > EXR_MAX_CHANNELS) {
        st = turb__fail(nch < 1 ? TURB_ERR_IO : TURB_ERR_UNSUPPORTED,
                        "turb_read_exr: \"%s\" has %d channels: 1..%d are supported", path, nch,
                        EXR_MAX_CHANNELS);
        goto done;
    }
    for (int i = 0; i < nch; ++i) {
        const exr_attr_chlist_entry_t *e = &chl->entries[i];
        if (e->pixel_type != EXR_PIXEL_HALF && e->pixel_type != EXR_PIXEL_FLOAT) {
            st = turb__fail(TURB_ERR_UNSUPPORTED, "turb_read_exr: \"%s\": channel \"%s\" is not HALF or FLOAT",
                            path, e->name.str);
            goto done;
        }
        if (e->x_sampling != 1 || e->y_sampling != 1) {
            st = turb__fail(TURB_ERR_UNSUPPORTED, "turb_read_exr: \"%s\": channel \"%s\" is subsampled "
                            "(%d x %d)", path, e->name.str, e->x_sampling, e->y_sampling);
            goto done;
        }
        if (e->name.length < 1 || e->name.length > EXR_MAX_NAME) {
            st = turb__fail(TURB_ERR_UNSUPPORTED, "turb_read_exr: \"%s\": channel %d has a name of %d bytes: "
                            "1..%d are supported", path, i, (int)e->name.length, EXR_MAX_NAME);
            goto done;
        }
    }

    /* Output position of each file channel: file (sorted) order, except R,G,B(,A). */
    int pos[EXR_MAX_CHANNELS];
    for (int i = 0; i < nch; ++i) pos[i] = i;
    if (nch == 3 || nch == 4) {
        static const char *const rgba[] = {"R", "G", "B", "A"};
        int found = 0;
        for (int i = 0; i < nch; ++i)
            for (int k = 0; k < nch; ++k)
                if (strcmp(chl->entries[i].name.str, rgba[k]) == 0) pos[i] = k, ++found;
        if (found != nch)
            for (int i = 0; i < nch; ++i) pos[i] = i;
    }

    const size_t nc = (size_t)nch, W = (size_t)Wd;
    if ((uint64_t)H * W * nc > SIZE_MAX / sizeof *out) {
        st = turb__fail(TURB_ERR_TOO_LARGE, "turb_read_exr: \"%s\": %lld x %lld x %d floats exceed the address "
                        "space", path, (long long)H, (long long)Wd, nch);
        goto done;
    }
    size_t total = (size_t)H * W * nc;
    out = malloc(total * sizeof *out);
    if (!out) {
        st = turb__fail(TURB_ERR_NO_MEMORY, "turb_read_exr: out of host memory (%zu bytes for \"%s\")",
                        total * sizeof *out, path);
        goto done;
    }

    for (int64_t y = dw.min.y; y <= dw.max.y;) {
        exr_chunk_info_t ci;
        if ((rv = exr_read_scanline_chunk_info(ctx, 0, (int)y, &ci)) != EXR_ERR_SUCCESS) goto exr_fail;
        if (ci.height < 1 || ci.start_y > y || (int64_t)ci.start_y + ci.height <= y ||
            ci.start_y < dw.min.y || (int64_t)ci.start_y + ci.height - 1 > dw.max.y) {
            rv = EXR_ERR_INCORRECT_CHUNK;
            goto exr_fail;
        }
        if (!dec_ready) {
            if ((rv = exr_decoding_initialize(ctx, 0, &ci, &dec)) != EXR_ERR_SUCCESS) goto exr_fail;
            dec_ready = 1;
        } else if ((rv = exr_decoding_update(ctx, 0, &ci, &dec)) != EXR_ERR_SUCCESS) {
            goto exr_fail;
        }
        float *rows = out + (size_t)(ci.start_y - dw.min.y) * W * nc;
        for (int j = 0; j < dec.channel_count; ++j) {
            exr_coding_channel_info_t *ch = &dec.channels[j];
            int k = -1;
            for (int i = 0; i < nch; ++i)
                if (strcmp(ch->channel_name, chl->entries[i].name.str) == 0) k = pos[i];
            if (k < 0) {
                st = turb__fail(TURB_ERR_INTERNAL, "turb_read_exr: OpenEXR returned unknown channel \"%s\"",
                                ch->channel_name);
                goto done;
            }
            ch->user_bytes_per_element = 4;
            ch->user_data_type = EXR_PIXEL_FLOAT;
            ch->user_pixel_stride = (int32_t)(nc * 4);
            ch->user_line_stride = (int32_t)(W * nc * 4);
            ch->decode_to_ptr = (uint8_t *)(rows + k);
        }
        if (y == dw.min.y && (rv = exr_decoding_choose_default_routines(ctx, 0, &dec)) != EXR_ERR_SUCCESS)
            goto exr_fail;
        if ((rv = exr_decoding_run(ctx, 0, &dec)) != EXR_ERR_SUCCESS) goto exr_fail;
        y = (int64_t)ci.start_y + ci.height;
    }

    if (names_out) {
        for (int i = 0; i < nch; ++i)
            if (pos[i] < max_channels) snprintf(names_out[pos[i]], 64, "%s", chl->entries[i].name.str);
    }
    *height = (int)H;
    *width = (int)Wd;
    *n_channels = nch;
    *data = out;
    out = NULL;
    goto done;

exr_fail:
    st = turb__exr_status_of(rv);
    st = turb__fail(st, "turb_read_exr: \"%s\": %s: %s", path,
                    st == TURB_ERR_UNSUPPORTED ? "not supported by this OpenEXR build" : "reading failed",
                    turb__exr_io_detail(&stream, rv));
done:
    if (dec_ready) exr_decoding_destroy(ctx, &dec);
    if (ctx) exr_finish(&ctx);
    close(stream.fd);
    free(out);
    return st;
}

void turb_free(void *p) { free(p); }
