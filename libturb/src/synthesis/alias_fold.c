/* The pixel grid's alias fold beyond the first ring, tabulated once per spectrum.
 *
 * The high part's power at cell k is (docs/two_scale.md, 2.2)
 *   P(k) = sum_n f(|q|) qhat qhat^T,  q = k + 2 pi n,  |n_x|, |n_y| <= n_a.
 * Beyond the first ring (max(|n_x|, |n_y|) >= 2) every |q| >= 3 pi lies far above
 * the low-pass cut (kc <= 0.4 rad/px), so f = S there, and the far sum
 *   F(k) = sum_{2 <= |n|_inf <= n_a} S(|q|) qhat qhat^T
 * is a smooth function of the continuous k in the cell [-pi, pi]^2 that does not
 * depend on the grid. It is tabulated once on a uniform node lattice of spacing
 * h = 2 pi / T and read back with tensor cubic Lagrange interpolation, whose error
 * is (3/128) h^4 max|F''''| per axis; a term's fourth derivative is at most
 * p(p+1)(p+2)(p+3)/|q|^4 times its value (S ~ |q|^-p, p <= 5), so with T = 48
 * and |q| >= 3 pi the error is ~1e-6 of the far sum, itself a small part of the
 * variance (tests/python/test_two_scale.py compares the plan against the
 * reference's direct sum). This turns (2 n_a + 1)^2 spectrum
 * evaluations per cell (841 at fig10 under the spherical geometry, 14 rings)
 * into 9 plus 16 table taps. */
#include "synthesis/alias_fold.h"
#include "core/parallel.h"

#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#define FOLD_T 48    /* nodes per 2 pi */
#define FOLD_PAD 2   /* nodes beyond +-pi on each side (the 4-tap stencil at +-pi) */
#define FOLD_N (FOLD_T + 2 * FOLD_PAD + 1)

/* line = NULL: every n; else only the n on the line a n_x + b n_y = m (line = {a, b, m}). */
static void far_sum(const turb__s_table *t, int na, const int *line, double kx, double ky, double P[3])
{
    P[0] = P[1] = P[2] = 0;
    for (int ny = -na; ny <= na; ++ny)
        for (int nx = -na; nx <= na; ++nx) {
            if (abs(nx) <= 1 && abs(ny) <= 1) continue;
            if (line && line[0] * nx + line[1] * ny != line[2]) continue;
            double qx = kx + TURB_TWO_PI * nx, qy = ky + TURB_TWO_PI * ny, q2 = qx * qx + qy * qy;
            double g = turb__s_table_eval(t, sqrt(q2)) / q2;
            P[0] += g * qx * qx, P[1] += g * qx * qy, P[2] += g * qy * qy;
        }
}

typedef struct {
    turb__alias_far *a;
    const turb__s_table *t;
    int na;
    const int *line;
} far_rows;

static void far_row(void *arg, int iy)
{
    const far_rows *r = arg;
    turb__alias_far *a = r->a;
    for (int ix = 0; ix < FOLD_N; ++ix)
        far_sum(r->t, r->na, r->line, a->k0 + a->h * ix, a->k0 + a->h * iy, a->F + 3 * (iy * FOLD_N + ix));
}

static turb_status build(turb__alias_far *a, const turb__s_table *t, int n_alias, const int *line)
{
    a->F = NULL;
    a->n = 0;
    if (n_alias < 2) return TURB_OK;
    a->n = FOLD_N;
    a->h = TURB_TWO_PI / FOLD_T;
    a->k0 = -TURB_PI - FOLD_PAD * a->h;
    a->F = malloc(sizeof(double) * 3 * FOLD_N * FOLD_N);
    if (!a->F) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (alias fold table)");
    /* each row of nodes on its own (the same sums in the same order: the same bits) */
    far_rows job = {a, t, n_alias, line};
    turb__parallel_for(FOLD_N, far_row, &job);
    return TURB_OK;
}

turb_status turb__alias_far_build(turb__alias_far *a, const turb__s_table *t, int n_alias)
{
    return build(a, t, n_alias, NULL);
}

turb_status turb__alias_far_build_line(turb__alias_far *a, const turb__s_table *t, int n_alias, int ax, int by, int m)
{
    return build(a, t, n_alias, (const int[]){ax, by, m});
}

/* Per-context copies of the last fold products built: far tables, and the high
 * part's folded power on a grid (two_scale.c). Each is a pure function of the S table
 * it sums (its log nodes, range and f theta_D) and a few numbers (the ring count; the
 * grid and its low-pass cut), so an entry that matches all of them exactly gives the
 * same bits; a later plan of the same scene and grid (the same S table) copies it
 * instead of summing 9 to 1369 aliases per node again. Hits are copied out, so an
 * entry may be replaced at any time; at most FOLD_BYTES are kept. */
#define FOLD_SLOTS 8
#define FOLD_BYTES ((size_t)64 << 20)

typedef struct {
    int used, n_ls;
    double lk0, dlk, fthd, key[TURB_FOLD_KEY];
    double *ls, *data;
    size_t bytes;
    unsigned long stamp;
} fold_entry;

struct turb__fold_cache {
    pthread_mutex_t lock;
    fold_entry e[FOLD_SLOTS];
    unsigned long clock;
};

static void fold_cache_free(void *p)
{
    struct turb__fold_cache *c = p;
    for (int i = 0; i < FOLD_SLOTS; ++i) free(c->e[i].ls), free(c->e[i].data);
    pthread_mutex_destroy(&c->lock);
    free(c);
}

static void *fold_cache_new(void)
{
    struct turb__fold_cache *c = calloc(1, sizeof *c);
    if (c) pthread_mutex_init(&c->lock, NULL);
    return c;
}

static struct turb__fold_cache *fold_cache_of(turb_context *ctx)
{
    return turb__context_attachment(ctx, TURB__ATTACH_FOLD, fold_cache_new, fold_cache_free);
}

static int fold_same(const fold_entry *e, const turb__s_table *t, const double key[TURB_FOLD_KEY], size_t bytes)
{
    return e->used && e->bytes == bytes && e->n_ls == t->n && e->lk0 == t->lk0 && e->dlk == t->dlk &&
           e->fthd == t->fthd && !memcmp(e->key, key, sizeof e->key) && !memcmp(e->ls, t->ls, sizeof(double) * t->n);
}

int turb__fold_cache_get(turb_context *ctx, const turb__s_table *t, const double key[TURB_FOLD_KEY], double *out,
                         size_t bytes)
{
    struct turb__fold_cache *c = ctx ? fold_cache_of(ctx) : NULL;
    if (!c) return 0;
    int hit = 0;
    pthread_mutex_lock(&c->lock);
    for (int i = 0; i < FOLD_SLOTS && !hit; ++i)
        if (fold_same(&c->e[i], t, key, bytes)) {
            memcpy(out, c->e[i].data, bytes);
            c->e[i].stamp = ++c->clock;
            hit = 1;
        }
    pthread_mutex_unlock(&c->lock);
    return hit;
}

void turb__fold_cache_put(turb_context *ctx, const turb__s_table *t, const double key[TURB_FOLD_KEY],
                          const double *data, size_t bytes)
{
    struct turb__fold_cache *c = ctx && bytes <= FOLD_BYTES / 4 ? fold_cache_of(ctx) : NULL;
    if (!c) return;
    double *ls = malloc(sizeof(double) * t->n), *copy = malloc(bytes);
    if (!ls || !copy) { /* not cached */
        free(ls), free(copy);
        return;
    }
    memcpy(ls, t->ls, sizeof(double) * t->n);
    memcpy(copy, data, bytes);
    pthread_mutex_lock(&c->lock);
    int slot = 0;
    for (int i = 1; i < FOLD_SLOTS; ++i)
        if (c->e[i].stamp < c->e[slot].stamp) slot = i;
    fold_entry *e = &c->e[slot];
    free(e->ls), free(e->data);
    *e = (fold_entry){.used = 1, .n_ls = t->n, .lk0 = t->lk0, .dlk = t->dlk, .fthd = t->fthd, .ls = ls,
                      .data = copy, .bytes = bytes, .stamp = ++c->clock};
    memcpy(e->key, key, sizeof e->key);
    /* the oldest others go while the whole is over budget */
    for (;;) {
        size_t total = 0;
        int old = -1;
        for (int i = 0; i < FOLD_SLOTS; ++i)
            if (c->e[i].used) {
                total += c->e[i].bytes;
                if (i != slot && (old < 0 || c->e[i].stamp < c->e[old].stamp)) old = i;
            }
        if (total <= FOLD_BYTES || old < 0) break;
        free(c->e[old].ls), free(c->e[old].data);
        memset(&c->e[old], 0, sizeof c->e[old]);
    }
    pthread_mutex_unlock(&c->lock);
}

turb_status turb__alias_far_build_cached(turb_context *ctx, turb__alias_far *a, const turb__s_table *t, int n_alias)
{
    if (n_alias < 2 || !ctx) return build(a, t, n_alias, NULL);
    const double key[TURB_FOLD_KEY] = {0, n_alias}; /* kind 0: the far table */
    size_t bytes = sizeof(double) * 3 * FOLD_N * FOLD_N;
    a->F = malloc(bytes);
    if (!a->F) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (alias fold table)");
    if (turb__fold_cache_get(ctx, t, key, a->F, bytes)) {
        a->n = FOLD_N, a->h = TURB_TWO_PI / FOLD_T, a->k0 = -TURB_PI - FOLD_PAD * a->h;
        return TURB_OK;
    }
    free(a->F);
    turb_status st = build(a, t, n_alias, NULL);
    if (st == TURB_OK) turb__fold_cache_put(ctx, t, key, a->F, bytes);
    return st;
}

/* 4-point Lagrange weights at fractional position f in [0, 1) of nodes -1, 0, 1, 2. */
static void lagrange4(double f, double w[4])
{
    w[0] = -f * (f - 1) * (f - 2) / 6;
    w[1] = (f + 1) * (f - 1) * (f - 2) / 2;
    w[2] = -(f + 1) * f * (f - 2) / 2;
    w[3] = (f + 1) * f * (f - 1) / 6;
}

void turb__alias_far_add(const turb__alias_far *a, double kx, double ky, double P[3])
{
    if (!a->F) return;
    double tx = (kx - a->k0) / a->h, ty = (ky - a->k0) / a->h;
    int ix = (int)floor(tx), iy = (int)floor(ty);
    /* k = +pi lands on a node; keep the stencil inside the table */
    if (ix > a->n - 3) ix = a->n - 3;
    if (iy > a->n - 3) iy = a->n - 3;
    double wx[4], wy[4];
    lagrange4(tx - ix, wx);
    lagrange4(ty - iy, wy);
    for (int j = 0; j < 4; ++j) {
        const double *row = a->F + 3 * ((size_t)(iy - 1 + j) * a->n + (ix - 1));
        double r0 = 0, r1 = 0, r2 = 0;
        for (int i = 0; i < 4; ++i) r0 += wx[i] * row[3 * i], r1 += wx[i] * row[3 * i + 1], r2 += wx[i] * row[3 * i + 2];
        P[0] += wy[j] * r0, P[1] += wy[j] * r1, P[2] += wy[j] * r2;
    }
}

void turb__alias_far_free(turb__alias_far *a)
{
    free(a->F);
    a->F = NULL;
    a->n = 0;
}
