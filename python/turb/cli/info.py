"""``turb info``: the physics of a scene (q, gamma, sigma, theta_D, rho, r0, theta0, blur)."""

from __future__ import annotations

import argparse
import json

from ._common import add_flow_args, add_scene_args, flow_options, scene_params


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``turb info`` and its options to ``subparsers``; returns its parser."""
    p = subparsers.add_parser("info", help="print the physics of a scene "
                                           "(q, gamma, sigma, theta_D, rho, r0, theta0, blur)")
    add_scene_args(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    add_flow_args(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Print the physics of the scene (``--json``: as JSON); returns the exit status."""
    flow = flow_options(args)
    p = scene_params(args)
    rows = [
        ("Fresnel number q (Eq. 2)", p.fresnel_number, ""),
        ("gamma(q) (Eq. 3, corrected)", p.gamma, ""),
        ("sigma_AA (Eq. 1)", p.sigma_aa, "rad"),
        ("sigma (pixels)", p.sigma_px, "px"),
        ("theta_D = D/L (Eq. 9)", p.theta_d, "rad"),
        ("f theta_D", p.f_theta_d_px, "px"),
        ("rho = L0/D (Eq. 11)", p.rho, ""),
        ("aperture D", p.aperture_m, "m"),
        ("outer scale L0", p.outer_scale_m, "m"),
    ]
    from .. import _turb
    from ..simulator import BLURS
    blur = getattr(args, "blur", "auto")
    d = dict(p._inputs)
    d["cn2_profile"] = None if p.cn2_profile is None else p.cn2_profile.tolist()
    bc = _turb.blur_choice(d, float(getattr(args, "tolerance", 1e-3)), BLURS[blur])
    choice = {v: k for k, v in BLURS.items()}[bc["blur"]]
    dev = bc["max_deviation"]
    if args.json:
        d = p.as_dict()
        d.update(p._optics)
        d["blur"] = choice
        d["blur_max_deviation"] = dev
        if flow is not None:
            from ..layers import layers
            d["flow"] = {"wind": flow["wind"].tolist(), "fps": flow["fps"], "boiling": flow["boiling"],
                         "layers": layers(p, flow["layers"] or 4, flow["wind"], flow["fps"],
                                   geometry=args.geometry)}
        print(json.dumps(d, indent=2))
        return 0
    rows += [
        ("r0 (spherical wave)", p.r0, "m"),
        ("D/r0", p.d_over_r0, ""),
        ("lambda/r0", p.lambda_over_r0_px, "px"),
        ("theta0 (isoplanatic angle)", p.isoplanatic_angle, "rad"),
        ("theta0", p.isoplanatic_angle_px, "px"),
        ("Fried Z-tilt sigma (alpha=1)", p.sigma_fried_px, "px"),
        ("diffraction cut-off", p.cutoff, "cycles/px"),
        ("max |1 - short-exposure MTF|", dev, ""),
    ]
    print(f"scene: {p!r}")
    for name, value, unit in rows:
        print(f"  {name:<30} {value:.6g} {unit}")
    print(f"  {'blur (--blur ' + blur + ')':<30} {choice}")
    if flow is not None:
        from ..layers import layers
        from .flow import layer_lines
        rows = layers(p, flow["layers"] or 4, flow["wind"], flow["fps"],
                                   geometry=args.geometry)
        print(f"  frozen flow at {flow['fps']:g} fps, boiling {flow['boiling']:g} 1/s "
              f"(screen lives: see the Simulator's layers):")
        for line in layer_lines(rows):
            print("  " + line)
    return 0
