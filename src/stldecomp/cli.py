"""The command line: a thin layer over the Python API.

Every subcommand is a :class:`Command` in :data:`COMMANDS`: a name, a one-line help, a function
that adds its arguments and a function that runs it and returns the exit code. A command calls
the public API and prints; it imports heavy modules (solvers, plotting) inside ``run`` so that
``stldecomp --help`` stays fast.

Every :class:`~stldecomp.errors.StldecompError` becomes one line ``error: <message>`` on
stderr and its exit code (2 for invalid input, 1 for a valid scenario the command cannot
handle); usage errors exit with 2. :func:`main` is the one error boundary: any other exception
(a bug) is reported the same way, as one line, with exit code ``INTERNAL_ERROR_EXIT``, and
never as a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, NoReturn

from . import __version__
from .errors import ScenarioError, StldecompError

__all__ = ["COMMANDS", "INTERNAL_ERROR_EXIT", "Command", "main"]

#: Exit code of an unexpected internal failure (a bug, not a property of the input).
INTERNAL_ERROR_EXIT: int = 3


@dataclass(frozen=True)
class Command:
    """One subcommand: ``configure`` adds its arguments, ``run`` does the work."""

    name: str
    help: str
    configure: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


def _cycle_length(text: str) -> int:
    """argparse type of ``--max-cycle-length``: an integer >= 3 (a triangle is the shortest cycle)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 3, got {text!r}") from None
    if value < 3:
        raise argparse.ArgumentTypeError(f"expected an integer >= 3 (a triangle), got {value}")
    return value


# ------------------------------------------------------------------ agent models
#: ``--dynamics``: the model names of ``stldecomp.control.dynamics.MODELS``.
DYNAMICS_CHOICES: tuple[str, ...] = ("single-integrator", "double-integrator", "unicycle")


def _add_dynamics(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dynamics", choices=DYNAMICS_CHOICES, default=None,
                        help="the agents' model, replacing the file's global 'dynamics' "
                             "(docs/dynamics.md)")


def _load(args: argparse.Namespace) -> Any:
    """The scenario file, with ``--dynamics`` (if given) as its global model."""
    from .scenario import DynamicsSpec, load_scenario

    scenario = load_scenario(args.scenario)
    if getattr(args, "dynamics", None) is not None:
        try:
            scenario = scenario.with_dynamics(DynamicsSpec(args.dynamics))
        except ScenarioError as exc:
            # The global model is the option's, not the file's 'dynamics'.
            where = f"--dynamics {args.dynamics}" if exc.where == "dynamics" else exc.where
            raise ScenarioError(exc.message, where, args.scenario) from None
    return scenario


def _keep_inputs() -> None:
    """The loaded inputs live until the command ends: move them out of the garbage
    collector's sight (``gc.freeze``), so that its passes during the work do not scan
    millions of objects that cannot be garbage (``verify`` at 10,000 agents:
    docs/performance.md). The command owns the process; the library never does this."""
    import gc

    gc.freeze()


# --------------------------------------------------------------------------- check
def _configure_check(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO", help="scenario file (YAML)")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    _add_dynamics(parser)


def _run_check(args: argparse.Namespace) -> int:
    from .check import check

    scenario = _load(args)
    with _naming_input(args.scenario):  # e.g. a model that cannot move (found when planning)
        report = check(scenario)
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
    else:
        print(report.format())
    return report.exit_code


# ----------------------------------------------------------------------- decompose
def _configure_decompose(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO", help="scenario file (YAML)")
    parser.add_argument("-o", "--output", metavar="OUT.yaml", required=True,
                        help="where to write the decomposed scenario ψ̄")
    from .decomposition.backends import DEFAULT_BACKEND, backend_names

    parser.add_argument("--backend", choices=backend_names(), default=DEFAULT_BACKEND,
                        help=f"solver stack for eq. 12 (default: {DEFAULT_BACKEND})")
    parser.add_argument("--conflicts", choices=("witness", "lemmas", "none"), default="witness",
                        help="conflict prevention: witness positions (default), the paper's "
                             "Lemmas 2-5, or none (sound but possibly conflicting)")
    parser.add_argument("--max-cycle-length", type=_cycle_length, default=None, metavar="L",
                        help="longest cycle examined by the conflict checks")
    parser.add_argument("--method", choices=("auto", "two-stage", "coupled"), default="auto",
                        help="how the witness program is solved: two-stage (lower bound, "
                             "restricted program, coupled only as a fall-back), coupled, or "
                             "auto (two-stage for large programs; default)")
    parser.add_argument("--plan", choices=("witness", "deepest", "none"), default="witness",
                        help="the plan saved with ψ̄ for the witness controller: the program's "
                             "witness (default), the deepest plan (one more program), or none")
    parser.add_argument("--quiet", action="store_true", help="print only the summary line")
    parser.add_argument("--force", action="store_true",
                        help="allow OUT.yaml to be the input file (it is replaced)")


@contextlib.contextmanager
def _naming_input(path: str) -> Iterator[None]:
    """A ScenarioError found after loading (e.g. a disconnected G_c) names the input file."""
    from .errors import ScenarioError

    try:
        yield
    except ScenarioError as exc:
        if exc.file:
            raise
        raise exc.in_file(path) from None


def _run_decompose(args: argparse.Namespace) -> int:
    from .decomposition import decompose
    from .files import check_outputs
    from .scenario import load_scenario

    check_outputs([args.output], [args.scenario], force=args.force)
    scenario = load_scenario(args.scenario)
    _keep_inputs()
    with _naming_input(args.scenario):
        result = decompose(scenario, backend=args.backend, conflicts=args.conflicts,
                           max_cycle_length=args.max_cycle_length, method=args.method, plan=args.plan)
    if not args.quiet:
        print(result.table() if result.subtasks else "nothing to decompose: every task is on "
              "a communication edge or one agent")
        print()
        print(result.verdict.format())
    print(result.summary())
    result.save(args.output)
    print(f"wrote {args.output}")
    return 0


# -------------------------------------------------------------------------- verify
def _configure_verify(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("original", metavar="ORIGINAL", help="the original scenario ψ")
    parser.add_argument("decomposed", metavar="DECOMPOSED", help="the decomposed scenario ψ̄")
    parser.add_argument("--no-conflicts", action="store_true",
                        help="check soundness (ψ̄ ⇒ ψ) only, not freedom from conflicts")
    parser.add_argument("--max-cycle-length", type=_cycle_length, default=None, metavar="L",
                        help="longest cycle examined by the conflict checks")
    parser.add_argument("--json", action="store_true", help="print the verdict as JSON")


def _run_verify(args: argparse.Namespace) -> int:
    from .scenario import load_scenario
    from .verification import verify

    original, decomposed = load_scenario(args.original), load_scenario(args.decomposed)
    _keep_inputs()
    with _naming_input(args.decomposed):  # the plans made are ψ̄'s
        verdict = verify(original, decomposed,
                         conflicts=not args.no_conflicts, max_cycle_length=args.max_cycle_length)
    print(json.dumps(verdict.to_dict(), indent=2) if args.json else verdict.format())
    return verdict.exit_code


# ------------------------------------------------------------------------ simulate
def _configure_simulate(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO", help="scenario file (YAML)")
    parser.add_argument("--out", metavar="DIR", required=True,
                        help="directory for trajectory.csv, metrics.json and the figures")
    parser.add_argument("--t-end", type=float, default=None, metavar="T",
                        help="end of the simulated span (default: the scenario's horizon)")
    parser.add_argument("--dt", type=float, default=None, metavar="DT",
                        help="integration step in seconds (default: 0.05)")
    parser.add_argument("--animate", action="store_true", help="also write animation.gif")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_dynamics(parser)
    parser.add_argument("--controller", choices=("witness", "nominal", "paper"), default="witness",
                        help="witness: track the plan, guarded by plan tubes (default); nominal: "
                             "formation-gradient input with ramp barriers; paper: min ||u||^2 "
                             "with the same barriers")


def _run_simulate(args: argparse.Namespace) -> int:
    from .files import prepare_run_directory
    from .simulation import DEFAULT_DT, simulate

    prepare_run_directory(args.out, ())  # refuse a directory it may not write, before the work
    scenario = _load(args)
    dt = DEFAULT_DT if args.dt is None else args.dt
    if args.t_end is None and scenario.horizon <= 0:
        print(f"error: {args.scenario}: tasks: no task, so the horizon of ψ is 0: pass --t-end",
              file=sys.stderr)
        return 2
    try:
        with _naming_input(args.scenario):
            result = simulate(scenario, t_end=args.t_end, dt=dt, quiet=args.quiet,
                              controller=args.controller)
    except ValueError as exc:
        if isinstance(exc, StldecompError):
            raise
        print(f"error: {args.scenario}: {exc}", file=sys.stderr)
        return 2
    if result.decomposition is not None:
        print(f"decomposed: {result.decomposition.summary()}")
    print(result.summary())
    result.save(args.out, animate=args.animate)
    print(f"wrote {args.out}")
    return 0 if result.metrics.satisfied and result.metrics.communication_ok else 1


# ------------------------------------------------------------------------ generate
def _configure_generate(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--agents", type=int, required=True, metavar="N", help="number of agents")
    parser.add_argument("--dim", type=int, default=2, choices=(2, 3), help="state dimension (default 2)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--tasks", type=int, default=None, metavar="M",
                        help="number of tasks (default: 2 per agent)")
    parser.add_argument("--cycles", action="store_true",
                        help="add task cycles and shared edges that exercise the conflict constraints")
    parser.add_argument("--feasible", action="store_true",
                        help="agents start anywhere, max_speed 10, and every interval begins after "
                             "the agents can reach a hidden formation at half that speed")
    parser.add_argument("-o", "--out", required=True, metavar="FILE", help="scenario file to write (YAML)")


def _run_generate(args: argparse.Namespace) -> int:
    from .files import check_outputs
    from .generate import generate_scenario

    check_outputs([args.out], [])
    for name in ("agents", "dim", "seed", "tasks"):
        value = getattr(args, name)
        if value is not None and not isinstance(value, int):  # argparse gives [] for "--agents=--"
            print(f"error: --{name}: expected an integer", file=sys.stderr)
            return 2
    try:
        scenario = generate_scenario(args.agents, dim=args.dim, seed=args.seed, tasks=args.tasks,
                                     cycles=args.cycles, feasible=args.feasible)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    scenario.save(args.out)
    print(f"wrote {args.out}: {len(scenario.agents)} agents, {len(scenario.communication)} "
          f"communication edges, {len(scenario.tasks)} tasks "
          f"({len(scenario.tasks_to_decompose())} to decompose)")
    return 0


# --------------------------------------------------------------------------- bench
def _configure_bench(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true", help="run only the smallest case (the paper example)")
    parser.add_argument("--out", metavar="FILE", default=None,
                        help="JSON output (default: benchmarks/results/<machine>.json)")


def _run_bench(args: argparse.Namespace) -> int:
    # The suite lives in the source checkout's benchmarks/ (python -m benchmarks), not in the
    # installed package: run it there as its own process, with this interpreter.
    import subprocess
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    if not (root / "benchmarks" / "suite.py").is_file():
        print("error: stldecomp bench runs from a source checkout (benchmarks/ not found)",
              file=sys.stderr)
        return 2
    command = [sys.executable, "-m", "benchmarks", *(["--quick"] if args.quick else []),
               *(["--out", str(Path(args.out).resolve())] if args.out else [])]
    return subprocess.run(command, cwd=root, check=False).returncode


# -------------------------------------------------------------------------- export
def _configure_export(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="DEC.yaml",
                        help="a (decomposed) scenario file; its tasks are exported")
    parser.add_argument("--format", choices=("rtamt", "text"), default="rtamt",
                        help="rtamt specifications (default) or stldecomp's STL text")
    parser.add_argument("-o", "--out", metavar="DIR", required=True,
                        help="directory for one file per agent and index.json")


def _run_export(args: argparse.Namespace) -> int:
    from .export import export, write_export
    from .monitor import load_monitored_file

    scenario, formulas = load_monitored_file(args.scenario)
    bundle = export(formulas, scenario.agent_ids, scenario.dim, args.format, scenario.name)
    written = write_export(bundle, args.out)
    agents = len(written) - 1
    print(f"wrote {args.out}: {agents} agent file{'s' * (agents != 1)} ({args.format}) "
          f"for {len(formulas)} tasks, and index.json")
    return 0


# ------------------------------------------------------------------------- monitor
def _configure_monitor(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("spec", metavar="SPEC_OR_SCENARIO",
                        help="an STL formula (quoted), a text file of formulas, or a scenario file")
    parser.add_argument("trajectory", metavar="TRAJ.csv",
                        help="a trajectory.csv as stldecomp simulate writes it")
    parser.add_argument("--json", action="store_true",
                        help='print {"rho": ..., "tasks": {id: value}} as JSON')
    parser.add_argument("--series", action="store_true",
                        help="also the robustness of every task at every sample")


def _run_monitor(args: argparse.Namespace) -> int:
    from .monitor import load_formulas, monitor
    from .simulation import read_trajectory_csv

    trajectory = read_trajectory_csv(args.trajectory)
    formulas = load_formulas(args.spec, trajectory.dim)
    with _naming_input(args.trajectory):  # a formula's agent the trajectory lacks, and the like
        report = monitor(formulas, trajectory, series=args.series)
    print(json.dumps(report.to_dict(), indent=2) if args.json else report.format())
    return report.exit_code


#: The subcommands, in the order ``--help`` lists them.
COMMANDS: tuple[Command, ...] = (
    Command(
        "check",
        "validate a scenario and report whether it can run as it is "
        "(exit 0 ready, 1 not ready, 2 invalid)",
        _configure_check,
        _run_check,
    ),
    Command(
        "decompose",
        "decompose the tasks on edges that cannot communicate and write ψ̄ (exit 0 done, "
        "1 infeasible or conflicting, 2 invalid)",
        _configure_decompose,
        _run_decompose,
    ),
    Command(
        "verify",
        "check independently that a decomposed scenario implies the original and is "
        "conflict-free (exit 0 verified, 1 not)",
        _configure_verify,
        _run_verify,
    ),
    Command(
        "simulate",
        "decompose if needed, run the distributed controller and write the trajectory, "
        "metrics and figures (exit 0 if ψ is satisfied, 1 if not, 2 invalid)",
        _configure_simulate,
        _run_simulate,
    ),
    Command(
        "export",
        "write per agent the monitor of the tasks it takes part in, as rtamt specifications "
        "or STL text, with index.json (exit 0 written, 2 invalid)",
        _configure_export,
        _run_export,
    ),
    Command(
        "monitor",
        "robustness of STL formulas (text or a scenario's tasks) on a trajectory.csv; last "
        "line rho = <value> (exit 0 if rho > 0, 1 if not, 2 invalid)",
        _configure_monitor,
        _run_monitor,
    ),
    Command(
        "generate",
        "write a random connected scenario whose tasks are satisfiable by construction "
        "(exit 0 written, 2 invalid arguments)",
        _configure_generate,
        _run_generate,
    ),
    Command(
        "bench",
        "run the benchmark suite (same as python -m benchmarks), print the table, write JSON",
        _configure_bench,
        _run_bench,
    ),
)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line, as every other error of the command
    line: ``error: stldecomp simulate: argument --controller: invalid choice: ...; see
    'stldecomp simulate --help'`` and exit code 2 (argparse prints its usage block instead).
    Its subparsers are of the same class (``add_subparsers`` uses the parser's own type)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"error: {self.prog}: {' '.join(message.split())}; see '{self.prog} --help'\n")


def build_parser(commands: Sequence[Command] = COMMANDS, only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser with one subparser per command.

    With ``only``, just that command's arguments are configured (the others keep their name
    and help line; ``only=""`` configures none, for ``stldecomp --help``): configuring
    ``decompose`` imports the backend registry, and with it the decomposition package, which
    neither ``stldecomp check`` nor the list of commands needs at start-up.
    """
    parser = _Parser(
        prog="stldecomp",
        description="Communication-constrained STL task decomposition through convex optimization.",
    )
    parser.add_argument("--version", action="version", version=f"stldecomp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for command in commands:
        p = sub.add_parser(command.name, help=command.help, description=command.help)
        if only is None or command.name == only:
            command.configure(p)
        p.set_defaults(_run=command.run)
    return parser


class _ReaderGone:
    """stdout that drops what it cannot write once its reader has gone (``stldecomp ... |
    head``): the command still does its work and writes its files, and keeps its exit code
    (a closed pipe was an internal error, exit 3, before any file was written)."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream
        self._gone = False

    def write(self, text: str) -> int:
        if not self._gone:
            try:
                return int(self._stream.write(text))
            except BrokenPipeError:
                self._drop()
        return len(text)

    def flush(self) -> None:
        if not self._gone:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._drop()

    def _drop(self) -> None:
        import os

        self._gone = True
        with contextlib.suppress(AttributeError, OSError, ValueError):
            # what the real stream still buffers goes to /dev/null at exit, not to a closed pipe
            os.dup2(os.open(os.devnull, os.O_WRONLY), self._stream.fileno())

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); return the exit code."""
    args_in = list(sys.argv[1:] if argv is None else argv)
    names = {command.name for command in COMMANDS}
    chosen = next((a for a in args_in if not a.startswith("-")), None)
    # no command named (--help, --version, a usage error): the list of commands is enough
    parser = build_parser(only=chosen if chosen in names else "")
    try:
        args = parser.parse_args(args_in)
    except SystemExit as exc:  # --help, --version and usage errors
        return exc.code if isinstance(exc.code, int) else 2
    run = getattr(args, "_run", None)
    if run is None:
        parser.print_help(sys.stderr)
        return 2
    for stream in (sys.stdout, sys.stderr):
        # A name or id that cannot be encoded for the terminal is escaped, never a crash.
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None:
            reconfigure(errors="backslashreplace")
    stdout, sys.stdout = sys.stdout, _ReaderGone(sys.stdout)  # type: ignore[assignment]
    try:
        return int(run(args))
    except StldecompError as exc:
        # One line, then a formula error's source line with a caret under the column.
        detail = getattr(exc, "detail", "")
        message = " ".join(str(exc).removesuffix(f"\n{detail}").split())
        print(f"error: {message}", file=sys.stderr)
        if detail:
            print(detail, file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 -- the error boundary: a bug, in one line, no traceback
        message = " ".join(str(exc).split()) or "no message"
        print(f"error: internal error ({type(exc).__name__}): {message}; please report it",
              file=sys.stderr)
        return INTERNAL_ERROR_EXIT
    finally:
        sys.stdout.flush()
        sys.stdout = stdout


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
