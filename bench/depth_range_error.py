"""Range planes for depth: the error of interpolating the distortion in range (docs/depth.md).

A depth renderer draws the fields alpha_p of a few range planes R_p (jointly, with their
exact cross-covariances) and gives a pixel at range R the field
alpha~(R) = sum_p c_p(R) alpha_p. The covariance of alpha~ is then known exactly from
the planes' cross-covariances (turb.depth_covariance), so its error against the true
two-range covariance is computed, not sampled:

    err(r; R, R') = sum_pq c_p(R) c_q(R') B(r; R_p, R_q) - B(r; R, R'),

in units of sigma(R) sigma(R'), the largest over ranges R, R' spanning 10x, separations
r and both components. P = 1 is one flat field at L scaled per pixel to sigma(R). Weights: "linear" in log R between the two neighbouring planes;
"lsq": least squares at zero lag (c = B_PP^-1 B_P(R)), which is exact at the planes and
never adds variance; "lsq+var": lsq rescaled to the exact variance.

Prints the scene, the planes, the weights and the error; run:
python bench/depth_range_error.py [preset] [P ...]

``--between P ... [--rule blup|blup0|linear] [--span 10]``: the renderer's rule (the library's
own weights, turb.depth_render.JointPlanes, on the planner's placement of that rule over
[L / span, L]: "blup", the predictor at the lag of 0-2 px with the least error times s^g, the
last plane inside the far end; "blup0", the zero-lag predictor on geometric planes; quadratic
in log R between a knot, the midpoint and the next knot) evaluated where the planner never
looks: over the knots and the quarter points of every interval (all pairs, the renderer's lags
0-16 px), with the physics table in place of the plan's realised coherence (they differ by
< 1e-5). Prints the error at the nodes (the planner's measure) and over all points.
"""
import itertools
import math
import sys
import time

import numpy as np

import turb


def covariance_table(p, ranges, lags):
    """B[i, j, l, c]: c = 0 par, 1 perp, for every pair of ranges and lag."""
    n = len(ranges)
    pairs = list(itertools.combinations_with_replacement(range(n), 2))
    i, j = (np.repeat([q[k] for q in pairs], len(lags)) for k in (0, 1))
    bp, bq = turb.depth_covariance(p, np.tile(lags, len(pairs)), ranges[i], ranges[j])  # one call: one normalisation
    out = np.zeros((n, n, len(lags), 2))
    for c, b in ((0, bp), (1, bq)):
        b = b.reshape(len(pairs), len(lags))
        for m, (a, d) in enumerate(pairs):
            out[a, d, :, c] = out[d, a, :, c] = b[m]
    return out


def weights(kind, planes, R, B0):
    """c (len(R), P). B0: zero-lag covariance over [planes..., R...] (one index space)."""
    P = len(planes)
    c = np.zeros((len(R), P))
    if kind == "linear":
        lp = np.log(planes)
        for i, r in enumerate(R):
            k = int(np.clip(np.searchsorted(lp, math.log(r)) - 1, 0, P - 2))
            w = (math.log(r) - lp[k]) / (lp[k + 1] - lp[k])
            c[i, k], c[i, k + 1] = 1 - w, w
        return c
    Bpp = B0[:P, :P]
    for i in range(len(R)):
        c[i] = np.linalg.solve(Bpp, B0[:P, P + i])
        if kind == "lsq+var":
            c[i] *= math.sqrt(B0[P + i, P + i] / (c[i] @ Bpp @ c[i]))
    return c


def between(p, Ps, rule="blup", span=10.0):
    """The renderer's rule's error at the nodes and between them (see the module docstring):
    the library's own weights (turb.depth_render.JointPlanes, the planner's placement of the
    rule), the planes' physics covariance in place of the realised one."""
    from turb import depth_joint as dj
    from turb import depth_render as dr
    L = p.distance
    lo, hi = L / span, L
    for P in Ps:
        t0 = time.perf_counter()
        m = dr.RangeModel(p, dr.ERROR_LAGS)
        if rule == "blup":
            rp = dr.JointPlanes(m, dr.far_plane_set(lo, hi, P), weights="blup", far=hi)
        else:
            rp = dr.JointPlanes(m, dr.plane_set(lo, hi, P), weights=rule)
        knots = rp.knots()
        R = np.concatenate([[knots[0]]] + [np.geomspace(a, b, 5)[1:] for a, b in zip(knots[:-1], knots[1:])])
        X = np.concatenate([rp.R, R])
        tp, tq = dj.physics_table(m, X)
        B = np.stack([tp, tq], -1)
        P_ = rp.R.size
        C = rp.weights_matrix(R)
        sig = np.sqrt(np.diagonal(B[:, :, 0, 0]))[P_:]
        norm = sig[:, None, None, None] * sig[None, :, None, None]
        A = np.einsum("ap,bq,pqlc->ablc", C, C, B[:P_, :P_])
        E = np.abs(A - B[P_:, P_:]) / norm
        nodes = list(range(0, len(R), 2))
        i = np.unravel_index(np.argmax(E), E.shape)
        print(f"P = {P} planes, {rule} (planes {np.round(rp.R).astype(int).tolist()} m, far end "
              f"{'predicted' if rp.far else 'a plane'}; predictor lag {rp.weight_lag:g} px, g = {rp.weight_power:.2f}): "
              f"max |err| {E[np.ix_(nodes, nodes)].max():.4f} over the knots and midpoints, {E.max():.4f} with the "
              f"quarter points (worst at R = {R[i[0]]:.0f}, R' = {R[i[1]]:.0f} m, r = {m.lags[i[2]]} px) "
              f"[{time.perf_counter() - t0:.0f} s]", flush=True)


def main():
    if "--between" in sys.argv:
        args = sys.argv[1:]
        rule, span = "blup", 10.0
        for flag in ("--rule", "--span"):
            if flag in args:
                k = args.index(flag)
                val = args[k + 1]
                del args[k:k + 2]
                rule, span = (val, span) if flag == "--rule" else (rule, float(val))
        k = args.index("--between")
        between(turb.preset(args[0] if k > 0 else "fig10"), [int(a) for a in args[k + 1:]] or [3], rule, span)
        return
    name = sys.argv[1] if len(sys.argv) > 1 else "fig10"
    p = turb.preset(name)
    L = p.distance
    lags = np.array([0.0, 1.0, 4.0, 16.0, 64.0])
    R = L * np.geomspace(0.1, 1.0, 7)[1:-1] * np.array([1.07, 0.97, 1.03, 0.95, 1.01])  # off the planes
    R = np.concatenate([[0.1 * L], R, [L]])
    print(f"scene {name}: L = {L:g} m, f theta_D = {p.f_theta_d_px:.3g} px, sigma = {p.sigma_px:.3g} px; "
          f"ranges {R.min():.0f}..{R.max():.0f} m (10x), lags {lags.tolist()} px")
    t0 = time.perf_counter()
    for P in [int(a) for a in sys.argv[2:]] or (2, 3, 4, 6):
        # P = 1: one flat field at L scaled per pixel to sigma(R) (what per-pixel scaling of a
        # flat simulation, as in DAATSim, amounts to)
        planes = np.array([L]) if P == 1 else L * np.geomspace(0.1, 1.0, P)
        allr = np.concatenate([planes, R])
        B = covariance_table(p, allr, lags)
        n = len(planes)
        sig = np.sqrt(B[np.arange(len(allr)), np.arange(len(allr)), 0, 0])
        exact = B[n:, n:] / (sig[n:, None, None, None] * sig[None, n:, None, None])
        for kind in ("lsq+var",) if P == 1 else ("linear", "lsq", "lsq+var"):
            c = weights(kind, planes, R, B[:, :, 0, 0])
            approx = np.einsum("ap,bq,pqlc->ablc", c, c, B[:n, :n]) / (
                sig[n:, None, None, None] * sig[None, n:, None, None])
            err = np.abs(approx - exact)
            var = np.max(np.abs(np.diagonal(approx[:, :, 0, 0]) - 1))
            worst = np.unravel_index(np.argmax(err), err.shape)
            print(f"P = {P} planes, {kind:8s}: max |err| = {err.max():.2e} (at R = {R[worst[0]]:.0f}, "
                  f"R' = {R[worst[1]]:.0f} m, r = {lags[worst[2]]:g} px), variance error {var:.2e}, "
                  f"mean |err| {err.mean():.1e}; over r >= 4 px: max {err[:, :, lags >= 4].max():.2e}")
    # Range modes: alpha(R) / sigma(R) ~ sum_m g_m(R) beta_m with g_m the leading eigenvectors of
    # the zero-lag correlation over a dense range grid (Karhunen-Loeve in range); beta_m are
    # jointly Gaussian fields with cross-spectra g_m^T S(k) g_n, one inverse FFT set each.
    grid = L * np.geomspace(0.1, 1.0, 16)
    B = covariance_table(p, grid, lags)
    sig = np.sqrt(B[np.arange(16), np.arange(16), 0, 0])
    C = B / (sig[:, None, None, None] * sig[None, :, None, None])
    w, V = np.linalg.eigh(C[:, :, 0, 0])
    for M in (1, 2, 3, 4):
        G = V[:, -M:]
        Pm = G @ G.T  # projection on the leading M range modes
        approx = np.einsum("ap,pqlc,qb->ablc", Pm, C, Pm)
        err = np.abs(approx - C)
        print(f"{M} range modes (Karhunen-Loeve over 16 ranges 200..2000 m): max |err| = {err.max():.2e}, "
              f"variance error {np.max(np.abs(np.diagonal(approx[:, :, 0, 0]) - 1)):.2e}, mean |err| {err.mean():.1e}, "
              f"eigenvalue share left {w[:-M].sum() / w.sum():.1e}")
    print(f"(computed in {time.perf_counter() - t0:.0f} s on the host CPU, double precision; "
          "the numbers are exact covariances, not samples)")


if __name__ == "__main__":
    main()
