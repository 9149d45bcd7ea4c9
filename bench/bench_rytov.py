"""Near-object Rytov filter (docs/geometry.md): cost of the model and of a plan, the
alias rings and the measured covariance error, against the geometric form in the same
run. Prints the device, each figure and the ratio to the geometric baseline.

    python bench/bench_rytov.py [size]    (default 256 px square frames)
"""
import sys
import time

import numpy as np
import turb

size = int(sys.argv[1]) if len(sys.argv) > 1 else 256
for name in ("fig10", "fig11", "fig12"):
    p = turb.preset(name)
    eta_max = 1.5 * size / p.f_theta_d_px
    row = {}
    for near in ("geometric", "rytov"):
        q = p.fresnel_number if near == "rytov" else None
        t = time.perf_counter()
        tab = turb.correlation_table(p.rho, eta_max, 1e-6, geometry="spherical", near_object=near, fresnel_number=q)
        t_tab = time.perf_counter() - t
        t = time.perf_counter()
        sim = turb.Simulator(p, (size, size), geometry="spherical", near_object=near, blur="none")
        t_plan = time.perf_counter() - t
        t = time.perf_counter()
        sim.field(0)
        t_frame = time.perf_counter() - t
        row[near] = (t_tab, tab.n_nodes, tab.max_error, t_plan, sim.info["alias_rings"], sim.covariance_error, t_frame)
        dev = sim.context.device_name if hasattr(sim.context, "device_name") else "?"
        sim.close()
    g, r = row["geometric"], row["rytov"]
    print(f"{name} (q = {p.fresnel_number:.3f}, {size}x{size}, device {dev}):")
    for near, v in row.items():
        print(f"  {near:9s}: table {v[0]:.2f} s ({v[1]} nodes, max error {v[2]:.1e}); plan {v[3]:.2f} s; "
              f"alias rings {v[4]}; covariance error {v[5]:.2e}; first field {v[6]:.3f} s")
    print(f"  rytov / geometric: table time {r[0] / g[0]:.2f}x, plan time {r[3] / g[3]:.2f}x, "
          f"rings {r[4]} vs {g[4]}")
