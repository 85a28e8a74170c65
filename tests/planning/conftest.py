"""Fixtures of the planner tests; the plain helpers live in planning_support.py."""

from __future__ import annotations

import pytest

from joulepath.lattice import Lattice


@pytest.fixture
def lattice() -> Lattice:
    return Lattice()


@pytest.fixture(autouse=True)
def _private_edge_cache(tmp_path_factory, monkeypatch) -> None:
    """`joulepath plan` uses the on-disk edge-cost cache by default: keep the tests' out of the user's cache."""
    monkeypatch.setenv("JOULEPATH_CACHE_DIR", str(tmp_path_factory.mktemp("edge-cache")))
