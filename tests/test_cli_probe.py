"""The CLI probe (issue 19): a table of commands with the exit code and the words of the message each
must give. Every subcommand is probed with bad sizes, non-finite numbers, wrong types, missing or
damaged files, foreign env ids, contradictory flags and unwritable outputs.

Each refusal is one line on stderr ("swimenv CMD: error: ..."), exit code 2, nothing on stdout, no
traceback, and it names the thing that is wrong. Argparse's own refusals (a word where a number
goes, an unknown choice) exit 2 through SystemExit with a final "error:" line.

The commands run in-process through :func:`swimenv.cli.main` and are refused before any episode,
trial or solve starts, so the whole table runs in seconds. Unwritable outputs are paths under a
regular file (``FILE/sub/out``), which no user (root included) can create.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from swimenv.cli import main

ENV = "swimenv/Jellyfish-v0"
EXPERT = ["evaluate", "--policy", "expert", "--env", ENV, "--episodes", "1"]
DEMOS = ["demos", "--env", ENV, "--episodes", "1", "--out", "{tmp}/demos"]
TUNE = ["tune", "--env", ENV, "--trials", "1", "--timesteps", "64", "--storage", "sqlite:///{tmp}/t.db",
        "--log-folder", "{tmp}/tune"]
TRAIN = ["train", "--env", ENV, "--timesteps", "64", "--out", "{tmp}/run", "--no-progress"]
GIF = ["--out", "{tmp}/a.gif"]

# (id, argv, exit code, words the error line must hold (case-insensitive), words it must not hold)
CASES = [
    # ---- simulate: sizes, non-finite numbers, gaits outside the model, ignored flags, files
    ("sim-links-big", ["simulate", "--links", "1000"], 2, ["--links", "[2, 100]"], []),
    ("sim-links-small", ["simulate", "--links", "1"], 2, ["--links"], []),
    ("sim-links-word", ["simulate", "--links", "many"], "argparse", ["--links", "invalid int"], []),
    ("sim-omega-huge", ["simulate", "--omega", "1e9"], 2, ["--omega", "10000"], []),
    ("sim-omega-nan", ["simulate", "--omega", "nan"], 2, ["--omega", "finite"], []),
    ("sim-omega-neg", ["simulate", "--omega", "-3"], 2, ["--omega"], []),
    ("sim-rate", ["simulate", "--omega", "600", "--amplitude", "1"], 2, ["rad/s", "500"], []),
    ("sim-amplitude-huge", ["simulate", "--amplitude", "1e6"], 2, ["--amplitude"], []),
    ("sim-folds", ["simulate", "--amplitude", "20", "--wavenumber", "8"], 2, ["past pi"], []),
    ("sim-wavenumber-inf", ["simulate", "--wavenumber", "inf"], 2, ["--wavenumber", "finite"], []),
    ("sim-speed-neg-exp", ["simulate", "--speed", "-1e9"], 2, ["--speed", "1 m/s"], ["expected one argument"]),
    ("sim-speed-inf", ["simulate", "--speed", "-inf"], 2, ["--speed"], []),
    ("sim-speed-right", ["simulate", "--speed", "0.1"], 2, ["negative"], []),
    ("sim-periods-huge", ["simulate", "--periods", "1e9"], 2, ["--periods", "1000"], []),
    ("sim-dt-step", ["simulate", "--mode", "torque", "--dt", "1"], 2, ["--dt 1 s", "gait period"], ["torque does"]),
    ("sim-dt-stiff", ["simulate", "--mode", "torque", "--omega", "1", "--dt", "0.007"], 2,
     ["--dt", "lambda_max"], []),
    ("sim-dt-tiny", ["simulate", "--mode", "torque", "--dt", "1e-9"], 2, ["RK4 steps", "200000"], []),
    ("sim-dt-nan", ["simulate", "--mode", "torque", "--dt", "nan"], 2, ["--dt"], []),
    ("sim-dt-enforced", ["simulate", "--dt", "0.001"], 2, ["--dt", "--mode torque"], []),
    ("sim-torque-huge", ["simulate", "--mode", "torque", "--amplitude", "5"], 2, ["--amplitude", "N m"], []),
    ("sim-gait-nan-omega", ["simulate", "--gait", "{nan_gait}"], 2, ["{nan_gait}", "omega", "finite"],
     ["--omega must"]),
    ("sim-gait-and-omega", ["simulate", "--gait", "{good_gait}", "--omega", "10"], 2, ["--omega", "ignored"], []),
    ("sim-gait-and-amplitude", ["simulate", "--gait", "{good_gait}", "--amplitude", "0.1"], 2,
     ["--amplitude", "ignored"], []),
    ("sim-gait-fast", ["simulate", "--gait", "{fast_gait}"], 2, ["{fast_gait}", "rad/s"], []),
    ("sim-gait-short", ["simulate", "--gait", "{short_gait}"], 2, ["theta_phasor", "3 entries", "18"], []),
    ("sim-gait-bad-json", ["simulate", "--gait", "{bad_json}"], 2, ["not valid JSON"], []),
    ("sim-gait-binary", ["simulate", "--gait", "{binary}"], 2, ["not a text"], []),
    ("sim-gait-missing", ["simulate", "--gait", "{tmp}/none.json"], 2, ["none.json", "no such file"], []),
    ("sim-gait-dir", ["simulate", "--gait", "{tmp}"], 2, ["is a directory"], []),
    ("sim-gait-keys", ["simulate", "--gait", "{keyless}"], 2, ["missing", "theta_phasor"], []),
    # ---- solve
    ("solve-links-big", ["solve", "--links", "1000"], 2, ["--links", "100"], []),
    ("solve-harmonics-big", ["solve", "--model", "nonlinear", "--harmonics", "1000"], 2, ["--harmonics", "8"], []),
    ("solve-iter-big", ["solve", "--model", "nonlinear", "--max-iter", "100000000"], 2, ["--max-iter", "5000"], []),
    ("solve-starts-bilinear", ["solve", "--starts", "bogus"], 2, ["--starts", "--model nonlinear"], []),
    ("solve-iter-bilinear", ["solve", "--max-iter", "5"], 2, ["--max-iter", "--model nonlinear"], []),
    ("solve-rules-bilinear", ["solve", "--joint-limit", "1", "--harmonics", "2"], 2,
     ["--harmonics", "--joint-limit", "--model nonlinear"], []),
    ("solve-speed-nan", ["solve", "--speed", "nan"], 2, ["--speed"], []),
    ("solve-speed-huge", ["solve", "--speed", "-50"], 2, ["--speed", "1 m/s"], []),
    ("solve-bound-nan", ["solve", "--amplitude-bound", "nan"], 2, ["--amplitude-bound"], []),
    ("solve-bound-word", ["solve", "--amplitude-bound", "big"], 2, ["--amplitude-bound"], []),
    ("solve-cost", ["solve", "--cost", "bogus"], 2, ["unknown cost", "power"], []),
    ("solve-actuated", ["solve", "--actuated", "bogus"], 2, ["actuated"], []),
    ("solve-joint-limit", ["solve", "--model", "nonlinear", "--joint-limit", "5"], 2, ["--joint-limit", "3.14159"], []),
    ("solve-clearance-inf", ["solve", "--model", "nonlinear", "--contact-clearance", "inf"], 2,
     ["--contact-clearance", "finite"], []),
    ("solve-model-choice", ["solve", "--model", "quadratic"], "argparse", ["--model", "invalid choice"], []),
    # ---- table2 and figures
    ("table2-option", ["table2", "--bogus"], "argparse", ["unrecognized", "--bogus"], []),
    ("figures-points-big", ["figures", "--pareto-points", "1000000"], 2, ["--pareto-points", "100"], []),
    ("figures-points-small", ["figures", "--pareto-points", "1"], 2, ["--pareto-points"], []),
    ("figures-overwrite", ["figures", "--out", "{figdir}"], 2, ["already holds", "fig3_gaits.png", "--force"], []),
    ("figures-force-default", ["figures", "--force"], 2, ["--force", "--out"], []),
    ("figures-unwritable", ["figures", "--out", "{file}/sub"], 2, ["not a directory"], []),
    # ---- render
    ("render-foreign-env", ["render", "--env", "CartPole-v1", *GIF], 2, ["CartPole-v1", "swimenv id"], []),
    ("render-unknown-env", ["render", "--env", "swimenv/Nope-v0", *GIF], 2, ["unknown env id"], []),
    ("render-seconds-huge", ["render", "--seconds", "1e9", *GIF], 2, ["--seconds", "60"], []),
    ("render-seconds-nan", ["render", "--seconds", "nan", *GIF], 2, ["--seconds", "finite"], []),
    ("render-fps-inf", ["render", "--fps", "inf", *GIF], 2, ["--fps"], []),
    ("render-slowdown-neg", ["render", "--slowdown", "-1", *GIF], 2, ["--slowdown"], []),
    ("render-fps-tiny", ["render", "--fps", "1e-300", *GIF], 2, ["--fps", "0.1"], []),  # was a struct.error
    ("render-frames", ["render", "--seconds", "60", "--fps", "100", *GIF], 2, ["frames", "5000"], []),
    ("render-size", ["render", "--size", "0x0", *GIF], 2, ["--size"], []),
    ("render-size-word", ["render", "--size", "axb", *GIF], 2, ["--size", "480x360"], []),
    ("render-png", ["render", "--out", "{tmp}/x.png"], 2, [".gif"], []),
    ("render-unwritable", ["render", "--out", "{file}/sub/a.gif"], 2, ["--out", "not a directory"], []),
    ("render-out-dir", ["render", "--out", "{gifdir}"], 2, ["--out", "is a directory"], []),
    ("render-cost", ["render", "--cost", "bogus", "--seconds", "0.01", *GIF], 2, ["cost", "power"], []),
    ("render-seed", ["render", "--seed", "-1", "--seconds", "0.01", *GIF], 2, ["seed"], []),
    ("render-mode-choice", ["render", "--action-mode", "gait", *GIF], "argparse", ["--action-mode"], []),
    # ---- evaluate
    ("eval-foreign-env", ["evaluate", "--policy", "expert", "--env", "CartPole-v1"], 2, ["CartPole-v1", "swimenv id"],
     []),
    ("eval-unknown-env", ["evaluate", "--policy", "expert", "--env", "Nope-v9"], 2, ["unknown env id"], []),
    ("eval-no-env", ["evaluate", "--policy", "expert"], 2, ["--env"], []),
    ("eval-stochastic-expert", [*EXPERT, "--stochastic"], 2, ["--stochastic", "deterministic"], []),
    ("eval-mode-contradiction", [*EXPERT, "--mode", "servo", "--env-kwarg", "action_mode=torque"], 2,
     ["--mode servo", "action_mode=torque", "contradicts"], []),
    ("eval-cost-contradiction", [*EXPERT, "--cost", "torque", "--env-kwarg", "cost=power"], 2, ["contradicts"], []),
    ("eval-expert-gait", [*EXPERT, "--env-kwarg", "action_mode=gait"], 2, ["action_mode", "'gait'", "expert"],
     ["shape"]),
    ("eval-episodes-zero", ["evaluate", "--policy", "expert", "--env", ENV, "--episodes", "0"], 2, ["--episodes"], []),
    ("eval-episodes-big", ["evaluate", "--policy", "expert", "--env", ENV, "--episodes", "100000000"], 2,
     ["--episodes", "4096"], []),
    ("eval-body-steps", [*EXPERT, "--env-kwarg", "episode_seconds=1e4"], 2, ["body-steps", "2e+06"], []),
    ("eval-links-big", [*EXPERT, "--env-kwarg", "n_links=1000"], 2, ["n_links", "100"], []),
    ("eval-links-inf", [*EXPERT, "--env-kwarg", "n_links=1e400"], 2, ["n_links"], ["raised from the environment"]),
    ("eval-links-type", [*EXPERT, "--env-kwarg", "n_links=abc"], 2, ["n_links"], []),
    ("eval-cost-type", [*EXPERT, "--env-kwarg", "cost=null"], 2, ["cost"], []),
    ("eval-kwarg-unknown", [*EXPERT, "--env-kwarg", "bogus=1"], 2, ["bogus"], []),
    ("eval-kwarg-syntax", [*EXPERT, "--env-kwarg", "noequals"], 2, ["KEY=VALUE"], []),
    ("eval-transient-nan", [*EXPERT, "--transient", "nan"], 2, ["--transient", "finite"], []),
    ("eval-damaged-model", ["evaluate", "--policy", "{bad_zip}", "--env", ENV, "--episodes", "1"], 2,
     ["{bad_zip}", "not a stable-baselines3 model"], []),
    ("eval-missing-model", ["evaluate", "--policy", "{tmp}/none.zip", "--env", ENV], 2, ["not found"], []),
    ("eval-empty-run", ["evaluate", "--policy", "{emptydir}", "--env", ENV], 2, ["no model"], []),
    ("eval-damaged-record", ["evaluate", "--policy", "{run_badjson}", "--episodes", "1"], 2,
     ["cannot read", "run.json"], []),
    ("eval-run-foreign-env", ["evaluate", "--policy", "{run_foreign}", "--episodes", "1"], 2,
     ["env_id", "CartPole-v1", "swimenv id"], []),
    # ---- demos
    ("demos-foreign-env", ["demos", "--env", "CartPole-v1", "--episodes", "1", "--out", "{tmp}/d"], 2,
     ["CartPole-v1", "swimenv id"], []),
    ("demos-episodes-zero", ["demos", "--env", ENV, "--episodes", "0", "--out", "{tmp}/d"], 2, ["--episodes"], []),
    ("demos-episodes-big", ["demos", "--env", ENV, "--episodes", "100000000", "--out", "{tmp}/d"], 2,
     ["--episodes", "4096"], []),
    ("demos-body-steps", ["demos", "--env", ENV, "--episodes", "4000", "--out", "{tmp}/d"], 2, ["body-steps"], []),
    ("demos-unwritable", ["demos", "--env", ENV, "--episodes", "1", "--out", "{file}/d"], 2, ["not a directory"], []),
    ("demos-dataset-id", [*DEMOS, "--dataset-id", "bad id!!"], 2, ["--dataset-id", "bad id!!"], []),
    ("demos-dataset-version", [*DEMOS, "--dataset-id", "noversion"], 2, ["--dataset-id", "-vN"], []),
    ("demos-damaged-folder", ["demos", "--env", ENV, "--episodes", "1", "--out", "{damaged_demos}"], 2,
     ["--out", "minari cannot list"], []),
    ("demos-mode-contradiction", [*DEMOS, "--mode", "servo", "--env-kwarg", "action_mode=torque"], 2,
     ["contradicts"], []),
    ("demos-gait-mode", [*DEMOS, "--env-kwarg", "action_mode=gait"], 2, ["'gait'"], ["shape"]),
    ("demos-seed", [*DEMOS, "--seed", "-1", "--env-kwarg", "episode_seconds=0.01"], 2, ["seed"], []),
    # ---- tune
    ("tune-foreign-env", ["tune", "--env", "CartPole-v1", "--storage", "sqlite:///{tmp}/t.db"], 2,
     ["CartPole-v1", "swimenv id"], []),
    ("tune-storage-scheme", [*TUNE, "--storage", "bogus://x"], 2, ["bogus", "unknown database scheme"], []),
    ("tune-storage-path", [*TUNE, "--storage", "{tmp}/t.db"], 2, ["storage", "SQLAlchemy URL"], []),
    ("tune-storage-folder", [*TUNE, "--storage", "sqlite:///{tmp}/none/t.db"], 2, ["does not exist"], []),
    ("tune-storage-damaged", [*TUNE, "--storage", "sqlite:///{bad_zip}"], 2, ["not a usable Optuna database"],
     ["internal error"]),
    ("tune-trials-zero", [*TUNE, "--trials", "0"], 2, ["trials", "[1, 1000]"], []),
    ("tune-trials-big", [*TUNE, "--trials", "100000000"], 2, ["trials"], []),
    ("tune-timesteps-big", [*TUNE, "--timesteps", "1000000000000"], 2, ["timesteps"], []),
    ("tune-jobs-big", [*TUNE, "--n-jobs", "1000"], 2, ["n_jobs"], []),
    ("tune-evaluations", [*TUNE, "--n-evaluations", "100", "--timesteps", "10"], 2, ["n_evaluations"], []),
    ("tune-n-envs", [*TUNE, "--hyper", "n_envs=100000000"], 2, ["n_envs", "64"], []),
    ("tune-gamma", [*TUNE, "--hyper", "gamma=2"], 2, ["gamma", "(0, 1]"], []),
    ("tune-hyper-unknown", [*TUNE, "--hyper", "bogus=1"], 2, ["unknown hyperparameter", "bogus"], []),
    ("tune-policy-kwargs", [*TUNE, "--hyper", "policy_kwargs=x"], 2, ["--hyper policy_kwargs"], []),  # NameError
    ("tune-bad-yaml", [*TUNE, "--config", "{bad_yaml}"], 2, ["{bad_yaml}", "not valid YAML"], []),
    ("tune-binary-yaml", [*TUNE, "--config", "{binary}"], 2, ["{binary}"], []),
    ("tune-missing-config", [*TUNE, "--config", "{tmp}/none.yml"], 2, ["none.yml"], []),
    ("tune-algo", [*TUNE, "--algo", "bogus"], 2, ["bogus"], []),
    ("tune-startup-ignored", [*TUNE, "--sampler", "random", "--pruner", "none", "--n-startup-trials", "3"], 2,
     ["--n-startup-trials", "ignored"], []),
    ("tune-mode-contradiction", [*TUNE, "--mode", "servo", "--env-kwarg", "action_mode=torque"], 2,
     ["contradicts"], []),
    ("tune-unwritable-log", [*TUNE, "--log-folder", "{file}/logs"], 2, ["--log-folder", "not a directory"], []),
    ("tune-unwritable-out", [*TUNE, "--config-out", "{file}/best.yml"], 2, ["--config-out", "not a directory"], []),
    ("tune-mode-choice", [*TUNE, "--mode", "residual"], "argparse", ["--mode", "invalid choice"], []),
    # ---- train (its own checks: swimenv/rl/train.py)
    ("train-foreign-env", ["train", "--env", "CartPole-v1", "--timesteps", "64", "--out", "{tmp}/r1"], 2,
     ["CartPole-v1"], []),
    ("train-gamma", [*TRAIN, "--hyper", "gamma=2"], 2, ["gamma"], []),
    ("train-verbose", [*TRAIN, "--verbose", "5"], 2, ["--verbose"], []),
    ("train-mode-contradiction", [*TRAIN, "--mode", "torque", "--env-kwarg", "action_mode=servo"], 2,
     ["action_mode", "contradicts"], []),
    ("train-n-envs", [*TRAIN, "--n-envs", "100000000"], 2, ["4096"], []),
    ("train-timesteps", [*TRAIN, "--timesteps", "-5"], 2, ["--timesteps"], []),
    ("train-save-seconds", [*TRAIN, "--save-seconds", "nan"], 2, ["--save-seconds"], []),
    ("train-bad-yaml", [*TRAIN, "--config", "{bad_yaml}"], 2, ["YAML"], []),
    ("train-unwritable", ["train", "--env", ENV, "--timesteps", "64", "--out", "{file}/run", "--no-progress"], 2,
     ["not a directory"], []),
]


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, str]:
    """The files the table refers to by ``{name}``: damaged, missing, foreign, unwritable."""
    tmp = tmp_path_factory.mktemp("probe")
    f: dict[str, str] = {"tmp": str(tmp)}

    def put(name: str, content, suffix: str) -> None:
        p = tmp / f"{name}{suffix}"
        if isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content)
        f[name] = str(p)

    pair = [[0.3, 0.0]]
    put("nan_gait", '{"omega": NaN, "theta_phasor": [[0.1, 0.0]]}', ".json")
    put("good_gait", json.dumps({"omega": 40.0, "theta_phasor": pair * 18, "torque_phasor": pair * 17}), ".json")
    put("fast_gait", json.dumps({"omega": 1e4, "theta_phasor": pair * 18}), ".json")  # 3000 rad/s links
    put("short_gait", json.dumps({"omega": 40.0, "theta_phasor": pair * 3}), ".json")
    put("keyless", json.dumps({"omega": 40.0}), ".json")
    put("bad_json", "{not json", ".json")
    put("binary", b"\x89PNG\r\n\x1a\n\x00\xff\xfe\x80", ".bin")
    put("bad_zip", "garbage, not a zip archive", ".zip")
    put("bad_yaml", ": [\n", ".yml")
    put("file", "a regular file: no folder can be created under it", ".txt")
    figdir = tmp / "figs"
    figdir.mkdir()
    (figdir / "fig3_gaits.png").write_bytes(b"tracked figure")
    f["figdir"] = str(figdir)
    (tmp / "d.gif").mkdir()
    f["gifdir"] = str(tmp / "d.gif")
    (tmp / "empty").mkdir()
    f["emptydir"] = str(tmp / "empty")
    # run folders: a damaged run.json, and one that names a foreign env (refused before the model loads)
    for name, record in (("run_badjson", "{bad"), ("run_foreign", json.dumps({"env_id": "CartPole-v1", "algo": "ppo",
                                                                            "env_kwargs": {}}))):
        (tmp / name).mkdir()
        (tmp / name / "run.json").write_text(record)
        (tmp / name / "model.zip").write_bytes(b"not loaded")
        f[name] = str(tmp / name)
    # what a recording refused by minari left behind before issue 19: a dataset folder with a bad id
    (tmp / "damaged" / "a" / "b-v0" / "data").mkdir(parents=True)
    f["damaged_demos"] = str(tmp / "damaged")
    return f


def _fill(items: list[str], files: dict[str, str]) -> list[str]:
    return [s.format(**files) for s in items]


@pytest.mark.parametrize("argv,code,words,absent", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_probe(argv, code, words, absent, files, capsys):
    argv, words, absent = _fill(argv, files), _fill(words, files), _fill(absent, files)
    capsys.readouterr()
    if code == "argparse":
        with pytest.raises(SystemExit) as exc:
            main(argv)
        rc = exc.value.code
        code = 2
    else:
        rc = main(argv)
    out, err = capsys.readouterr()
    assert "Traceback" not in err, err
    errors = [ln for ln in err.strip().splitlines() if "error:" in ln]
    assert rc == code, (rc, err[-2000:])
    assert out == "", out[-2000:]
    assert len(errors) == 1, err[-2000:]
    line = errors[0]
    assert line.startswith("swimenv"), line
    for w in words:
        assert w.lower() in line.lower(), (w, line)
    for w in absent:
        assert w.lower() not in line.lower(), (w, line)


def test_the_table_covers_every_subcommand():
    from swimenv.cli import COMMANDS

    probed = {c[1][0] for c in CASES}
    assert probed == set(COMMANDS), set(COMMANDS) - probed


def test_refused_figures_are_left_untouched(files, capsys):
    assert main(["figures", "--out", files["figdir"]]) == 2
    assert (Path(files["figdir"]) / "fig3_gaits.png").read_bytes() == b"tracked figure"
