"""The RL layer (imports torch / stable-baselines3, unlike the physics, the solver and the envs).

* :mod:`swimenv.rl.vec_adapter`: the native batched vector env as an SB3 ``VecEnv``
  (:class:`~swimenv.rl.vec_adapter.SB3VecEnvAdapter`, :func:`~swimenv.rl.vec_adapter.make_sb3_vec_env`).

Submodules are imported on use, so ``import swimenv.rl`` itself stays light.
"""
