# CrossQ (sb3-contrib) hyperparameters for the swimenv envs, in rl-baselines3-zoo's format (keys as ppo.yml).
#
# Start: rl-zoo's MuJoCo CrossQ entries (Swimmer-v4: learning_rate 1e-3, learning_starts 5000,
# policy_delay 3, net_arch pi [256, 256], qf [2048, 2048], gamma 0.999). Changes: gamma 0.9995 at
# 1 ms (torque) / 0.9975 at 5 ms (servo) (ppo.yml's 2 s horizon); n_envs 16, train_freq 1,
# gradient_steps 2 (one update per 8 env steps, sac.yml); critics [1024, 1024] (2048
# wide is ~4x slower on one CPU thread); buffer 3e5; learning_starts 4000; log_std_init -3.5 and
# target_entropy -35 (sd 0.03 per joint, sac.yml), ent_coef auto_0.001 (sac.yml); reward normalised, NOT clipped (clip_reward 1e9).
# CrossQ has no gSDE (--noise gsde is refused); --noise pink replaces its actor's squashed Gaussian
# sampling as for SAC.

swimenv/Jellyfish-v0: &torque
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  n_envs: 16
  normalize: "{'norm_obs': True, 'norm_reward': True, 'clip_reward': 1.0e9}"
  learning_rate: !!float 1e-3
  buffer_size: 300000
  learning_starts: 4000
  batch_size: 256
  gamma: 0.9995
  train_freq: 1
  gradient_steps: 2
  policy_delay: 3
  ent_coef: auto_0.001
  target_entropy: -35.0
  policy_kwargs: "dict(log_std_init=-3.5, net_arch=dict(pi=[256, 256], qf=[1024, 1024]))"

swimenv/Jellyfish-v0:torque:
  <<: *torque

swimenv/Jellyfish-v0:servo: &servo
  <<: *torque
  env_kwargs: {action_mode: servo}
  gamma: 0.9975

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
  policy_kwargs: "dict(net_arch=dict(pi=[32, 32], qf=[64, 64]))"
