"""Shared fixtures."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def study():
    """experiments/rl_vs_expert.py as a module (it is a script, not part of the package)."""
    sys.path.insert(0, str(REPO / "experiments"))
    try:
        import rl_vs_expert
    finally:
        sys.path.pop(0)
    return rl_vs_expert
