# PPO hyperparameters for the swimenv envs, in rl-baselines3-zoo's format.
#
# One entry per env id and mode. rl-zoo keys entries by env id only, so the torque agents (the
# envs' default action mode) use the plain id and work with rl-zoo unchanged:
#   python -m rl_zoo3.train --algo ppo --env swimenv/Jellyfish-v0 --gym-packages swimenv \
#          --conf-file baselines/ppo.yml --env-kwargs cost:"'power'" dynamics:"'bilinear'"
# the other modes are keyed "<id>:<mode>" and read by `swimenv train --mode servo|residual`
# (swimenv.rl.config falls back from "<id>:<mode>" to "<id>").
#
# Why these numbers (details in baselines/README.md):
# * gamma. rl-zoo's only change for MuJoCo Swimmer is gamma = 0.9999 (PPO fails on Swimmer with
#   0.99: a myopic agent settles in a poor local optimum; cf. Franceschetti et al. 2022,
#   arXiv:2208.07587). There the control period is 0.04 s, so the horizon 1/(1-gamma) = 1e4 steps
#   = 400 s spans the whole 40 s episode and hundreds of strokes. Our control period is 1 ms
#   (torque) or 5 ms (servo) and the optimal gait's period 2 pi/omega is 0.075-0.21 s
#   (0.158 s for power): gamma = 0.99 would see 0.1 s, less than one stroke. We ask for a horizon
#   of 2 s = one episode ~ 13 power-gait periods: gamma = 1 - dt/2 s = 0.9995 (torque, residual)
#   and 0.9975 (servo). gae_lambda is set so that the advantage horizon 1/(1 - gamma lambda) is
#   ~0.1 s (~0.6 stroke) in both modes: 0.99 at 1 ms, 0.95 at 5 ms.
# * policy_kwargs: log_std_init = -3.5 (action noise sd 0.03 of the per-joint range): a prototype
#   showed that larger initial noise spins the light links past 300 rad/s and kills the episodes.
#   The residual agent's correction is scaled by 0.2, so log_std_init = -2 gives it about the same
#   absolute noise (0.2 e^-2 = 0.027).
# * normalize: observations and rewards. The reward is NOT clipped (clip_reward = 1e9): the env's
#   divergence penalty must stay worse than any remainder of the episode ("dying never pays"),
#   which VecNormalize's default clip of 10 would break. Scaling preserves that ordering.
# * n_envs / n_steps: 16 bodies in one batched step (the env's per-call overhead dominates at 4:
#   PPO ran 1.5k steps/s with 4 envs, 2.3k with 8, 2.9k with 16, one thread); rollouts of 8192
#   steps (16 x 512 = 0.5 s per body) in torque mode, 4096 (16 x 256 = 1.28 s) in servo mode.

swimenv/Jellyfish-v0: &torque
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  n_envs: 16
  normalize: "{'norm_obs': True, 'norm_reward': True, 'clip_reward': 1.0e9}"
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.9995
  gae_lambda: 0.99
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-3.5, activation_fn=nn.Tanh, net_arch=dict(pi=[128, 128], vf=[128, 128]))"

swimenv/Jellyfish-v0:torque:
  <<: *torque

swimenv/Jellyfish-v0:servo: &servo
  <<: *torque
  env_kwargs: {action_mode: servo}
  n_steps: 256
  gamma: 0.9975
  gae_lambda: 0.95

swimenv/Jellyfish-v0:residual: &residual
  <<: *torque
  policy_kwargs: "dict(log_std_init=-2.0, activation_fn=nn.Tanh, net_arch=dict(pi=[128, 128], vf=[128, 128]))"
  vec_env_wrapper:
    - swimenv.rl.residual.ResidualVecEnv:
        scale: 0.2
        expert: auto   # speed-matched expert on nonlinear dynamics, the paper's gait on bilinear

# The per-stroke gait interface (action_mode="gait", issue 12): one decision per stroke (~0.16-0.25 s),
# the action a stroke's joint phasors and frequency. gamma 0.9 = a horizon of ~10 strokes (2-2.5 s,
# the same 2 s as the other modes); 32 bodies x 32 strokes = 1024 decisions per rollout. Episodes of
# 6 s: a 2 s episode's return weights the start-up (the speed average's transient) so much that a
# gait of 13.5% more power than the optimum returns only 2.4% less (-1602 vs -1565, README);
# at 6 s the optimum's return leads it by 25%. log_std_init -3.5: action noise sd 0.03 of the phasor
# range (0.085 rad). The U posture's arms are close: constant random gaits of sd 0.22 / 0.1 / 0.05 /
# 0.02 end 94% / 72% / 22% / 0% of 2 s episodes by self-contact; with log_std_init -1.5 every training
# episode ended within 2 strokes. Screened (experiments/runs/screening/gait-*, 1 seed, eval every 5k
# strokes): lr 3e-4, 16 x 32 strokes, 10 epochs, from no stroke: 40k strokes, |v_x| < 4 mm/s, the
# share of training episodes ended by contact rising from 8% to 65%; a linear policy (pi=[]), lr 1e-4:
# 15k strokes, |v_x| < 1 mm/s; from the paper's gait (gait_center="paper", -67 mm/s): lr 3e-4 took
# the return from -3.4e4 to -4.3e4 in 10k strokes, lr 3e-5 with 32 x 32 strokes and 5 epochs from
# -3.0e4 to -4.2e4 in 25k (-60 mm/s at 0.56 mW). These are the lr 3e-5 settings.
swimenv/Jellyfish-v0:gait: &gait
  <<: *torque
  env_kwargs: {action_mode: gait, episode_seconds: 6.0}
  n_envs: 32
  n_steps: 32
  batch_size: 256
  n_epochs: 5
  learning_rate: !!float 3e-5
  gamma: 0.9
  gae_lambda: 0.95
  eval_freq: 5000
  save_freq: 5000
  policy_kwargs: "dict(log_std_init=-3.5, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

swimenv/Leech-v0:
  <<: *torque

swimenv/Leech-v0:torque:
  <<: *torque

swimenv/Leech-v0:servo:
  <<: *servo

swimenv/Leech-v0:residual:
  <<: *residual

swimenv/Leech-v0:gait:
  <<: *gait

# The -v1 envs (the exact speed penalty, 6 s episodes; docs/reward.md).
# The recommended RL interface is now baselines/ppo-servo-12ms.yml (12.5 ms set points on -v0 with
# speed_tau 0.25: on target in 2 of 3 seeds on both bodies); on -v1 that setting swam the wrong way (lever
# x-v1-tau-sd3, +28.2 mm/s, one seed), so no -v1 entry carries it. The -v1 servo entries below stay as they
# were: servo set points every 20 ms, the screening's first best setting (benchmarks/rl_screening.py, lever a:
# -103.5 / -11.0 / -93.3 mm/s at 300k steps, 2.9-3.1x the K = 1 optimum's power). gamma 0.96 = a 0.5 s horizon (two
# strokes of the optimum), gae_lambda 0.8 (an advantage horizon of 4.3 decisions = 86 ms), 16 x 64
# decisions = 1.28 s per body a rollout. The study's agent "servo-20ms" (swimenv/study/grid.py) is the
# same setting on the -v0 envs.
swimenv/Jellyfish-v1:servo: &servo20
  <<: *servo
  env_kwargs: {action_mode: servo, control_dt: 0.02}
  n_steps: 64
  gamma: 0.96
  gae_lambda: 0.8

swimenv/Leech-v1:servo:
  <<: *servo20

swimenv/Jellyfish-v1:torque:
  <<: *torque

swimenv/Leech-v1:torque:
  <<: *torque

# The policy-driven oscillator (action_mode="oscillator", issue 20): one decision every 20 ms sets 17
# amplitudes, 17 phase offsets and one frequency; the env integrates the phase and tracks the shape.
# gamma 0.96 / gae_lambda 0.8 / n_steps 64: the horizons of the 20 ms servo lever of the screening
# (0.5 s, 2 strokes of the optimum; benchmarks/rl_screening.py), 16 x 64 = 1024 decisions per rollout.
swimenv/Jellyfish-v0:oscillator: &oscillator
  <<: *torque
  env_kwargs: {action_mode: oscillator}
  n_steps: 64
  gamma: 0.96
  gae_lambda: 0.8

swimenv/Leech-v0:oscillator:
  <<: *oscillator

swimenv/Jellyfish-v1:oscillator:
  <<: *oscillator

swimenv/Leech-v1:oscillator:
  <<: *oscillator

# Rate costs. An entry may be keyed "<id>:<mode>:<cost>" (looked up before "<id>:<mode>"); none is
# shipped, after this was measured. A rate cost (bending rate sum phi_dot^2, torque rate sum
# u_dot^2) is a sum of squared time derivatives, so PPO's white exploration noise, resampled every
# control step, adds ~(sd/dt)^2 to it whatever the gait (benchmarks/exploration_noise_study.py,
# docs/exploration_noise_study.txt: expert + servo noise sd 0.03 = e^-3.5 -> 51 x the optimal
# bending rate, half the steps at the reward floor; residual sd 0.135 = e^-2 -> 369 x, 99% at the
# floor; sd e^-5 -> 3.8 x / 3.5 x, none at the floor). Tried: servo bending_rate with
# log_std_init -5.0 (2 seeds): PPO became unstable instead (its step in the mean is large against
# so small an sd): after ~19k env steps every episode diverged within 20 steps and from ~0.6M on
# within one step (evaluation: all episodes diverge, reward -40000 per 2 s episode, 1.3M steps).
# The rate-cost cells therefore use the mode entries above.

# Stand-in used by tests/test_rl.py to exercise the training plumbing on a tiny classic env.
Pendulum-v1:
  n_timesteps: !!float 4e3
  policy: MlpPolicy
  n_envs: 2
  normalize: "{'norm_obs': True, 'norm_reward': True, 'clip_reward': 1.0e9}"
  n_steps: 256
  batch_size: 128
  n_epochs: 2
  gamma: 0.98
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[32, 32])"
