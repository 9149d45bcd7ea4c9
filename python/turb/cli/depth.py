"""The depth options of ``turb render``: --depth FILE with --depth-scale (docs/depth.md)."""

from __future__ import annotations


def add_depth_args(p):
    """--depth, --depth-scale, --depth-tolerance, --depth-planes."""
    g = p.add_argument_group("depth (a range per pixel; default: every pixel at --distance)")
    g.add_argument("--depth", default=None, metavar="FILE",
                   help="depth map: the range in metres of each pixel's scene point along its ray, as an EXR "
                        "(one channel, or Z/depth/Y/R) or a 16-bit grey PNG with --depth-scale; ranges beyond "
                        "--distance take the field at the end of the turbulent path")
    g.add_argument("--depth-scale", type=float, default=None, metavar="M",
                   help="metres per stored unit of --depth (required for PNG; default 1 for EXR)")
    g.add_argument("--depth-tolerance", type=float, default=None,
                   help="largest range-interpolation error accepted (units of sigma(R) sigma(R'); default 1e-2)")
    g.add_argument("--depth-planes", type=int, default=None, help="fix the number of range planes (1..64)")


def depth_options(args, shape):
    """The Simulator keywords of the depth options (ValueError naming the option)."""
    if args.depth is None:
        for flag, v in (("--depth-scale", args.depth_scale), ("--depth-tolerance", args.depth_tolerance),
                        ("--depth-planes", args.depth_planes)):
            if v is not None:
                raise ValueError(f"{flag} needs --depth FILE")
        return {}
    from ..io.depth import read_depth
    try:
        d = read_depth(args.depth, args.depth_scale)
    except (TypeError, ValueError) as e:
        raise ValueError(f"--depth: {e}") from None
    if d.shape != tuple(shape):
        raise ValueError(f"--depth {args.depth!r}: {d.shape[1]}x{d.shape[0]} pixels, the image is "
                         f"{shape[1]}x{shape[0]}: give one range per image pixel")
    out = {"depth": d}
    if args.depth_tolerance is not None:
        out["depth_tolerance"] = args.depth_tolerance
    if args.depth_planes is not None:
        out["depth_planes"] = args.depth_planes
    return out
