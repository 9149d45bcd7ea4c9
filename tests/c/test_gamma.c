/* Tests of turb_gamma (Eq. 3, corrected reading) and turb_fresnel_number
 * (Eq. 2) through the public API only. Returns 0 on success; on failure
 * prints every failed check and returns 1.
 *
 * The reference values below were computed with mpmath 1.3 at 30 digits from
 * gamma(q) = P [3/8 + (6/17) Re X], X = zeta^(1/6) 2F1(1/6,17/6;23/6;1-zeta),
 * zeta = j pi (beta q)^2 / 2, using mpmath.hyp2f1's own analytic continuation
 * (tests/python/reference_gamma.py holds that code and a hypergeometric-free
 * derivation that agrees to 1e-15). */
#include "turb.h"
#include "check.h"

#include <math.h>
#include <stdio.h>
#include <string.h>


static const double beta = 0.5216; /* Eq. (3) */

/* P of Eq. (3), independently of the library. */
static double prefactor(void)
{
    return sqrt(3.0) / 16.0 * tgamma(1.0 / 6.0) * tgamma(8.0 / 3.0) * pow(2.0 / beta, 1.0 / 3.0);
}

static double rel(double a, double b) { return fabs(a - b) / fabs(b); }

static void expect_invalid_gamma(double q, double *out, const char *name, const char *what)
{
    turb_status st = turb_gamma(q, out);
    CHECK(st == TURB_ERR_INVALID_ARG, "turb_gamma(%s): status %d, expected %d", what, (int)st,
          (int)TURB_ERR_INVALID_ARG);
    const char *msg = turb_last_error();
    CHECK(msg && strstr(msg, name) != NULL, "turb_gamma(%s): message \"%s\" does not name \"%s\"",
          what, msg ? msg : "(null)", name);
}

static void expect_invalid_fresnel(double D, double lam, double L, double *out, const char *name)
{
    turb_status st = turb_fresnel_number(D, lam, L, out);
    CHECK(st == TURB_ERR_INVALID_ARG,
          "turb_fresnel_number(%g, %g, %g): status %d, expected %d", D, lam, L, (int)st,
          (int)TURB_ERR_INVALID_ARG);
    const char *msg = turb_last_error();
    CHECK(msg && strstr(msg, name) != NULL,
          "turb_fresnel_number(%g, %g, %g): message \"%s\" does not name \"%s\"", D, lam, L,
          msg ? msg : "(null)", name);
}

int main(void)
{
    const double P = prefactor();
    double g = 0.0, g2 = 0.0, q = 0.0;

    /* ---- bad input: exact status codes and messages naming the parameter ---- */
    expect_invalid_gamma(1.0, NULL, "gamma", "out = NULL");
    expect_invalid_gamma(-1.0, &g, "q", "q = -1");
    expect_invalid_gamma(-1e-300, &g, "q", "q = -1e-300");
    expect_invalid_gamma(NAN, &g, "q", "q = NaN");
    expect_invalid_gamma(INFINITY, &g, "q", "q = +Inf");
    expect_invalid_gamma(-INFINITY, &g, "q", "q = -Inf");
    /* the range is part of the message */
    turb_gamma(-1.0, &g);
    CHECK(strstr(turb_last_error(), ">= 0") != NULL, "message \"%s\" lacks the range \">= 0\"",
          turb_last_error());

    const double D = 0.3 / 5.6, lam = 550e-9, L = 2000.0; /* Sec. 4.3 */
    expect_invalid_fresnel(D, lam, L, NULL, "q");
    const double bad[] = {0.0, -1.0, NAN, INFINITY, -INFINITY};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
        expect_invalid_fresnel(bad[i], lam, L, &q, "aperture");
        expect_invalid_fresnel(D, bad[i], L, &q, "wavelength");
        expect_invalid_fresnel(D, lam, bad[i], &q, "distance");
    }
    turb_fresnel_number(D, -1.0, L, &q);
    CHECK(strstr(turb_last_error(), "> 0") != NULL, "message \"%s\" lacks the range \"> 0\"",
          turb_last_error());

    /* ---- Eq. (2) and the worked example of Sec. 4.3 ---- */
    CHECK(turb_fresnel_number(D, lam, L, &q) == TURB_OK, "fresnel_number failed: %s",
          turb_last_error());
    CHECK(rel(q, D / sqrt(lam * L)) < 1e-15, "q = %.17g, expected %.17g", q, D / sqrt(lam * L));
    CHECK(rel(q, 1.6152393459523051213) < 1e-14, "worked-example q = %.17g", q);
    CHECK(turb_gamma(q, &g) == TURB_OK, "gamma(worked q) failed: %s", turb_last_error());
    CHECK(rel(g, 1.0496641218133887579) < 1e-12, "worked-example gamma = %.17g", g);

    /* ---- limits ---- */
    CHECK(turb_gamma(0.0, &g) == TURB_OK, "gamma(0) failed: %s", turb_last_error());
    CHECK(isfinite(g) && rel(g, 3.0 * P / 8.0) < 1e-10, "gamma(0) = %.17g, expected 3P/8 = %.17g",
          g, 3.0 * P / 8.0);
    CHECK(turb_gamma(1e8, &g) == TURB_OK, "gamma(1e8) failed: %s", turb_last_error());
    CHECK(isfinite(g) && rel(g, 3.0 * P / 4.0) < 1e-10, "gamma(1e8) = %.17g, expected 3P/4 = %.17g",
          g, 3.0 * P / 4.0);
    CHECK(fabs(3.0 * P / 4.0 - 1.0643) < 5e-5, "3P/4 = %.17g is not 1.0643", 3.0 * P / 4.0);
    /* extremes stay finite: tiny q (zeta underflows) and huge q (q^2 overflows) */
    const double extreme[] = {1e-300, 5e-324, 1e-160, 1e154, 1e200, 1.7e308};
    for (size_t i = 0; i < sizeof extreme / sizeof extreme[0]; ++i) {
        double e = extreme[i];
        CHECK(turb_gamma(e, &g) == TURB_OK, "gamma(%g) failed: %s", e, turb_last_error());
        double lim = e < 1.0 ? 3.0 * P / 8.0 : 3.0 * P / 4.0;
        CHECK(isfinite(g) && rel(g, lim) < 1e-10, "gamma(%g) = %.17g, expected %.17g", e, g, lim);
    }

    /* ---- reference values (mpmath, 30 digits) ---- */
    static const double ref[][2] = {
        {1e-3, 0.58984636123193167243}, {1e-2, 0.65647193504008107727},
        {0.1, 0.7991915495094350883},   {1.0, 1.0256659247103909299},
        {1.5, 1.0469842109286527092},   {2.0, 1.0556188449765645957},
        {10.0, 1.0642176562045540343},  {1e3, 1.0642603581572921979},
        {1e5, 1.0642603581578018836},
    };
    for (size_t i = 0; i < sizeof ref / sizeof ref[0]; ++i) {
        CHECK(turb_gamma(ref[i][0], &g) == TURB_OK, "gamma(%g) failed", ref[i][0]);
        CHECK(rel(g, ref[i][1]) < 1e-12, "gamma(%g) = %.17g, mpmath %.17g (rel %.2e)", ref[i][0],
              g, ref[i][1], rel(g, ref[i][1]));
    }

    /* ---- continuity across the switch between the two series ----
     * aa_variance.c switches from the 1-z to the 1/z connection formula at
     * |zeta| = 1, i.e. q_s = sqrt(2/pi)/beta = 1.5297. A relative step of
     * 1e-13 in q straddles the switch whatever the rounding of y, and moves a
     * smooth gamma by < 1e-14 (|d ln gamma / d ln q| < 0.1 there). */
    const double qs = sqrt(2.0 / 3.14159265358979323846) / beta;
    for (int k = 1; k <= 3; ++k) {
        double h = pow(10.0, -14.0 + k); /* 1e-13, 1e-12, 1e-11 */
        turb_gamma(qs * (1.0 - h), &g);
        turb_gamma(qs * (1.0 + h), &g2);
        CHECK(g2 >= g, "gamma not increasing across the switch: %.17g then %.17g", g, g2);
        CHECK(rel(g2, g) < 1e-12, "jump at the series switch (h = %g): %.17g vs %.17g (rel %.2e)",
              h, g, g2, rel(g2, g));
    }
    /* the same, measured against the local slope: a third difference over
     * points spanning the switch is at rounding level only if both series agree */
    {
        double v[4], hq = 1e-5 * qs;
        for (int i = 0; i < 4; ++i) turb_gamma(qs + (i - 1.5) * hq, &v[i]);
        double d3 = v[3] - 3.0 * v[2] + 3.0 * v[1] - v[0];
        CHECK(fabs(d3) < 1e-12, "third difference across the switch %.3e", d3);
    }

    /* ---- monotonic between the limits over q in [1e-6, 1e8] ---- */
    double prev = 0.0;
    for (int i = 0; i <= 1400; ++i) {
        double qq = pow(10.0, -6.0 + i * 0.01);
        CHECK(turb_gamma(qq, &g) == TURB_OK, "gamma(%g) failed", qq);
        CHECK(g > 3.0 * P / 8.0 * (1 - 1e-15) && g < 3.0 * P / 4.0 * (1 + 1e-15),
              "gamma(%g) = %.17g outside [3P/8, 3P/4]", qq, g);
        /* allow 2 ulp of rounding where gamma has saturated at 3P/4 (q > 1e3) */
        CHECK(i == 0 || g >= prev * (1.0 - 4.5e-16), "gamma decreases at q = %g: %.17g < %.17g", qq, g, prev);
        prev = g;
    }

    if (failures) {
        printf("test_gamma: %d check(s) failed\n", failures);
        return 1;
    }
    printf("test_gamma: all checks passed\n");
    return 0;
}
