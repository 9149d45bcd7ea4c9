/* blur = TURB_BLUR_RANDOM with wind (docs/blur.md, "blur = random", "With wind"): the
 * phase screens move with the same frozen-flow layers as the tilt, so one atmosphere
 * gives both.
 *
 * Layers. The path is cut as the flow cuts it (turb_layers: equal shares of the tilt
 * variance, the wind at each layer's centre). Each interval [xi_a, xi_b] is one phase
 * layer with its own share of r0^(-5/3) ~ \int_j Cn^2 (1 - xi)^(5/3) dxi (so r0_j =
 * r0 share_j^(-3/5)) and its effective t_j, t_j^(5/3) = \int_j Cn^2 xi^(5/3) /
 * \int_j Cn^2 (1 - xi)^(5/3): the identity of blur_random.c's header holds for any
 * cut, so the model keeps the library's r0 and theta0. The screens are drawn at the
 * equal-share r0 n_L^(3/5) and layer j's values scaled by (share_j n_L)^(1/2).
 *
 * Motion. A layer at xi moving by v / frame_rate per frame in its own plane moves by
 * v / frame_rate / (1 - xi) in pupil units (its footprint D (1 - xi) rescaled to the
 * pupil; tests/reference/layered_pupil.py does the same). Layer j moves by
 * d_j = v_j / frame_rate * f_j with f_j^(5/3) = \int_j Cn^2 / \int_j Cn^2 (1 - xi)^(5/3)
 * (f_j = 1 + t_j for a thin layer), which makes the model's temporal structure function
 * of the point phase under a uniform wind, sum_j 6.88 r0_j^(-5/3) (d_j dx tau)^(5/3) =
 * 2.91 k^2 (v tau)^(5/3) \int Cn^2 dz, the path's own, as t_j does for theta0.
 * Frame t reads layer j's screen at (offset + x - D_j(t)), D_j(t) = round(d_j t) whole
 * samples (the footprint offsets are rounded the same way), so a feature drifts with +v.
 * The FFT part is periodic (a cyclic read is still a stationary screen); the
 * subharmonics are evaluated at the unwrapped position, an exact translation.
 *
 * Epochs. Screen e of a complex screen (two layers) is a pure function of (seed, screen,
 * e): Philox stream RB_WIND_TAG << 32 ^ e. It serves frames |t - e T| < T with weight
 * cos(pi (t - e T) / (2 T)), crossfaded into screen e + 1 (weights w_A^2 + w_B^2 = 1: the
 * phase stays Gaussian with the same structure function, so the correction C and the
 * mean PSF are unchanged). T = the frames until a read could wrap onto itself within the
 * screen's life 2T, capped at frame_rate / boiling as the flow's screens are
 * (flow.c: the covariance envelope is 1/pi ~ e^-1 at the eddy lifetime). So frame t is a
 * pure function of (seed, t): the slots below only cache epochs. */
#define _POSIX_C_SOURCE 200809L
#include "imaging/blur_random_internal.h"

#include <math.h>

/* \int Cn^2 (1 - xi)^(5/3), \int Cn^2 xi^(5/3) and \int Cn^2 over [a, b]: composite 6-point
 * Gauss-Legendre. */
static void layer_integrals(const turb_params *p, double a, double b, double *S, double *C, double *I)
{
    enum { NC = 512 };
    static const double gx[6] = {-0.9324695142031521, -0.6612093864662645, -0.2386191860831969,
                                 0.2386191860831969,  0.6612093864662645,  0.9324695142031521};
    static const double gw[6] = {0.1713244923791704, 0.3607615730481386, 0.4679139345726910,
                                 0.4679139345726910, 0.3607615730481386, 0.1713244923791704};
    double s = 0, c = 0, u = 0, h = 0.5 * (b - a) / NC;
    for (int i = 0; i < NC; ++i) {
        double m = a + (2 * i + 1) * h;
        for (int q = 0; q < 6; ++q) {
            double x = m + h * gx[q], w = gw[q] * h * turb__cn2_at(p, x);
            s += w * pow(1 - x, 5.0 / 3.0), c += w * pow(x, 5.0 / 3.0), u += w;
        }
    }
    *S = s, *C = c, *I = u;
}

turb_status turb__rbf_layers(turb__blur_random *r, const turb_opts *o)
{
    int n = o->n_layers ? o->n_layers : 4; /* the flow's default (turb_opts.n_layers) */
    if (n < 1 || n > RB_MAX_LAYERS)
        return turb__fail(TURB_ERR_INVALID_ARG, "n_layers = %d: must be in 1..%d", n, RB_MAX_LAYERS);
    turb_layer L[RB_MAX_LAYERS];
    turb_status st = turb_layers(&r->p, o->geometry, n, o->wind, o->n_wind, o->frame_rate, L);
    if (st != TURB_OK) return st;
    double S[RB_MAX_LAYERS], C[RB_MAX_LAYERS], I[RB_MAX_LAYERS], tot = 0;
    for (int j = 0; j < n; ++j) layer_integrals(&r->p, L[j].xi_a, L[j].xi_b, &S[j], &C[j], &I[j]), tot += S[j];
    if (!(tot > 0)) return TURB_OK; /* no phase: nothing moves */
    for (int j = 0; j < n; ++j) {
        r->t[j] = S[j] > 0 ? pow(C[j] / S[j], 0.6) : 0;
        r->f[j] = S[j] > 0 ? pow(I[j] / S[j], 0.6) : 1;
        r->scale[j] = sqrt(S[j] / tot * n);
        r->vx[j] = L[j].vx, r->vy[j] = L[j].vy, r->xi_a[j] = L[j].xi_a, r->xi_b[j] = L[j].xi_b;
    }
    r->wl = n, r->wind = 1, r->boiling = o->boiling, r->frame_rate = o->frame_rate;
    return TURB_OK;
}

void turb__rbf_motion(turb__blur_random *r)
{
    for (int j = 0; j < r->wl; ++j) {
        double k = r->f[j] / (r->frame_rate * r->dx);
        r->d[j][0] = r->vy[j] * k, r->d[j][1] = r->vx[j] * k;
    }
}

turb_status turb__rbf_lives(turb__blur_random *r)
{
    turb__rbf_motion(r);
    double T_boil = r->boiling > 0 ? r->frame_rate / r->boiling : INFINITY;
    for (int i = 0; i < r->n_screens; ++i) {
        int n = r->scr[i].side;
        double T = INFINITY;
        for (int j = 2 * i; j < 2 * i + 2 && j < r->wl; ++j)
            for (int ax = 0; ax < 2; ++ax) {
                /* the samples one frame reads along this axis: the pupil plus the footprints' spread */
                int ext = r->B + 1;
                if (r->nl)
                    for (int pi = 0; pi < r->P; ++pi) {
                        int e = r->B + r->off[2 * (pi * r->nl + j) + ax] + 1;
                        if (e > ext) ext = e;
                    }
                double a = fabs(r->d[j][ax]);
                /* 2T frames of travel (plus a sample for the rounding) must fit in the slack */
                if (a > 0) T = fmin(T, (n - ext - 1) / (2 * a));
            }
        if (r->keyed) T = INFINITY; /* position-keyed screens never wrap (blur_random_keyed.c) */
        r->wrap_limited[i] = T < T_boil;
        T = fmin(T, T_boil);
        r->T[i] = isinf(T) ? 0 : (T < 1 ? 1 : (T > 1e15 ? (int64_t)1e15 : (int64_t)floor(T)));
        if (r->nl)
            for (int k = 0; k < 2; ++k) {
                r->slot[i][k].valid = 0;
                r->slot[i][k].z = malloc(sizeof(double) * 2 * (size_t)n * n);
                if (!r->slot[i][k].z) return turb__fail(TURB_ERR_NO_MEMORY, "out of host memory (blur random: screens)");
            }
    }
    return TURB_OK;
}

void turb__rbf_free(turb__blur_random *r)
{
    for (int i = 0; i < RB_MAX_LAYERS / 2; ++i)
        for (int k = 0; k < 2; ++k) free(r->slot[i][k].z), r->slot[i][k].z = NULL;
}

/* Screen (unit, epoch) into z (FFT part, n x n complex) and sh (subharmonic coefficients),
 * the normals in make_screen's order (blur_random_psf.c). */
static void draw(const screen_spec *sc, uint64_t seed, int64_t epoch, uint32_t unit, double *z, double sh[3][9][2],
                 double *col)
{
    rng g;
    turb__rb_rng_init(&g, seed, (RB_WIND_TAG << 32) ^ (uint64_t)epoch, unit);
    int n = sc->side;
    for (size_t i = 0; i < (size_t)n * n; ++i) {
        double a = sc->amp[i], g1 = turb__rb_gauss(&g), g2 = turb__rb_gauss(&g);
        z[2 * i] = a * g1, z[2 * i + 1] = a * g2;
    }
    turb__rb_fft2(z, n, &sc->tab, +1, col);
    for (int lev = 0; lev < 3; ++lev)
        for (int i = 0; i < 9; ++i) {
            if (i == 4) { /* (a, b) = (0, 0): none */
                sh[lev][i][0] = sh[lev][i][1] = 0;
                continue;
            }
            double amp = sc->sh[lev][i];
            sh[lev][i][0] = amp * turb__rb_gauss(&g), sh[lev][i][1] = amp * turb__rb_gauss(&g);
        }
}

/* The cached slot of (seed, epoch) for layered screen i, drawing it into the slot the frame does not need. */
static rb_slot *slot_of(turb__blur_random *r, int i, uint64_t seed, int64_t e, int64_t keep)
{
    rb_slot *s = r->slot[i];
    for (int k = 0; k < 2; ++k)
        if (s[k].valid && s[k].seed == seed && s[k].epoch == e) return &s[k];
    int k = (s[0].valid && s[0].seed == seed && s[0].epoch == keep) ? 1 : 0;
    draw(&r->scr[i], seed, e, (uint32_t)i, s[k].z, s[k].sh, r->tb[0].col);
    s[k].valid = 1, s[k].seed = seed, s[k].epoch = e;
    return &s[k];
}

void turb__rbf_frame(turb__blur_random *r, uint64_t seed, int64_t index, double u)
{
    if (!r->nl) return; /* independent patch screens: drawn per patch */
    for (int i = 0; i < r->n_screens; ++i) {
        int64_t e0;
        double w[2];
        turb__crossfade_at(r->T[i], index, u, &e0, w);
        slot_of(r, i, seed, e0, e0 + 1);
        if (w[1] != 0) slot_of(r, i, seed, e0 + 1, e0);
    }
}

/* round(d (t + u)) reduced modulo m (m a multiple of every period the reads use): exact while
 * |d t| < 2^53, and finite for any t. */
static int64_t displacement(double d, int64_t t, double u, int64_t m)
{
    double D = d * (double)t;
    if (u != 0) D += d * u;
    if (!(fabs(D) < 0x1p62)) D = fmod(D, (double)m);
    int64_t k = (int64_t)llround(D) % m;
    return k < 0 ? k + m : k;
}

/* ph += w (z[part] + subharmonics) read at sample (Y0 + y, X0 + x), 0 <= Y0, X0 < 27 n. */
static void add_layer(const turb__blur_random *r, const double *z, const double sh[3][9][2], int n, int part,
                      int64_t Y0, int64_t X0, double w, double *ph, double *wbuf)
{
    int B = r->B;
    /* wbuf (12 B): ex 4 B, R 6 B, read indices 2 B (ints in the last 2 B doubles) */
    double *ex = wbuf, *R = wbuf + 4 * B;
    int *ix = (int *)(wbuf + 10 * B);
    for (int k = 0; k < B; ++k) ix[k] = (int)((X0 + k) % n), ix[B + k] = (int)((Y0 + k) % n);
    for (int y = 0; y < B; ++y) {
        const double *row = z + 2 * (size_t)ix[B + y] * n;
        for (int x = 0; x < B; ++x) ph[y * B + x] += w * row[2 * ix[x] + part];
    }
    /* subharmonics sum_{a,b} c_ab exp(2 pi i (a X + b Y) / (n 3^p)) = sum_b ey_b(Y) R_b(X),
     * R_b(X) = sum_a c_ab ex_a(X): three row products per level instead of eight terms */
    for (int lev = 1; lev <= 3; ++lev) {
        int64_t Pn = (int64_t)n * (lev == 1 ? 3 : lev == 2 ? 9 : 27);
        /* ex: exp(2 pi i (X0 + k) / Pn) (a = 1; a = -1 is its conjugate), ey the same for Y */
        for (int k = 0; k < B; ++k) {
            double px = 2 * TURB_PI * (double)((X0 + k) % Pn) / (double)Pn,
                   py = 2 * TURB_PI * (double)((Y0 + k) % Pn) / (double)Pn;
            ex[2 * k] = cos(px), ex[2 * k + 1] = sin(px), ex[2 * B + 2 * k] = cos(py), ex[2 * B + 2 * k + 1] = sin(py);
        }
        for (int b = -1; b <= 1; ++b) {
            const double *cm = sh[lev - 1][(b + 1) * 3], *c0 = sh[lev - 1][(b + 1) * 3 + 1],
                         *cp = sh[lev - 1][(b + 1) * 3 + 2];
            double *Rb = R + 2 * B * (b + 1);
            for (int k = 0; k < B; ++k) {
                double er = ex[2 * k], ei = ex[2 * k + 1];
                /* c_+ e + c_- conj(e) + c_0 */
                Rb[2 * k] = w * (cp[0] * er - cp[1] * ei + cm[0] * er + cm[1] * ei + c0[0]);
                Rb[2 * k + 1] = w * (cp[0] * ei + cp[1] * er - cm[0] * ei + cm[1] * er + c0[1]);
            }
        }
        for (int y = 0; y < B; ++y) {
            double yr = ex[2 * B + 2 * y], yi = ex[2 * B + 2 * y + 1];
            /* ey_{-1} = conj(ey_1), ey_0 = 1 */
            const double *Rm = R, *R0 = R + 2 * B, *Rp = R + 4 * B;
            double *o = ph + (size_t)y * B;
            if (part == 0)
                for (int x = 0; x < B; ++x)
                    o[x] += R0[2 * x] + yr * (Rp[2 * x] + Rm[2 * x]) - yi * (Rp[2 * x + 1] - Rm[2 * x + 1]);
            else
                for (int x = 0; x < B; ++x)
                    o[x] += R0[2 * x + 1] + yr * (Rp[2 * x + 1] + Rm[2 * x + 1]) + yi * (Rp[2 * x] - Rm[2 * x]);
        }
    }
}

void turb__rbf_phase(turb__blur_random *r, rb_thread *t, uint64_t seed, int64_t index, double u, int pi, double *ph)
{
    if (r->keyed) {
        turb__rbk_phase(r, t, seed, index, u, pi, ph);
        return;
    }
    double *scr = t->scr, *col = t->col;
    double shb[3][9][2];
    for (int i = 0; i < r->n_screens; ++i) {
        int n = r->scr[i].side;
        int64_t e0, m = (int64_t)n * 27;
        double wt[2];
        turb__crossfade_at(r->T[i], index, u, &e0, wt);
        for (int k = 0; k < 2; ++k) {
            if (wt[k] == 0) continue;
            const double *z;
            const double(*sh)[9][2];
            if (r->nl) {
                const rb_slot *s = r->slot[i];
                const rb_slot *hit = s[0].valid && s[0].seed == seed && s[0].epoch == e0 + k ? &s[0] : &s[1];
                z = hit->z, sh = (const double(*)[9][2])hit->sh;
            } else {
                /* independent screens: unit = patch x screen */
                draw(&r->scr[i], seed, e0 + k, (uint32_t)(pi * (RB_MAX_LAYERS / 2) + i), scr, shb, col);
                z = scr, sh = (const double(*)[9][2])shb;
            }
            for (int part = 0; part < 2; ++part) {
                int j = 2 * i + part;
                if (j >= r->wl) break;
                int64_t oy = r->nl ? r->off[2 * (pi * r->nl + j)] : 0, ox = r->nl ? r->off[2 * (pi * r->nl + j) + 1] : 0;
                int64_t Y0 = ((oy - displacement(r->d[j][0], index, u, m)) % m + m) % m,
                        X0 = ((ox - displacement(r->d[j][1], index, u, m)) % m + m) % m;
                add_layer(r, z, sh, n, part, Y0, X0, wt[k] * r->scale[j], ph, t->wbuf);
            }
        }
    }
}

void turb__rbf_report(const turb__blur_random *r, char *buf, size_t n)
{
    if (!n) return;
    int64_t lo = INT64_MAX, hi = 0;
    int wrap = 0;
    for (int i = 0; i < r->n_screens; ++i) {
        int64_t T = r->T[i];
        if (T && T < lo) lo = T;
        if (T > hi) hi = T;
        wrap |= T && r->wrap_limited[i];
    }
    int moving = 0;
    for (int j = 0; j < r->wl; ++j) moving |= r->d[j][0] != 0 || r->d[j][1] != 0;
    if (r->keyed && moving)
        snprintf(buf, n, "; with wind: the screens move with the flow's %d layers, position-keyed per patch (frozen "
                 "flow without wrap)%s", r->wl, hi ? "" : ", no boiling: frozen for ever");
    else if (!hi)
        snprintf(buf, n, "; with wind: the screens move with the flow's %d layers (no motion, no boiling: one screen for ever)",
                 r->wl);
    else
        snprintf(buf, n, "; with wind: the screens move with the flow's %d layers, epochs T %lld..%lld frames (%s)", r->wl,
                 (long long)lo, (long long)hi, wrap ? "screen side" : "boiling");
    if (r->keyed && moving && hi) {
        size_t used = strlen(buf);
        snprintf(buf + used, n > used ? n - used : 0, ", epochs T %lld..%lld frames (boiling)", (long long)lo,
                 (long long)hi);
    }
}
