# TD3 hyperparameters for the swimenv envs, in rl-baselines3-zoo's format (keys as ppo.yml).
#
# Start: rl-zoo's MuJoCo TD3 entries (Swimmer-v4: gamma 0.9999, learning_starts 1e4,
# noise_type normal, noise_std 0.1, learning_rate 1e-3, batch 256, net_arch [400, 300]).
# Changes, and why:
# * gamma 0.9995 at 1 ms (torque) / 0.9975 at 5 ms (servo): rl-zoo's horizon translated to our
#   control period, 2 s = one episode (ppo.yml).
# * n_envs 16, train_freq 1, gradient_steps 2: one update per 8 env steps at 1 ms (sac.yml).
# * noise_std 0.03 (rl-zoo's keys noise_type / noise_std; --noise white = NormalActionNoise,
#   --noise pink = pink.PinkActionNoise of the same sd): torque noise of 5-8% of the limit already
#   kills the torque-mode bodies (ppo.yml), 0.1 would.
# * target_policy_noise 0.05, target_noise_clip 0.1 (defaults 0.2, 0.5): the smoothing noise of the
#   critic's target, kept in the range of actions the body survives.
# * buffer 3e5 (saved with the checkpoints, ~120 MB), learning_starts 4000 (uniformly random
#   torques only fill the buffer with episodes that diverge at once); reward normalised, NOT
#   clipped (clip_reward 1e9, ppo.yml). The pink sequences are one episode (2000 steps) long.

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
  noise_type: normal
  noise_std: 0.03
  target_policy_noise: 0.05
  target_noise_clip: 0.1
  policy_kwargs: "dict(net_arch=[400, 300])"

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
  noise_type: normal
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[32, 32])"
