"""The architecture: physics and solver work without gymnasium; nothing below the RL layer imports torch."""

import subprocess
import sys
import textwrap


def run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=120)


def test_physics_and_solver_work_without_gymnasium_or_torch():
    res = run("""
        import sys
        sys.modules["gymnasium"] = None  # any import of gymnasium now raises ImportError
        sys.modules["torch"] = None
        sys.modules["stable_baselines3"] = None
        from swimenv.model import u_posture, Chain
        from swimenv.model.bilinear import bilinearize
        from swimenv.gait import solve_gait
        import swimenv.expert.reference, swimenv.costs
        sol = solve_gait(u_posture(), "power")
        assert 39 < sol.omega < 40.5, sol.omega
        print("ok")
    """)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().endswith("ok")


def test_envs_and_expert_do_not_import_torch():
    res = run("""
        import sys
        import gymnasium as gym
        import swimenv
        from swimenv.expert import ExpertPolicy
        env = gym.make("swimenv/Jellyfish-v0", episode_seconds=0.01)
        obs, _ = env.reset(seed=0)
        ExpertPolicy.from_env(env).predict(obs)
        gym.make_vec("swimenv/Leech-v0", num_envs=2, vectorization_mode="vector_entry_point")
        bad = [m for m in ("torch", "stable_baselines3") if m in sys.modules]
        assert not bad, bad
        print("ok")
    """)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().endswith("ok")


def test_cli_help_does_not_import_torch():
    res = run("""
        import sys
        from swimenv.cli import build_parser
        build_parser()
        assert "torch" not in sys.modules
        print("ok")
    """)
    assert res.returncode == 0, res.stderr
