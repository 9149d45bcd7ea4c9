/* A program of the context's cache built on a background thread while the host does
 * other plan work (the first plan of a context spends most of its time in the OpenCL
 * compiler, single-threaded; the scene's tables and spectra are host work). */
#ifndef TURB_PREFETCH_H
#define TURB_PREFETCH_H

#include "core/context.h"

typedef struct turb__prefetch turb__prefetch;

/* Starts building kernels/<source_name> with options (may be NULL) into ctx's program
 * cache, exactly as turb__program_get would. NULL when nothing was started (no thread,
 * no memory): the later turb__kernel_create builds it then. A failed build is left for
 * that later call to report. */
turb__prefetch *turb__prefetch_start(turb_context *ctx, const char *source_name, const char *options);
/* Waits for the build and frees p (NULL: nothing). Must run before ctx is destroyed. */
void turb__prefetch_join(turb__prefetch *p);

#endif
