/* Writing OpenEXR files (turb_write_exr, turb_write_exr_threads): see exr_common.c. */
#define _POSIX_C_SOURCE 200809L
#define _FILE_OFFSET_BITS 64
#include "core/env.h"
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
 * float <-> half
 * ------------------------------------------------------------------------- */

/* IEEE binary32 -> binary16, round to nearest, ties to even. */
static uint16_t float_to_half(float f)
{
    uint32_t x;
    memcpy(&x, &f, sizeof x);
    uint16_t sign = (uint16_t)((x >> 16) & 0x8000u);
    uint32_t ax = x & 0x7fffffffu;
    if (ax >= 0x7f800000u) {                       /* Inf or NaN */
        if (ax == 0x7f800000u) return sign | 0x7c00u;
        return (uint16_t)(sign | 0x7e00u | ((ax >> 13) & 0x3ffu)); /* quiet NaN, top payload bits */
    }
    if (ax >= 0x477ff000u) return sign | 0x7c00u;  /* >= 65520 = 65504 + half ulp: Inf */
    if (ax >= 0x38800000u) {                       /* >= 2^-14: normal half */
        uint32_t r = ax - 0x38000000u;             /* rebias exponent 127 -> 15 */
        r += 0x0fffu + ((r >> 13) & 1u);           /* round to nearest even at bit 13 */
        return (uint16_t)(sign | (r >> 13));       /* a carry may reach the next binade: correct */
    }
    uint32_t e = ax >> 23;                         /* biased float exponent */
    if (e < 102) return sign;                      /* < 2^-25: rounds to 0 */
    uint32_t m = (ax & 0x7fffffu) | 0x800000u;     /* value = m 2^(e-150) = (m >> (126-e)) 2^-24 */
    uint32_t shift = 126 - e;                      /* 14..24 */
    uint32_t q = m >> shift, rem = m & ((1u << shift) - 1u), halfway = 1u << (shift - 1);
    if (rem > halfway || (rem == halfway && (q & 1u))) ++q; /* may become 0x400 = 2^-14: correct */
    return (uint16_t)(sign | q);
}

/* ---------------------------------------------------------------------------
 * Argument validation
 * ------------------------------------------------------------------------- */

static const char *const default_names_1[] = {"Y"};
static const char *const default_names_3[] = {"R", "G", "B"};
static const char *const default_names_4[] = {"R", "G", "B", "A"};

static turb_status check_dim(int v, const char *name)
{
    if (v < 1 || v > EXR_MAX_DIM)
        return turb__fail(TURB_ERR_INVALID_ARG, "%s = %d: must be in 1..%d", name, v, EXR_MAX_DIM);
    return TURB_OK;
}

static turb_status exr_compression_of(turb_exr_compression c, exr_compression_t *out)
{
    switch (c) {
    case TURB_EXR_NONE: *out = EXR_COMPRESSION_NONE; return TURB_OK;
    case TURB_EXR_ZIP: *out = EXR_COMPRESSION_ZIP; return TURB_OK;
    case TURB_EXR_PIZ: *out = EXR_COMPRESSION_PIZ; return TURB_OK;
    case TURB_EXR_ZIPS: *out = EXR_COMPRESSION_ZIPS; return TURB_OK;
    case TURB_EXR_RLE: *out = EXR_COMPRESSION_RLE; return TURB_OK;
    }
    return turb__fail(TURB_ERR_INVALID_ARG,
                      "compression = %d: must be TURB_EXR_NONE (0), TURB_EXR_ZIP (1), TURB_EXR_PIZ (2), "
                      "TURB_EXR_ZIPS (3) or TURB_EXR_RLE (4)",
                      (int)c);
}

/* ---------------------------------------------------------------------------
 * Temporary file next to the target
 * ------------------------------------------------------------------------- */

static uint64_t splitmix64(uint64_t *s)
{
    uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

/* Create "<dir>/.<base>.turbtmp.<12 hex>" with O_EXCL; *tmp_out is malloc'ed. */
static turb_status create_temp(const char *path, char **tmp_out, int *fd_out)
{
    *tmp_out = NULL;
    *fd_out = -1;
    const char *slash = strrchr(path, '/');
    size_t dir_len = slash ? (size_t)(slash - path) + 1 : 0;
    const char *base = path + dir_len;
    size_t base_len = strlen(base);
    if (base_len > 200) base_len = 200; /* keep the temporary name within NAME_MAX */
    size_t cap = dir_len + 1 + base_len + 9 + 12 + 1;
    char *tmp = malloc(cap);
    if (!tmp) return turb__fail(TURB_ERR_NO_MEMORY, "turb_write_exr: out of host memory");

    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    uint64_t seed = (uint64_t)ts.tv_nsec ^ ((uint64_t)ts.tv_sec << 30) ^ ((uint64_t)getpid() << 48) ^
                    (uint64_t)(uintptr_t)&ts ^ (uint64_t)(uintptr_t)path;
    int err = 0;
    for (int attempt = 0; attempt < 64; ++attempt) {
        uint64_t r = splitmix64(&seed) & 0xffffffffffffull;
        snprintf(tmp, cap, "%.*s.%.*s.turbtmp.%012llx", (int)dir_len, path, (int)base_len, base,
                 (unsigned long long)r);
        int fd = open(tmp, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
        if (fd >= 0) {
            *tmp_out = tmp;
            *fd_out = fd;
            return TURB_OK;
        }
        err = errno;
        if (err != EEXIST && err != EINTR) break;
    }
    free(tmp);
    return turb__fail(TURB_ERR_IO, "turb_write_exr: cannot create a temporary file next to \"%s\": %s", path,
                      strerror(err));
}

/* Best-effort fsync of the folder holding path (makes the rename durable). */
static void sync_parent_dir(const char *path)
{
    const char *slash = strrchr(path, '/');
    char *dir;
    if (!slash) {
        dir = strdup(".");
    } else {
        size_t n = slash == path ? 1 : (size_t)(slash - path);
        dir = malloc(n + 1);
        if (dir) memcpy(dir, path, n), dir[n] = '\0';
    }
    if (!dir) return;
    int fd = open(dir, O_RDONLY | O_CLOEXEC);
    if (fd >= 0) {
        (void)fsync(fd);
        close(fd);
    }
    free(dir);
}

/* ---------------------------------------------------------------------------
 * Write
 * ------------------------------------------------------------------------- */

/* EXR marks a chunk as stored uncompressed by its packed size being equal to
 * the unpacked size. OpenEXRCore 3.1 (measured with 3.1.5) keeps a compressed
 * chunk that came out exactly as large as the raw data, which every reader then
 * takes for raw data: a silently corrupted scanline (seen with ZIPS on smooth
 * float data). This wrapper around the library's compressor stores the raw
 * chunk whenever compression does not make it strictly smaller. */
typedef struct exr_encode_hook {
    exr_result_t (*compress)(exr_encode_pipeline_t *encode);
} exr_encode_hook;

static exr_result_t compress_or_store(exr_encode_pipeline_t *e)
{
    const exr_encode_hook *hook = e->encoding_user_data;
    exr_result_t rv = hook->compress(e);
    if (rv != EXR_ERR_SUCCESS || e->compressed_bytes < e->packed_bytes) return rv;
    if (e->compressed_buffer != e->packed_buffer) {
        if (!e->compressed_buffer || e->compressed_alloc_size < e->packed_bytes) {
            snprintf(turb__exr_msg, sizeof turb__exr_msg, "compressed chunk buffer too small to store %llu raw bytes",
                     (unsigned long long)e->packed_bytes);
            return EXR_ERR_UNKNOWN;
        }
        memcpy(e->compressed_buffer, e->packed_buffer, e->packed_bytes);
    }
    e->compressed_bytes = e->packed_bytes;
    return EXR_ERR_SUCCESS;
}

/* Number of encoding threads: threads > 0 as given; 0 = TURB_EXR_THREADS
 * from the environment when it is an integer in 1..256, else the number of
 * online CPUs. At most one per chunk and at most EXR_MAX_THREADS. */
#define EXR_MAX_THREADS 256
static int exr_thread_count(int threads, int n_chunks)
{
    long n = threads;
    if (n <= 0) {
        n = turb__env_get()->exr_threads;
        if (n < 1) n = sysconf(_SC_NPROCESSORS_ONLN);
    }
    if (n < 1) n = 1;
    if (n > EXR_MAX_THREADS) n = EXR_MAX_THREADS;
    if (n > n_chunks) n = n_chunks;
    return (int)n;
}

/* State shared by the encoding workers of one turb_write_exr call. Chunks are
 * claimed in index order through `next`; each worker runs OpenEXRCore's encode
 * pipeline (pack, compress) of its chunks in its own exr_encode_pipeline_t,
 * without the pipeline's write step, and leaves the compressed bytes of chunk k
 * in out + off[k] (room for the raw size, which compress_or_store never
 * exceeds). The calling thread then writes the chunks in order, so the file is
 * the same byte for byte whatever the thread count. OpenEXRCore's C API is made
 * for this: pipelines are independent, and the context is only read while
 * encoding (its calls take the context's lock where they touch it). */
typedef struct exr_job {
    exr_context_t ctx;
    int part, n_chunks, n_channels, half;
    size_t W, nc;
    const float *data;
    const char *const *names;
    const exr_chunk_info_t *chunks;
    const size_t *off;     /* n_chunks + 1 offsets into out */
    unsigned char *out;
    uint64_t *size;        /* compressed bytes of each chunk */
    int lines;
    _Atomic int next;      /* next chunk to claim */
    _Atomic int failed;    /* set by the first failing worker: the others stop */
    pthread_mutex_t lock;  /* guards err_* */
    int err_chunk;         /* lowest failing chunk index, n_chunks if none */
    exr_result_t err_rv;
    turb_status err_st;
    char err_msg[512];
} exr_job;

static void job_fail(exr_job *j, int k, exr_result_t rv, turb_status st, const char *msg)
{
    pthread_mutex_lock(&j->lock);
    if (k < j->err_chunk) {
        j->err_chunk = k;
        j->err_rv = rv;
        j->err_st = st;
        snprintf(j->err_msg, sizeof j->err_msg, "%s", msg);
    }
    pthread_mutex_unlock(&j->lock);
    atomic_store(&j->failed, 1);
}

static void *exr_encode_worker(void *arg)
{
    exr_job *j = arg;
    exr_encode_pipeline_t enc;
    memset(&enc, 0, sizeof enc);
    int enc_ready = 0;
    exr_encode_hook hook = {NULL};
    uint16_t *hbuf = NULL;
    turb__exr_msg[0] = '\0'; /* this thread's OpenEXR messages */
    if (j->half) {
        hbuf = malloc((size_t)j->lines * j->W * j->nc * sizeof *hbuf);
        if (!hbuf) {
            job_fail(j, 0, EXR_ERR_OUT_OF_MEMORY, TURB_ERR_NO_MEMORY, "out of host memory for a half chunk");
            return NULL;
        }
    }
    for (;;) {
        if (atomic_load(&j->failed)) break;
        int k = atomic_fetch_add(&j->next, 1);
        if (k >= j->n_chunks) break;
        const exr_chunk_info_t *ci = &j->chunks[k];
        exr_result_t rv = enc_ready ? exr_encoding_update(j->ctx, j->part, ci, &enc)
                                    : exr_encoding_initialize(j->ctx, j->part, ci, &enc);
        if (rv != EXR_ERR_SUCCESS) {
            job_fail(j, k, rv, turb__exr_status_of(rv), turb__exr_msg[0] ? turb__exr_msg : exr_get_error_code_as_string(rv));
            break;
        }
        int first = !enc_ready;
        enc_ready = 1;
        const float *rows = j->data + (size_t)ci->start_y * j->W * j->nc;
        size_t count = (size_t)ci->height * j->W * j->nc;
        if (j->half)
            for (size_t i = 0; i < count; ++i) hbuf[i] = float_to_half(rows[i]);
        int bad = 0;
        for (int c = 0; c < enc.channel_count; ++c) {
            exr_coding_channel_info_t *ch = &enc.channels[c];
            int u = -1;
            for (int d = 0; d < j->n_channels; ++d)
                if (strcmp(ch->channel_name, j->names[d]) == 0) u = d;
            if (u < 0) {
                char m[128];
                snprintf(m, sizeof m, "OpenEXR returned unknown channel \"%.63s\"", ch->channel_name);
                job_fail(j, k, EXR_ERR_UNKNOWN, TURB_ERR_INTERNAL, m);
                bad = 1;
                break;
            }
            if (j->half) {
                ch->user_bytes_per_element = 2;
                ch->user_data_type = EXR_PIXEL_HALF;
                ch->encode_from_ptr = (const uint8_t *)(hbuf + u);
            } else {
                ch->user_bytes_per_element = 4;
                ch->user_data_type = EXR_PIXEL_FLOAT;
                ch->encode_from_ptr = (const uint8_t *)(rows + u);
            }
            ch->user_pixel_stride = (int32_t)(j->nc * (size_t)ch->user_bytes_per_element);
            ch->user_line_stride = (int32_t)(j->W * j->nc * (size_t)ch->user_bytes_per_element);
        }
        if (bad) break;
        if (first) {
            rv = exr_encoding_choose_default_routines(j->ctx, j->part, &enc);
            if (rv == EXR_ERR_SUCCESS && enc.compress_fn) {
                hook.compress = enc.compress_fn;
                enc.encoding_user_data = &hook;
                enc.compress_fn = compress_or_store;
            }
            /* Written later, in order, by the calling thread. */
            enc.yield_until_ready_fn = NULL;
            enc.write_fn = NULL;
        }
        if (rv == EXR_ERR_SUCCESS) rv = exr_encoding_run(j->ctx, j->part, &enc);
        if (rv == EXR_ERR_SUCCESS && (!enc.compressed_buffer || enc.compressed_bytes > j->off[k + 1] - j->off[k])) {
            snprintf(turb__exr_msg, sizeof turb__exr_msg, "chunk %d: %llu encoded bytes for a %llu byte slot", k,
                     (unsigned long long)enc.compressed_bytes, (unsigned long long)(j->off[k + 1] - j->off[k]));
            rv = EXR_ERR_UNKNOWN;
        }
        if (rv != EXR_ERR_SUCCESS) {
            job_fail(j, k, rv, turb__exr_status_of(rv), turb__exr_msg[0] ? turb__exr_msg : exr_get_error_code_as_string(rv));
            break;
        }
        memcpy(j->out + j->off[k], enc.compressed_buffer, enc.compressed_bytes);
        j->size[k] = enc.compressed_bytes;
    }
    if (enc_ready) exr_encoding_destroy(j->ctx, &enc);
    free(hbuf);
    return NULL;
}

turb_status turb_write_exr(const char *path, int height, int width, int n_channels, const float *data,
                           const char *const *channel_names, turb_exr_pixel pixel_type,
                           turb_exr_compression compression)
{
    return turb_write_exr_threads(path, height, width, n_channels, data, channel_names, pixel_type, compression,
                                  0);
}

turb_status turb_write_exr_threads(const char *path, int height, int width, int n_channels, const float *data,
                                   const char *const *channel_names, turb_exr_pixel pixel_type,
                                   turb_exr_compression compression, int threads)
{
    turb_status st;
    if ((st = turb__check_ptr(path, "path")) != TURB_OK) return st;
    if (path[0] == '\0') return turb__fail(TURB_ERR_INVALID_ARG, "path = \"\": must be a file name");
    if ((st = check_dim(height, "height")) != TURB_OK) return st;
    if ((st = check_dim(width, "width")) != TURB_OK) return st;
    if (n_channels < 1 || n_channels > EXR_MAX_CHANNELS)
        return turb__fail(TURB_ERR_INVALID_ARG, "n_channels = %d: must be in 1..%d", n_channels,
                          EXR_MAX_CHANNELS);
    if ((st = turb__check_ptr(data, "data")) != TURB_OK) return st;
    if (pixel_type != TURB_EXR_FLOAT && pixel_type != TURB_EXR_HALF)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "pixel_type = %d: must be TURB_EXR_FLOAT (0) or TURB_EXR_HALF (1)", (int)pixel_type);
    exr_compression_t ctype = EXR_COMPRESSION_NONE;
    if ((st = exr_compression_of(compression, &ctype)) != TURB_OK) return st;
    if (threads < 0 || threads > EXR_MAX_THREADS)
        return turb__fail(TURB_ERR_INVALID_ARG,
                          "threads = %d: must be in 0..%d (0 = TURB_EXR_THREADS or the number of online CPUs)",
                          threads, EXR_MAX_THREADS);

    const char *const *names = channel_names;
    if (!names) {
        if (n_channels == 1) names = default_names_1;
        else if (n_channels == 3) names = default_names_3;
        else if (n_channels == 4) names = default_names_4;
        else
            return turb__fail(TURB_ERR_INVALID_ARG,
                              "channel_names = NULL with n_channels = %d: default names exist only for 1 "
                              "(\"Y\"), 3 (\"R\",\"G\",\"B\") and 4 (\"R\",\"G\",\"B\",\"A\") channels",
                              n_channels);
    }
    int long_names = 0;
    for (int c = 0; c < n_channels; ++c) {
        if (!names[c])
            return turb__fail(TURB_ERR_INVALID_ARG, "channel_names[%d]: must not be NULL", c);
        size_t len = strlen(names[c]);
        if (len == 0)
            return turb__fail(TURB_ERR_INVALID_ARG, "channel_names[%d] = \"\": must be 1..%d bytes", c,
                              EXR_MAX_NAME);
        if (len > EXR_MAX_NAME)
            return turb__fail(TURB_ERR_INVALID_ARG, "channel_names[%d] (%zu bytes): must be 1..%d bytes", c,
                              len, EXR_MAX_NAME);
        if (len > EXR_SHORT_NAME) long_names = 1;
        for (int d = 0; d < c; ++d)
            if (strcmp(names[c], names[d]) == 0)
                return turb__fail(TURB_ERR_INVALID_ARG,
                                  "channel_names[%d] = \"%s\": duplicate of channel_names[%d]; names must be "
                                  "distinct",
                                  c, names[c], d);
    }

    size_t path_len = strlen(path);
    struct stat target;
    if (path[path_len - 1] == '/' || (lstat(path, &target) == 0 && S_ISDIR(target.st_mode)))
        return turb__fail(TURB_ERR_IO, "turb_write_exr: \"%s\" is a folder: path must name a file", path);

    const size_t nc = (size_t)n_channels, W = (size_t)width;
    const int half = pixel_type == TURB_EXR_HALF;
    const exr_pixel_type_t ptype = half ? EXR_PIXEL_HALF : EXR_PIXEL_FLOAT;

    char *tmp = NULL;
    exr_stream stream = {-1, 0};
    if ((st = create_temp(path, &tmp, &stream.fd)) != TURB_OK) return st;

    turb__exr_msg[0] = '\0';
    exr_context_t ctx = NULL;
    exr_chunk_info_t *chunks = NULL;
    size_t *off = NULL;
    uint64_t *size = NULL;
    unsigned char *out = NULL;
    pthread_t *tids = NULL;
    int job_ready = 0;
    exr_job job;
    memset(&job, 0, sizeof job);
    const char *stage = "creating the OpenEXR context";

    exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
    init.error_handler_fn = turb__exr_on_error;
    init.user_data = &stream;
    init.write_fn = turb__exr_stream_write;
    exr_result_t rv = exr_start_write(&ctx, path, EXR_WRITE_FILE_DIRECTLY, &init);

    int part = 0;
    if (rv == EXR_ERR_SUCCESS) {
        stage = "defining the image";
        rv = exr_add_part(ctx, "", EXR_STORAGE_SCANLINE, &part);
    }
    if (rv == EXR_ERR_SUCCESS) rv = exr_initialize_required_attr_simple(ctx, part, width, height, ctype);
    if (rv == EXR_ERR_SUCCESS && long_names) rv = exr_set_longname_support(ctx, 1);
    for (int c = 0; rv == EXR_ERR_SUCCESS && c < n_channels; ++c)
        rv = exr_add_channel(ctx, part, names[c], ptype, EXR_PERCEPTUALLY_LOGARITHMIC, 1, 1);
    if (rv == EXR_ERR_SUCCESS) {
        stage = "writing the header";
        rv = exr_write_header(ctx);
    }

    int lines = 1;
    if (rv == EXR_ERR_SUCCESS) rv = exr_get_scanlines_per_chunk(ctx, part, &lines);
    if (rv == EXR_ERR_SUCCESS && lines < 1) rv = EXR_ERR_INVALID_ATTR;
    if (rv != EXR_ERR_SUCCESS) goto exr_fail;

    stage = "writing pixels";
    const int n_chunks = (int)(((int64_t)height + lines - 1) / lines);
    const size_t row_bytes = W * nc * (half ? 2u : 4u);
    chunks = malloc((size_t)n_chunks * sizeof *chunks);
    off = malloc(((size_t)n_chunks + 1) * sizeof *off);
    size = calloc((size_t)n_chunks, sizeof *size);
    out = malloc((size_t)height * row_bytes);
    if (!chunks || !off || !size || !out) {
        st = turb__fail(TURB_ERR_NO_MEMORY, "turb_write_exr: out of host memory (%zu bytes for the encoded image)",
                        (size_t)height * row_bytes);
        goto fail;
    }
    for (int k = 0; k < n_chunks; ++k) {
        int y = k * lines;
        rv = exr_write_scanline_chunk_info(ctx, part, y, &chunks[k]);
        if (rv != EXR_ERR_SUCCESS) goto exr_fail;
        const exr_chunk_info_t *ci = &chunks[k];
        if (ci->start_y != y || ci->height < 1 || ci->height > lines || y + ci->height > height) {
            rv = EXR_ERR_INCORRECT_CHUNK;
            goto exr_fail;
        }
        off[k] = (size_t)y * row_bytes;
    }
    off[n_chunks] = (size_t)height * row_bytes;

    job.ctx = ctx;
    job.part = part;
    job.n_chunks = n_chunks;
    job.n_channels = n_channels;
    job.half = half;
    job.W = W;
    job.nc = nc;
    job.data = data;
    job.names = names;
    job.chunks = chunks;
    job.off = off;
    job.out = out;
    job.size = size;
    job.lines = lines < height ? lines : height;
    atomic_init(&job.next, 0);
    atomic_init(&job.failed, 0);
    job.err_chunk = n_chunks;
    if (pthread_mutex_init(&job.lock, NULL) != 0) {
        st = turb__fail(TURB_ERR_NO_MEMORY, "turb_write_exr: cannot create a mutex");
        goto fail;
    }
    job_ready = 1;

    /* The calling thread is worker 0; a thread that cannot be started leaves its
     * share to the others (the result is the same). */
    int n_threads = exr_thread_count(threads, n_chunks), started = 0;
    if (n_threads > 1) tids = malloc((size_t)(n_threads - 1) * sizeof *tids);
    for (int t = 0; tids && t < n_threads - 1; ++t) {
        if (pthread_create(&tids[started], NULL, exr_encode_worker, &job) != 0) break;
        ++started;
    }
    char own_msg[sizeof turb__exr_msg];
    memcpy(own_msg, turb__exr_msg, sizeof own_msg);
    exr_encode_worker(&job);
    for (int t = 0; t < started; ++t) pthread_join(tids[t], NULL);
    memcpy(turb__exr_msg, own_msg, sizeof turb__exr_msg);
    if (job.err_chunk < n_chunks) {
        st = turb__fail(job.err_st,
                        "turb_write_exr: \"%s\": encoding chunk %d (rows %d..) failed: %s", path, job.err_chunk,
                        chunks[job.err_chunk].start_y, job.err_msg);
        goto fail;
    }
    for (int k = 0; k < n_chunks; ++k) {
        rv = exr_write_scanline_chunk(ctx, part, chunks[k].start_y, out + off[k], size[k]);
        if (rv != EXR_ERR_SUCCESS) goto exr_fail;
    }

    stage = "finishing the file";
    rv = exr_finish(&ctx); /* writes the chunk offset table */
    if (rv != EXR_ERR_SUCCESS || stream.err) {
        st = turb__fail(TURB_ERR_IO, "turb_write_exr: \"%s\": %s failed: %s", path, stage,
                        turb__exr_io_detail(&stream, rv));
        goto fail;
    }
    if (fsync(stream.fd) != 0) {
        st = turb__fail(TURB_ERR_IO, "turb_write_exr: \"%s\": flushing to disk failed: %s", path,
                        strerror(errno));
        goto fail;
    }
    int fd = stream.fd;
    stream.fd = -1;
    if (close(fd) != 0) {
        st = turb__fail(TURB_ERR_IO, "turb_write_exr: \"%s\": closing failed: %s", path, strerror(errno));
        goto fail;
    }
    if (rename(tmp, path) != 0) {
        st = turb__fail(TURB_ERR_IO, "turb_write_exr: cannot rename the temporary file onto \"%s\": %s", path,
                        strerror(errno));
        goto fail;
    }
    sync_parent_dir(path);
    st = TURB_OK;
    goto done;

exr_fail:
    st = turb__fail(stream.err ? TURB_ERR_IO : turb__exr_status_of(rv), "turb_write_exr: \"%s\": %s failed: %s", path, stage,
                    turb__exr_io_detail(&stream, rv));
fail:
    if (ctx) exr_finish(&ctx);
    if (stream.fd >= 0) close(stream.fd);
    unlink(tmp);
done:
    if (job_ready) pthread_mutex_destroy(&job.lock);
    free(tids);
    free(out);
    free(size);
    free(off);
    free(chunks);
    free(tmp);
    return st;
}

