/* Host-side parallel loop (parallel.h). */
#define _POSIX_C_SOURCE 200809L
#include "core/parallel.h"

#include <pthread.h>
#include <unistd.h>

typedef struct {
    void (*fn)(void *, int);
    void *arg;
    int n, next;
    pthread_mutex_t lock;
} par_job;

static void *worker(void *p)
{
    par_job *J = p;
    for (;;) {
        pthread_mutex_lock(&J->lock);
        int i = J->next++;
        pthread_mutex_unlock(&J->lock);
        if (i >= J->n) return NULL;
        J->fn(J->arg, i);
    }
}

void turb__parallel_for(int n, void (*fn)(void *arg, int i), void *arg)
{
    if (n <= 0) return;
    long ncpu = sysconf(_SC_NPROCESSORS_ONLN);
    int nt = ncpu < 1 ? 1 : ncpu > 8 ? 8 : (int)ncpu;
    if (nt > n) nt = n;
    if (nt == 1) {
        for (int i = 0; i < n; ++i) fn(arg, i);
        return;
    }
    par_job J = {.fn = fn, .arg = arg, .n = n, .next = 0};
    pthread_mutex_init(&J.lock, NULL);
    pthread_t th[8];
    int started = 0;
    for (int i = 1; i < nt; ++i)
        if (pthread_create(&th[started], NULL, worker, &J) == 0) ++started;
    worker(&J);
    for (int i = 0; i < started; ++i) pthread_join(th[i], NULL);
    pthread_mutex_destroy(&J.lock);
}
