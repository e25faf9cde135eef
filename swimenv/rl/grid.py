"""The experiment grid on Ray (issue 13): every training or evaluation cell is a Ray task with
``num_cpus=1``.

:class:`RayScheduler` runs *jobs* (JSON-able dicts) of a job script: each task starts
``python SCRIPT --_job '<json>'`` in its own process (one thread: ``OPENBLAS_NUM_THREADS`` etc. = 1)
from the script's folder, with its stderr in ``<job["dir"]>/job.log``, and returns the job's
stdout and exit code. The task is a process, not a function, so a job is exactly what the study's
own ``--_job`` mode runs, and nothing of the driver's interpreter (torch threads, imported
modules) leaks into it.

* Embedded default: ``address=None`` starts a local Ray instance with ``num_cpus`` CPUs (the
  machine's cores by default), so at most that many jobs run at once.
* ``address="auto"`` (a cluster started with ``ray start``) or ``"ray://HOST:PORT"`` (Ray Client)
  runs the same jobs on a Ray cluster. Every node must see the same checkout at the same path and
  the same runs/results folder (a shared file system): the jobs read and write their run folders
  there, and the driver rebuilds the table from them.

Progress: a line when a job is queued and when it ends (with its wall time), the job's own output
as it comes (Ray forwards it), and every ``heartbeat`` seconds a line listing the running jobs,
each training's steps (from the job's ``@progress <steps> <total>`` lines) and elapsed time.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["RayScheduler", "JobOutcome", "run_job_process"]

_THREAD_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@dataclass(frozen=True)
class JobOutcome:
    """A finished job: the job, its exit code, its stdout, its wall time (s) and the node it ran on."""

    job: dict
    returncode: int
    stdout: str
    seconds: float
    node: str = ""


PROGRESS_FILE = "progress.txt"


def run_job_process(script: str, job: dict, cwd: str, progress_prefix: str = "@progress") -> tuple[int, str, float, str]:
    """Run one job as ``python script --_job <json>`` in ``cwd``; returns (exit code, stdout,
    seconds, host). Executed inside a Ray task (or directly).

    The job's stdout is read as it comes: a line starting with ``progress_prefix`` replaces
    ``<job dir>/progress.txt`` (what the driver's heartbeat shows; the folder is shared on a
    cluster), every other line is printed (Ray forwards it to the driver) and returned."""
    import socket

    t0 = time.time()
    env = {**os.environ, **_THREAD_ENV}
    d = Path(cwd) / job["dir"]
    d.mkdir(parents=True, exist_ok=True)
    lines = []
    with open(d / "job.log", "a") as logf:
        proc = subprocess.Popen([sys.executable, script, "--_job", json.dumps(job)], cwd=cwd, env=env,
                                stdout=subprocess.PIPE, stderr=logf, text=True, bufsize=1)
        for line in proc.stdout:
            line = line.rstrip("\n")
            if line.startswith(progress_prefix):
                tmp = d / (PROGRESS_FILE + ".tmp")
                tmp.write_text(line[len(progress_prefix):].strip())
                os.replace(tmp, d / PROGRESS_FILE)
            elif line.strip():
                print(line, flush=True)
                lines.append(line)
        proc.wait()
    return proc.returncode, "\n".join(lines), time.time() - t0, socket.gethostname()


@dataclass
class RayScheduler:
    """Runs jobs of ``script`` as Ray tasks (``num_cpus=1`` each); see the module docstring.

    :param script: the job script (absolute path; the same path on every node of a cluster).
    :param cwd: the jobs' working directory (default: the driver's), against which relative
        ``job["dir"]`` paths resolve; the same path on every node.
    :param address: ``None`` (embedded local Ray), ``"auto"`` or ``"ray://HOST:PORT"``.
    :param num_cpus: CPUs of the embedded instance (default: the machine's); ignored on a cluster.
    :param label: ``job -> str``, the name of a job in progress lines.
    :param progress_prefix: the job's progress lines (``<prefix> <steps> <total>``) on its stdout.
    :param heartbeat: seconds between progress lines while jobs run.
    """

    script: str
    cwd: str | None = None
    address: str | None = None
    num_cpus: int | None = None
    label: Callable[[dict], str] = lambda job: job.get("dir", "?")
    heartbeat: float = 10.0
    progress_prefix: str = "@progress"
    printer: Callable[[str], None] = lambda line: print(line, flush=True)
    running: dict = field(default_factory=dict)
    failed: list = field(default_factory=list)
    finished: list = field(default_factory=list)

    def __post_init__(self) -> None:
        import ray

        if self.address is not None and not (self.address == "auto" or self.address.startswith("ray://")):
            raise ValueError(f"address must be None (embedded Ray), 'auto' or 'ray://HOST:PORT', got {self.address!r}")
        if self.num_cpus is not None and (isinstance(self.num_cpus, bool) or self.num_cpus < 1):
            raise ValueError(f"num_cpus must be an integer >= 1, got {self.num_cpus!r}")
        self.script = str(Path(self.script).resolve())
        self.cwd = str(Path(self.cwd or os.getcwd()).resolve())
        os.environ.setdefault("RAY_COLOR_PREFIX", "0")  # plain "(run_job_process pid=...)" prefixes
        if not ray.is_initialized():
            if self.address is None:
                ray.init(num_cpus=self.num_cpus or os.cpu_count(), include_dashboard=False,
                         configure_logging=False, log_to_driver=True)
            else:
                ray.init(address=self.address, log_to_driver=True)
        self._remote = ray.remote(num_cpus=1, max_retries=0)(run_job_process)
        self._last_beat = time.time()

    def submit(self, job: dict) -> None:
        """Queue a job; Ray starts it when a CPU is free."""
        ref = self._remote.remote(self.script, job, self.cwd, self.progress_prefix)
        p = Path(self.cwd) / job["dir"] / PROGRESS_FILE
        if p.exists():
            p.unlink()
        self.running[ref] = (job, time.time())
        self.printer(f"queued: {self.label(job)}")

    def poll(self, timeout: float = 0.0) -> list[JobOutcome]:
        """Collect the jobs that finished (waiting up to ``timeout`` s); print their lines."""
        import ray

        done = []
        if self.running:
            ready, _ = ray.wait(list(self.running), num_returns=len(self.running), timeout=timeout)
            for ref in ready:
                job, t0 = self.running.pop(ref)
                try:
                    code, out, secs, node = ray.get(ref)
                except Exception as exc:  # noqa: BLE001 - a task that could not run counts as failed
                    code, out, secs, node = -1, f"{type(exc).__name__}: {exc}", time.time() - t0, ""
                res = JobOutcome(job, code, out, secs, node)
                done.append(res)
                if code != 0:
                    self.failed.append(job)
                    self.printer(f"failed (exit {code}) after {secs:.0f} s: {self.label(job)}; "
                                 f"see {Path(self.cwd) / job['dir'] / 'job.log'}")
                else:
                    self.finished.append(res)
                    self.printer(f"finished in {secs / 60:.1f} min: {self.label(job)}")
        now = time.time()
        if self.running and now - self._last_beat >= self.heartbeat:
            self._last_beat = now
            items = "; ".join(f"{self.label(j)} {self._progress(j)}({int(now - t0)} s)" for j, t0 in self.running.values())
            self.printer(f"[{time.strftime('%H:%M:%S')}] {len(self.finished) + len(self.failed)} done, "
                         f"{len(self.running)} queued or running: {items}")
        return done

    def _progress(self, job: dict) -> str:
        try:
            steps, total = (int(x) for x in (Path(self.cwd) / job["dir"] / PROGRESS_FILE).read_text().split()[:2])
        except (OSError, ValueError):
            return ""
        return f"{steps:,}/{total:,} steps "

    def wait(self) -> None:
        """Block until every submitted job has finished, with progress lines."""
        while self.running:
            self.poll(timeout=1.0)

    def shutdown(self) -> None:
        import ray

        if ray.is_initialized():
            ray.shutdown()
