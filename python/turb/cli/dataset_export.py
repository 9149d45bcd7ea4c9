"""``turb dataset export DIR --layout tmt|datum|pairs -o OUT``: a dataset in the layouts
that TMT, DATUM and single-frame networks read (turb.dataset.export)."""

from __future__ import annotations

import argparse
import signal
import sys
from typing import Sequence


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``turb dataset export`` (reached through ``turb dataset export ...``)."""
    from ..dataset.exporters import EXPORT_LAYOUTS, TRANSFERS
    p = argparse.ArgumentParser(prog="turb dataset export", description=(
        "Rewrite a dataset of turb dataset as TMT videos (OUT/{gt,turb,blur}/NAME.mp4), DATUM LMDBs "
        "(OUT/{split}_{gt,turb,tilt,blur}, keys NAME_FFFFF, OUT/{split}_info.json) or PNG pairs "
        "(OUT/{clean,distorted,...}/NAME.png); see docs/training.md."))
    p.add_argument("dataset", help="a complete dataset folder (manifest.parquet, dataset.json, shards/)")
    p.add_argument("--layout", required=True, help=f"one of {', '.join(EXPORT_LAYOUTS)}")
    p.add_argument("-o", "--output", required=True, help="the folder to create (absent or empty)")
    p.add_argument("--split", default="train", help="datum: the split name of the LMDBs and info JSON (default train)")
    p.add_argument("--transfer", default="none",
                   help=f"float -> 8-bit: {' or '.join(TRANSFERS)} (default none: round(clip(v, 0, 1) * 255), "
                        "the values as stored; srgb: IEC 61966-2-1 encoding first, for linear-light datasets)")
    p.add_argument("--crf", type=int, default=None, help="tmt: h264 quality 0..51 (default 18; 0 = lossless RGB)")
    p.add_argument("--no-blur", action="store_true",
                   help="tmt: export gt and turb only (TMT's training loader also opens blur/NAME.mp4)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    return p


def main(argv: Sequence[str]) -> int:
    """Run ``turb dataset export`` with ``argv`` (the arguments after ``export``); returns the exit status."""
    args = build_parser().parse_args(list(argv))
    from ..dataset.exporters import export

    def on_term(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, on_term)
    try:
        res = export(args.dataset, args.output, args.layout, split=args.split, transfer=args.transfer,
                     crf=args.crf, blur=not args.no_blur, progress=not args.quiet)
    except KeyboardInterrupt:
        print(f"\ninterrupted; {args.output} was not written", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, old)
    print(f"exported {res['videos']} {'pairs' if args.layout == 'pairs' else 'videos'} ({res['frames']} frames) "
          f"to {res['out']} as {args.layout} in {res['seconds']:.1f} s")
    return 0
