/* Background program builds (prefetch.h). */
#define _POSIX_C_SOURCE 200809L
#include "core/prefetch.h"

#include <pthread.h>
#include <stdlib.h>
#include <string.h>

struct turb__prefetch {
    pthread_t thread;
    turb_context *ctx;
    char source[128], options[128];
};

static void *build(void *arg)
{
    turb__prefetch *p = arg;
    cl_program prog;
    (void)turb__program_get(p->ctx, p->source, p->options, &prog); /* the cache owns prog */
    return NULL;
}

turb__prefetch *turb__prefetch_start(turb_context *ctx, const char *source_name, const char *options)
{
    if (!options) options = "";
    if (strlen(source_name) >= sizeof ((turb__prefetch *)0)->source ||
        strlen(options) >= sizeof ((turb__prefetch *)0)->options)
        return NULL;
    turb__prefetch *p = calloc(1, sizeof *p);
    if (!p) return NULL;
    p->ctx = ctx;
    strcpy(p->source, source_name);
    strcpy(p->options, options);
    if (pthread_create(&p->thread, NULL, build, p) != 0) {
        free(p);
        return NULL;
    }
    return p;
}

void turb__prefetch_join(turb__prefetch *p)
{
    if (!p) return;
    pthread_join(p->thread, NULL);
    free(p);
}
