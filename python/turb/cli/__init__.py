"""The ``turb`` command line (``turb`` and ``python -m turb``).

One module per subcommand (render, video, validate, info, plot_correlation, dataset,
devices, demo), each with ``add_parser(subparsers)`` and ``run(args)``; the options
they share are in :mod:`turb.cli._common`, frozen flow's in :mod:`turb.cli.flow`,
:mod:`turb.cli.sidecar` and :mod:`turb.cli.flow_check`.
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from .. import _errors
from . import dataset, demo, devices, info, plot_correlation, render, validate, video

#: the subcommands, in the order ``turb --help`` lists them
SUBCOMMANDS = (render, video, validate, info, plot_correlation, dataset, devices, demo)


def build_parser() -> argparse.ArgumentParser:
    """The ``turb`` argument parser, one subparser per module of :data:`SUBCOMMANDS`."""
    ap = argparse.ArgumentParser(prog="turb", description=(
        "Turbulence-induced image distortion (Schwartzman et al., ICCP 2017) on OpenCL. "
        "Scenes are given in SI units, starting from a preset of the paper."))
    sub = ap.add_subparsers(dest="command", required=True)
    for m in SUBCOMMANDS:
        m.add_parser(sub)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``turb`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv[:2] == ["dataset", "export"]:  # its own parser: `turb dataset CONFIG` keeps its positional
            from . import dataset_export
            return dataset_export.main(argv[2:])
        args = build_parser().parse_args(argv)
        return args.func(args)
    except (_errors.TurbError, ValueError, TypeError, OSError) as e:
        print(f"turb: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
