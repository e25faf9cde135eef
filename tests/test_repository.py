"""The repository stays small and portable (issue 18): no committed file over 2 MB, and no committed
zip archive or JSON record that holds an absolute path of the machine that wrote it.

Checkpoints, replay buffers and logs are not committed (``.gitignore``); each study run keeps its
records and its final policy (``model.zip`` + ``model.vecnormalize.pkl``).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
MAX_BYTES = 2_000_000
# an absolute POSIX path with at least two components, or a Windows drive path
ABSOLUTE = re.compile(r"^(/[^/\s]+/[^\s]*|[A-Za-z]:[\\/].+)$")


def _tracked() -> list[Path]:
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    out = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=True).stdout
    return [REPO / p for p in out.decode().split("\0") if p and (REPO / p).is_file()]


def absolute_paths(obj) -> list[str]:
    """Every string in a JSON value that is an absolute file-system path."""
    if isinstance(obj, str):
        return [obj] if ABSOLUTE.match(obj) else []
    if isinstance(obj, dict):
        return [p for v in obj.values() for p in absolute_paths(v)]
    if isinstance(obj, list):
        return [p for v in obj for p in absolute_paths(v)]
    return []


def test_the_detector_finds_absolute_paths_and_nothing_else():
    assert absolute_paths({"a": ["/work/main/runs/x", {"b": "C:\\runs\\x"}], "c": "runs/x"}) == [
        "/work/main/runs/x", "C:\\runs\\x"]
    assert absolute_paths({"unit": "m/s", "ratio": "1/2", "n": 3, "root": "/"}) == []


def test_no_committed_file_is_over_2_MB():
    big = [(str(p.relative_to(REPO)), p.stat().st_size) for p in _tracked() if p.stat().st_size > MAX_BYTES]
    assert not big, f"committed files over {MAX_BYTES / 1e6:g} MB (commit final policies, not checkpoints): {big}"


def test_no_committed_zip_or_json_holds_an_absolute_path():
    bad = []
    for p in _tracked():
        rel = str(p.relative_to(REPO))
        if p.suffix == ".json":
            found = absolute_paths(json.loads(p.read_text()))
        elif p.suffix == ".zip":
            with zipfile.ZipFile(p) as z:
                # SB3 archives: `data` is JSON (tensorboard_log among its keys); the rest is binary
                found = absolute_paths(json.loads(z.read("data"))) if "data" in z.namelist() else []
        else:
            continue
        if found:
            bad.append((rel, found[:2]))
    assert not bad, f"absolute paths in committed records (write paths relative to the run or repo): {bad}"


def test_the_suite_runs_numpy_with_one_blas_thread():
    """tests/conftest.py sets OPENBLAS_NUM_THREADS=1 before numpy loads (OpenBLAS reads it once, at load): with
    two threads the suite took 760 s on CI's 2 cores (17 min of CPU), with one 529 s beside a training."""
    import conftest

    assert conftest.NUMPY_LOADED_BEFORE_THE_THREAD_SETTING is False
    assert "OPENBLAS_NUM_THREADS" in os.environ  # "1", or the value the caller exported
