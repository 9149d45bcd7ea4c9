/* OpenCL context: device selection, the program cache and embedded kernels.
 *
 * Programs are cached per context (hence per device) keyed by (source name,
 * source text, options), as CLBlast does: a plan created twice on one context
 * compiles nothing the second time. Every build gets -cl-denorms-are-zero:
 * PoCL kernels that meet float32 denormals run ~70x slower (NOTES.md); every
 * build for a CPU device -DTURB_PHILOX_EVEN_ODD=1 too (kernels/noise.cl). */
#define _POSIX_C_SOURCE 200809L
#include "core/context.h"
#include "core/env.h"
#include "core/launch.h"

#include <ctype.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <unistd.h>

struct turb__embedded_source {
    const char *name;
    const char *text;
};
extern const struct turb__embedded_source turb__embedded_sources[];

#define TURB_BASE_BUILD_OPTIONS "-cl-std=CL1.2 -cl-denorms-are-zero"

typedef struct program_entry {
    char *name;
    char *source;
    char *options;
    cl_program program;
    struct program_entry *next;
} program_entry;

struct turb__program_cache {
    pthread_mutex_t lock;
    program_entry *head;
    int built;
};

/* Its own lock: the program cache's is held across kernel builds, which a plan's
 * background compile (prefetch.c) runs while the host makes the scene's caches. */
struct turb__attachments {
    pthread_mutex_t lock;
    void *data[TURB__ATTACH_COUNT];
    void (*destroy[TURB__ATTACH_COUNT])(void *);
};

/* ---------------------------------------------------------------- devices */

typedef struct {
    cl_platform_id platform;
    cl_device_id device;
    int p, d;
    cl_device_type type;
    char label[512]; /* "platform / device" */
} device_info;

static int list_all_devices(device_info **out)
{
    cl_uint np = 0;
    *out = NULL;
    if (clGetPlatformIDs(0, NULL, &np) != CL_SUCCESS || np == 0) return 0;
    cl_platform_id *plats = calloc(np, sizeof *plats);
    if (!plats) return -1;
    clGetPlatformIDs(np, plats, NULL);
    int count = 0, cap = 0;
    device_info *list = NULL;
    for (cl_uint p = 0; p < np; ++p) {
        cl_uint nd = 0;
        if (clGetDeviceIDs(plats[p], CL_DEVICE_TYPE_ALL, 0, NULL, &nd) != CL_SUCCESS || nd == 0) continue;
        cl_device_id *devs = calloc(nd, sizeof *devs);
        if (!devs) continue;
        clGetDeviceIDs(plats[p], CL_DEVICE_TYPE_ALL, nd, devs, NULL);
        char pname[200] = "", dname[300] = "";
        clGetPlatformInfo(plats[p], CL_PLATFORM_NAME, sizeof pname, pname, NULL);
        for (cl_uint d = 0; d < nd; ++d) {
            if (count == cap) {
                cap = cap ? 2 * cap : 8;
                device_info *grown = realloc(list, (size_t)cap * sizeof *list);
                if (!grown) break;
                list = grown;
            }
            device_info *di = &list[count++];
            di->platform = plats[p];
            di->device = devs[d];
            di->p = (int)p;
            di->d = (int)d;
            clGetDeviceInfo(devs[d], CL_DEVICE_NAME, sizeof dname, dname, NULL);
            clGetDeviceInfo(devs[d], CL_DEVICE_TYPE, sizeof di->type, &di->type, NULL);
            snprintf(di->label, sizeof di->label, "%s / %s", pname, dname);
        }
        free(devs);
    }
    free(plats);
    *out = list;
    return count;
}

static const char *type_name(cl_device_type t)
{
    if (t & CL_DEVICE_TYPE_CPU) return "CPU";
    if (t & CL_DEVICE_TYPE_GPU) return "GPU";
    if (t & CL_DEVICE_TYPE_ACCELERATOR) return "accelerator";
    return "other";
}

static int contains_nocase(const char *hay, const char *needle)
{
    size_t n = strlen(needle);
    for (; *hay; ++hay) {
        size_t i = 0;
        while (i < n && hay[i] && tolower((unsigned char)hay[i]) == tolower((unsigned char)needle[i])) ++i;
        if (i == n) return 1;
    }
    return n == 0;
}

static turb_status no_platform(const char *what);

turb_status turb_list_devices(char *buf, size_t buf_size)
{
    turb_status st;
    if ((st = turb__check_ptr(buf, "buf")) != TURB_OK) return st;
    if (buf_size == 0) return turb__fail(TURB_ERR_INVALID_ARG, "buf_size = 0: must be > 0");
    device_info *list;
    int n = list_all_devices(&list);
    buf[0] = '\0';
    size_t used = 0;
    for (int i = 0; i < n; ++i) {
        int w = snprintf(buf + used, buf_size - used, "%d:%d %s (%s)\n", list[i].p, list[i].d,
                         list[i].label, type_name(list[i].type));
        if (w < 0 || (size_t)w >= buf_size - used) {
            free(list);
            return turb__fail(TURB_ERR_INVALID_ARG, "buf_size = %zu: too small for the device list", buf_size);
        }
        used += (size_t)w;
    }
    free(list);
    if (n <= 0) return no_platform("no OpenCL platform found: install an ICD such as pocl-opencl-icd");
    return TURB_OK;
}

/* The error for "no OpenCL platform": under an address-space limit (ulimit -v,
 * RLIMIT_AS) the ICD loader cannot map the driver (PoCL maps LLVM, hundreds of MiB)
 * and reports no platform, so the usual advice to install an ICD would mislead. */
static turb_status no_platform(const char *what)
{
    struct rlimit rl;
    if (getrlimit(RLIMIT_AS, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY)
        return turb__fail(TURB_ERR_NO_DEVICE,
                          "no OpenCL platform could be loaded under the address-space limit "
                          "(ulimit -v) of %llu MiB: the OpenCL driver needs more memory than that, "
                          "raise the limit (where no driver is installed at all: %s)",
                          (unsigned long long)(rl.rlim_cur >> 20), what);
    return turb__fail(TURB_ERR_NO_DEVICE, "%s", what);
}

static turb_status select_device(const char *spec, device_info *chosen)
{
    device_info *list;
    int n = list_all_devices(&list);
    if (n < 0) return turb__fail(TURB_ERR_NO_MEMORY, "listing OpenCL devices: out of memory");
    if (n == 0)
        return no_platform("no OpenCL platform or device found: install an ICD such as "
                           "pocl-opencl-icd (Debian) and check /etc/OpenCL/vendors");
    int pick = -1, p, d;
    char tail;
    if (!spec || !*spec) {
        for (int i = 0; i < n && pick < 0; ++i)
            if (list[i].type & CL_DEVICE_TYPE_CPU) pick = i;
        if (pick < 0) pick = 0;
    } else if (sscanf(spec, "%d:%d%c", &p, &d, &tail) == 2) {
        for (int i = 0; i < n; ++i)
            if (list[i].p == p && list[i].d == d) pick = i;
    } else {
        for (int i = 0; i < n && pick < 0; ++i)
            if (contains_nocase(list[i].label, spec)) pick = i;
    }
    if (pick < 0) {
        char avail[1024] = "";
        size_t used = 0;
        for (int i = 0; i < n && used < sizeof avail; ++i) {
            int w = snprintf(avail + used, sizeof avail - used, "%s%d:%d %s", i ? "; " : "", list[i].p,
                             list[i].d, list[i].label);
            if (w > 0) used += (size_t)w;
        }
        free(list);
        return turb__fail(TURB_ERR_NO_DEVICE,
                          "device = \"%s\": no device matches (give \"P:D\" indices or a name "
                          "substring); available: %s",
                          spec, avail);
    }
    *chosen = list[pick];
    free(list);
    return TURB_OK;
}

/* A context for `device` with an empty program cache and the device's
 * limits; the caller sets its cl_context and queue. */
static turb_status context_alloc(cl_device_id device, const char *what, turb_context **out)
{
    turb_context *ctx = calloc(1, sizeof *ctx);
    struct turb__program_cache *cache = calloc(1, sizeof *cache);
    struct turb__attachments *attached = calloc(1, sizeof *attached);
    if (!ctx || !cache || !attached) {
        free(ctx);
        free(cache);
        free(attached);
        return turb__fail(TURB_ERR_NO_MEMORY, "%s: out of host memory", what);
    }
    pthread_mutex_init(&cache->lock, NULL);
    pthread_mutex_init(&attached->lock, NULL);
    ctx->cache = cache;
    ctx->attached = attached;
    ctx->device = device;
    clGetDeviceInfo(device, CL_DEVICE_PLATFORM, sizeof ctx->platform, &ctx->platform, NULL);
    char pname[200] = "", dname[300] = "";
    clGetPlatformInfo(ctx->platform, CL_PLATFORM_NAME, sizeof pname, pname, NULL);
    clGetDeviceInfo(device, CL_DEVICE_NAME, sizeof dname, dname, NULL);
    snprintf(ctx->name, sizeof ctx->name, "%s / %s", pname, dname);
    clGetDeviceInfo(device, CL_DEVICE_MAX_MEM_ALLOC_SIZE, sizeof ctx->max_alloc, &ctx->max_alloc, NULL);
    clGetDeviceInfo(device, CL_DEVICE_GLOBAL_MEM_SIZE, sizeof ctx->global_mem, &ctx->global_mem, NULL);
    *out = ctx;
    return TURB_OK;
}

void turb_context_opts_default(turb_context_opts *opts)
{
    if (!opts) return;
    *opts = (turb_context_opts){.device = NULL, .fft = NULL, .fftw_threads = 0, .zero_copy = -1,
                                .blur_threads = 0, .kernel_dir = NULL, .fftw_lock = NULL,
                                .fftw_unlock = NULL, .fftw_lock_data = NULL};
}

/* The threads of a count option: given, else the environment's, else the
 * online CPUs, at most 64. */
static int thread_count(int given, int from_env)
{
    long n = given > 0 ? given : from_env > 0 ? from_env : sysconf(_SC_NPROCESSORS_ONLN);
    return n < 1 ? 1 : n > 64 ? 64 : (int)n;
}

static turb_status check_opts(const turb_context_opts *o)
{
    if (o->fftw_threads < 0 || o->fftw_threads > 64)
        return turb__fail(TURB_ERR_INVALID_ARG, "fftw_threads = %d: must be in 0..64 (0: default)", o->fftw_threads);
    if (o->blur_threads < 0 || o->blur_threads > 64)
        return turb__fail(TURB_ERR_INVALID_ARG, "blur_threads = %d: must be in 0..64 (0: default)", o->blur_threads);
    if (o->zero_copy < -1 || o->zero_copy > 1)
        return turb__fail(TURB_ERR_INVALID_ARG, "zero_copy = %d: must be -1 (default), 0 or 1", o->zero_copy);
    if (!o->fftw_lock != !o->fftw_unlock)
        return turb__fail(TURB_ERR_INVALID_ARG, "fftw_lock and fftw_unlock: set both or neither");
    return TURB_OK;
}

/* ctx->opts from o and the environment (env.c). */
static turb_status resolve_opts(const turb_context_opts *o, turb_context *ctx)
{
    const turb__env *env = turb__env_get();
    ctx->opts = *o;
    ctx->opts.device = NULL;
    ctx->opts.fft = NULL;
    ctx->opts.fftw_threads = thread_count(o->fftw_threads, env->fftw_threads);
    ctx->opts.blur_threads = thread_count(o->blur_threads, env->blur_threads);
    ctx->opts.zero_copy = o->zero_copy >= 0 ? o->zero_copy : env->zero_copy;
    const char *dir = o->kernel_dir && *o->kernel_dir ? o->kernel_dir : env->kernel_dir;
    ctx->opts.kernel_dir = NULL;
    if (dir && !(ctx->opts.kernel_dir = strdup(dir)))
        return turb__fail(TURB_ERR_NO_MEMORY, "turb_context_create: out of host memory");
    ctx->fftw_map = env->fftw_map;
    return TURB_OK;
}

turb_status turb_context_create(const char *device, turb_context **out)
{
    turb_context_opts o;
    turb_context_opts_default(&o);
    o.device = device;
    return turb__context_create(&o, out);
}

turb_status turb__context_create(const turb_context_opts *opts, turb_context **out)
{
    turb_status st;
    if ((st = turb__check_ptr(out, "out")) != TURB_OK) return st;
    *out = NULL;
    turb_context_opts defaults;
    turb_context_opts_default(&defaults);
    if (!opts) opts = &defaults;
    if ((st = check_opts(opts)) != TURB_OK) return st;
    const char *device = opts->device;
    if (!device || !*device) device = turb__env_get()->device;
    device_info di;
    if ((st = select_device(device, &di)) != TURB_OK) return st;

    turb_context *ctx;
    if ((st = context_alloc(di.device, "turb_context_create", &ctx)) != TURB_OK) return st;
    if ((st = resolve_opts(opts, ctx)) != TURB_OK) {
        turb_context_destroy(ctx);
        return st;
    }
    cl_int err;
    cl_context_properties props[] = {CL_CONTEXT_PLATFORM, (cl_context_properties)di.platform, 0};
    ctx->context = clCreateContext(props, 1, &di.device, NULL, NULL, &err);
    if (err != CL_SUCCESS) {
        st = turb__cl_fail(err, "clCreateContext");
        turb_context_destroy(ctx);
        return st;
    }
    ctx->queue = clCreateCommandQueue(ctx->context, di.device, 0, &err);
    if (err != CL_SUCCESS) {
        st = turb__cl_fail(err, "clCreateCommandQueue");
        turb_context_destroy(ctx);
        return st;
    }
    *out = ctx;
    return TURB_OK;
}

turb_status turb_context_from_cl(void *context_handle, void *device_handle, void *queue_handle, turb_context **out)
{
    turb_status st;
    if ((st = turb__check_ptr(out, "out")) != TURB_OK) return st;
    *out = NULL;
    if ((st = turb__check_ptr(context_handle, "cl_context")) != TURB_OK) return st;
    if ((st = turb__check_ptr(device_handle, "cl_device")) != TURB_OK) return st;
    if ((st = turb__check_ptr(queue_handle, "cl_queue")) != TURB_OK) return st;
    cl_context c = (cl_context)context_handle;
    cl_device_id d = (cl_device_id)device_handle;
    cl_command_queue q = (cl_command_queue)queue_handle;
    cl_context qc = NULL;
    cl_device_id qd = NULL;
    cl_int err = clGetCommandQueueInfo(q, CL_QUEUE_CONTEXT, sizeof qc, &qc, NULL);
    if (err == CL_SUCCESS) err = clGetCommandQueueInfo(q, CL_QUEUE_DEVICE, sizeof qd, &qd, NULL);
    if (err != CL_SUCCESS) return turb__fail(TURB_ERR_INVALID_ARG, "cl_queue: not a valid command queue (%d)", (int)err);
    if (qc != c || qd != d)
        return turb__fail(TURB_ERR_INVALID_ARG, "cl_queue: belongs to another context or device than the ones given");
    cl_command_queue_properties props = 0;
    clGetCommandQueueInfo(q, CL_QUEUE_PROPERTIES, sizeof props, &props, NULL);
    if (props & CL_QUEUE_OUT_OF_ORDER_EXEC_MODE_ENABLE)
        return turb__fail(TURB_ERR_INVALID_ARG, "cl_queue: must be an in-order queue");

    turb_context *ctx;
    if ((st = context_alloc(d, "turb_context_from_cl", &ctx)) != TURB_OK) return st;
    ctx->context = c;
    ctx->queue = q;
    clRetainContext(c);
    clRetainCommandQueue(q);
    turb_context_opts defaults;
    turb_context_opts_default(&defaults);
    if ((st = resolve_opts(&defaults, ctx)) != TURB_OK) {
        turb_context_destroy(ctx);
        return st;
    }
    *out = ctx;
    return TURB_OK;
}

turb_status turb_context_get_cl(const turb_context *ctx, void **context_handle, void **device_handle,
                                void **queue_handle)
{
    turb_status st;
    if ((st = turb__check_ptr(ctx, "ctx")) != TURB_OK) return st;
    if (context_handle) *context_handle = ctx->context;
    if (device_handle) *device_handle = ctx->device;
    if (queue_handle) *queue_handle = ctx->queue;
    return TURB_OK;
}

void turb_context_destroy(turb_context *ctx)
{
    if (!ctx) return;
    if (ctx->attached) {
        for (int i = 0; i < TURB__ATTACH_COUNT; ++i)
            if (ctx->attached->data[i]) ctx->attached->destroy[i](ctx->attached->data[i]);
        pthread_mutex_destroy(&ctx->attached->lock);
        free(ctx->attached);
    }
    if (ctx->cache) {
        program_entry *e = ctx->cache->head;
        while (e) {
            program_entry *next = e->next;
            if (e->program) clReleaseProgram(e->program);
            free(e->name);
            free(e->source);
            free(e->options);
            free(e);
            e = next;
        }
        pthread_mutex_destroy(&ctx->cache->lock);
        free(ctx->cache);
    }
    if (ctx->queue) clReleaseCommandQueue(ctx->queue);
    if (ctx->context) clReleaseContext(ctx->context);
    free((char *)ctx->opts.kernel_dir);
    free(ctx);
}

const char *turb_context_device_name(const turb_context *ctx) { return ctx ? ctx->name : ""; }

int turb_context_programs_built(const turb_context *ctx)
{
    if (!ctx) return 0;
    pthread_mutex_lock(&ctx->cache->lock);
    int n = ctx->cache->built;
    pthread_mutex_unlock(&ctx->cache->lock);
    return n;
}

/* ---------------------------------------------------------------- programs */

/* The source of kernels/<name>: from $TURB_KERNEL_DIR when set (development:
 * edit a .cl file without rebuilding the library), else the embedded copy. */
static turb_status load_one_source(const char *dir, const char *name, char **out);

/* A program may be made of several kernels/ files joined in order, named
 * "a.cl+b.cl" (OpenCL 1.2 has no #include of embedded sources). */
static turb_status load_source(const char *dir, const char *names, char **out)
{
    char *all = NULL;
    size_t len = 0;
    const char *p = names;
    while (*p) {
        const char *plus = strchr(p, '+');
        size_t n = plus ? (size_t)(plus - p) : strlen(p);
        char one[256];
        if (n == 0 || n >= sizeof one) {
            free(all);
            return turb__fail(TURB_ERR_INTERNAL, "bad kernel source list \"%s\"", names);
        }
        memcpy(one, p, n);
        one[n] = '\0';
        char *text;
        turb_status st = load_one_source(dir, one, &text);
        if (st != TURB_OK) {
            free(all);
            return st;
        }
        size_t tl = strlen(text);
        char *grown = realloc(all, len + tl + 2);
        if (!grown) {
            free(text);
            free(all);
            return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory");
        }
        all = grown;
        memcpy(all + len, text, tl);
        all[len + tl] = '\n';
        all[len + tl + 1] = '\0';
        len += tl + 1;
        free(text);
        p += n;
        if (*p == '+') ++p;
    }
    *out = all;
    return all ? TURB_OK : turb__fail(TURB_ERR_INTERNAL, "empty kernel source list");
}

static turb_status load_one_source(const char *dir, const char *name, char **out)
{
    if (dir && *dir) {
        char path[4096];
        snprintf(path, sizeof path, "%s/%s", dir, name);
        FILE *f = fopen(path, "rb");
        if (!f)
            return turb__fail(TURB_ERR_IO, "kernel_dir (TURB_KERNEL_DIR): cannot read kernel source %s", path);
        fseek(f, 0, SEEK_END);
        long len = ftell(f);
        fseek(f, 0, SEEK_SET);
        char *text = len >= 0 ? malloc((size_t)len + 1) : NULL;
        if (!text || fread(text, 1, (size_t)len, f) != (size_t)len) {
            free(text);
            fclose(f);
            return turb__fail(TURB_ERR_IO, "TURB_KERNEL_DIR: cannot read kernel source %s", path);
        }
        text[len] = '\0';
        fclose(f);
        *out = text;
        return TURB_OK;
    }
    for (const struct turb__embedded_source *s = turb__embedded_sources; s->name; ++s)
        if (strcmp(s->name, name) == 0) {
            *out = strdup(s->text);
            return *out ? TURB_OK : turb__fail(TURB_ERR_NO_MEMORY, "out of host memory");
        }
    return turb__fail(TURB_ERR_INTERNAL, "no embedded kernel source named %s", name);
}

turb_status turb__program_get(turb_context *ctx, const char *source_name, const char *options,
                              cl_program *out)
{
    if (!options) options = "";
    char *source = NULL;
    turb_status st = load_source(ctx->opts.kernel_dir, source_name, &source);
    if (st != TURB_OK) return st;

    struct turb__program_cache *cache = ctx->cache;
    pthread_mutex_lock(&cache->lock);
    for (program_entry *e = cache->head; e; e = e->next)
        if (!strcmp(e->name, source_name) && !strcmp(e->options, options) && !strcmp(e->source, source)) {
            *out = e->program;
            pthread_mutex_unlock(&cache->lock);
            free(source);
            return TURB_OK;
        }

    cl_int err;
    const char *text = source;
    cl_program prog = clCreateProgramWithSource(ctx->context, 1, &text, NULL, &err);
    if (err != CL_SUCCESS) {
        pthread_mutex_unlock(&cache->lock);
        free(source);
        return turb__cl_fail(err, "clCreateProgramWithSource");
    }
    /* CPU devices: noise.cl's Philox rounds from 32 x 32 -> 64-bit products (the same
     * words; 2x faster there, GPUs have mul_hi), unless the caller chose (tests) */
    cl_device_type type = 0;
    const int even_odd = clGetDeviceInfo(ctx->device, CL_DEVICE_TYPE, sizeof type, &type, NULL) == CL_SUCCESS &&
                         (type & CL_DEVICE_TYPE_CPU) && !strstr(options, "TURB_PHILOX_EVEN_ODD");
    char full_options[1024];
    snprintf(full_options, sizeof full_options, "%s%s %s", TURB_BASE_BUILD_OPTIONS,
             even_odd ? " -DTURB_PHILOX_EVEN_ODD=1" : "", options);
    err = clBuildProgram(prog, 1, &ctx->device, full_options, NULL, NULL);
    if (err != CL_SUCCESS) {
        size_t log_size = 0;
        clGetProgramBuildInfo(prog, ctx->device, CL_PROGRAM_BUILD_LOG, 0, NULL, &log_size);
        char *log = malloc(log_size + 1);
        if (log) {
            clGetProgramBuildInfo(prog, ctx->device, CL_PROGRAM_BUILD_LOG, log_size, log, NULL);
            log[log_size] = '\0';
        }
        fprintf(stderr, "libturb: building kernels/%s with \"%s\" failed:\n%s\n", source_name, full_options,
                log ? log : "(no build log)");
        st = turb__fail(TURB_ERR_BUILD, "building kernels/%s failed (%s):\n%s", source_name,
                        turb__cl_error_name(err), log ? log : "(no build log)");
        free(log);
        clReleaseProgram(prog);
        pthread_mutex_unlock(&cache->lock);
        free(source);
        return st;
    }
    program_entry *e = calloc(1, sizeof *e);
    if (!e || !(e->name = strdup(source_name)) || !(e->options = strdup(options))) {
        if (e) free(e->name);
        free(e);
        clReleaseProgram(prog);
        pthread_mutex_unlock(&cache->lock);
        free(source);
        return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory");
    }
    e->source = source;
    e->program = prog;
    e->next = cache->head;
    cache->head = e;
    cache->built++;
    *out = prog;
    pthread_mutex_unlock(&cache->lock);
    return TURB_OK;
}

void *turb__context_attachment(turb_context *ctx, int slot, void *(*make)(void), void (*destroy)(void *))
{
    struct turb__attachments *a = ctx->attached;
    pthread_mutex_lock(&a->lock);
    if (!a->data[slot] && (a->data[slot] = make())) a->destroy[slot] = destroy;
    void *data = a->data[slot];
    pthread_mutex_unlock(&a->lock);
    return data;
}

turb_status turb__kernel_create(turb_context *ctx, const char *source_name, const char *kernel_name,
                                const char *options, cl_kernel *out)
{
    cl_program prog;
    turb_status st = turb__program_get(ctx, source_name, options, &prog);
    if (st != TURB_OK) return st;
    cl_int err;
    *out = clCreateKernel(prog, kernel_name, &err);
    if (err != CL_SUCCESS) return turb__cl_fail(err, kernel_name);
    return TURB_OK;
}

/* ---------------------------------------------------------------- noise */

turb_status turb_gaussian_noise(turb_context *ctx, uint64_t seed, uint64_t stream, size_t n, float *out)
{
    turb_status st;
    if ((st = turb__check_ptr(ctx, "ctx")) != TURB_OK) return st;
    if (n == 0) return TURB_OK;
    if ((st = turb__check_ptr(out, "out")) != TURB_OK) return st;
    if (n * sizeof(float) > ctx->max_alloc)
        return turb__fail(TURB_ERR_TOO_LARGE, "n = %zu: needs %zu bytes, device max allocation is %llu", n,
                          n * sizeof(float), (unsigned long long)ctx->max_alloc);
    cl_kernel k;
    if ((st = turb__kernel_create(ctx, "noise.cl", "noise_gaussian", NULL, &k)) != TURB_OK) return st;
    cl_int err;
    cl_mem buf = turb__create_buffer(ctx->context, CL_MEM_WRITE_ONLY, n * sizeof(float), NULL, &err);
    if (err != CL_SUCCESS) {
        clReleaseKernel(k);
        return turb__cl_fail(err, "clCreateBuffer (noise)");
    }
    cl_ulong s = seed, str = stream, nn = n;
    size_t global = ((n + 3) / 4 + 7) / 8; /* eight blocks of four values per work-item */
    st = TURB_LAUNCH(ctx->queue, k, 1, &global, TURB_ARG(s), TURB_ARG(str), TURB_ARG(nn), TURB_ARG(buf));
    if (st == TURB_OK) {
        err = clEnqueueReadBuffer(ctx->queue, buf, CL_TRUE, 0, n * sizeof(float), out, 0, NULL, NULL);
        if (err != CL_SUCCESS) st = turb__cl_fail(err, "gaussian_noise: reading the noise");
    }
    clReleaseMemObject(buf);
    clReleaseKernel(k);
    return st;
}
