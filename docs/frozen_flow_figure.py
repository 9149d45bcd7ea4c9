"""The README's frozen-flow figure: docs/frozen_flow_correlation.png.

The fig10 scene at 128x128 with 4 layers and a crosswind of 0.15 m/s along x at 30 fps
(the layers then move 0.8 to 4 px per frame): the space-time correlation of the
simulator's fields, its theory (sim.space_time_correlation), the exact realised one and
a Monte Carlo over rendered fields (independent seeds and random start frames for
each sample and frame lag, pixel means; error bars one standard error). Prints the figures the plot shows.

    python docs/frozen_flow_figure.py [--samples N] [-o PNG]
"""

import argparse
import os
import time

import numpy as np

import turb
from turb.cli.flow import layer_lines
from turb.cli.flow_check import agreement, agreement_line, default_tracks, flow_monte_carlo, plot_flow

HERE = os.path.dirname(os.path.abspath(__file__))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=256)
    ap.add_argument("-o", "--output", default=os.path.join(HERE, "frozen_flow_correlation.png"))
    a = ap.parse_args()
    p = turb.preset("fig10")
    t0 = time.perf_counter()
    sim = turb.Simulator(p, (128, 128), seed=0, wind=(0.15, 0.0), frame_rate=30.0, layers=4, geometry="paper")
    print(f"fig10 128x128, sigma = {sim.sigma_px:.3f} px, f theta_D = {p.f_theta_d_px:.3f} px; "
          f"device {sim.context.device_name}")
    for line in layer_lines(sim.layers):
        print(line)
    dts = [0, 1, 2, 3, 4, 5, 6, 8, 10, 12, 16, 20, 24]
    res = flow_monte_carlo(sim, dts, default_tracks(sim), samples=a.samples, seed0=1)
    agr = agreement(res)
    print(f"temporal error (max |realised - theory| on sim's lag set) {sim.temporal_error:.3g}; "
          f"spatial covariance error {sim.covariance_error:.3g}")
    for k, r in res.items():
        d = np.abs(r["realised"] - r["theory"]).max()
        print(f"{k}: max |realised - theory| over the plotted dt {d:.2g}")
    same = res["same pixel"]
    for dt in (1, 4, 12):
        j = dts.index(dt)
        print(f"  B(0, {dt:2d}): xx theory {same['theory'][j, 0]:.4f} realised {same['realised'][j, 0]:.4f} "
              f"MC {same['mc'][j, 0]:.4f} ± {same['se'][j, 0]:.4f}; yy theory {same['theory'][j, 1]:.4f} "
              f"realised {same['realised'][j, 1]:.4f} MC {same['mc'][j, 1]:.4f} ± {same['se'][j, 1]:.4f}")
    print(agreement_line(agr, a.samples))
    plot_flow(res, sim, a.output, title=(f"Frozen flow, fig10, 128x128, 4 layers, wind 0.15 m/s along x at 30 fps "
                                         f"(temporal error {sim.temporal_error:.1g}; MC {a.samples} samples per dt, "
                                         f"max |z| {agr['max_abs_z']:.1f})"))
    print(f"wrote {a.output} in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
