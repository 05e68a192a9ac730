"""``python -m benchmarks [--quick] [--out FILE]``: run the suite, print the table, write JSON."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks",
        description="Benchmark stldecomp (decomposition on Clarabel and IPOPT, simulation, CLI "
                    "start-up) and compare with the performance targets.",
    )
    parser.add_argument("--quick", action="store_true",
                        help="run only the smallest case (the paper example)")
    parser.add_argument("--out", metavar="FILE", default=None,
                        help="JSON output (default: benchmarks/results/<machine>.json)")
    parser.add_argument("--markdown", metavar="JSON", default=None,
                        help="print the Markdown tables of an existing result file and exit")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.markdown:
        import json
        from pathlib import Path

        from .suite import markdown_report

        print(markdown_report(json.loads(Path(args.markdown).read_text())), end="")
        return 0
    from .suite import run_suite

    run_suite(quick=args.quick, out=args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
