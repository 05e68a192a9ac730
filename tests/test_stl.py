"""Robust semantics ρ on sampled trajectories (paper Sec. II-A) and the window rules of stl.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rtamt
from hypothesis import given, settings
from hypothesis import strategies as st

from stldecomp import Always, Ball, Box, Eventually, Polytope, Scenario, Task
from stldecomp.predicates import Predicate
from stldecomp.stl import (
    TIME_RTOL,
    TIME_TOL,
    And,
    Atom,
    F,
    Formula,
    G,
    Not,
    Or,
    Trajectory,
    TrueFormula,
    U,
    conjunction,
    task_formula,
    task_robustness,
    time_tolerance,
)


def scalar_trajectory(times, **signals) -> Trajectory:
    """Agents named after the keyword arguments, each with a scalar state."""
    return Trajectory.from_mapping(np.asarray(times, dtype=float), signals)


def ge(agent: str, c: float) -> Atom:
    """The atom x >= c on a scalar agent: h = x - c."""
    return Atom(Polytope([[-1.0]], [-c]), (agent,))


X = [0.0, 1.0, 3.0, 2.0, -1.0, 4.0]  # x(t_k) at t_k = 0..5
UNIT = scalar_trajectory(np.arange(6.0), x=X)


# ------------------------------------------------------------------------------ Trajectory
class TestTrajectory:
    def test_state_and_relative_follow_the_agent_order(self):
        states = np.arange(2 * 3 * 2, dtype=float).reshape(2, 3, 2)
        traj = Trajectory(np.array([0.0, 0.5]), states, (7, "b", 3))
        np.testing.assert_array_equal(traj.state("b"), states[:, 1])
        np.testing.assert_array_equal(traj.relative(7, 3), states[:, 2] - states[:, 0])
        assert traj.index(3) == 2 and traj.n_samples == 2 and traj.dim == 2

    def test_from_mapping_keeps_mapping_order_and_accepts_scalar_signals(self):
        traj = Trajectory.from_mapping([0, 1, 2], {"b": [1, 2, 3], "a": [4, 5, 6]})
        assert traj.agents == ("b", "a")
        assert traj.states.shape == (3, 2, 1)
        np.testing.assert_array_equal(traj.relative("b", "a")[:, 0], [3, 3, 3])

    def test_arrays_are_read_only(self):
        with pytest.raises(ValueError):
            UNIT.states[0, 0, 0] = 1.0
        with pytest.raises(ValueError):
            UNIT.times[0] = 1.0

    @pytest.mark.parametrize(
        ("times", "states", "agents", "message"),
        [
            ([0.0, 1.0, 1.0], np.zeros((3, 1, 1)), (1,), "strictly increasing"),
            ([0.0, 2.0, 1.0], np.zeros((3, 1, 1)), (1,), "strictly increasing"),
            ([], np.zeros((0, 1, 1)), (1,), "non-empty"),
            ([[0.0, 1.0]], np.zeros((2, 1, 1)), (1,), "1-D"),
            ([0.0, math.inf], np.zeros((2, 1, 1)), (1,), "times must be finite"),
            ([0.0, 1.0], np.zeros((2, 1)), (1,), r"shape \(T, N, n\)"),
            ([0.0, 1.0], np.zeros((3, 1, 1)), (1,), "3 samples"),
            ([0.0, 1.0], np.zeros((2, 2, 1)), (1,), "2 agents but 1 ids"),
            ([0.0, 1.0], np.zeros((2, 2, 1)), (1, 1), "unique"),
            ([0.0, 1.0], np.full((2, 1, 1), np.nan), (1,), "states must be finite"),
            # the first non-finite number is named: its agent, coordinate and sample
            ([0.0, 1.0], np.array([[[0.0, 0.0], [1.0, 2.0]], [[0.0, 0.0], [1.0, math.inf]]]), (3, 7),
             r"got inf for agent 7, coordinate 1 at t\[1\] = 1"),
            ([0.0, math.nan], np.zeros((2, 1, 1)), (1,), r"got t\[1\] = nan"),
            ([0.0, 1.0], np.zeros((2, 1, 0)), (1,), "n >= 1"),
        ],
    )
    def test_invalid_trajectories_are_rejected(self, times, states, agents, message):
        with pytest.raises(ValueError, match=message):
            Trajectory(np.asarray(times, dtype=float), states, agents)

    def test_from_mapping_rejects_mismatched_shapes(self):
        with pytest.raises(ValueError, match="have shape"):
            Trajectory.from_mapping([0, 1], {1: [[0, 0], [1, 1]], 2: [0, 1]})
        with pytest.raises(ValueError, match="at least one agent"):
            Trajectory.from_mapping([0, 1], {})

    def test_unknown_agent_is_named(self):
        with pytest.raises(ValueError, match="unknown agent 'y'"):
            UNIT.state("y")
        with pytest.raises(ValueError, match="unknown agent 'y'"):
            ge("y", 0.0).robustness(UNIT)


# ---------------------------------------------------------------------- atoms and predicates
class TestAtoms:
    """ρ^μ(x, t) = h(x(t)) for every predicate kind, on one agent and on an edge."""

    traj = Trajectory.from_mapping(
        [0.0, 1.0], {1: [[0.0, 0.0], [1.0, 1.0]], 2: [[3.0, 4.0], [1.0, 3.0]]}
    )

    def test_ball_on_an_agent(self):
        atom = Atom(Ball((0.0, 0.0), 2.0), (2,))
        np.testing.assert_allclose(atom.robustness_trace(self.traj), [2.0 - 5.0, 2.0 - 10**0.5])

    def test_ball_on_an_edge_uses_e_ij_equal_x_j_minus_x_i(self):
        atom = Atom(Ball((3.0, 4.0), 1.0), (1, 2))  # e_12(0) = (3, 4), e_12(1) = (0, 2)
        np.testing.assert_allclose(atom.robustness_trace(self.traj), [1.0, 1.0 - 13**0.5])
        flipped = Atom(Ball((-3.0, -4.0), 1.0), (2, 1))
        np.testing.assert_allclose(
            flipped.robustness_trace(self.traj), atom.robustness_trace(self.traj)
        )

    def test_box(self):
        atom = Atom(Box((1.0, 1.0), (4.0, 2.0)), (1,))  # h = min(2 - |x - 1|, 1 - |y - 1|)
        np.testing.assert_allclose(atom.robustness_trace(self.traj), [0.0, 1.0])
        edge = Atom(Box((3.0, 4.0), (2.0, 2.0)), (1, 2))
        np.testing.assert_allclose(edge.robustness_trace(self.traj), [1.0, -2.0])

    def test_polytope(self):
        atom = Atom(Polytope([[1.0, 1.0], [-1.0, 0.0]], [5.0, 0.0]), (2,))  # x + y <= 5, x >= 0
        np.testing.assert_allclose(atom.robustness_trace(self.traj), [-2.0, 1.0])

    def test_true_has_infinite_robustness(self):
        assert TrueFormula().robustness(UNIT) == math.inf
        assert (~TrueFormula()).robustness(UNIT) == -math.inf
        np.testing.assert_array_equal(TrueFormula().robustness_trace(UNIT), np.full(6, np.inf))

    def test_an_atom_accepts_one_agent_or_one_edge(self):
        assert Atom(Ball((0.0,), 1.0), "x").agents == ("x",)
        with pytest.raises(ValueError, match="one agent"):
            Atom(Ball((0.0,), 1.0), (1, 2, 3))
        with pytest.raises(ValueError, match="two different agents"):
            Atom(Ball((0.0,), 1.0), (1, 1))
        with pytest.raises(TypeError, match="Predicate"):
            Atom("ball", (1,))  # type: ignore[arg-type]

    def test_dimension_mismatch_is_reported(self):
        with pytest.raises(ValueError, match="dimension 1"):
            Atom(Ball((0.0,), 1.0), (1,)).robustness(self.traj)


# ------------------------------------------------------------------------------ operators
class TestOperators:
    """Hand-computed values on x = [0, 1, 3, 2, -1, 4] at t = 0..5."""

    def test_not_negates(self):
        np.testing.assert_array_equal(
            (~ge("x", 1.0)).robustness_trace(UNIT), [1.0, 0.0, -2.0, -1.0, 2.0, -3.0]
        )

    def test_and_is_min_or_is_max(self):
        low, high = ge("x", 1.0), Not(ge("x", 2.0))  # x - 1 and 2 - x
        np.testing.assert_array_equal(
            (low & high).robustness_trace(UNIT), [-1.0, 0.0, -1.0, 0.0, -2.0, -2.0]
        )
        np.testing.assert_array_equal(
            (low | high).robustness_trace(UNIT), [2.0, 1.0, 2.0, 1.0, 3.0, 3.0]
        )

    def test_eventually_is_the_window_max(self):
        np.testing.assert_array_equal(
            ge("x", 0.0).eventually(1, 2).robustness_trace(UNIT), [3, 3, 2, 4, 4, 4]
        )

    def test_always_is_the_window_min(self):
        np.testing.assert_array_equal(
            ge("x", 0.0).always(0, 2).robustness_trace(UNIT), [0, 1, -1, -1, -1, 4]
        )

    def test_until_uses_the_closed_interval_of_the_paper(self):
        # ρ = max_{t1 in [a,b]} min(ρ_right(t1), min_{t2 in [0, t1]} ρ_left(t2)), left at t1 included.
        left = Atom(Polytope([[1.0]], [2.5]), ("x",))  # 2.5 - x: [2.5, 1.5, -0.5, 0.5, 3.5, -1.5]
        right = ge("x", 2.0)  # x - 2:                         [-2, -1, 1, 0, -3, 2]
        phi = left.until(right, 1, 2)
        # t1 = 1: min(-1, 2.5, 1.5) = -1;  t1 = 2: min(1, 2.5, 1.5, -0.5) = -0.5
        assert phi.robustness(UNIT) == -0.5
        # At t = 3: t1 = 4: min(-3, 0.5, 3.5) = -3; t1 = 5: min(2, 0.5, 3.5, -1.5) = -1.5
        assert phi.robustness(UNIT, 3.0) == -1.5
        # Always true left: until reduces to eventually.
        np.testing.assert_array_equal(
            TrueFormula().until(right, 1, 2).robustness_trace(UNIT),
            right.eventually(1, 2).robustness_trace(UNIT),
        )

    def test_until_with_a_zero_interval_is_the_conjunction_now(self):
        left, right = ge("x", 1.0), Not(ge("x", 2.0))
        np.testing.assert_array_equal(
            U(left, right, 0, 0).robustness_trace(UNIT), (left & right).robustness_trace(UNIT)
        )

    def test_nested_temporal_operators(self):
        # F_[0,1] x >= 0 : [1, 3, 3, 2, 4, 4];   G_[1,3] of it at 0: min(3, 3, 2) = 2
        assert ge("x", 0.0).eventually(0, 1).always(1, 3).robustness(UNIT) == 2.0

    def test_operators_and_methods_build_the_ast(self):
        a, b, c = ge("x", 0.0), ge("x", 1.0), ge("x", 2.0)
        assert a & b & c == And(a, b, c)
        assert a | b | c == Or(a, b, c)
        assert ~a == Not(a)
        assert a.always(1, 2) == G(a, 1, 2)
        assert a.eventually(1, 2) == F(a, 1, 2)
        assert a.until(b, 1, 2) == U(a, b, 1, 2)
        assert G(a, 1, 2) != F(a, 1, 2)
        assert str(a.until(~b, 0, 3) | c.always(1, 2)) == (
            "((halfspaces(x_x) U[0,3] ~halfspaces(x_x)) | G[1,2]halfspaces(x_x))"
        )

    def test_horizon_adds_nested_interval_ends(self):
        a = ge("x", 0.0)
        assert (a.eventually(0, 2).always(1, 3) & a.until(a, 0, 4)).horizon == 5.0

    @pytest.mark.parametrize(("a", "b"), [(-1, 2), (3, 2), (0, math.inf), (math.nan, 1)])
    def test_intervals_must_lie_in_the_nonnegative_reals(self, a, b):
        with pytest.raises(ValueError, match="interval"):
            G(ge("x", 0.0), a, b)
        with pytest.raises(ValueError, match="interval"):
            U(ge("x", 0.0), ge("x", 0.0), a, b)

    def test_operands_must_be_formulas(self):
        with pytest.raises(TypeError, match="Formula"):
            And(ge("x", 0.0), 3.0)  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="at least one"):
            Or()

    def test_formulas_are_hashable_values(self):
        assert hash(ge("x", 0.0).always(0, 1)) == hash(ge("x", 0.0).always(0, 1))


# ---------------------------------------------------------------------------- window rules
class TestWindows:
    def test_float_end_points_include_the_grid_samples(self):
        times = 0.1 * np.arange(11)  # 0.30000000000000004, 0.6000000000000001, ...
        traj = scalar_trajectory(times, x=np.arange(11.0))
        assert ge("x", 0.0).always(0.3, 0.6).robustness(traj) == 3.0
        assert ge("x", 0.0).eventually(0.3, 0.6).robustness(traj) == 6.0
        assert TIME_TOL < 0.05

    def test_a_punctual_window_between_samples_uses_the_nearest_sample(self):
        traj = scalar_trajectory([0.0, 1.0, 2.0], x=[10.0, 20.0, 30.0])
        assert ge("x", 0.0).eventually(1.3, 1.3).robustness(traj) == 20.0
        assert ge("x", 0.0).eventually(1.7, 1.7).robustness(traj) == 30.0
        assert ge("x", 0.0).always(0.6, 0.8).robustness(traj) == 20.0

    def test_a_tie_goes_to_the_earlier_sample(self):
        traj = scalar_trajectory([0.0, 1.0, 2.0], x=[10.0, 20.0, 30.0])
        assert ge("x", 0.0).eventually(0.5, 0.5).robustness(traj) == 10.0

    def test_a_window_past_the_end_uses_the_samples_that_exist(self):
        assert ge("x", 0.0).always(4, 10).robustness(UNIT) == -1.0
        assert ge("x", 0.0).eventually(3, 10).robustness(UNIT) == 4.0

    def test_a_window_after_the_last_sample_holds_the_final_value(self):
        assert ge("x", 0.0).always(7, 9).robustness(UNIT) == 4.0
        assert ge("x", 0.0).eventually(7, 9).robustness(UNIT, 2.0) == 4.0
        assert ge("x", 0.0).until(ge("x", 3.0), 8, 9).robustness(UNIT) == -1.0
        assert ge("x", 0.0).robustness(UNIT, 100.0) == 4.0

    def test_a_window_before_the_first_sample_uses_the_first(self):
        traj = scalar_trajectory([5.0, 6.0], x=[1.0, 2.0])
        assert ge("x", 0.0).always(0, 2).robustness(traj, 0.0) == 1.0
        assert ge("x", 0.0).robustness(traj, 0.0) == 1.0

    def test_an_atom_between_samples_uses_the_nearest_sample(self):
        assert ge("x", 0.0).robustness(UNIT, 1.4) == 1.0
        assert ge("x", 0.0).robustness(UNIT, 1.6) == 3.0

    def test_temporal_windows_start_at_t_itself(self):
        # [1.5, 2.5] holds t = 2 only; [0.5 + 1.5, ...] would be different.
        assert ge("x", 0.0).always(0, 1).robustness(UNIT, 1.5) == 3.0
        # t1 = 2 and t2 in [1.5, 2]: the left operand at t = 1 (x - 1.5 = -0.5) does not count.
        phi = ge("x", 1.5).until(ge("x", 2.5), 0.5, 0.5)
        assert phi.robustness(UNIT, 1.5) == 0.5

    def test_a_time_within_the_tolerance_is_the_sample(self):
        phi = ge("x", 0.0).eventually(0, 1) & ge("x", 1.0).always(1, 2)
        trace = phi.robustness_trace(UNIT)
        for k, t in enumerate(UNIT.times):
            assert phi.robustness(UNIT, t + TIME_TOL / 2) == trace[k]

    def test_time_must_be_finite(self):
        with pytest.raises(ValueError, match="finite"):
            ge("x", 0.0).robustness(UNIT, math.nan)


# ---------------------------------------------------- reference: the rules, sample by sample
def _ref_window(times, s, a, b) -> list[int]:
    inside = [k for k, tk in enumerate(times) if s + a - TIME_TOL <= tk <= s + b + TIME_TOL]
    if inside:
        return inside
    distance = [max(s + a - tk, tk - (s + b)) for tk in times]
    return [int(np.argmin(distance))]  # argmin takes the first, i.e. the earlier, on a tie


def _reference(phi: Formula, traj: Trajectory, t: float, memo: dict) -> float:
    """ρ^φ(x, t) straight from the definitions, one sample at a time."""
    times = list(traj.times)
    key = (id(phi), t)
    if key in memo:
        return memo[key]

    def at(k: int, child: Formula) -> float:
        return _reference(child, traj, times[k], memo)

    if isinstance(phi, TrueFormula):
        value = math.inf
    elif isinstance(phi, Atom):
        k = int(np.argmin([abs(tk - t) for tk in times]))
        z = traj.states[k, traj.index(phi.agents[-1])]
        if len(phi.agents) == 2:
            z = z - traj.states[k, traj.index(phi.agents[0])]
        value = float(phi.predicate.h(z))
    elif isinstance(phi, Not):
        value = -_reference(phi.child, traj, t, memo)
    elif isinstance(phi, And):
        value = min(_reference(c, traj, t, memo) for c in phi.children)
    elif isinstance(phi, Or):
        value = max(_reference(c, traj, t, memo) for c in phi.children)
    elif isinstance(phi, G):
        value = min(at(k, phi.child) for k in _ref_window(times, t, phi.a, phi.b))
    elif isinstance(phi, F):
        value = max(at(k, phi.child) for k in _ref_window(times, t, phi.a, phi.b))
    elif isinstance(phi, U):
        value = -math.inf
        for m in _ref_window(times, t, phi.a, phi.b):
            ks = [k for k in range(m + 1) if times[k] >= t - TIME_TOL] or [m]
            left = min(at(k, phi.left) for k in ks)
            value = max(value, min(at(m, phi.right), left))
    else:  # pragma: no cover
        raise TypeError(phi)
    memo[key] = value
    return value


# ---------------------------------------------------------------- random formulas (hypothesis)
_SIGNALS = ("x", "y")
_consts = st.integers(-8, 8).map(lambda v: v / 4)


@st.composite
def _atoms(draw) -> tuple[Atom, str]:
    """An atom and the same predicate in rtamt's syntax (its predicates are ``lhs >= rhs``)."""
    kind = draw(st.sampled_from(["ge", "le", "edge", "ball", "box"]))
    agent = draw(st.sampled_from(_SIGNALS))
    c = draw(_consts)
    if kind == "ge":
        return Atom(Polytope([[-1.0]], [-c]), (agent,)), f"({agent} >= {c!r})"
    if kind == "le":
        return Atom(Polytope([[1.0]], [c]), (agent,)), f"({agent} <= {c!r})"
    if kind == "edge":
        return Atom(Polytope([[-1.0]], [-c]), ("x", "y")), f"(y - x >= {c!r})"
    r = draw(st.integers(1, 8)) / 4
    if kind == "ball":
        return Atom(Ball((c,), r), (agent,)), f"({r!r} - abs({agent} - {c!r}) >= 0)"
    return Atom(Box((c,), (2 * r,)), (agent,)), f"({r!r} - abs({agent} - {c!r}) >= 0)"


_intervals = st.tuples(st.integers(0, 3), st.integers(0, 3)).map(sorted)


def _formulas(depth: int) -> st.SearchStrategy[tuple[Formula, str]]:
    """Formula trees of depth <= ``depth`` paired with their rtamt text."""
    if depth == 0:
        return _atoms()
    sub = _formulas(depth - 1)

    def unary(args):
        (phi, text), kind, (a, b) = args
        if kind == "not":
            return Not(phi), f"not({text})"
        if kind == "G":
            return G(phi, a, b), f"always[{a}:{b}]({text})"
        return F(phi, a, b), f"eventually[{a}:{b}]({text})"

    def binary(args):
        (p, tp), (q, tq), kind, (a, b) = args
        if kind == "and":
            return p & q, f"(({tp}) and ({tq}))"
        if kind == "or":
            return p | q, f"(({tp}) or ({tq}))"
        # rtamt's until takes φ1 over [t, t1); the paper's closed [t, t1] is φ1 U (φ1 ∧ φ2).
        return p.until(q, a, b), f"(({tp}) until[{a}:{b}] (({tp}) and ({tq})))"

    unaries = st.tuples(sub, st.sampled_from(["not", "G", "F"]), _intervals).map(unary)
    binaries = st.tuples(sub, sub, st.sampled_from(["and", "or", "U"]), _intervals).map(binary)
    # Operators listed twice: deeper trees than a uniform choice with the bare subtree gives.
    return st.one_of(sub, unaries, binaries, unaries, binaries)


def _rtamt_trace(text: str, x: list[float], y: list[float]) -> list[float]:
    spec = rtamt.StlDiscreteTimeOfflineSpecification()
    spec.declare_var("x", "float")
    spec.declare_var("y", "float")
    spec.spec = text
    spec.parse()
    out = spec.evaluate({"time": list(range(len(x))), "x": list(x), "y": list(y)})
    return [v for _, v in out]


_values = st.integers(-12, 12).map(lambda v: v / 4) | st.floats(-3, 3, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(formula=_formulas(3), extra=st.integers(1, 3), data=st.data())
def test_robustness_matches_rtamt_where_every_window_fits(formula, extra, data):
    """Unit sampling, windows inside the signal: both monitors compute the same ρ."""
    phi, text = formula
    horizon = int(phi.horizon)
    n = horizon + 1 + extra  # rtamt 0.4 fails on a signal of one sample
    x = data.draw(st.lists(_values, min_size=n, max_size=n))
    y = data.draw(st.lists(_values, min_size=n, max_size=n))
    traj = scalar_trajectory(np.arange(n, dtype=float), x=x, y=y)
    expected = _rtamt_trace(text, x, y)
    fits = n - horizon  # samples k with t_k + horizon <= t_{T-1}
    np.testing.assert_allclose(phi.robustness_trace(traj)[:fits], expected[:fits], atol=1e-9)
    np.testing.assert_allclose(phi.robustness(traj), expected[0], atol=1e-9)


_real_intervals = st.tuples(st.floats(0, 2), st.floats(0, 2)).map(sorted)


def _real_formulas(depth: int) -> st.SearchStrategy[Formula]:
    if depth == 0:
        return st.one_of(_atoms().map(lambda pair: pair[0]), st.just(TrueFormula()))
    sub = _real_formulas(depth - 1)
    return st.one_of(
        sub,
        sub.map(Not),
        st.builds(lambda p, ab: G(p, *ab), sub, _real_intervals),
        st.builds(lambda p, ab: F(p, *ab), sub, _real_intervals),
        st.builds(lambda p, q: p & q, sub, sub),
        st.builds(lambda p, q: p | q, sub, sub),
        st.builds(lambda p, q, ab: U(p, q, *ab), sub, sub, _real_intervals),
    )


@settings(max_examples=150, deadline=None)
@given(
    phi=_real_formulas(3),
    gaps=st.lists(st.floats(0.05, 1.0), min_size=1, max_size=25),
    t=st.floats(-1.0, 8.0),
    data=st.data(),
)
def test_vectorised_semantics_matches_the_definition_on_irregular_grids(phi, gaps, t, data):
    """Sparse tables and the until sweep give ρ of the rules above, windows past the end too."""
    times = np.concatenate([[0.0], np.cumsum(gaps)])
    n = times.size
    x = data.draw(st.lists(_values, min_size=n, max_size=n))
    y = data.draw(st.lists(_values, min_size=n, max_size=n))
    traj = scalar_trajectory(times, x=x, y=y)
    memo: dict = {}
    expected = [_reference(phi, traj, float(tk), memo) for tk in times]
    np.testing.assert_allclose(phi.robustness_trace(traj), expected, atol=1e-12)
    # Formula.robustness takes a time within the tolerance of a sample to be that sample.
    k = int(np.argmin(np.abs(times - t)))
    t_ref = float(times[k]) if abs(times[k] - t) <= time_tolerance(times, t) else t
    np.testing.assert_allclose(phi.robustness(traj, t), _reference(phi, traj, t_ref, memo), atol=1e-12)


def test_a_time_within_the_tolerance_of_a_sample_is_that_sample_for_until():
    """Found by the test above: t = 1e-9 is sample 0 (|t - 0| <= TIME_TOL), so the window of U
    starts at 0 + a and includes sample 0 (a = 9.4e-12 < TIME_TOL), where φ1 = 0 and φ2 = True."""
    traj = scalar_trajectory([0.0, 1.0], x=[0.0, 0.25])
    phi = U(Atom(Polytope([[1.0]], [0.0]), ("x",)), TrueFormula(), 9.367463660550794e-12, 1.0)
    assert phi.robustness(traj, 1e-9) == phi.robustness(traj, 0.0) == 0.0
    assert phi.robustness(traj, 1e-9 + 2 * TIME_TOL) == -0.25  # not a sample: sample 0 is before t


# --------------------------------------------------------------------------- task bridges
class TestTasks:
    times = np.linspace(0.0, 10.0, 101)
    traj = Trajectory.from_mapping(
        times,
        {1: np.c_[times, 0 * times], 2: np.c_[times + 3.0, 0 * times], 3: np.c_[0 * times, times]},
    )

    def test_task_formula_is_g_or_f_over_an_atom(self):
        ball = Ball((3.0, 0.0), 1.0)
        assert task_formula(Task(Always(1, 2), ball, edge=(1, 2))) == G(Atom(ball, (1, 2)), 1, 2)
        eventually = Task(Eventually(2, 8, at=5), ball, agent=1)
        assert task_formula(eventually) == F(Atom(ball, (1,)), 2, 8)  # [a, b], not [at, at]

    def test_an_eventually_task_uses_its_whole_interval(self):
        task = Task(Eventually(2, 8, at=2), Ball((7.0, 0.0), 1.0), agent=1)
        assert task_robustness(task, self.traj) == pytest.approx(1.0)  # x_1 = (7, 0) at t = 7

    def test_task_robustness_equals_the_formula(self):
        tasks = [
            Task(Always(0, 10), Box((3.0, 0.0), (1.0, 1.0)), edge=(1, 2)),
            Task(Eventually(1, 4), Ball((0.0, 3.0), 0.5), agent=3),
            Task(Always(2.04, 2.04), Polytope([[1.0, 0.0]], [5.0]), edge=(3, 1)),
        ]
        for task in tasks:
            for t in (0.0, 0.37, 5.0, 9.99, 12.0):
                assert task_robustness(task, self.traj, t) == task_formula(task).robustness(
                    self.traj, t
                )
        assert task_robustness(tasks[0], self.traj) == pytest.approx(0.5)
        assert task_robustness(tasks[1], self.traj) == pytest.approx(0.5)
        # [2.04, 2.04] holds no sample: the nearest, t = 2, gives e_31 = x_1 - x_3 = (2, -2).
        assert task_robustness(tasks[2], self.traj) == pytest.approx(5.0 - 2.0)

    def test_conjunction_is_psi_of_eq_5(self):
        scenario = Scenario(
            name="three",
            dim=2,
            agents={1: (0.0, 0.0), 2: (3.0, 0.0), 3: (0.0, 0.0)},
            communication=((1, 2), (2, 3)),
            tasks=(
                Task(Always(0, 10), Box((3.0, 0.0), (1.0, 1.0)), edge=(1, 2)),
                Task(Eventually(1, 4), Ball((0.0, 3.0), 0.5), agent=3),
                Task(Always(0, 5), Ball((0.0, 0.0), 2.0), edge=(1, 3)),
            ),
        )
        psi = conjunction(scenario.tasks)
        assert isinstance(psi, And) and len(psi.children) == 3
        values = [task_robustness(task, self.traj) for task in scenario.tasks]
        assert psi.robustness(self.traj) == min(values)
        assert conjunction([]) == TrueFormula()
        assert conjunction(scenario.tasks[:1]) == task_formula(scenario.tasks[0])


# ------------------------------------------------------------------------------ efficiency
class _Counting(Predicate):
    """A ball that records how many points h was evaluated on."""

    def __init__(self) -> None:
        self.inner = Ball((0.0,), 1.0)
        self.points = 0

    dim = property(lambda self: 1)
    kind = property(lambda self: "counting")
    is_bounded = property(lambda self: True)

    def h(self, z):
        z = np.asarray(z)
        self.points += z.size
        return self.inner.h(z)

    def flip(self):  # pragma: no cover
        return self

    def vertices(self):  # pragma: no cover
        return None


def test_robustness_at_one_time_evaluates_only_its_window():
    times = np.linspace(0.0, 1000.0, 100_001)  # dt = 0.01
    traj = scalar_trajectory(times, x=np.sin(times))
    counting = _Counting()
    atom = Atom(counting, ("x",))
    value = atom.eventually(10.0, 11.0).always(0.0, 1.0).robustness(traj)
    assert counting.points == 201  # samples in [10, 12]
    h = 1.0 - np.abs(np.sin(times))
    assert value == min(h[1000 + k : 1101 + k].max() for k in range(101))


def test_long_trajectories_with_many_agents_are_fast():
    rng = np.random.default_rng(0)
    T, N = 20_000, 100
    traj = Trajectory(np.linspace(0, 200, T), rng.normal(size=(T, N, 2)), tuple(range(N)))
    tasks = [
        Task(Always(10, 150) if k % 2 else Eventually(5, 190), Ball((0.0, 0.0), 2.0),
             edge=(k, (k + 3) % N))
        for k in range(N)
    ]
    psi = conjunction(tasks)
    trace = psi.robustness_trace(traj)
    assert trace.shape == (T,)
    assert trace[0] == psi.robustness(traj) == min(task_robustness(t, traj) for t in tasks)
    until = Atom(Ball((0.0, 0.0), 3.0), (0,)).until(Atom(Ball((0.0, 0.0), 0.5), (1,)), 0, 1.0)
    assert until.robustness_trace(traj).shape == (T,)


# ------------------------------------------------------- float edges of the time semantics
def test_a_window_halfway_between_two_samples_takes_the_earlier_at_every_time():
    """F[0.3,0.3] on the grid 0.2*k: t + 0.3 lies halfway between two samples up to float
    noise; the tie goes to the earlier sample everywhere (the last sample: rule 3)."""
    times = np.arange(11) * 0.2
    traj = scalar_trajectory(times, x=np.arange(11.0))
    trace = F(ge("x", 0.0), 0.3, 0.3).robustness_trace(traj)
    assert trace.tolist() == [*range(1, 11), 10]  # x(t_k + 0.2) = k + 1, held at the end


@pytest.mark.parametrize("t0", [0.0, 1e8, 1.7e9])
def test_windows_hold_the_same_samples_at_unix_times(t0):
    """Every window [t + 0.1 i, t + 0.1 (i + w)] on the grid t0 + 0.1*k holds the samples
    k + i .. k + i + w, also where the absolute TIME_TOL is below the float spacing."""
    n = 30
    values = np.random.default_rng(7).normal(size=n)
    traj = scalar_trajectory(t0 + 0.1 * np.arange(n), x=values)
    for i in range(8):
        for w in range(5):
            expected = [values[min(k + i, n - 1): min(k + i + w, n - 1) + 1].min() for k in range(n)]
            trace = G(ge("x", 0.0), 0.1 * i, 0.1 * (i + w)).robustness_trace(traj)
            assert trace.tolist() == expected, (t0, i, w)


def test_the_time_tolerance_grows_with_the_magnitude_of_the_times():
    assert time_tolerance([0.0, 10.0]) == TIME_TOL
    assert time_tolerance([1.7e9, 1.7e9 + 1]) == pytest.approx(TIME_RTOL * (1.7e9 + 1))
    assert 1e-7 < time_tolerance([1.7e9]) < 1e-4  # above the float spacing, far below a step


def test_one_sample_traces_keep_answering():
    """rtamt 0.4 fails on a signal of one sample; every operator here holds that sample."""
    traj = scalar_trajectory([3.0], x=[2.0], y=[-1.0])
    x, y = ge("x", 0.0), ge("y", 0.0)
    for phi, value in [(x, 2.0), (~x, -2.0), (x & y, -1.0), (x | y, 2.0), (G(x, 0, 5), 2.0),
                       (F(y, 1, 2), -1.0), (U(x, y, 0, 3), -1.0), (TrueFormula(), math.inf)]:
        assert phi.robustness_trace(traj).tolist() == [value]
        assert phi.robustness(traj, 3.0) == value
        assert phi.robustness(traj) == value  # t = 0 lies before the only sample
