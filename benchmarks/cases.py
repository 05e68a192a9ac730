"""The benchmark cases: which scenario, which measurement, how many repeats, which backends.

Every case is measured in its own fresh Python process per backend (see :mod:`.worker`), so
that its peak memory is its own and the backends do not share caches.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

__all__ = [
    "BENCH_SEED",
    "CASE_TIMEOUT",
    "IPOPT_MAX_SUBTASKS",
    "IPOPT_SINGLE_RUN_AGENTS",
    "IPOPT_TIMEOUT",
    "PAPER_EXAMPLE",
    "Case",
    "full_cases",
    "quick_cases",
]

#: The paper's 8-agent example shipped with the project.
PAPER_EXAMPLE: Path = Path(__file__).resolve().parent.parent / "examples" / "paper_8_agents.yaml"
#: Seed of every generated scenario of the suite.
BENCH_SEED: int = 0
#: IPOPT (through CasADi) runs only on cases with at most this many sub-tasks. With the
#: witness constraints it needs about 35 s for the 100-agent cases (~240 sub-tasks, most of it
#: building the CasADi graph) on the reference machine, and grows faster than linearly, so
#: the 1,000-agent cases alone would take several minutes per run and break the suite's
#: 15-minute budget.
IPOPT_MAX_SUBTASKS: int = 300
#: IPOPT on generated cases with at least this many agents gets one measured run, after a
#: warm-up on the paper example, instead of the case's warm-up and repeats.
IPOPT_SINGLE_RUN_AGENTS: int = 100
#: Rounds of the paper example's runs (:attr:`Case.rounds`) and the pause between rounds. The
#: 21 runs of one round take about 0.1 s; on the shared host the median of each second moved
#: from 4 ms to 8 ms for 1-2 s at a time, several times a minute, while other work ran
#: (docs/performance.md, "Issue 15, sixth pass"). Seven rounds a second apart span 7 s, so
#: that such a second decides at most a minority of the rounds; a slow spell of minutes
#: still shows in full.
PAPER_ROUNDS: int = 7
ROUND_PAUSE_S: float = 1.0
#: Wall-clock limit of one IPOPT measurement (warm-up and repeats); beyond it the case is
#: reported as timed out, not as a number.
IPOPT_TIMEOUT: float = 240.0
#: Wall-clock limit of any other single measurement process.
CASE_TIMEOUT: float = 420.0


@dataclass(frozen=True)
class Case:
    """One benchmark case.

    ``kind`` is ``"decompose"`` (build, solve, verify of :func:`stldecomp.decompose`),
    ``"simulate"`` (closed loop of :func:`stldecomp.simulate` on the decomposed scenario) or
    ``"cli"`` (a whole ``stldecomp`` process, ``argv`` after the program name) or
    ``"file"`` (the command-line path of a generated scenario: ``stldecomp generate`` writes
    it, ``stldecomp decompose`` and ``stldecomp verify`` run on the files, each a whole
    process with its own peak memory, next to the in-process ``decompose`` of the same
    scenario in the same run) or ``"verify"`` (the same path without the in-process call:
    what it measures is ``stldecomp verify``) or ``"throughput"`` (``python -m
    benchmarks.throughput``: both controllers' agent-steps/s and solved QPs/s, ``repeats``
    runs each).
    ``agents`` is None for the paper example. ``warmup`` runs of the case itself are made
    and discarded before ``repeats`` measured runs; when ``warmup`` is 0 the process is warmed
    up on the paper example instead (for cases too large to run twice in the time budget).
    A decomposition case with ``rounds`` > 1 makes its ``repeats`` runs that many times,
    :data:`ROUND_PAUSE_S` apart, and reports the median of the rounds' medians (every
    round's median is kept): the cases of a few milliseconds, whose runs would otherwise all
    fall into one second of the shared host.
    """

    name: str
    kind: str
    agents: int | None = None
    dim: int = 2
    cycles: bool = False
    conflicts: str = "witness"
    backends: tuple[str, ...] = ("clarabel", "ipopt")
    repeats: int = 5
    warmup: int = 1
    argv: tuple[str, ...] = ()
    t_end: float | None = None
    dt: float | None = None
    tags: tuple[str, ...] = field(default=())
    rounds: int = 1

    def runs(self, backend: str) -> tuple[int, int]:
        """(warm-up runs, measured runs) of this case on ``backend``.

        IPOPT on generated cases of IPOPT_SINGLE_RUN_AGENTS agents or more gets one measured
        run (warmed up on the paper example): one run takes about as long as the whole rest
        of the case.
        """
        if backend == "ipopt" and self.agents is not None and self.agents >= IPOPT_SINGLE_RUN_AGENTS:
            return 0, 1
        return self.warmup, self.repeats

    @property
    def is_generated(self) -> bool:
        return self.agents is not None

    def to_dict(self) -> dict[str, object]:
        return {"name": self.name, "kind": self.kind, "agents": self.agents, "dim": self.dim,
                "cycles": self.cycles, "conflicts": self.conflicts, "backends": list(self.backends),
                "repeats": self.repeats, "warmup": self.warmup, "argv": list(self.argv),
                "t_end": self.t_end, "dt": self.dt, "tags": list(self.tags), "rounds": self.rounds}

    @staticmethod
    def from_dict(data: dict[str, object]) -> Case:
        """The case written by :meth:`to_dict`."""
        values = dict(data)
        for key in ("backends", "argv", "tags"):
            values[key] = tuple(values.get(key, ()))  # type: ignore[arg-type]
        return Case(**values)  # type: ignore[arg-type]


def _generated(agents: int, dim: int, repeats: int, warmup: int) -> Case:
    return Case(f"generated-{agents}-{dim}d", "decompose", agents=agents, dim=dim,
                repeats=repeats, warmup=warmup, tags=("scaling",))


def quick_cases() -> tuple[Case, ...]:
    """The smallest case only: the paper example on both backends (the smoke test runs it)."""
    return (Case("paper", "decompose", repeats=5, warmup=1),)


def full_cases() -> tuple[Case, ...]:
    """Every case of the suite, in the order they are run and printed."""
    cases: list[Case] = [
        Case("paper", "decompose", repeats=21, warmup=3, rounds=PAPER_ROUNDS),
        Case("paper-lemmas", "decompose", conflicts="lemmas", repeats=21, warmup=3),
        Case("paper-none", "decompose", conflicts="none", repeats=21, warmup=3),
    ]
    for dim in (2, 3):
        cases += [
            _generated(10, dim, repeats=11, warmup=2),
            _generated(100, dim, repeats=7, warmup=1),
            _generated(1000, dim, repeats=3, warmup=1),
            _generated(10000, dim, repeats=1, warmup=0),
        ]
    cases.append(Case("generated-100-2d-cycles", "decompose", agents=100, dim=2, cycles=True,
                      repeats=5, warmup=1))
    cases += [
        Case("simulate-paper", "simulate", backends=("clarabel",), repeats=1, warmup=0),
        Case("simulate-generated-100-2d", "simulate", agents=100, dim=2, backends=("clarabel",),
             repeats=1, warmup=0),
        Case("simulate-generated-1000-2d", "simulate", agents=1000, dim=2, backends=("clarabel",),
             repeats=1, warmup=0),
        Case("file-1000-2d", "file", agents=1000, dim=2, backends=("clarabel",), repeats=1,
             warmup=0),
        Case("file-10000-2d", "file", agents=10000, dim=2, backends=("clarabel",), repeats=1,
             warmup=0),
        Case("verify-10000-3d", "verify", agents=10000, dim=3, backends=(), repeats=1, warmup=0),
        Case("throughput-1000-2d", "throughput", agents=1000, dim=2, backends=(), repeats=1,
             warmup=0),
        Case("cli-help", "cli", backends=(), argv=("--help",), repeats=5, warmup=1),
        Case("cli-check-paper", "cli", backends=(), argv=("check", str(PAPER_EXAMPLE)),
             repeats=5, warmup=1),
    ]
    return tuple(cases)
