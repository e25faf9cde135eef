"""Shared fixtures."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest  # pytest itself loads no numpy

# One BLAS / OpenMP thread, set before numpy or torch loads (the libraries read these once): a second
# OpenBLAS thread slows this project's small kernels, and two torch threads on CI's 2 cores make the
# trainings in the tests fight each other. A value the caller exported is kept.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
NUMPY_LOADED_BEFORE_THE_THREAD_SETTING = "numpy" in sys.modules  # tests/test_repository.py: must stay False

REPO = Path(__file__).resolve().parents[1]


def experiment_script(name: str):
    """The module of the script ``experiments/<name>.py`` (scripts, not part of the package)."""
    import importlib

    sys.path.insert(0, str(REPO / "experiments"))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.pop(0)


@pytest.fixture(scope="session")
def study():
    """The RL study: :mod:`swimenv.study`'s names plus its entry point's (``experiments/rl_vs_expert.py``,
    a script, not part of the package: ``parse_args``, ``main``)."""
    import types

    import swimenv.study as pkg

    rl_vs_expert = experiment_script("rl_vs_expert")
    names = {n: getattr(pkg, n) for n in pkg.__all__}
    names.update(parse_args=rl_vs_expert.parse_args, main=rl_vs_expert.main)
    return types.SimpleNamespace(**names)
