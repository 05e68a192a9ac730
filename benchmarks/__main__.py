"""``python -m benchmarks [--quick | --cases NAME,...] [--out FILE]``: run the suite (or some of
its cases), print the table, write JSON."""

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
    parser.add_argument("--cases", metavar="NAME,...", default=None,
                        help="run only these cases of the full suite (by name, e.g. "
                             "paper,file-1000-2d,cli-check-paper); needs --out, so that the "
                             "reference results file is not replaced by a part of the suite")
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

    cases = None
    if args.cases is not None:
        from .cases import full_cases

        known = {case.name: case for case in full_cases()}
        names = [name.strip() for name in args.cases.split(",") if name.strip()]
        unknown = [name for name in names if name not in known]
        if unknown or not names:
            print(f"error: unknown case(s) {', '.join(unknown) or '(none given)'}; the cases are: "
                  f"{', '.join(known)}", file=sys.stderr)
            return 2
        if args.out is None:
            print("error: --cases needs --out FILE (a part of the suite does not replace the "
                  "reference results)", file=sys.stderr)
            return 2
        cases = [known[name] for name in names]
    run_suite(quick=args.quick, out=args.out, cases=cases)
    return 0


if __name__ == "__main__":
    sys.exit(main())
