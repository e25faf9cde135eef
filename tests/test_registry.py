"""The RL layer's registry (issue 18, item 4): one module names the algorithms, training modes and
exploration noises; the others import them, and the CLI offers exactly them."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from swimenv.rl import registry

REPO = Path(__file__).resolve().parents[1]
RL = REPO / "swimenv" / "rl"


def _code_strings(path: Path) -> list[tuple[int, str]]:
    """The string constants of a module that are not docstrings, with their line numbers."""
    tree = ast.parse(path.read_text())
    docs = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                docs.add(id(first.value))
    return [(n.lineno, n.value) for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in docs]


def test_only_the_registry_spells_the_algorithm_names():
    # every module of swimenv/rl and the train command; rl/tune.py (the tuner, another room's) aside
    files = [p for p in sorted(RL.glob("*.py")) if p.name not in ("registry.py", "tune.py")]
    files.append(REPO / "swimenv" / "commands" / "train.py")
    assert len(files) >= 14
    names = set(registry.ALGO_NAMES)
    found = [(p.name, line, s) for p in files for line, s in _code_strings(p) if s in names]
    assert not found, f"algorithm names outside swimenv/rl/registry.py: {found}"


def test_only_the_registry_spells_the_training_modes():
    # the modules that train (the env's own action_mode values, which some modes share, are the env's)
    files = [RL / f for f in ("records.py", "config.py", "train.py", "callbacks.py", "resume.py", "noise.py")]
    files.append(REPO / "swimenv" / "commands" / "train.py")
    found = [(p.name, line, s) for p in files for line, s in _code_strings(p) if s in set(registry.MODES)]
    assert not found, f"training modes outside swimenv/rl/registry.py: {found}"


def test_registry_tables_agree_and_the_classes_load():
    assert registry.ALGO_NAMES == ("ppo", "sac", "td3", "tqc", "crossq")
    assert set(registry.SUPPORTED_NOISES) == set(registry.ALGO_NAMES)
    assert all(set(n) <= set(registry.NOISES) and registry.DEFAULT_NOISE in n
               for n in registry.SUPPORTED_NOISES.values())
    assert set(registry.OFF_POLICY_ALGOS) == set(registry.ALGO_NAMES) - {"ppo"}
    assert registry.MODES == ("torque", "servo", "residual", "gait", "oscillator")
    from swimenv.envs.config import ACTION_MODES  # every mode acts through one of the env's action modes

    assert {registry.mode_env_kwargs(m)["action_mode"] for m in registry.MODES} == set(ACTION_MODES)
    assert registry.mode_env_kwargs("residual") == {"action_mode": "torque"}
    assert set(registry.TUNE_MODES) <= set(registry.MODES) and registry.DEMOS_MODE in registry.MODES
    for algo in registry.ALGO_NAMES:  # each has its hyperparameter file
        assert (REPO / "baselines" / f"{algo}.yml").is_file()
    pytest.importorskip("sb3_contrib")
    assert [registry.ALGOS[a].__name__ for a in registry.ALGO_NAMES] == ["PPO", "SAC", "TD3", "TQC", "CrossQ"]
    with pytest.raises(ValueError, match="--algo must be one of ppo, sac, td3, tqc, crossq, got 'a2c'"):
        registry.check_algo("a2c")
    with pytest.raises(ValueError, match="--mode must be one of torque, servo, residual, gait, oscillator, got 'x'"):
        registry.check_mode("x")


def test_the_old_import_paths_still_work():
    from swimenv.rl import noise, records, train

    assert records.ALGOS is registry.ALGOS and train.ALGOS is registry.ALGOS and records.MODES is registry.MODES
    assert noise.SUPPORTED_NOISES is registry.SUPPORTED_NOISES and noise.NOISES is registry.NOISES
    assert records.mode_env_kwargs is registry.mode_env_kwargs
    for name in ("make_venv", "resolve_hyperparams", "train", "TrainingInterrupted", "RunExistsError",
                 "RecordError", "TrainResult", "wrap_mode", "latest_checkpoint", "_core_of_venv", "SAVE_SECONDS"):
        assert hasattr(train, name), name


def test_the_train_command_offers_the_registry_names():
    code = ("import sys; from swimenv.cli import build_parser; p = build_parser(); "
            "a = {x.dest: x for x in p._subparsers._group_actions[0].choices['train']._actions}; "
            "print(a['algo'].choices, a['mode'].choices, a['noise'].choices); "
            "print('torch' in sys.modules or 'stable_baselines3' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    lines = out.stdout.strip().splitlines()
    assert lines[0] == f"{list(registry.ALGO_NAMES)} {list(registry.MODES)} {list(registry.NOISES)}"
    assert lines[1] == "False"  # the registry is light: --help imports neither torch nor SB3
