"""The RL layer: the only part of swimenv that imports torch / stable-baselines3.

- :mod:`swimenv.rl.config`: rl-zoo-format hyperparameters (``baselines/*.yml``), no torch.
- :mod:`swimenv.rl.train`: resumable PPO training on the native vector env.
- :mod:`swimenv.rl.evaluate`: metrics of the expert and of trained agents in SI units.
- :mod:`swimenv.rl.residual`: expert action + bounded learned correction (a VecEnv wrapper).
- :mod:`swimenv.rl.vec_adapter`: the native Gymnasium vector env as an SB3 ``VecEnv``.

Importing this package imports nothing heavy; the submodules import torch / SB3 as needed.
"""
