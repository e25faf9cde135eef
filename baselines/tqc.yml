# TQC (sb3-contrib) hyperparameters for the swimenv envs, in rl-baselines3-zoo's format (keys as ppo.yml).
#
# Start: rl-zoo's MuJoCo TQC entries (Swimmer-v4: sb3-contrib defaults, learning_starts 1e4,
# gamma 0.999; 5 quantile critics x 25 quantiles, 2 dropped per net). The changes are those of
# sac.yml, for the same reasons: gamma 0.9995 at 1 ms (torque) / 0.9975 at 5 ms (servo) = a 2 s
# horizon; n_envs 16 with train_freq 1, gradient_steps 2 (one update per 8 env steps at 1 ms,
# sac.yml); buffer 3e5; learning_starts 4000; log_std_init -3.5 and target_entropy -35 (sd 0.03
# per joint: larger random torques kill the torque-mode bodies); reward normalised, NOT clipped
# (clip_reward 1e9, ppo.yml); ent_coef auto_0.001 (sac.yml: alpha = 1 lets the entropy term swamp
# the normalised Q-values); sde_sample_freq for --noise gsde. Critics: sb3-contrib's defaults
# (2 critics of [256, 256], 25 quantiles each).

swimenv/Jellyfish-v0: &torque
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  n_envs: 16
  normalize: "{'norm_obs': True, 'norm_reward': True, 'clip_reward': 1.0e9}"
  learning_rate: !!float 3e-4
  buffer_size: 300000
  learning_starts: 4000
  batch_size: 256
  tau: 0.005
  gamma: 0.9995
  train_freq: 1
  gradient_steps: 2
  ent_coef: auto_0.001
  target_entropy: -35.0
  top_quantiles_to_drop_per_net: 2
  sde_sample_freq: 64
  policy_kwargs: "dict(log_std_init=-3.5, net_arch=[256, 256], n_critics=2)"

swimenv/Jellyfish-v0:torque:
  <<: *torque

swimenv/Jellyfish-v0:servo: &servo
  <<: *torque
  env_kwargs: {action_mode: servo}
  gamma: 0.9975
  sde_sample_freq: 16

swimenv/Leech-v0:
  <<: *torque

swimenv/Leech-v0:torque:
  <<: *torque

swimenv/Leech-v0:servo:
  <<: *servo

# Stand-in used by tests/test_offpolicy.py.
Pendulum-v1:
  n_timesteps: !!float 600
  policy: MlpPolicy
  n_envs: 2
  normalize: "{'norm_obs': True, 'norm_reward': True, 'clip_reward': 1.0e9}"
  buffer_size: 5000
  learning_starts: 100
  batch_size: 32
  gamma: 0.98
  train_freq: 1
  gradient_steps: 1
  sde_sample_freq: 8
  policy_kwargs: "dict(net_arch=[32, 32], n_critics=2, n_quantiles=5)"
