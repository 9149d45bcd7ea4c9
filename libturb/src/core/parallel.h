/* Independent items of host-side plan work spread over the machine's cores. */
#ifndef TURB_PARALLEL_H
#define TURB_PARALLEL_H

/* Calls fn(arg, i) once for every i in [0, n), on up to min(cores, 8) threads (the
 * caller is one), items handed out in increasing order. fn must only write what item
 * i owns, so the result does not depend on the thread count or the order. Threads
 * that fail to start leave their share to the others. */
void turb__parallel_for(int n, void (*fn)(void *arg, int i), void *arg);

#endif
