"""``turb devices``: the OpenCL devices."""

from __future__ import annotations

import argparse


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``turb devices`` and its options to ``subparsers``; returns its parser."""
    p = subparsers.add_parser("devices", help="list OpenCL devices")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Print one line per OpenCL device; returns the exit status."""
    from ..device import devices
    for line in devices():
        print(line)
    return 0
