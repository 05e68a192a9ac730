"""``python -m tests.fuzz --minutes 10``: the fuzz properties of tests/fuzz with many examples.

Runs pytest on tests/fuzz with the ``fuzz-long`` hypothesis profile (500 examples per
property), one round after another with a new seed each, until the time is spent; stops at
the first failure and prints hypothesis' falsifying example. Run it from the repository
root with the package importable (``pip install -e .`` or ``PYTHONPATH=src``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.fuzz", description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="time budget (default 10)")
    parser.add_argument("--seed", type=int, default=int(time.time()), help="seed of the first round")
    args = parser.parse_args(argv)
    here = Path(__file__).resolve().parent
    env = {**os.environ, "STLDECOMP_FUZZ_PROFILE": "fuzz-long"}
    deadline = time.monotonic() + 60.0 * args.minutes
    seed, rounds = args.seed, 0
    while time.monotonic() < deadline:
        left = max(1, int(deadline - time.monotonic()))
        command = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
                   f"--hypothesis-seed={seed}", f"--timeout={left + 60}", str(here)]
        print(f"round {rounds + 1}: seed {seed}, {left} s left", flush=True)
        try:
            code = subprocess.call(command, env=env, timeout=left)
        except subprocess.TimeoutExpired:
            # Time is up within a round: pytest -x would have stopped at a failure already.
            print(f"time is up in round {rounds + 1} (no failure so far)")
            break
        if code != 0:
            print(f"fuzzing failed in round {rounds + 1} (seed {seed})")
            return 1
        rounds, seed = rounds + 1, seed + 1
    print(f"fuzzing passed: {rounds} complete round(s) in {args.minutes:g} min")
    return 0


if __name__ == "__main__":
    sys.exit(main())
