"""The experiment grid on Ray (issue 13): jobs run as Ray tasks on an embedded local instance,
at most num_cpus at once, with their output, failures and progress reported."""

from __future__ import annotations

import json
import textwrap

import pytest

ray = pytest.importorskip("ray")

from swimenv.rl.grid import RayScheduler  # noqa: E402

SCRIPT = textwrap.dedent('''
    import json, os, sys, time
    job = json.loads(sys.argv[sys.argv.index("--_job") + 1])
    t0 = time.time()
    print("@progress 5 10", flush=True)
    time.sleep(job["sleep"])
    with open(os.path.join(job["dir"], "out.json"), "w") as f:
        json.dump({"x2": 2 * job["x"], "t0": t0, "t1": time.time(), "threads": os.environ["OPENBLAS_NUM_THREADS"]}, f)
    print(f"job {job['x']} done")
    if job["x"] < 0:
        print("negative x", file=sys.stderr)
        sys.exit(3)
''')


def test_jobs_run_as_ray_tasks_two_at_a_time(tmp_path):
    script = tmp_path / "job.py"
    script.write_text(SCRIPT)
    lines: list[str] = []
    sched = RayScheduler(str(script), cwd=str(tmp_path), num_cpus=2, heartbeat=0.0, printer=lines.append,
                         label=lambda j: f"x={j['x']}")
    try:
        jobs = [{"dir": f"runs/{k}", "x": x, "sleep": 1.5} for k, x in enumerate([1, 2, 3, -1])]
        for job in jobs:
            sched.submit(job)
        sched.wait()
    finally:
        sched.shutdown()
    assert [j["x"] for j in sched.failed] == [-1]
    assert sorted(r.job["x"] for r in sched.finished) == [1, 2, 3]
    outs = [json.loads((tmp_path / j["dir"] / "out.json").read_text()) for j in jobs]
    assert [o["x2"] for o in outs] == [2, 4, 6, -2] and {o["threads"] for o in outs} == {"1"}
    # never more than num_cpus = 2 jobs at once: at every job's start, at most 2 are in progress
    for o in outs:
        assert sum(p["t0"] <= o["t0"] + 0.05 < p["t1"] for p in outs) <= 2
    assert "negative x" in (tmp_path / "runs/3/job.log").read_text()
    assert any(line.startswith("finished in") and "x=2" in line for line in lines)
    assert any("failed (exit 3)" in line and "x=-1" in line for line in lines)
    assert any("queued or running" in line for line in lines)  # the heartbeat
    assert any("5/10 steps" in line for line in lines)  # the heartbeat shows a job's progress
    assert [r.stdout for r in sorted(sched.finished, key=lambda r: r.job["x"])] == [f"job {x} done" for x in (1, 2, 3)]


def test_bad_address_is_refused(tmp_path):
    with pytest.raises(ValueError, match="address"):
        RayScheduler(str(tmp_path / "job.py"), address="localhost:6379")
