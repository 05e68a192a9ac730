"""The satisfiability certificate of ψ̄ as file data: witness positions that travel with ψ̄.

In the witness mode, :func:`stldecomp.decompose` returns positions w_k of the agents at every
end point t_k of ψ̄ that satisfy every active task and, with ``max_speed``, the speed bound
from the initial states (:mod:`stldecomp.satisfiability`). Checked exactly, they prove ψ̄
satisfiable and so free of every conflicting conjunction (Def. 2, Theorem 2). Saving them
in ψ̄'s ``decomposition:`` section lets ``stldecomp verify`` run the same exact check on the
files as the in-process call does, instead of the cycle search and the convex programs
(which took 752 s at 10,000 agents). Nothing in the file is trusted: a certificate that
does not hold exactly is reported and the convex tests run as without one.

The format is made for size and exactness, not for reading: ``agents`` lists the agent ids
once; each entry of ``instants`` has the time ``t`` and one string ``positions`` of
whitespace-separated numbers, ``k x_1 ... x_n`` for every agent with a position at t (k its
index in ``agents``), each number written with ``repr`` so that it reads back bit for bit.
One YAML scalar per instant instead of one per number keeps reading a 10,000-agent
certificate at a fraction of a second.

>>> data = witness_to_data({1.0: {"a": (0.5, -2.0)}, 2.0: {"a": (1.0, 0.0), 7: (3.0, 4.0)}})
>>> data["agents"], data["instants"][1]["positions"]
(['a', 7], '0 1.0 0.0 1 3.0 4.0')
>>> witness_from_data(data, dim=2)[2.0][7]
(3.0, 4.0)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .tasks import AgentId

__all__ = ["WITNESS_KEY", "Witness", "witness_from_data", "witness_to_data"]

#: The key of the certificate in ψ̄'s ``decomposition:`` section.
WITNESS_KEY: str = "witness"

#: Witness positions: instant -> agent -> position.
Witness = Mapping[float, Mapping[AgentId, tuple[float, ...]]]


def witness_to_data(witness: Witness) -> dict[str, Any]:
    """The certificate as plain data for the ``decomposition:`` section (see the module)."""
    index: dict[AgentId, int] = {}
    instants = []
    for t in sorted(witness):
        parts: list[str] = []  # k x_1 ... x_n of every agent, joined once per instant
        for agent, pos in witness[t].items():
            parts.append(str(index.setdefault(agent, len(index))))
            parts.extend(map(repr, map(float, pos)))
        instants.append({"t": float(t), "positions": " ".join(parts)})
    return {"agents": list(index), "instants": instants}


def witness_from_data(data: Any, dim: int) -> dict[float, dict[AgentId, tuple[float, ...]]]:
    """The positions of :func:`witness_to_data`'s data in dimension ``dim``; ValueError
    saying what is malformed."""
    if not isinstance(data, Mapping) or not isinstance(data.get("agents"), list) \
            or not isinstance(data.get("instants"), list):
        raise ValueError("expected a mapping with lists 'agents' and 'instants'")  # noqa: TRY004 - malformed data, reported as a value
    agents = data["agents"]
    out: dict[float, dict[AgentId, tuple[float, ...]]] = {}
    for j, entry in enumerate(data["instants"]):
        if not isinstance(entry, Mapping) or not isinstance(entry.get("positions"), str):
            raise ValueError(f"instants[{j}]: expected 't' and a string 'positions'")  # noqa: TRY004
        t = entry.get("t")
        if isinstance(t, bool) or not isinstance(t, (int, float)):
            raise ValueError(f"instants[{j}].t: expected a number")  # noqa: TRY004
        try:
            values = np.array(entry["positions"].split(), dtype=float)
        except ValueError:
            raise ValueError(f"instants[{j}].positions: expected numbers") from None
        if not (math.isfinite(t) and np.all(np.isfinite(values))):
            # A NaN compares false with every bound: the exact checks would pass it.
            raise ValueError(f"instants[{j}]: expected finite numbers")
        if values.size % (dim + 1):
            raise ValueError(f"instants[{j}].positions: expected records 'k x_1 ... x_{dim}'")
        rows = values.reshape(-1, dim + 1)
        ks = rows[:, 0]
        if not (np.all(ks == np.floor(ks)) and np.all((ks >= 0) & (ks < len(agents)))) \
                or np.unique(ks).size != ks.size:
            raise ValueError(f"instants[{j}].positions: agent indices must be distinct entries "
                             f"of 'agents' (0 ... {len(agents) - 1})")
        out[float(t)] = {agents[int(k)]: tuple(row[1:].tolist()) for k, row in zip(ks, rows, strict=True)}
    return out
