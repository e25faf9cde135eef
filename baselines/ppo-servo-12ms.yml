# PPO on servo set points every 12.5 ms: the screening's best from-scratch setting on both bodies (issue 20
# item 3; benchmarks/rl_screening.py, lever o-tau-sd3; baselines/README.md, "Screening from scratch") and the
# study's agent `servo-12ms` (swimenv/study/grid.py; tests/test_study.py checks that the two agree).
#
#   swimenv train --env swimenv/Jellyfish-v0 --mode servo --config baselines/ppo-servo-12ms.yml --seed 0
#   python -m rl_zoo3.train --algo ppo --env swimenv/Jellyfish-v0 --gym-packages swimenv \
#          --conf-file baselines/ppo-servo-12ms.yml    # rl-zoo keys by env id: here the plain ids are servo agents
#
# Measured (1M steps, 3 seeds, 8 deterministic 6 s episodes): on nonlinear Jellyfish power -103.3, -100.2 and
# -120.7 mm/s (2 of 3 within +-5 % of the target) at 2.93x, 2.54x and 4.63x the K = 1 optimum's power; on the
# nonlinear Leech with 3M steps -95.5, -96.2 and -93.9 mm/s at 1.36x, 1.18x and 1.49x. Not within 10 % of the
# optimum on either body. It is a -v0 setting: on swimenv/Jellyfish-v1 (the exact speed penalty) the same
# setting swam the wrong way (+28.2 mm/s, lever x-v1-tau-sd3, one seed), so the -v1 entries of ppo.yml are
# unchanged.
#
# Why these numbers:
# * control_dt 0.0125: the longest decision period at which the servo still carries the optimum
#   (experiments/servo_interface_floor.py: expert-optimal's own set points held 12.5 ms swim -100.24 mm/s at
#   0.6504 mW; at 15 ms every episode ends by self-contact).
# * gamma 0.975, gae_lambda 0.877, n_steps 102: the 20 ms lever's horizons kept in seconds (a 0.5 s horizon, an
#   advantage horizon of 86 ms, 1.28 s a body a rollout).
# * speed_tau 0.25: the reward's speed average (two stages of tau / 2) inside the 0.5 s horizon; with v0's 6
#   nominal periods (0.95 s Jellyfish, 2.4 s Leech) the Leech's agents swam the wrong way.
# * log_std_init -3: set-point noise sd 0.050 of the range (the screening's -2 kept the Leech's strokes fast).
# * learning_rate lin_3e-4 (to 0 at the budget), 6 s episodes (a 2 s return is mostly start-up).
# * n_timesteps: 1M on the Jellyfish (the 3M run of the same seed ended at 6.36x, worse than at 1M), 3M on the
#   Leech (its curves flattened by 2.3M).

swimenv/Jellyfish-v0: &servo12
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  n_envs: 16
  normalize: "{'norm_obs': True, 'norm_reward': True, 'clip_reward': 1.0e9}"
  n_steps: 102
  batch_size: 256
  n_epochs: 10
  gamma: 0.975
  gae_lambda: 0.877
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-3.0, activation_fn=nn.Tanh, net_arch=dict(pi=[128, 128], vf=[128, 128]))"
  env_kwargs: {action_mode: servo, control_dt: 0.0125, speed_tau: 0.25, episode_seconds: 6.0}

swimenv/Jellyfish-v0:servo:
  <<: *servo12

swimenv/Leech-v0: &servo12_leech
  <<: *servo12
  n_timesteps: !!float 3e6

swimenv/Leech-v0:servo:
  <<: *servo12_leech
