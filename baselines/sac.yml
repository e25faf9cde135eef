# SAC hyperparameters for the swimenv envs, in rl-baselines3-zoo's format (same keys as ppo.yml:
# the plain id is the torque agent, "<id>:<mode>" the others; see baselines/README.md).
#
# Start: rl-zoo's MuJoCo SAC entries (Swimmer-v4: SB3 defaults, learning_starts 1e4, gamma 0.999).
# Changes, and why:
# * gamma: as in ppo.yml, rl-zoo's horizon translated to our control period: a horizon of 2 s
#   (one episode, ~13 power strokes) = 1 - dt/2 s: 0.9995 at 1 ms (torque), 0.9975 at 5 ms (servo).
# * n_envs 16, train_freq 1, gradient_steps 2: a vector step advances 16 bodies by 1 ms each, so
#   one update per 8 env steps. At 1 ms consecutive transitions are nearly identical and an update
#   per env step (rl-zoo's 1:1 at 25-50 ms control periods) would cost ~16x more wall time for
#   little more information. Measured on 2 cores shared with two other trainings (one torch thread):
#   347 env steps/s with pink noise over 150k steps (experiments/runs/screening/torque-sac-pink).
# * buffer_size 3e5 (= 300 s of body time, 150 episodes): the checkpoint saves it (about 120 MB,
#   float32 obs 40 + next obs 40 + action 17) every save_seconds (300 s) at most.
# * learning_starts 4000: rl-zoo's 1e4 of uniformly random torques would only fill the buffer with
#   episodes that diverge within a few control steps.
# * log_std_init -3.5 (sd 0.03 of each joint's action range, as ppo.yml) and target_entropy -35
#   (= 17 joints x the entropy 1.42 + ln 0.03 of a N(0, 0.03) per joint): SAC's state-dependent sd
#   otherwise starts at ~1 and its default target entropy (-17) keeps it near 0.09, and random
#   torques of 5-8% of the limit already spin the light links past 300 rad/s (ppo.yml).
#   swimenv.rl.noise.init_actor applies log_std_init (SB3 uses it only with gSDE) and scales the
#   initial mean layer by 0.01 as PPO's init does (SB3's default gives mean torques ~0.3 of the limit).
# * ent_coef auto_0.001 (auto-tuned from 0.001, SB3 starts at 1): with normalised returns Q is O(1)
#   while log pi ~ +35 at sd 0.03 on 17 joints, so alpha = 1 makes the entropy term ~30x the Q-values:
#   measured, alpha was still 0.75 after 11k steps and every episode ended within ~6 control steps.
# * normalize: observations and rewards, the reward NOT clipped (clip_reward 1e9): the divergence
#   penalty must stay worse than any remainder of the episode (ppo.yml).
# * sde_sample_freq 64 (64 ms, ~0.4 stroke) for --noise gsde; unused otherwise.
# * --noise pink: the pink sequences are one episode long (2000 control steps at 1 ms, from the env).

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
  sde_sample_freq: 64
  policy_kwargs: "dict(log_std_init=-3.5, net_arch=[256, 256])"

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

# Stand-in used by tests/test_offpolicy.py to exercise the training plumbing on a tiny classic env.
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
  policy_kwargs: "dict(net_arch=[32, 32])"
