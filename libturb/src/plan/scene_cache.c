/* Per-context scene cache (scene_cache.h).
 *
 * Under the spherical geometry the correlation table and model are most of a cached
 * plan's creation time (docs/geometry.md, "Plan creation"): their long G tail makes every
 * table node ~4x dearer than the paper geometry's. They depend on the scene only, so a
 * plan of a scene already planned on this context reuses them. Entries match exactly
 * (same inputs, same bits out), are shared read-only, counted while a plan creation
 * uses them, and only an unused entry is replaced. */
#define _POSIX_C_SOURCE 200809L
#include "plan/scene_cache.h"

#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#define SCENE_SLOTS 4

typedef struct {
    int used, geometry, n_profile, users;
    double rho, eta_max, tab_tol;
    double q; /* Rytov Fresnel number, +inf: geometric */
    double *profile;
    turb_correlation_table *tab;
    turb__corr_model *model;
    unsigned long stamp;
} scene_entry;

struct turb__scene_cache {
    pthread_mutex_t lock;
    scene_entry e[SCENE_SLOTS];
    unsigned long clock;
};

static void entry_clear(scene_entry *e)
{
    turb_correlation_table_destroy(e->tab);
    turb__corr_model_destroy(e->model);
    free(e->profile);
    memset(e, 0, sizeof *e);
}

static void scene_cache_free(void *p)
{
    struct turb__scene_cache *c = p;
    for (int i = 0; i < SCENE_SLOTS; ++i) entry_clear(&c->e[i]);
    pthread_mutex_destroy(&c->lock);
    free(c);
}

static int same(const scene_entry *e, int geometry, double rho, double q, const double *profile, int n_profile,
                double eta_max, double tab_tol)
{
    if (!e->used || e->geometry != geometry || e->rho != rho || e->q != q || e->eta_max != eta_max ||
        e->tab_tol != tab_tol || e->n_profile != n_profile)
        return 0;
    return n_profile == 0 || !memcmp(e->profile, profile, sizeof(double) * n_profile);
}

static void *scene_cache_new(void)
{
    struct turb__scene_cache *c = calloc(1, sizeof *c);
    if (c) pthread_mutex_init(&c->lock, NULL);
    return c;
}

/* The context's cache, made on first use. */
static struct turb__scene_cache *cache_of(turb_context *ctx)
{
    return turb__context_attachment(ctx, TURB__ATTACH_SCENE, scene_cache_new, scene_cache_free);
}

turb_status turb__scene_get(turb_context *ctx, int geometry, double rho, const double *profile, int n_profile,
                            double eta_max, double tab_tol, int want_model, turb_correlation_table **tab,
                            turb__corr_model **model)
{
    return turb__scene_get_q(ctx, geometry, rho, INFINITY, profile, n_profile, eta_max, tab_tol, want_model, tab,
                             model);
}

turb_status turb__scene_get_q(turb_context *ctx, int geometry, double rho, double q, const double *profile,
                              int n_profile, double eta_max, double tab_tol, int want_model,
                              turb_correlation_table **tab, turb__corr_model **model)
{
    *tab = NULL;
    *model = NULL;
    struct turb__scene_cache *c = cache_of(ctx);
    if (c) {
        pthread_mutex_lock(&c->lock);
        for (int i = 0; i < SCENE_SLOTS; ++i) {
            scene_entry *e = &c->e[i];
            if (same(e, geometry, rho, q, profile, n_profile, eta_max, tab_tol) && (!want_model || e->model)) {
                e->users++;
                e->stamp = ++c->clock;
                *tab = e->tab;
                *model = want_model ? e->model : NULL;
                pthread_mutex_unlock(&c->lock);
                return TURB_OK;
            }
        }
        pthread_mutex_unlock(&c->lock);
    }
    /* The table is made from the plan's model where the plan wants one (the same model
     * the table would make itself, so the same bits): one model built, not two. */
    turb_status st = TURB_OK;
    if (want_model) {
        st = q == INFINITY ? turb__corr_model_create_ex(rho, profile, n_profile, geometry, 0.0, 1.0, model)
                           : turb__corr_model_create_rytov(rho, q, profile, n_profile, model);
        if (st == TURB_OK) st = turb__correlation_table_of_model(*model, rho, eta_max, tab_tol, tab);
        if (st != TURB_OK) {
            turb__corr_model_destroy(*model);
            *model = NULL;
        }
    } else {
        st = turb__correlation_table_create_q((turb_geometry)geometry, rho, q, profile, n_profile, eta_max, tab_tol,
                                              tab);
    }
    if (st != TURB_OK || !c) return st;
    double *prof = NULL;
    if (n_profile > 0 && !(prof = malloc(sizeof(double) * n_profile))) return TURB_OK; /* not cached */
    if (prof) memcpy(prof, profile, sizeof(double) * n_profile);
    pthread_mutex_lock(&c->lock);
    int slot = -1;
    for (int i = 0; i < SCENE_SLOTS; ++i)
        if (c->e[i].users == 0 && (slot < 0 || c->e[i].stamp < c->e[slot].stamp)) slot = i;
    if (slot < 0) {
        free(prof); /* every entry in use: this plan owns its own */
    } else {
        scene_entry *e = &c->e[slot];
        entry_clear(e);
        *e = (scene_entry){.used = 1, .geometry = geometry, .n_profile = n_profile, .users = 1, .rho = rho, .q = q,
                           .eta_max = eta_max, .tab_tol = tab_tol, .profile = prof, .tab = *tab, .model = *model,
                           .stamp = ++c->clock};
    }
    pthread_mutex_unlock(&c->lock);
    return TURB_OK;
}

void turb__scene_release(turb_context *ctx, turb_correlation_table *tab, turb__corr_model *model)
{
    struct turb__scene_cache *c = cache_of(ctx);
    if (c) {
        pthread_mutex_lock(&c->lock);
        for (int i = 0; i < SCENE_SLOTS; ++i)
            if (c->e[i].used && c->e[i].tab == tab && tab) {
                c->e[i].users--;
                pthread_mutex_unlock(&c->lock);
                return;
            }
        pthread_mutex_unlock(&c->lock);
    }
    turb_correlation_table_destroy(tab); /* not cached: the plan's own */
    turb__corr_model_destroy(model);
}
