"""The stldecomp benchmark suite: ``python -m benchmarks [--quick] [--out FILE]``.

Measures, for the paper's example and for generated scenarios of 10 to 10,000 agents in 2-D
and 3-D, the build, solve and verify times, peak memory and objective of
:func:`stldecomp.decompose` on the default backend (Clarabel) and on CasADi/IPOPT in the same
run, the closed-loop simulation rate, and the start-up time of the command line; fits the
growth exponent of the cost in the number of sub-tasks; compares everything with the targets
of issue 5 and says by how much each missed one is missed. See ``docs/performance.md``.
"""

from .suite import run_suite

__all__ = ["run_suite"]
