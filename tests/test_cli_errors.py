"""Every bad input of issue 11's part 2 gives one line on stderr and exit code 2 (never a
traceback, never exit 0 with a wrong answer); one case per finding."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from swimenv.cli import build_parser, main

REPO = Path(__file__).resolve().parents[1]
ENV = "swimenv/Jellyfish-v0"


def _refused(capsys, argv: list[str], *needles: str) -> str:
    capsys.readouterr()
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    lines = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(lines) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def test_simulate_gait_file_without_the_keys(tmp_path, capsys):
    f = tmp_path / "g.json"
    f.write_text(json.dumps({"omega": 40.0}))
    _refused(capsys, ["simulate", "--gait", str(f)], "theta_phasor", "missing")
    f.write_text("{not json")
    _refused(capsys, ["simulate", "--gait", str(f)], "not valid JSON")


def test_render_size_zero(tmp_path, capsys):
    _refused(capsys, ["render", "--size", "0x0", "--out", str(tmp_path / "a.gif")], "--size")
    assert not (tmp_path / "a.gif").exists()


def test_unknown_env_ids(tmp_path, capsys):
    _refused(capsys, ["render", "--env", "swimenv/Nope-v0", "--out", str(tmp_path / "a.gif")], "unknown env id")
    _refused(capsys, ["evaluate", "--policy", "expert", "--env", "Nope-v9", "--episodes", "1"], "unknown env id")


def test_unknown_env_kwarg_and_hyperparameter(tmp_path, capsys):
    _refused(capsys, ["evaluate", "--policy", "expert", "--env", ENV, "--episodes", "1", "--env-kwarg", "bogus=1"],
             "bogus")
    _refused(capsys, ["train", "--env", ENV, "--timesteps", "64", "--out", str(tmp_path / "r"), "--no-progress",
                      "--hyper", "bogus=1"], "bogus", "unknown hyperparameter")
    assert not (tmp_path / "r").exists()


def test_solve_with_an_amplitude_bound_the_numerics_cannot_resolve(capsys):
    # 1e12 rad^2 gave a negative mean power (-1.05 W) and exit 0; the solver now detects it
    line = _refused(capsys, ["solve", "--amplitude-bound", "1e12"], "broke down", "amplitude bound")
    assert "<= 0" in line


def test_simulate_amplitude_nan(capsys):
    _refused(capsys, ["simulate", "--amplitude", "nan"], "--amplitude", "finite")


def test_evaluate_transient_longer_than_the_episode(capsys):
    _refused(capsys, ["evaluate", "--policy", "expert", "--env", ENV, "--episodes", "1", "--env-kwarg",
                      "episode_seconds=0.05", "--transient", "0.5"], "--transient", "no window")


def test_evaluate_a_servo_run_in_torque_mode_is_refused(tmp_path, capsys):
    run = tmp_path / "servo"
    assert main(["train", "--env", ENV, "--mode", "servo", "--timesteps", "64", "--out", str(run), "--no-progress",
                 "--eval-freq", "0", "--env-kwarg", "episode_seconds=0.05", "--hyper", "n_envs=2",
                 "--hyper", "n_steps=32", "--hyper", "batch_size=64", "--hyper", "n_epochs=1"]) == 0
    _refused(capsys, ["evaluate", "--policy", str(run), "--mode", "torque", "--episodes", "1"],
             "action_mode='servo'", "--mode applies to the expert")


def test_render_to_a_png_is_refused(tmp_path, capsys):
    _refused(capsys, ["render", "--out", str(tmp_path / "x.png")], ".gif")
    assert not (tmp_path / "x.png").exists()


def test_help_states_each_default_once():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, p in sub.choices.items():
        text = p.format_help()
        assert "(default: None)" not in text, name
        for block in re.split(r"\n  (?=-)", text):  # one option's help each
            assert block.lower().count("default") <= 1 or "(default:" not in block, (name, block)
    out = subprocess.run([sys.executable, "-m", "swimenv.cli", "train", "--help"], cwd=REPO, capture_output=True,
                         text=True, check=True).stdout
    assert "(default: the entry's) (default" not in " ".join(out.split())


@pytest.mark.parametrize("argv", [["simulate", "--links", "1000"], ["simulate", "--omega", "inf"]])
def test_more_bad_numbers(capsys, argv):
    _refused(capsys, argv, argv[1])


def test_a_directory_where_a_file_goes(tmp_path, capsys):
    _refused(capsys, ["simulate", "--gait", str(tmp_path)], "Is a directory")


def test_readme_table2_excerpt_is_the_commands_output(capsys):
    """The README's `swimenv table2` excerpt is the real output (the solve-time column aside)."""
    text = (REPO / "README.md").read_text()
    i = text.index("## Table II")
    excerpt = text[text.index("```\n", i) + 4: text.index("```", text.index("```\n", i) + 4)].rstrip("\n")
    assert main(["table2"]) == 0
    out = capsys.readouterr().out.rstrip("\n")

    def strip_time(block: str) -> list[str]:
        lines = block.splitlines()
        return [re.sub(r"\s+[0-9.]+$", "", ln) if re.match(r"^(power|bending_rate|torque_rate) .*(True|False)\s+[0-9.]+$", ln)
                else ln for ln in lines]

    assert strip_time(excerpt) == strip_time(out)
