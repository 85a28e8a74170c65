"""Fixtures of the planner tests; the plain helpers live in planning_support.py."""

from __future__ import annotations

import pytest

from joulepath.lattice import Lattice


@pytest.fixture
def lattice() -> Lattice:
    return Lattice()
