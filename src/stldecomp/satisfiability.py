"""Exact joint satisfiability: whether a plan exists (:mod:`stldecomp.plan`).

The end-point test of issue 6 and the witness program of the decomposition are one program
now, the plan of :mod:`stldecomp.plan`; this module keeps the names other modules and users
import.
"""

from __future__ import annotations

from .plan import DEPTH_CAP, SATISFIABILITY_TOL, Satisfiability, certify, joint_satisfiability

__all__ = ["DEPTH_CAP", "SATISFIABILITY_TOL", "Satisfiability", "certify", "joint_satisfiability"]
