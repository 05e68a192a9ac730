"""Fixtures shared by the test modules."""

from __future__ import annotations

from pathlib import Path

import pytest

from stldecomp import Scenario, load_scenario

#: The paper's 8-agent example (Sec. VI) as shipped.
PAPER_EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "paper_8_agents.yaml"


@pytest.fixture(scope="session")
def paper() -> Scenario:
    """The shipped paper example, read from its file (a Scenario is immutable, so one serves
    every test). A module that means another form of it defines its own ``paper``."""
    return load_scenario(PAPER_EXAMPLE)
