"""Largest differences between the spherical (derived) and paper geometries of b_par, b_perp.

python tests/reference/geometry_table.py   -> the markdown table of docs/geometry.md.
For rho = 4, 10, 30, 100: over eta in [0, 1000]; for the presets: over the lags of a
1024-pixel image (eta <= 1024 sqrt(2) / f theta_D)."""
import numpy as np

import turb


def row(name, rho, eta_max):
    eta = np.concatenate([np.linspace(0, 10, 2001)[1:], np.geomspace(10, eta_max, 800)])
    eta = eta[eta <= eta_max]
    sp, sq = turb.correlation(eta, rho, geometry="paper")
    pp, pq = turb.correlation(eta, rho, geometry="paper")
    dp, dq = np.abs(sp - pp), np.abs(sq - pq)
    ip, iq = int(np.argmax(dp)), int(np.argmax(dq))
    tp = turb.correlation_table(rho, 10.0, geometry="paper").c_inf
    tq = turb.correlation_table(rho, 10.0, geometry="paper").c_inf
    return (f"| {name} | {rho:g} | {eta_max:.0f} | {dp[ip]:.3f} at η = {eta[ip]:.2g} | "
            f"{dq[iq]:.3f} at η = {eta[iq]:.2g} | {sp[np.searchsorted(eta, 1.0)]:.3f} / "
            f"{pp[np.searchsorted(eta, 1.0)]:.3f} | {tp:.3f} / {tq:.3f} |")


print("| case | ρ | η range | max \\|Δb∥\\| | max \\|Δb⊥\\| | b∥(1) spherical / paper | c (b⊥ → c/η) spherical / paper |")
print("|---|---|---|---|---|---|---|")
for rho in (4.0, 10.0, 30.0, 100.0):
    print(row(f"ρ = {rho:g}", rho, 1000.0))
for name in ("fig10", "fig11", "fig12"):
    p = turb.preset(name)
    print(row(name, p.rho, 1024 * np.sqrt(2) / p.f_theta_d_px))
