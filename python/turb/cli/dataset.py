"""``turb dataset``: a training set of clean/distorted/field shards and a manifest (turb.dataset)."""

from __future__ import annotations

import argparse
import signal
import sys


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``turb dataset`` and its options to ``subparsers``; returns its parser."""
    p = subparsers.add_parser("dataset", help="training set: clean/distorted/field shards + manifest, on Dask",
                              epilog="turb dataset export DIR --layout tmt|datum|pairs -o OUT rewrites a dataset "
                                     "for TMT, DATUM or single-frame networks (turb dataset export --help)")
    p.add_argument("config", help="dataset config, .json or .toml (see docs/dataset.md)")
    p.add_argument("-o", "--output", required=True, help="output folder (an unfinished one is completed)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: one per OpenCL device; 0: no Dask, this process)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS", help="join a running Dask scheduler")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.add_argument("--worker-timeout", type=float, default=60.0, metavar="S",
                   help="stop when no Dask worker has been alive for S seconds (default 60)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Generate or complete the dataset of ``args.config`` in ``args.output``; returns the exit status."""
    from .. import dataset

    def on_term(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, on_term)
    try:
        res = dataset.generate(args.config, args.output, workers=args.workers, scheduler=args.scheduler,
                               progress=not args.quiet, worker_timeout=args.worker_timeout)
    except KeyboardInterrupt:
        print(f"\ninterrupted; complete shards are kept in {args.output}; run the same command "
              f"again to finish (complete shards are verified and skipped)", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, old)
    t = res["timing"]
    print(f"wrote {res['samples']} samples in {res['shards']} shards to {args.output} "
          f"({res['written']} written, {res['skipped']} already complete; {res['seconds']:.1f} s; "
          f"plans built {t['plans_built']})")
    return 0
