"""``turb render``: frame ``--index`` of a scene, one distorted image."""

from __future__ import annotations

import argparse
import os

from ._common import (add_camera_args, add_scene_args, camera_options, check_frames, check_out_dir,
                      load_input_channels, scene_params)
from .depth import add_depth_args, depth_options


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``turb render`` and its options to ``subparsers``; returns its parser."""
    p = subparsers.add_parser("render", help="distort one image (frame --index of the scene)")
    p.add_argument("input", help='image (EXR, PNG, TIFF, JPEG) or "chart" for the built-in test chart')
    p.add_argument("-o", "--output", required=True, help="output image (.exr, .png, .tif, .jpg)")
    p.add_argument("--index", type=int, default=0, help="frame index, 0..2**63-1 (default 0)")
    p.add_argument("--save-field", default=None, metavar="F.exr", help="also write the field (dx, dy) as EXR")
    add_scene_args(p)
    add_camera_args(p)
    add_depth_args(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Render frame ``--index`` of ``args.input`` to ``args.output``; returns the exit status."""
    from ..io.exr import write_exr
    from ..io.images import check_output_channels, write_image
    from ..simulator import Simulator
    check_frames(args.index)
    camera = camera_options(args)
    for flag, path in (("-o", args.output), ("--save-field", args.save_field)):
        if path is not None and os.path.isdir(path):
            raise ValueError(f"{flag} {path!r} is a folder: give the path of a file")
    if args.save_field is not None:
        if not args.save_field.lower().endswith(".exr"):
            raise ValueError(f"--save-field {args.save_field!r}: must be an .exr path")
        if os.path.realpath(args.save_field) == os.path.realpath(args.output):
            raise ValueError(f"--save-field {args.save_field!r}: the same file as -o; give the field its own path")
    img, names = load_input_channels(args.input)
    check_output_channels(args.output, names)
    p = scene_params(args)
    camera.update(depth_options(args, img.shape[:2]))
    d = os.path.dirname(os.path.abspath(args.output))
    check_out_dir(d)
    if args.save_field is not None:
        check_out_dir(os.path.dirname(os.path.abspath(args.save_field)))
    sim = Simulator(p, img.shape[:2], method=args.method, seed=args.seed, device=args.device,
                    tolerance=args.tolerance, blur=args.blur, geometry=args.geometry, **camera)
    out = sim.render(img, args.index, method=args.warp)
    # the field first: when its write fails the image is not written at all (each
    # write is atomic, so neither file is ever left half-done)
    if args.save_field is not None:
        write_exr(args.save_field, sim.field(args.index), channels=("dx", "dy"))
    write_image(args.output, out, channels=names if out.shape[2:] == (len(names),) else None)
    print(f"wrote {args.output} ({img.shape[1]}x{img.shape[0]}, sigma = {sim.sigma_px:.3f} px, "
          f"covariance error {sim.covariance_error:.3g}, blur {sim.blur}"
          + (f", {len(sim.planes)} range planes, range error {sim.depth_interpolation_error:.3g})"
             if "depth" in camera else ")"))
    return 0

