"""RL screening of issue 20 (item 1): which levers let a from-scratch agent swim on the nonlinear
Jellyfish, under one fixed protocol. CleanRL style: one config dataclass, one table of levers, one
run per call.

    python benchmarks/rl_screening.py --list                  # the levers and their commands
    python benchmarks/rl_screening.py --lever a --seed 0      # train (or resume) + evaluate one run
    python benchmarks/rl_screening.py --report                # table (JSON + Markdown) and figure

The fixed protocol (every lever):

* env ``swimenv/Jellyfish-v0``, nonlinear dynamics, the power cost (Table I), the reward of ``-v0``;
* a screening budget of ``Config.timesteps`` env steps (200k; the issue asks 1M x 3 seeds, which did
  not fit the session: seed 0 for each lever, seeds 1 and 2 for the best two; the lead ``a`` seed 0
  ran 300k, and every run's curve is also read at ``Config.compare_at`` = 200k);
* the learning curve is the training's own evaluation (``eval.csv``: 4 deterministic episodes of
  the training's episode length every 20k steps, metrics after the 0.5 s start-up);
* the final evaluation is the same for every lever (``evaluation.json``): the final policy,
  deterministic, 8 episodes (seeds 1000-1007) of **6 s** (``episode_seconds=6`` for every run, so a
  2 s run is judged on the same steady strokes as a 6 s one), metrics after 0.5 s
  (:func:`swimenv.rl.evaluate.evaluate_policy_spec`);
* the yardstick: the K = 1 optimum of the nonlinear Jellyfish, ``expert-optimal``, 0.653 mW at
  -100 mm/s (experiments/results/rl_vs_expert.json).

PPO levers run ``swimenv train`` (resumable: the same command with ``--resume``, added when the run
folder holds a run.json). ARS (sb3-contrib, not among ``swimenv train --algo``) is trained here with
sb3-contrib's ``ARS`` on the same vector env, with checkpoints every 50k steps and the same
``eval.csv`` columns. One run at a time, one thread (torch, OpenBLAS).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
REPO = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Config:
    """The screening protocol.

    :param env_id: Gymnasium id.
    :param cost: Table I cost.
    :param dynamics: env dynamics.
    :param timesteps: env-step budget of one run.
    :param compare_at: the step count at which every run's learning curve is read for the table.
    :param runs: the runs' root folder.
    :param eval_episodes: final-evaluation episodes.
    :param eval_seed: first final-evaluation episode seed.
    :param eval_episode_seconds: episode length of the final evaluation, s.
    :param transient: start-up excluded from the metrics, s.
    :param optimum_cost: the K = 1 optimum's mean power, W (``expert-optimal``).
    :param target_speed: the target v_x, m/s.
    :param results: the table's stem (``.json`` and ``.md`` are written).
    :param figure: the learning-curve figure of every lever.
    :param best_figure: the learning curves of the levers in ``highlight`` only, one body a row, with the K = 1
        optimum and the best-known certified optimum (``convergence``) as lines.
    :param highlight: the levers of ``best_figure``.
    :param convergence: the optima over K (``python experiments/convergence_in_k.py``).
    :param frequency_floor: the least-cost one-harmonic gait at fixed frequencies on the protocol's body
        (``python experiments/cost_at_frequency.py``), which splits an agent's cost into its frequency's and
        its shape's share (:func:`frequency_floor`).
    """

    env_id: str = "swimenv/Jellyfish-v0"
    cost: str = "power"
    dynamics: str = "nonlinear"
    timesteps: int = 200_000
    compare_at: int = 200_000
    runs: Path = REPO / "experiments" / "runs" / "screening-v2"
    eval_episodes: int = 8
    eval_seed: int = 1000
    eval_episode_seconds: float = 6.0
    transient: float = 0.5
    optimum_cost: float = 0.653e-3
    target_speed: float = -0.1
    results: Path = REPO / "experiments" / "results" / "rl_screening"
    figure: Path = REPO / "docs" / "figures" / "rl_screening_curves.png"
    best_figure: Path = REPO / "docs" / "figures" / "rl_screening_best.png"
    highlight: tuple[str, ...] = ("l-dt12-tau", "o-tau-sd3", "p-stroke-tau", "v-open-20", "v-open-20-3m", "w-open-gsde-20",
                                  "v-open-20-s03", "y-open-20-m4", "t-hold-open", "leech-o-tau-sd3-3m", "leech-v-open-20")
    convergence: Path = REPO / "experiments" / "results" / "convergence_in_k.json"
    frequency_floor: Path = REPO / "experiments" / "results" / "cost_at_frequency.json"


@dataclass(frozen=True)
class Lever:
    """One row of the screening.

    :param about: what the lever changes against the lead ``a``.
    :param args: ``swimenv train`` arguments besides env / cost / dynamics / budget / seed / out.
    :param algo: ``ppo`` (via ``swimenv train``) or ``ars`` (sb3-contrib, trained here).
    :param ars: ARS settings (``algo="ars"``).
    :param env_id: the env id, if not the protocol's (``Config.env_id``).
    :param optimum_cost: the yardstick of that env's body and cost (W), if not the protocol's
        (``Config.optimum_cost``): the K = 1 optimum's mean cost as ``expert-optimal`` measures it.
    """

    about: str
    args: tuple[str, ...]
    algo: str = "ppo"
    ars: dict = field(default_factory=dict)
    env_id: str | None = None
    optimum_cost: float | None = None


# the K = 1 power optimum of the nonlinear Leech, as the env measures expert-optimal (README, "The optimal
# expert": 0.1447 mW at -99.99 mm/s; swimenv solve: 0.144706 mW at 15.87 rad/s, KKT 2.1e-10)
LEECH_OPTIMUM_COST = 0.1447e-3

# a: the lead. Servo set points every 20 ms (the servo inside at the 0.25 ms RK4 step),
# gamma 0.96 (horizon 1/(1-gamma) = 25 steps = 0.5 s = 2 optimal strokes), gae_lambda 0.8
# (advantage horizon 1/(1-gamma lambda) = 4.3 steps = 0.086 s), 16 x 64 steps = 1.28 s per body.
_SERVO = ("--mode", "servo")
_A = (*_SERVO, "--env-kwarg", "control_dt=0.02", "--hyper", "gamma=0.96", "--hyper", "gae_lambda=0.8",
      "--hyper", "n_steps=64")
_NET = "activation_fn=nn.Tanh, net_arch=dict(pi=[128, 128], vf=[128, 128])"


def _translated(dt: float) -> tuple[str, ...]:
    """a at another decision period ``dt``, with a's horizons kept in seconds: gamma = 1 - dt/0.5 s,
    gae_lambda from the advantage horizon 0.086 s (1/(1-gamma lambda) = 0.086 s / dt), n_steps =
    1.28 s / dt."""
    gamma = 1.0 - dt / 0.5
    adv_steps = (1.0 / (1.0 - 0.96 * 0.8)) * 0.02 / dt
    lam = (1.0 - 1.0 / adv_steps) / gamma
    n_steps = int(round(1.28 / dt))
    return (*_SERVO, "--env-kwarg", f"control_dt={dt:g}", "--hyper", f"gamma={gamma:.4g}", "--hyper",
            f"gae_lambda={lam:.3f}", "--hyper", f"n_steps={n_steps}")


# the open-loop clock stroke of session 14 (v-open-20, v-open-20-3m, leech-v-open-20; session 15: v-open-20-s03,
# y-open-20-m4): l-dt12-tau's servo settings, a 20 rad/s clock, ClockStrokePolicy with feedback=False (lever comments below)
def _open_loop(stroke_init: float = 0.15, log_std: float = -3.5, extra: tuple[str, ...] = ()) -> tuple[str, ...]:
    """The open-loop clock stroke's arguments (v-open-20 and its variants), with its initial stroke, its noise's
    log-std and further env arguments ``extra``."""
    return (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg", "episode_seconds=6",
            "--env-kwarg", "phase_clock=20", "--env-kwarg", "speed_tau=0.25", *extra,
            "--hyper", "policy=swimenv.rl.clock_policy:ClockStrokePolicy", "--hyper",
            f"policy_kwargs=dict(log_std_init={log_std:g}, stroke_init={stroke_init:g}, feedback=False, {_NET})")


_V_OPEN = _open_loop()

LEVERS: dict[str, Lever] = {
    "a": Lever("servo, decisions every 20 ms, gamma 0.96, gae_lambda 0.8, n_steps 64 (the issue's lead, no clock)", _A),
    "b-clock": Lever("a + phase_clock=gait (sin, cos of the optimal gait's clock in the observation)",
                     (*_A, "--env-kwarg", "phase_clock=gait")),
    "c-noortho": Lever("a + ortho_init=False (PyTorch's default init: the initial mean action varies with the "
                       "state, off the zero-stroke saddle)",
                       (*_A, "--hyper", f"policy_kwargs=dict(log_std_init=-3.5, ortho_init=False, {_NET})")),
    "d-gsde": Lever("a + gSDE (use_sde, exploration matrix resampled every 4 decisions = 80 ms)",
                    (*_A, "--noise", "gsde", "--hyper", "sde_sample_freq=4")),
    "e-dt10": Lever("a with decisions every 10 ms (gamma, gae_lambda, n_steps translated to a's seconds)",
                    _translated(0.01)),
    "e-dt30": Lever("a with decisions every 30 ms (gamma, gae_lambda, n_steps translated to a's seconds)",
                    _translated(0.03)),
    "f-ep6": Lever("a + 6 s episodes (episode_seconds=6)", (*_A, "--env-kwarg", "episode_seconds=6")),
    "g-ars": Lever("ARS (sb3-contrib, LinearPolicy; rl-zoo's Swimmer lr 0.02, delta_std 0.01, n_top = n_delta, "
                   "but n_delta 8: the 16 candidates are one batched 16-body step) on a's interface, "
                   "observations normalised", (*_SERVO, "--env-kwarg", "control_dt=0.02"), algo="ars",
                   ars=dict(learning_rate=0.02, delta_std=0.01, n_delta=8, n_top=8, alive_bonus_offset=0)),
    "g-ars-clock": Lever("g-ars + phase_clock=gait (a linear map of the clock is a harmonic gait)",
                         (*_SERVO, "--env-kwarg", "control_dt=0.02", "--env-kwarg", "phase_clock=gait"), algo="ars",
                         ars=dict(learning_rate=0.02, delta_std=0.01, n_delta=8, n_top=8, alive_bonus_offset=0)),
    "g-crossq": Lever("CrossQ (sb3-contrib, baselines/crossq.yml servo entry) on a's interface, gamma 0.96",
                      (*_A[:4], "--algo", "crossq", "--hyper", "gamma=0.96")),
    "h-osc": Lever("the policy-driven oscillator (action_mode=oscillator: amplitudes, phase offsets and a frequency "
                   "every 20 ms, the oscillator's phase in the observation; a = 0 is a stroke) with a's PPO settings",
                   ("--mode", "oscillator", "--hyper", "gamma=0.96",
                    "--hyper", "gae_lambda=0.8", "--hyper", "n_steps=64")),
    "h-osc-v1": Lever("h-osc on swimenv/Jellyfish-v1 (the exact speed penalty, 6 s episodes): the two levers together",
                      ("--mode", "oscillator"), env_id="swimenv/Jellyfish-v1"),
    "h-v1": Lever("a on swimenv/Jellyfish-v1 (the exact speed penalty w = 3 mu, speed_tau 1 s, a 2 s warm-up, "
                  "6 s episodes; baselines/ppo.yml entry swimenv/Jellyfish-v1:servo = the servo entry)",
                  _A, env_id="swimenv/Jellyfish-v1"),
    # session 7: the oscillator with a larger initial exploration (h-osc kept the entry's sd 0.03 and never
    # moved its frequency or wave direction), and torque mode (issue 20 item 4)
    "h-osc-sd": Lever("h-osc with log_std_init -2 (action sd 0.135: phase offsets +-0.42 rad, amplitudes x1.57, "
                      "frequency x1.22 a standard deviation; h-osc's entry has sd 0.03)",
                      ("--mode", "oscillator", "--hyper", "gamma=0.96", "--hyper", "gae_lambda=0.8",
                       "--hyper", "n_steps=64", "--hyper",
                       f"policy_kwargs=dict(log_std_init=-2.0, {_NET})")),
    "t-clock": Lever("torque mode (1 ms decisions, the torque entry: gamma 0.9995, gae_lambda 0.99) + "
                     "phase_clock=gait", ("--mode", "torque", "--env-kwarg", "phase_clock=gait")),
    "t-clock-free": Lever("t-clock without the self-contact rule (contact_clearance=0; the joint limit kept): "
                          "the first stage a curriculum on contact_clearance would start from",
                          ("--mode", "torque", "--env-kwarg", "phase_clock=gait", "--env-kwarg",
                           "contact_clearance=0")),
    # t-clock's episodes all ended within 0.2 s: raw torques of 1 % of the range as white noise end an episode by
    # self-contact within 0.3 s, nothing restores a light link's angle. residual mode on expert "hold" (the expert's
    # joint PD to the nominal posture, no gait, no feedforward) is that restoring inner loop; the agent's correction
    # spans the whole torque range (scale 1), so the stroke is learned from nothing. 1 ms decisions (the PD must
    # run at 1 ms), the torque entry's gamma 0.9995 / gae_lambda 0.99, the screening's 6 s episodes, 0.25 s speed
    # average and a 25 rad/s clock; noise sd 0.05 of the range (log_std_init -3: on the hold, 0.1 kept every body)
    "t-hold": Lever("torque mode on a posture-holding joint PD (residual mode, expert hold, correction scale 1: "
                    "the whole torque range), 1 ms decisions, phase_clock=25, speed_tau=0.25, 6 s episodes, "
                    "log_std_init -3",
                    ("--mode", "residual", "--hyper",
                     'vec_env_wrapper=[{"swimenv.rl.residual.ResidualVecEnv": {"scale": 1.0, "expert": "hold"}}]',
                     "--hyper", "learning_rate=lin_3e-4", "--env-kwarg", "episode_seconds=6", "--env-kwarg",
                     "speed_tau=0.25", "--env-kwarg", "phase_clock=25", "--hyper",
                     f"policy_kwargs=dict(log_std_init=-3.0, {_NET})")),
    # session 8: the oscillator with decisions of 100 ms on the -v1 reward. The speed term sees the
    # centre-of-mass velocity through a 1 s average, so an action's effect on it arrives ~1 s (50
    # decisions of 20 ms) later, beyond the 0.5 s horizon (gamma 0.96) of every 20 ms lever: those
    # agents see a stroke's cost at once and its speed heavily discounted. Here gamma 0.95 is a 2 s
    # horizon (20 decisions), gae_lambda 0.9 an advantage horizon of 6.9 decisions (0.69 s),
    # n_steps 60 = one 6 s episode per body a rollout; action sd 0.135 (log_std_init -2).
    "i-osc-100": Lever("the oscillator on swimenv/Jellyfish-v1, decisions every 100 ms, gamma 0.95 (a 2 s horizon, "
                       "past the speed average's 1 s delay), gae_lambda 0.9, n_steps 60, log_std_init -2",
                       ("--mode", "oscillator", "--env-kwarg", "control_dt=0.1", "--hyper", "gamma=0.95",
                        "--hyper", "gae_lambda=0.9", "--hyper", "n_steps=60", "--hyper",
                        f"policy_kwargs=dict(log_std_init=-2.0, {_NET})"), env_id="swimenv/Jellyfish-v1"),
    # i-osc-100 measured first: its per-decision white noise (60 independent draws an episode) averages out
    # in the episode's speed, and a = 0 swims at +2 mm/s (return -170 a 6 s episode against the K = 1
    # optimum's -40), so the mean stroke's gradient is small there. gSDE with sde_sample_freq -1 draws the
    # exploration matrix once a rollout (n_steps 60 = one episode a body): the noise is a smooth function
    # of the state, near-constant over an episode, i.e. exploration in the gait's parameters as CMA-ES's.
    # log_std_init -3: sd e^-3 x |latent| (128 tanh features) ~ 0.2-0.3 of the action range at the start.
    "i-osc-gsde": Lever("i-osc-100 with gSDE, the exploration matrix drawn once an episode (sde_sample_freq -1, "
                        "n_steps 60), log_std_init -3",
                        ("--mode", "oscillator", "--env-kwarg", "control_dt=0.1", "--hyper", "gamma=0.95",
                         "--hyper", "gae_lambda=0.9", "--hyper", "n_steps=60", "--noise", "gsde", "--hyper",
                         "sde_sample_freq=-1", "--hyper", f"policy_kwargs=dict(log_std_init=-3.0, {_NET})"),
                        env_id="swimenv/Jellyfish-v1"),
    # Both i-osc runs measured first: they drift to no stroke, the exact penalty's pull there is weak. At
    # v = 0 the speed term's slope in v is w / |v*|: 4.1 / |v*| for v1's default w = 3 mu, against v0's
    # quadratic 2 x 50 / |v*| = 100 / |v*|, 24x stronger, and lever a (v0) swims where h-v1 (v1) does not.
    # Any w above mu = 1.35 keeps the maximiser on target, so v1 with w_speed 50 keeps v0's pull at no
    # stroke (half its slope there, the same slope everywhere) and the exact penalty's maximiser.
    "j-v1-w50": Lever("a on swimenv/Jellyfish-v1 with w_speed 50 (the exact penalty at v0's weight: 12x v1's "
                      "default pull away from the target, the maximiser still on target)",
                      (*_A, "--env-kwarg", "w_speed=50"), env_id="swimenv/Jellyfish-v1"),
    # j-v1-w50 measured first: no better than h-v1. v1's other change against v0 that a policy cannot see
    # is the warm-up: the speed term counts only after 2 s, and the observation carries no time, so for a
    # third of the steps the same states are paid for their cost alone (no stroke is best there).
    "j-v1-w50-nowarm": Lever("j-v1-w50 with speed_warmup 0 (the speed term counts from the start, as in v0)",
                             (*_A, "--env-kwarg", "w_speed=50", "--env-kwarg", "speed_warmup=0"),
                             env_id="swimenv/Jellyfish-v1"),
    # the j levers measured first (2 seeds each, no better than h-v1); f-ep6 swims on -v0 with 6 s episodes,
    # so the one difference left between a on -v0 and on -v1 is the penalty's shape: linear or quadratic
    "j-v0-exact": Lever("a on swimenv/Jellyfish-v0 with the exact penalty at w_speed 50 (speed_penalty=exact): "
                        "v0's episode, average and no warm-up, v1's penalty shape",
                        (*_A, "--env-kwarg", "speed_penalty=exact", "--env-kwarg", "w_speed=50")),
    # a's seed 0 run resumed from its 1M checkpoint to 3M (the same command, budget 3M), kept apart so that
    # a's row stays the 1M x 3 seeds
    "a-3m": Lever("a with a 3M budget (seed 0: a's 1M run resumed to 3M)", _A),
    # a's seed 0 resumed past 1M (-86.8 mm/s at 2.02x) fell to no stroke at 1.32M and swam -17 ... -43 mm/s
    # up to 1.6M: PPO's constant step size does not settle. rl-zoo's remedy is a linearly decaying one.
    "k-lin": Lever("a with the learning rate decaying linearly to 0 over the budget (rl-zoo's lin_3e-4)",
                   (*_A, "--hyper", "learning_rate=lin_3e-4")),
    # experiments/servo_interface_floor.py: the optimum's own set points, held for a decision, swim it at
    # 0.650 mW up to 12.5 ms and end by self-contact from 15 ms (a's 20 ms cannot carry the optimum)
    # k-lin's seed 0 swam -101 ... -107 mm/s in its 2 s evaluations from 640k on, and every 6 s evaluation
    # episode of its final policy ended early: trained on 2 s episodes, it never met t > 2 s
    "l-dt12": Lever("k-lin with decisions every 12.5 ms, the longest period at which the servo interface carries "
                    "the optimum (gamma, gae_lambda, n_steps translated to a's seconds), and 6 s episodes (the "
                    "evaluation's)",
                    (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg", "episode_seconds=6")),
    # l-dt12's seed 0 swam at 2.5-2.9x from 400k on, at the fast strokes of a's agents; with a clock a stroke
    # at the clock's frequency is a linear function of the observation. phase_clock=gait is the clock of
    # the env's nominal gait, the paper's (bilinear) optimum: 39.6 rad/s, not the nonlinear optimum's 25
    "l-dt12-clock": Lever("l-dt12 + phase_clock=gait (sin, cos of the paper's gait's clock, 39.6 rad/s, in the "
                          "observation)",
                          (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                           "episode_seconds=6", "--env-kwarg", "phase_clock=gait")),
    # l-dt12-clock's agent stroked at its clock's frequency (12.7 decisions = 39.6 rad/s), where the least-cost
    # one-harmonic gait alone costs ~1.1x (experiments/cost_at_frequency.py): a clock at a fixed 25 rad/s
    # (the "a few fixed frequencies"; the nonlinear optimum's is 25.0) asks whether the stroke
    # follows the clock there too and what the shape then costs
    "l-dt12-clock25": Lever("l-dt12 + phase_clock=25 (sin, cos of a 25 rad/s clock in the observation)",
                            (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                             "episode_seconds=6", "--env-kwarg", "phase_clock=25")),
    # v0's speed average has a mean delay of 6 nominal periods (0.95 s on the Jellyfish), past the 0.5 s discount
    # horizon of every translated lever (gamma = 1 - dt / 0.5 s): most of an action's effect on the speed term
    # falls outside the horizon, its effect on the cost inside. A 0.25 s average (one optimal stroke; the
    # stroke's 2 omega ripple is damped to ~2.5 % by its two stages) puts the speed's credit inside the horizon
    "l-dt12-tau": Lever("l-dt12 + speed_tau=0.25 (the reward's speed average: mean delay 0.25 s instead of v0's "
                        "0.95 s, inside the 0.5 s discount horizon)",
                        (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                         "episode_seconds=6", "--env-kwarg", "speed_tau=0.25")),
    # l-dt12-clock25's agent stroked at the clock's 25 rad/s from the start but barely swam (-3.4 mm/s at 1M): with
    # the clock a stroke is a linear map B of (sin, cos), and B starts at 0, the zero-stroke saddle, where the
    # return's gradient in B vanishes. swimenv.rl.clock_policy adds that map explicitly, drawn at random
    # (entries of sd 0.15 of the action range: a random stroke at 0.46x the optimum's power that swims -0.5 mm/s
    # and ends no episode early; sd 0.3 diverged): off the saddle, the gradient in B is ~ Q B
    "m-clock-stroke": Lever("l-dt12-clock25 with a trainable linear clock path to the action mean, drawn at random "
                            "(swimenv.rl.clock_policy.ClockStrokePolicy, stroke_init 0.15): the initial policy "
                            "strokes at 25 rad/s with a random shape, off the zero-stroke saddle",
                            (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                             "episode_seconds=6", "--env-kwarg", "phase_clock=25", "--hyper",
                             "policy=swimenv.rl.clock_policy:ClockStrokePolicy", "--hyper",
                             f"policy_kwargs=dict(log_std_init=-3.5, stroke_init=0.15, {_NET})")),
    # the goal's "the same agent and settings should also be on target on the Leech": l-dt12 unchanged on the
    # straight body (its K = 1 power optimum strokes at 15.9 rad/s, 31.7 decisions of 12.5 ms)
    "leech-l-dt12": Lever("l-dt12 on the nonlinear Leech (swimenv/Leech-v0; yardstick its K = 1 power optimum, "
                          "0.1447 mW)",
                          (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                           "episode_seconds=6"), env_id="swimenv/Leech-v0", optimum_cost=LEECH_OPTIMUM_COST),
    # leech-l-dt12's seeds 0 and 1 swam the wrong way (+22.4, +19.1 mm/s), worse on the reward than no stroke: the
    # Leech's v0 speed average has a mean delay of 6 nominal periods = 2.4 s, five times the 0.5 s horizon
    "leech-l-dt12-tau": Lever("leech-l-dt12 + speed_tau=0.25 (l-dt12-tau on the Leech)",
                              (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                               "episode_seconds=6", "--env-kwarg", "speed_tau=0.25"), env_id="swimenv/Leech-v0",
                              optimum_cost=LEECH_OPTIMUM_COST),
    # l-dt12-tau swam on target in 1 of 2 seeds but at 4.4-4.9x, stroking at 57-88 rad/s (the optimum: 25), and
    # l-dt12-clock25's agent stroked at its clock's 25 rad/s: the two levers together ask whether a clock at
    # the optimum's frequency holds the on-target agent near the optimum's frequency and so its cost down
    "n-tau-clock25": Lever("l-dt12-tau + phase_clock=25 (the speed average inside the horizon, and a clock at "
                           "the K = 1 optimum's 25 rad/s)",
                           (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                            "episode_seconds=6", "--env-kwarg", "speed_tau=0.25", "--env-kwarg",
                            "phase_clock=25")),
    # the same on the Leech: leech-l-dt12-tau's agents stroked at 35-49 rad/s against its optimum's 15.9
    "leech-n-tau-clock16": Lever("leech-l-dt12-tau + phase_clock=16 (a clock at the Leech's K = 1 optimum's "
                                 "15.9 rad/s)",
                                 (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                                  "episode_seconds=6", "--env-kwarg", "speed_tau=0.25", "--env-kwarg",
                                  "phase_clock=16"), env_id="swimenv/Leech-v0",
                                 optimum_cost=LEECH_OPTIMUM_COST),
    # with the short speed average the on-target agents stroke at 2-4x the optimum's frequency, clock or not: a lead on
    # whether the servo entry's exploration noise (log_std_init -2: set-point noise of sd 0.135 of each joint's
    # range, every 12.5 ms) favours fast, small strokes that stay clear of the rules
    "leech-o-tau-sd3": Lever("leech-l-dt12-tau with log_std_init -3 (set-point noise sd 0.050 of the range "
                             "instead of 0.135)",
                             (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                              "episode_seconds=6", "--env-kwarg", "speed_tau=0.25", "--hyper",
                              f"policy_kwargs=dict(log_std_init=-3.0, {_NET})"), env_id="swimenv/Leech-v0",
                             optimum_cost=LEECH_OPTIMUM_COST),
    # leech-o-tau-sd3's curves were still falling when lin_3e-4 reached 0 at 1M (seed 1: 0.289 mW at 600k, 0.257 at
    # 800k, 0.234 at 1M, its frequency 36.7 -> 29.5 rad/s): the same lever from scratch with a 3M budget
    # (--timesteps 3000000; the learning rate then decays over 3M)
    "leech-o-tau-sd3-3m": Lever("leech-o-tau-sd3 with a 3M budget (from scratch, --timesteps 3000000)",
                                (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                                 "episode_seconds=6", "--env-kwarg", "speed_tau=0.25", "--hyper",
                                 f"policy_kwargs=dict(log_std_init=-3.0, {_NET})"), env_id="swimenv/Leech-v0",
                                optimum_cost=LEECH_OPTIMUM_COST),
    # leech-o-tau-sd3 stroked at 29.6-31.4 rad/s (against 35-49 at sd 0.135) at 1.62-1.88x: the same noise level on the
    # Jellyfish, whose l-dt12-tau agents stroked at 39.7-88 rad/s
    "o-tau-sd3": Lever("l-dt12-tau with log_std_init -3 (set-point noise sd 0.050 of the range instead of 0.135)",
                       (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                        "episode_seconds=6", "--env-kwarg", "speed_tau=0.25", "--hyper",
                        f"policy_kwargs=dict(log_std_init=-3.0, {_NET})")),
    # o-tau-sd3's agents swam on target in 2 of 3 seeds but stroked at 57-84 rad/s (the optimum: 25), and their cost
    # went with the frequency (2.54-4.63x): at a fixed speed v ~ omega A^2 and power ~ omega^2 A^2, so power ~ omega v.
    # On the Leech the same lever went from 1.62-1.88x at 1M to 1.18x at 3M: the Jellyfish's lever with 3M
    "o-tau-sd3-3m": Lever("o-tau-sd3 with a 3M budget (from scratch, --timesteps 3000000)",
                          (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                           "episode_seconds=6", "--env-kwarg", "speed_tau=0.25", "--hyper",
                           f"policy_kwargs=dict(log_std_init=-3.0, {_NET})")),
    # saddle_probe: around the K = 1 optimum, set-point noise of sd 0.01 of the range ends 54 % of the episodes (the
    # optimum lies on the clearance rule), so a stochastic policy keeps a margin that grows with its noise; on the
    # Leech sd 0.050 (o-tau-sd3) stroked slower and cheaper than 0.135. The next step down: sd 0.018
    "q-tau-sd4": Lever("l-dt12-tau with log_std_init -4 (set-point noise sd 0.018 of the range)",
                       (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                        "episode_seconds=6", "--env-kwarg", "speed_tau=0.25", "--hyper",
                        f"policy_kwargs=dict(log_std_init=-4.0, {_NET})")),
    # the per-stroke gait interface holds every one-harmonic gait (CMA-ES climbs it from no stroke to 1.07-1.12x), but
    # PPO's mean started at no stroke (SB3's init), where v(-B) = v(B) makes the return's gradient in the mean vanish:
    # 0.1 mm/s after 30,720 strokes. swimenv.rl.stroke_policy draws the action layer's bias at random (a random
    # initial stroke of sd 0.05 of the range per phasor entry), off the saddle, where the gradient is ~ Q B
    "r-gait-stroke": Lever("the per-stroke gait interface (baselines/ppo.yml gait entry: one decision a stroke, 32 "
                           "bodies x 32 strokes a rollout, gamma 0.9, 6 s episodes) with a random initial stroke "
                           "(swimenv.rl.stroke_policy.RandomStrokePolicy, stroke_init 0.05) and lin_3e-4; steps are "
                           "strokes",
                           ("--mode", "gait", "--hyper", "learning_rate=lin_3e-4", "--hyper",
                            "policy=swimenv.rl.stroke_policy:RandomStrokePolicy", "--hyper",
                            "policy_kwargs=dict(log_std_init=-3.5, stroke_init=0.05, activation_fn=nn.Tanh, "
                            "net_arch=dict(pi=[64, 64], vf=[64, 64]))")),
    # the Jellyfish's agents keep their first frequency (o-tau-sd3 seed 1: 51 rad/s at 200k, 57 at 1M; o-tau-sd3-3m
    # seed 0: 102 -> 101 over 3M) where the Leech's come down (leech-o-tau-sd3-3m seed 1: 69 -> 24 rad/s): a slower
    # stroke at the same speed needs a larger one, and the curled body's self-contact rule (none binds on the
    # straight Leech) ends the noisy policy's larger strokes. A diagnostic, not a result: the same lever without
    # the self-contact rule (the joint limit kept), evaluated on its own env (contact off)
    "s-tau-sd3-free": Lever("o-tau-sd3 without the self-contact rule (contact_clearance=0; the joint limit kept): "
                            "a diagnostic of whether the rule holds the frequency up",
                            (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                             "episode_seconds=6", "--env-kwarg", "speed_tau=0.25", "--env-kwarg",
                             "contact_clearance=0", "--hyper", f"policy_kwargs=dict(log_std_init=-3.0, {_NET})")),
    # s-tau-sd3-free stroked at 72-84 rad/s without the contact rule too: the rule does not hold the frequency up. The
    # servo agents' strokes last 5-9 decisions at every decision period tried (a: 5-6 of 20 ms, e-dt30: 3-5 of 30 ms,
    # o-tau-sd3: 6-9 of 12.5 ms): if the frequency follows the decision period, a longer one lowers it. o-tau-sd3 with
    # decisions every 25 ms (horizons translated; the optimum's own set points held 25 ms end by self-contact, so the agent must find
    # another stroke), 500k decisions = the simulated time of 1M at 12.5 ms
    "u-dt25-tau-sd3": Lever("o-tau-sd3 with decisions every 25 ms (gamma, gae_lambda, n_steps translated to a's "
                            "seconds)",
                            (*_translated(0.025), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                             "episode_seconds=6", "--env-kwarg", "speed_tau=0.25", "--hyper",
                             f"policy_kwargs=dict(log_std_init=-3.0, {_NET})")),
    # m-clock-stroke stroked at its clock's 25 rad/s but did not grow the stroke (4.5 mm/s at 1M) with v0's 0.95 s
    # speed average, past the 0.5 s horizon; speed_tau=0.25 made the other servo levers swim: the two together ask
    # whether the random clock stroke then climbs toward the least-cost stroke at the clock's frequency
    "p-stroke-tau": Lever("m-clock-stroke + speed_tau=0.25 (a random initial stroke at a 25 rad/s clock, and the "
                          "speed average inside the horizon)",
                          (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                           "episode_seconds=6", "--env-kwarg", "phase_clock=25", "--env-kwarg", "speed_tau=0.25",
                           "--hyper", "policy=swimenv.rl.clock_policy:ClockStrokePolicy", "--hyper",
                           f"policy_kwargs=dict(log_std_init=-3.5, stroke_init=0.15, {_NET})")),
    # session 14. p-stroke-tau's clock fixed the frequency but its shape cost 1.8-4.0x short of the target: its
    # feedback net adds its own oscillation to the clock's. With feedback=False the mean is a constant plus the
    # clock path alone, an open-loop one-harmonic gait: v ~ B^H Q(omega) B and the power ~ B^H P(omega) B, so
    # PPO's gradient in B climbs the paper's Rayleigh quotient at the clock's frequency. 20 rad/s is a round
    # number below the optimum's 25.0, chosen so no optimum is in the loop; the least-cost one-harmonic gait
    # at 20 rad/s costs 1.016x the optimum (experiments/results/cost_at_frequency.json)
    "v-open-20": Lever("p-stroke-tau open loop (ClockStrokePolicy feedback=False: the mean is a constant plus a "
                       "linear map of the clock, a one-harmonic gait) with a 20 rad/s clock",
                       _V_OPEN),
    # v-open-20 seed 0's curve was still rising at 1M (-50.4 mm/s at 840k, -59.4 at 1M) when the learning rate reached 0
    "v-open-20-3m": Lever("v-open-20 with a 3M budget (from scratch, --timesteps 3000000)",
                          _V_OPEN),
    "leech-v-open-20": Lever("v-open-20 on the nonlinear Leech (its K = 1 optimum strokes at 15.9 rad/s)",
                             _V_OPEN,
                             env_id="swimenv/Leech-v0", optimum_cost=LEECH_OPTIMUM_COST),
    # v-open-20's noise is white per decision: a set point's perturbation moves the mean speed by one decision's
    # share of a stroke. gSDE on the clock (ClockStrokePolicy with use_sde) draws the noise as a random stroke,
    # [sin, cos] Theta, held for a rollout (sde_sample_freq -1: 102 decisions = 1.28 s, 4 strokes at 20 rad/s),
    # one draw a body: a perturbation in the space of strokes, whose return differs by whole strokes. sd 0.05
    # (log_std_init -3): a perturbation of about 2 x 0.05 = 0.1 of the range, a third of the initial stroke
    "w-open-gsde-20": Lever("v-open-20 with gSDE on the clock (the noise a random one-harmonic stroke, drawn once a "
                            "rollout of 1.28 s, sd 0.05)",
                            (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                             "episode_seconds=6", "--env-kwarg", "phase_clock=20", "--env-kwarg", "speed_tau=0.25",
                             "--hyper", "policy=swimenv.rl.clock_policy:ClockStrokePolicy", "--noise", "gsde",
                             "--hyper", "sde_sample_freq=-1", "--hyper",
                             f"policy_kwargs=dict(log_std_init=-3.0, stroke_init=0.15, feedback=False, {_NET})")),
    # item 3: o-tau-sd3 is the best from-scratch setting on both bodies (on target in 2 of 3 seeds each), on -v0 with
    # speed_tau 0.25. Before it becomes the -v1 servo entries of baselines/ppo.yml: the same on -v1 (the exact
    # speed penalty at w = 3 mu, 6 s episodes, its 2 s warm-up), with v1's 1 s speed average replaced by 0.25 s
    "x-v1-tau-sd3": Lever("o-tau-sd3 on swimenv/Jellyfish-v1 (the exact speed penalty, its warm-up; speed_tau 0.25 "
                          "instead of v1's 1 s)",
                          (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                           "speed_tau=0.25", "--hyper", f"policy_kwargs=dict(log_std_init=-3.0, {_NET})"),
                          env_id="swimenv/Jellyfish-v1"),
    # torque mode (item 4): t-hold's hold PD kept the body alive but its agent did not stroke. Two obstacles:
    # (1) with the correction bounded by the torque limit (scale 1) the hold PD blocks the optimal gait at the
    # end joints, which need 1.78x the limit on top of the hold (kp x servo_range / 2 over torque_limits; the
    # middle joints 0.12-0.57x): scale 2 lifts that; (2) a stroke through 1 ms decisions: the open-loop clock
    # path makes the stroke a shared 34-parameter map, so each decision's noise informs the same weights. The
    # expert's action is left out of the observation (the clock must end it); noise sd 0.03 of the range
    # (x2 = 0.06 of the limit), an initial stroke of about 4 x 0.05 = 0.2 of the limit a joint
    "t-hold-open": Lever("torque mode on the posture-holding PD (t-hold) with the correction up to twice the limit "
                         "(scale 2), an open-loop clock stroke (ClockStrokePolicy feedback=False, stroke_init 0.05, "
                         "phase_clock=20), log_std_init -3.5",
                         ("--mode", "residual", "--hyper",
                          'vec_env_wrapper=[{"swimenv.rl.residual.ResidualVecEnv": {"scale": 2.0, "expert": "hold", '
                          '"include_expert_action": false}}]',
                          "--hyper", "learning_rate=lin_3e-4", "--env-kwarg", "episode_seconds=6", "--env-kwarg",
                          "speed_tau=0.25", "--env-kwarg", "phase_clock=20",
                          "--hyper", "policy=swimenv.rl.clock_policy:ClockStrokePolicy", "--hyper",
                          f"policy_kwargs=dict(log_std_init=-3.5, stroke_init=0.05, feedback=False, {_NET})")),
    # session 15, experiments/stroke_scale.py: every v-open-20 agent sits where its own stroke's speed peaks (scaled
    # by 0.9 or 1.1 it swims slower; by 1.2 it ends by self-contact), so its shape was set early, by the random
    # initial stroke (stroke_init 0.15: a set-point stroke of about 0.3 of the range a joint, random in shape).
    # In the quadratic regime, v ~ B^H Q B and power ~ B^H P B, the return's gradient grows each direction of B
    # at its own rate, fastest along the least-cost stroke (a power iteration): a smaller initial stroke has more
    # of that growth before the amplitude saturates
    "v-open-20-s03": Lever("v-open-20 with stroke_init 0.03 (the initial stroke a fifth as large)",
                           _open_loop(stroke_init=0.03)),
    # session 15: every servo lever above has the default servo_margin=2, a set-point range sized on the paper's
    # (bilinear) gait, on which the K = 1 optimum's set points saturate (README: expert-optimal through --mode
    # servo measures -95.4 mm/s at 0.562 mW with it, -100.1 at 0.6518 with servo_margin=4). An agent's mean beyond
    # the range is clipped, so the saturated joints' return is flat in their stroke. The same levers with the range
    # doubled, and the noise and the initial stroke halved in range units (the same in radians)
    "y-tau-sd3-m4": Lever("o-tau-sd3 with servo_margin=4 (the range the optimum needs) and log_std_init -3.69 (sd "
                          "0.025 of the doubled range = o-tau-sd3's 0.05 of the default)",
                          (*_translated(0.0125), "--hyper", "learning_rate=lin_3e-4", "--env-kwarg",
                           "episode_seconds=6", "--env-kwarg", "speed_tau=0.25", "--env-kwarg", "servo_margin=4",
                           "--hyper", f"policy_kwargs=dict(log_std_init=-3.69, {_NET})")),
    "y-open-20-m4": Lever("v-open-20 with servo_margin=4, log_std_init -4.2 and stroke_init 0.075 (v-open-20's "
                          "noise and initial stroke in radians)",
                          _open_loop(stroke_init=0.075, log_std=-4.2, extra=("--env-kwarg", "servo_margin=4"))),
}


# ------------------------------------------------------------------------------------------ running
def _rel(p: Path) -> str:
    """``p`` relative to the repository when inside it."""
    try:
        return str(Path(p).resolve().relative_to(REPO))
    except ValueError:
        return str(p)


def run_dir(cfg: Config, lever: str, seed: int) -> Path:
    """The run folder of ``lever`` / ``seed``."""
    return cfg.runs / lever / f"seed{seed}"


def train_command(cfg: Config, lever: str, seed: int, resume: bool = False) -> list[str]:
    """The ``swimenv train`` command of a PPO / off-policy lever."""
    lv = LEVERS[lever]
    cmd = ["swimenv", "train", "--env", lv.env_id or cfg.env_id, "--cost", cfg.cost, "--dynamics", cfg.dynamics, *lv.args,
           "--timesteps", str(cfg.timesteps), "--seed", str(seed), "--no-progress",
           "--out", _rel(run_dir(cfg, lever, seed))]
    return cmd + (["--resume"] if resume else [])


def _env_kwargs(cfg: Config, lever: Lever) -> dict:
    """The env kwargs of a lever (ARS: from its ``--mode`` / ``--env-kwarg`` arguments)."""
    from swimenv.commands.train import parse_kv

    a = list(lever.args)
    kw = {"cost": cfg.cost, "dynamics": cfg.dynamics}
    if "--mode" in a:
        kw["action_mode"] = a[a.index("--mode") + 1]
    kw.update(parse_kv([a[i + 1] for i, x in enumerate(a) if x == "--env-kwarg"]))
    return kw


def _metrics_row(ev: dict, steps: int, wall: float) -> dict:
    """One eval.csv row (the columns of ``swimenv train``'s)."""
    def g(k):
        v = ev.get(k)
        return float("nan") if v is None else float(v)
    return {"timesteps": steps, "wall_seconds": wall, "mean_reward": g("episode_reward"),
            "std_reward": g("episode_reward_sd"), "mean_cost": g("mean_cost"), "v_x": g("v_x"),
            "abs_v_y": g("abs_v_y"), "positive_power": g("positive_power"), "gait_frequency": g("gait_frequency"),
            "success_rate": g("success_rate"), "diverged_rate": g("terminated_rate")}


def evaluate_sb3(model, obs_rms, env_id: str, env_kwargs: dict, *, episodes: int, seed: int,
                 transient: float) -> dict:
    """Evaluate an in-memory SB3 model (deterministic) with swimenv's episode metrics.

    :param obs_rms: the training's observation statistics (None: raw observations).
    """
    import numpy as np
    from stable_baselines3.common.vec_env import VecNormalize

    from swimenv.rl.evaluate import _core, episode_metrics, run_episodes, summarize
    from swimenv.rl.records import make_venv

    venv = make_venv(env_id, episodes, seed, env_kwargs)
    raw_fn = None
    if obs_rms is not None:
        venv = VecNormalize(venv, training=False, norm_obs=True, norm_reward=False)
        venv.obs_rms = obs_rms.copy()
        raw_fn = venv.get_original_obs
    venv.seed(seed)
    core = _core(venv)
    traces = run_episodes(model.policy, venv, raw_obs_fn=raw_fn, deterministic=True)
    venv.close()
    eps = [episode_metrics(tr, float(core.dt), float(core.cfg.target_speed), transient) for tr in traces]
    out = summarize(eps)
    out.update(env_id=env_id, env_kwargs=env_kwargs, transient=transient, control_dt=float(core.dt), seed=seed,
               window=max(0.0, float(np.mean([e.length for e in eps])) - transient))
    return out


def _batched_ars():
    """sb3-contrib's ARS with its synchronous candidate evaluation batched: the env has one body per
    candidate (n_envs = 2 n_delta), each body runs its candidate's first episode, and the episode's
    return is the candidate's (``n_eval_episodes`` = 1). The update, the policy and the observation
    filter are sb3-contrib's; only the loop over candidates becomes one vector step (as its
    AsyncEval, without processes)."""
    import numpy as np
    import torch as th
    from sb3_contrib import ARS

    class BatchedARS(ARS):
        def evaluate_candidates(self, candidate_weights, callback, async_eval):
            env = self.env
            n = env.num_envs
            if n != self.pop_size:
                raise ValueError(f"BatchedARS needs one body per candidate: n_envs {n} != 2 n_delta {self.pop_size}")
            params = list(self.policy.parameters())
            act_dim, obs_dim = self.action_space.shape[0], self.observation_space.shape[0]
            if len(params) != 1 or params[0].shape != (act_dim, obs_dim):
                raise ValueError("BatchedARS evaluates the LinearPolicy (one bias-free weight matrix) only")
            w = candidate_weights.detach().cpu().numpy().reshape(n, act_dim, obs_dim)
            low, high = self.action_space.low, self.action_space.high
            self.ep_info_buffer = []
            callback.on_rollout_start()
            obs = env.reset()
            done = np.zeros(n, dtype=bool)
            ret, length = np.zeros(n), np.zeros(n, dtype=int)
            while not done.all():
                act = np.clip(np.einsum("kao,ko->ka", w, obs), low, high)  # LinearPolicy: clip(W obs)
                obs, rew, dones, _ = env.step(act)
                live = ~done
                ret[live] += rew[live]
                length[live] += 1
                self.num_timesteps += int(live.sum())
                callback.on_step()
                done |= np.asarray(dones, dtype=bool)
            for i in range(n):
                self._mimic_monitor_wrapper([float(ret[i])], [int(length[i])])
            mon = getattr(self, "monitor_csv", None)  # SB3 Monitor's format: '#' line, r,l,t
            if mon is not None:
                new = not mon.exists()
                with mon.open("a") as f:
                    if new:
                        f.write('#{"t_start": 0}\nr,l,t\n')
                    f.writelines(f"{ret[i]:.6g},{length[i]},0\n" for i in range(n))
            callback.on_rollout_end()
            return th.as_tensor(ret + self.alive_bonus_offset * length, dtype=th.float32, device=self.device)

    return BatchedARS


def train_ars(cfg: Config, lever: str, seed: int, log=print) -> dict:
    """Train (or resume) an ARS lever: checkpoints every 50k steps, eval.csv every 20k, model.zip.

    :returns: the result.json record.
    """
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    from swimenv.rl.records import make_venv, write_json_atomic

    torch.set_num_threads(1)
    lv = LEVERS[lever]
    out = run_dir(cfg, lever, seed)
    out.mkdir(parents=True, exist_ok=True)
    kw = _env_kwargs(cfg, lv)
    hp = dict(lv.ars)
    n_envs = 2 * int(hp["n_delta"])  # one body per candidate (BatchedARS)
    info = {"env_id": cfg.env_id, "algo": "ars", "mode": kw.get("action_mode"), "seed": seed, "env_kwargs": kw,
            "hyperparams": {**lv.ars, "policy": "LinearPolicy", "normalize": {"norm_obs": True, "norm_reward": False},
                            "n_timesteps": cfg.timesteps},
            "eval_freq": 20_000, "n_eval_episodes": 4, "transient": cfg.transient}
    res_path = out / "result.json"
    if res_path.exists():
        return json.loads(res_path.read_text())
    ck_dir = out / "checkpoints"
    cks = sorted(ck_dir.glob("ars_*.zip"), key=lambda p: int(p.stem.split("_")[1])) if ck_dir.is_dir() else []
    venv = make_venv(cfg.env_id, n_envs, seed, kw)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=False)
    wall_before = 0.0
    if cks:
        ck = cks[-1]
        log(f"{out}: resuming from {ck.name}")
        venv = VecNormalize.load(str(ck.with_suffix(".vecnormalize.pkl")), venv.venv)
        model = _batched_ars().load(str(ck), env=venv, device="cpu")
        state = json.loads(ck.with_suffix(".json").read_text())
        wall_before = float(state["wall_seconds"])
        rows = [r for r in _read_csv(out / "eval.csv") if r["timesteps"] <= model.num_timesteps]
    else:
        (out / "run.json").write_text(json.dumps(info, indent=1))
        model = _batched_ars()("LinearPolicy", venv, seed=seed, device="cpu", verbose=0, **hp)
        rows = []
    _write_csv(out / "eval.csv", rows)
    (out / "monitor").mkdir(exist_ok=True)
    model.monitor_csv = out / "monitor" / f"{len(cks)}.monitor.csv"  # one file per session (cut at no step)
    if model.monitor_csv.exists():
        model.monitor_csv.unlink()
    t0 = time.perf_counter()
    start_steps = int(model.num_timesteps)
    marks = {"eval": (start_steps // 20_000 + 1) * 20_000, "save": (start_steps // 50_000 + 1) * 50_000}

    class Cb(BaseCallback):
        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:  # after each ARS update (the candidates' episodes)
            n = int(self.model.num_timesteps)
            wall = wall_before + time.perf_counter() - t0
            if n >= marks["eval"]:
                ev = evaluate_sb3(self.model, venv.obs_rms, cfg.env_id, kw, episodes=4, seed=0,
                                  transient=cfg.transient)
                rows.append(_metrics_row(ev, n, wall))
                _write_csv(out / "eval.csv", rows)
                marks["eval"] = (n // 20_000 + 1) * 20_000
            if n >= marks["save"]:
                ck_dir.mkdir(exist_ok=True)
                p = ck_dir / f"ars_{n}.zip"
                venv.save(str(p.with_suffix(".vecnormalize.pkl")))
                write_json_atomic(p.with_suffix(".json"), {"timesteps": n, "wall_seconds": wall})
                self.model.save(str(p))
                marks["save"] = (n // 50_000 + 1) * 50_000

    remaining = cfg.timesteps - start_steps
    if remaining > 0:
        model.learn(total_timesteps=remaining, callback=Cb(), reset_num_timesteps=not cks, progress_bar=False)
    seconds = time.perf_counter() - t0
    venv.save(str(out / "model.vecnormalize.pkl"))
    model.save(str(out / "model.zip"))
    session = int(model.num_timesteps) - start_steps
    res = {"out_dir": ".", "model_path": "model.zip", "num_timesteps": int(model.num_timesteps),
           "session_timesteps": session, "seconds": seconds, "total_seconds": wall_before + seconds,
           "steps_per_second": session / seconds if seconds > 0 and session > 0 else float("nan"),
           "resumed": bool(cks)}
    write_json_atomic(res_path, res)
    return res


def final_evaluation(cfg: Config, lever: str, seed: int) -> dict:
    """The protocol's evaluation of a finished run, written to its evaluation.json."""
    from swimenv.rl.records import write_json_atomic

    out = run_dir(cfg, lever, seed)
    path = out / "evaluation.json"
    trained = _trained_steps(out)
    if path.exists():
        ev = json.loads(path.read_text())
        if ev.get("trained_steps") == trained or trained is None:
            return ev
        print(f"{lever} seed {seed}: evaluation of {ev.get('trained_steps', 'an earlier')} steps, the model has "
              f"{trained}: evaluated again", flush=True)
    over = {"episode_seconds": cfg.eval_episode_seconds}
    if LEVERS[lever].algo == "ars":
        from stable_baselines3.common.vec_env import VecNormalize

        from swimenv.rl.records import make_venv

        kw = {**_env_kwargs(cfg, LEVERS[lever]), **over}
        model = _batched_ars().load(str(out / "model.zip"), device="cpu")
        vn = VecNormalize.load(str(out / "model.vecnormalize.pkl"), make_venv(cfg.env_id, 1, 0, kw))
        ev = evaluate_sb3(model, vn.obs_rms, cfg.env_id, kw, episodes=cfg.eval_episodes, seed=cfg.eval_seed,
                          transient=cfg.transient)
        ev["policy"] = _rel(out)
    else:
        from swimenv.rl.evaluate import evaluate_policy_spec

        ev = evaluate_policy_spec(str(out), episodes=cfg.eval_episodes, seed=cfg.eval_seed, env_overrides=over,
                                  transient=cfg.transient)
        ev["policy"] = _rel(out)
    ev = {k: v for k, v in ev.items() if k != "traces"}
    ev["trained_steps"] = trained
    write_json_atomic(path, ev)
    return ev


def _trained_steps(out: Path) -> int | None:
    """The env steps the run's final model was trained for (its result.json), None if unknown."""
    p = out / "result.json"
    if not p.exists():
        return None
    res = json.loads(p.read_text())
    n = res.get("num_timesteps", res.get("timesteps"))
    return None if n is None else int(n)


def run_one(cfg: Config, lever: str, seed: int) -> int:
    """Train (resuming if the folder holds a run) and evaluate one lever / seed; 0 on success."""
    lv = LEVERS[lever]
    out = run_dir(cfg, lever, seed)
    if lv.algo == "ars":
        train_ars(cfg, lever, seed)
    else:
        cmd = train_command(cfg, lever, seed, resume=(out / "run.json").exists())
        print("+", " ".join(cmd), flush=True)
        rc = subprocess.call(cmd, cwd=REPO)
        if rc != 0:
            print(f"{lever} seed {seed}: swimenv train exited {rc}", file=sys.stderr)
            return rc
    ev = final_evaluation(cfg, lever, seed)
    print(f"{lever} seed {seed}: v_x {_fmt(ev['v_x'], 1e3)} mm/s, cost {_fmt(ev['mean_cost'], 1e3, 3)} mW, "
          f"ended early {ev['terminated_rate']:.2f}", flush=True)
    return 0


# ------------------------------------------------------------------------------------------ report
def _read_csv(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open() as f:
        return [{k: (int(float(v)) if k == "timesteps" else float(v) if v not in ("", None) else math.nan)
                 for k, v in r.items()} for r in csv.DictReader(f)]


def _write_csv(path: Path, rows: list[dict]) -> None:
    cols = ["timesteps", "wall_seconds", "mean_reward", "std_reward", "mean_cost", "v_x", "abs_v_y",
            "positive_power", "gait_frequency", "success_rate", "diverged_rate"]
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, float("nan")) for k in cols})
    os.replace(tmp, path)


TRAIN_ENDED_EARLY = "train_ended_early.json"  # committed beside the run: the monitor logs are not (.gitignore)


def _training_ended_early(out: Path, last_share: float = 0.2) -> float | None:
    """Share of the training episodes in the last ``last_share`` of the run that ended before the
    episode's length, from the monitor logs, written to :data:`TRAIN_ENDED_EARLY` so that a clone without the
    logs reports it too; from that file without them; None without either, and None for a gait-interface run
    (one step a stroke: its episodes' lengths in steps follow the frequencies it chose, so a full-length episode
    has no one length to compare with)."""
    if _interface(out)[0] == "gait":
        return None
    files = sorted((out / "monitor").glob("*.monitor.csv")) if (out / "monitor").is_dir() else []
    lens: list[int] = []
    for f in files:
        with f.open() as fh:
            next(fh)
            lens += [int(r["l"]) for r in csv.DictReader(fh)]
    kept = out / TRAIN_ENDED_EARLY
    if not lens:
        return json.loads(kept.read_text())["share"] if kept.exists() else None
    full = max(lens)
    tail = lens[int(len(lens) * (1 - last_share)):]
    share = sum(1 for n in tail if n < full) / len(tail)
    kept.write_text(json.dumps({"share": share, "last_share": last_share, "episodes": len(tail)}) + "\n")
    return share


def _curve_trend(rows: list[dict]) -> float | None:
    """Speed gain toward the target over the last three evaluations vs the three before (mm/s,
    positive = still improving)."""
    v = [-1e3 * r["v_x"] for r in rows if math.isfinite(r["v_x"])]
    if len(v) < 6:
        return None
    return sum(v[-3:]) / 3 - sum(v[-6:-3]) / 3


def _msd(xs: list[float]) -> tuple[float, float]:
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    if not xs:
        return float("nan"), float("nan")
    m = sum(xs) / len(xs)
    return m, math.sqrt(sum((x - m) ** 2 for x in xs) / len(xs))


# the envs' default decision periods by action mode (swimenv.envs.swimmer: control_dt)
_DEFAULT_DT = {"torque": 1e-3, "servo": 5e-3, "oscillator": 0.02}


def _interface(run: Path) -> tuple[str | None, float | None]:
    """(action mode, decision period in s) of a run from its run.json: the env's control_dt, else the mode's
    default; (None, None) without a record."""
    p = run / "run.json"
    if not p.exists():
        return None, None
    rec = json.loads(p.read_text())
    kw = rec.get("env_kwargs") or {}
    mode = kw.get("action_mode", rec.get("mode", "torque"))
    return mode, (float(kw["control_dt"]) if "control_dt" in kw else _DEFAULT_DT.get(mode))


def collect(cfg: Config) -> list[dict]:
    """One row per lever with at least one evaluated run."""
    rows = []
    for lever, lv in LEVERS.items():
        seeds = []
        for d in sorted((cfg.runs / lever).glob("seed*")) if (cfg.runs / lever).is_dir() else []:
            ev_p, res_p = d / "evaluation.json", d / "result.json"
            if not (ev_p.exists() and res_p.exists()):
                continue
            ev, res, curve = json.loads(ev_p.read_text()), json.loads(res_p.read_text()), _read_csv(d / "eval.csv")
            fin = [r for r in curve if math.isfinite(r["v_x"])]
            best = min(fin, key=lambda r: r["v_x"]) if fin else None
            at = [r for r in curve if r["timesteps"] <= cfg.compare_at]
            mode, dt = _interface(d)
            f = ev.get("gait_frequency")
            seeds.append({"seed": int(d.name[4:]), "v_x": ev["v_x"], "v_x_sd": ev.get("v_x_sd"),
                          "control_dt": dt, "mode": mode,
                          "decisions_per_stroke": (2 * math.pi / (f * dt) if dt and f and math.isfinite(f) and f > 0
                                                   else None),
                          "mean_cost": ev["mean_cost"], "terminated_rate": ev["terminated_rate"],
                          "success_rate": ev["success_rate"], "gait_frequency": ev.get("gait_frequency"),
                          "train_ended_early": _training_ended_early(d), "steps": res["num_timesteps"],
                          "steps_per_second": res["num_timesteps"] / res["total_seconds"],
                          "minutes": res["total_seconds"] / 60, "curve_last_gain_mm_s": _curve_trend(curve),
                          "curve_best_v_x": best["v_x"] if best else None,
                          "curve_best_at": best["timesteps"] if best else None,
                          "curve_last_v_x": curve[-1]["v_x"] if curve else None,
                          "curve_v_x_at_compare": at[-1]["v_x"] if at else None,
                          "curve_cost_at_compare": at[-1]["mean_cost"] if at else None})
        if not seeds:
            continue
        opt = lv.optimum_cost or cfg.optimum_cost
        vm, vs = _msd([s["v_x"] for s in seeds])
        cm, cs = _msd([s["mean_cost"] for s in seeds])
        rows.append({"lever": lever, "about": lv.about, "algo": lv.algo, "n_seeds": len(seeds),
                     "v_x": vm, "v_x_sd": vs, "v_x_min": min(s["v_x"] for s in seeds),
                     "v_x_max": max(s["v_x"] for s in seeds), "mean_cost": cm, "mean_cost_sd": cs,
                     "optimum_cost": opt, "cost_over_optimum": cm / opt,
                     "terminated_rate": _msd([s["terminated_rate"] for s in seeds])[0],
                     "train_ended_early": _msd([s["train_ended_early"] for s in seeds])[0],
                     "steps_per_second": _msd([s["steps_per_second"] for s in seeds])[0],
                     "minutes": _msd([s["minutes"] for s in seeds])[0],
                     "command": " ".join(["python", "benchmarks/rl_screening.py", "--lever", lever, "--seed", "S"]),
                     "train_command": (" ".join(train_command(cfg, lever, 0)).replace("seed0", "seedS")
                                       .replace("--seed 0", "--seed S") if lv.algo != "ars" else None),
                     "seeds": seeds})
    return rows


def _fmt(x, scale=1.0, nd=1):
    """``scale x`` with ``nd`` decimals; a dash for None / NaN."""
    return "–" if x is None or not math.isfinite(x) else f"{scale * x:.{nd}f}"


def frequency_floor(cfg: Config, omega: float | None) -> float | None:
    """C*(omega) / C*: the least-cost one-harmonic gait at the fixed frequency ``omega`` on the protocol's body,
    over the free K = 1 optimum, interpolated linearly between the computed frequencies of
    ``cfg.frequency_floor`` (the free optimum is the point of ratio 1). None outside them, for no frequency, or
    when the file is missing. An agent's cost / C* is then its frequency's share times its shape's,
    cost / C*(omega).
    """
    if omega is None or not math.isfinite(omega) or not cfg.frequency_floor.exists():
        return None
    d = json.loads(cfg.frequency_floor.read_text())
    pts = sorted([(d["free"]["omega"], 1.0)] + [(p["omega"], p["ratio"]) for p in d.get("points", [])])
    for (w0, r0), (w1, r1) in zip(pts, pts[1:]):
        if w0 <= omega <= w1:
            return r0 + (r1 - r0) * (omega - w0) / (w1 - w0)
    return None


def write_table(cfg: Config, rows: list[dict]) -> str:
    """The Markdown table (and the JSON) of the screening."""
    from swimenv.rl.records import write_json_atomic

    md = [f"| lever | seeds | steps | v_x (mm/s), mean ± sd [seeds] | cost (mW) | cost / K = 1 optimum "
          f"| ended early (eval / train) | curve at {cfg.compare_at // 1000}k: v_x (mm/s), cost / opt. "
          "| best curve v_x (mm/s) at steps | last-3 vs prior-3 curve gain (mm/s) | steps/s | min |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        per = ", ".join(_fmt(s["v_x"], 1e3) for s in r["seeds"])
        best = "; ".join(f"{_fmt(s['curve_best_v_x'], 1e3)} at {s['curve_best_at'] // 1000}k" if s["curve_best_at"]
                         else "–" for s in r["seeds"])
        gain = ", ".join(_fmt(s["curve_last_gain_mm_s"]) for s in r["seeds"])
        steps = ", ".join(f"{s['steps'] // 1000}k" for s in r["seeds"])
        at = "; ".join(f"{_fmt(s['curve_v_x_at_compare'], 1e3)}, "
                       f"{_fmt((s['curve_cost_at_compare'] or math.nan) / r['optimum_cost'], 1, 2)}" for s in r["seeds"])
        md.append(f"| {r['lever']} | {r['n_seeds']} | {steps} | {_fmt(r['v_x'], 1e3)} ± {_fmt(r['v_x_sd'], 1e3)} [{per}] "
                  f"| {_fmt(r['mean_cost'], 1e3, 3)} | {_fmt(r['cost_over_optimum'], 1, 2)} "
                  f"| {_fmt(r['terminated_rate'], 1, 2)} / {_fmt(r['train_ended_early'], 1, 2)} | {at} | {best} | {gain} "
                  f"| {r['steps_per_second']:.0f} | {r['minutes']:.1f} |")
    text = "\n".join(md) + "\n"
    head = (f"# RL screening (issue 20, item 1)\n\nProtocol: {cfg.env_id}, {cfg.dynamics} dynamics, {cfg.cost} cost, "
            f"{cfg.timesteps // 1000}k env steps per run; final policy evaluated deterministically on "
            f"{cfg.eval_episodes} episodes of {cfg.eval_episode_seconds:g} s (seeds {cfg.eval_seed}-"
            f"{cfg.eval_seed + cfg.eval_episodes - 1}), metrics after {cfg.transient:g} s. Yardstick: the K = 1 "
            f"optimum, {1e3 * cfg.optimum_cost:.3f} mW at {1e3 * cfg.target_speed:.0f} mm/s (a lever on another "
            f"body says so, with that body's K = 1 optimum).\n"
            f"Made by `python benchmarks/rl_screening.py --report`.\n\n")
    # the stroke in decisions: a servo policy (no oscillator) makes its stroke as a limit cycle of its own loop
    strokes = ["| lever | decision period (ms) | gait frequency (rad/s) per seed | decisions per stroke per seed "
               "| frequency's share C*(omega) / C* per seed | shape's share cost / C*(omega) per seed |",
               "|---|---|---|---|---|---|"]
    for r in rows:
        ss = [s for s in r["seeds"] if s.get("decisions_per_stroke") and s.get("mode") == "servo"]
        if ss:
            # the floor is the protocol's body's: a lever on another body (its own optimum) gets dashes
            own = LEVERS[r["lever"]].env_id in (None, cfg.env_id) if r["lever"] in LEVERS else False
            # the floor is at the target speed: only for a run on target (within 5 %) do the shares compare like speeds
            on = [abs(s["v_x"] - cfg.target_speed) <= 0.05 * abs(cfg.target_speed) for s in ss]
            floor = [frequency_floor(cfg, s["gait_frequency"]) if own and o else None for s, o in zip(ss, on)]
            shape = [_fmt(s["mean_cost"] / (f * r["optimum_cost"]) if f else None, 1, 2) for s, f in zip(ss, floor)]
            strokes.append(f"| {r['lever']} | {1e3 * ss[0]['control_dt']:g} | "
                           f"{', '.join(_fmt(s['gait_frequency']) for s in ss)} | "
                           f"{', '.join(_fmt(s['decisions_per_stroke'], 1, 2) for s in ss)} | "
                           f"{', '.join(_fmt(f, 1, 2) for f in floor)} | "
                           f"{', '.join(shape)} |")
    text += ("\nThe servo levers' stroke in decisions (the final evaluation's gait frequency omega; 2 pi / (omega x "
             "decision period)); the K = 1 optimum's stroke, 25.0 rad/s, is 12.6 decisions of 20 ms. The frequency's "
             "share is the least-cost one-harmonic gait at the agent's frequency over the K = 1 optimum (at -100 "
             f"mm/s; `{_rel(cfg.frequency_floor)}`, `python experiments/cost_at_frequency.py`, interpolated "
             "linearly; a dash outside its frequencies, on another body, or for a run more than 5 % off the target "
             "speed); the shape's share is the rest, the agent's cost over that gait's:\n\n"
             + "\n".join(strokes) + "\n")
    levers = "\n".join(f"* **{r['lever']}**: {r['about']}" for r in rows)
    cfg.results.parent.mkdir(parents=True, exist_ok=True)
    cfg.results.with_suffix(".md").write_text(head + text + "\n" + levers + "\n")
    write_json_atomic(cfg.results.with_suffix(".json"),
                      {"protocol": {k: (_rel(v) if isinstance(v, Path) else v)
                                    for k, v in cfg.__dict__.items()}, "rows": rows})
    return text


def draw_figure(cfg: Config, rows: list[dict]) -> None:
    """Speed and cost against steps (the training's evaluations), one colour per lever."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_v, ax_c) = plt.subplots(1, 2, figsize=(12, 4.6))
    cmap = plt.get_cmap("tab20")
    for i, r in enumerate(rows):
        for s in r["seeds"]:
            curve = _read_csv(run_dir(cfg, r["lever"], s["seed"]) / "eval.csv")
            if not curve:
                continue
            x = [c["timesteps"] / 1e3 for c in curve]
            kw = dict(color=cmap((2 * i) % 20 if i < 10 else (2 * (i - 10) + 1) % 20), ls="-" if i < 10 else "--", lw=1.6 if s["seed"] == 0 else 0.8, alpha=1.0 if s["seed"] == 0 else 0.6,
                      label=r["lever"] if s["seed"] == r["seeds"][0]["seed"] else None)
            ax_v.plot(x, [1e3 * c["v_x"] for c in curve], **kw)
            ax_c.plot(x, [c["mean_cost"] / r["optimum_cost"] for c in curve], **kw)
            if s["v_x"] is not None and s["mean_cost"] is not None:  # the final 6 s evaluation
                ax_v.plot(s["steps"] / 1e3, 1e3 * s["v_x"], marker="*", ms=9, color=kw["color"], ls="none", alpha=0.9)
                ax_c.plot(s["steps"] / 1e3, s["mean_cost"] / r["optimum_cost"], marker="*", ms=9, color=kw["color"], ls="none",
                          alpha=0.9)
    ax_v.axhline(1e3 * cfg.target_speed, color="k", ls="--", lw=1, label="target -100 mm/s")
    ax_c.axhline(1.0, color="k", ls="--", lw=1, label="K = 1 optimum (Jellyfish 0.653 mW)")
    ax_v.set(xlabel="env steps (k)", ylabel="v_x (mm/s)", title="speed (training evaluations, 4 x 2 s episodes)")
    ax_c.set(xlabel="env steps (k)", ylabel="mean power / K = 1 optimum", title="cost", yscale="log")
    ax_v.legend(fontsize=6, ncol=3, loc="upper left", framealpha=0.6)
    ax_c.legend(fontsize=6, ncol=3, loc="lower right", framealpha=0.6)
    fig.suptitle("RL screening, nonlinear Jellyfish (leech-* levers: the Leech), power: thick = seed 0, thin = seeds 1, 2; "
                 "* = final evaluation (8 x 6 s episodes)")
    fig.tight_layout()
    cfg.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(cfg.figure, dpi=110)
    plt.close(fig)


def best_known(cfg: Config, body: str) -> tuple[float, int] | None:
    """The least-cost certified power optimum of ``body`` over K (KKT <= 1e-6, admissible on 400 instants a
    period; imported rows included) in ``cfg.convergence``, as (mean cost W, K), or None."""
    try:
        cell = json.loads(cfg.convergence.read_text())["cells"][f"{body}/power"]
    except (OSError, KeyError, ValueError):
        return None
    rows = [r for r in cell.get("rows", []) if r.get("kkt_residual") is not None and r["kkt_residual"] <= 1e-6
            and r.get("admissible_400")]
    if not rows:
        return None
    r = min(rows, key=lambda r: r["cost"])
    return float(r["cost"]), int(r["K"])


def draw_best_figure(cfg: Config, rows: list[dict]) -> None:
    """The highlighted levers' learning curves (the training's evaluations): speed and cost / the body's K = 1
    optimum against steps, the Jellyfish's levers on the first row and the Leech's on the second, the final
    evaluation as a star, the target, the K = 1 optimum and the best-known optimum as lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    cmap = plt.get_cmap("tab10")
    chosen = [r for r in rows if r["lever"] in cfg.highlight]
    for row, (body, ids) in enumerate((("Jellyfish", (None, cfg.env_id)), ("Leech", ("swimenv/Leech-v0",)))):
        ax_v, ax_c = axes[row]
        mine = [r for r in chosen if (LEVERS[r["lever"]].env_id if r["lever"] in LEVERS else None) in ids]
        for i, r in enumerate(mine):
            for s in r["seeds"]:
                curve = _read_csv(run_dir(cfg, r["lever"], s["seed"]) / "eval.csv")
                if not curve:
                    continue
                x = [c["timesteps"] / 1e6 for c in curve]
                kw = dict(color=cmap(i % 10), lw=1.6 if s["seed"] == r["seeds"][0]["seed"] else 0.8,
                          alpha=1.0 if s["seed"] == r["seeds"][0]["seed"] else 0.6,
                          label=f"{r['lever']} ({len(r['seeds'])} seed{'s' if len(r['seeds']) > 1 else ''})"
                          if s["seed"] == r["seeds"][0]["seed"] else None)
                ax_v.plot(x, [1e3 * c["v_x"] for c in curve], **kw)
                ax_c.plot(x, [c["mean_cost"] / r["optimum_cost"] for c in curve], **kw)
                if s["v_x"] is not None and s["mean_cost"] is not None:
                    ax_v.plot(s["steps"] / 1e6, 1e3 * s["v_x"], marker="*", ms=10, color=kw["color"], ls="none")
                    ax_c.plot(s["steps"] / 1e6, s["mean_cost"] / r["optimum_cost"], marker="*", ms=10,
                              color=kw["color"], ls="none")
        ax_v.axhline(1e3 * cfg.target_speed, color="k", ls="--", lw=1, label="target -100 mm/s")
        ax_c.axhline(1.0, color="k", ls="--", lw=1, label="K = 1 optimum")
        k1 = best_known(cfg, body)
        k1_cost = next((r["optimum_cost"] for r in mine), None)
        if k1 is not None and k1_cost and k1[1] > 1:
            ax_c.axhline(k1[0] / k1_cost, color="k", ls=":", lw=1.2,
                         label=f"best-known optimum (K = {k1[1]}, {k1[0] / k1_cost:.2f}x)")
        ax_v.set(xlabel="env steps (M)", ylabel="v_x (mm/s)", title=f"{body}: speed (training evaluations)")
        ax_c.set(xlabel="env steps (M)", ylabel="mean power / K = 1 optimum", title=f"{body}: cost", yscale="log",
                 ylim=(0.1, 20))
        ax_v.legend(fontsize=7, loc="upper right", framealpha=0.7)
        ax_c.legend(fontsize=7, loc="upper right", framealpha=0.7)
    fig.suptitle("RL from scratch, nonlinear power (benchmarks/rl_screening.py): thick = first seed, thin = the "
                 "others; * = final evaluation (8 x 6 s episodes)")
    fig.tight_layout()
    cfg.best_figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(cfg.best_figure, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--lever", choices=list(LEVERS), help="train and evaluate one lever")
    p.add_argument("--seed", type=int, default=0, help="the run's seed (default 0)")
    p.add_argument("--timesteps", type=int, default=Config.timesteps, help="env-step budget of a run")
    p.add_argument("--report", action="store_true", help="collect the evaluated runs: table and figure")
    p.add_argument("--list", action="store_true", help="print the levers and their commands")
    p.add_argument("--runs", type=Path, default=Config.runs, help="the runs' root folder")
    a = p.parse_args(argv)
    if a.timesteps < 1:
        print(f"rl_screening: --timesteps must be >= 1, got {a.timesteps}", file=sys.stderr)
        return 2
    if a.seed < 0:
        print(f"rl_screening: --seed must be >= 0, got {a.seed}", file=sys.stderr)
        return 2
    cfg = Config(timesteps=a.timesteps, runs=a.runs.resolve())
    if a.list:
        for k, lv in LEVERS.items():
            print(f"{k}: {lv.about}\n   " + (" ".join(train_command(cfg, k, a.seed)) if lv.algo != "ars"
                                           else f"(ARS, trained by this script: {lv.ars})"))
        return 0
    if a.report:
        rows = collect(cfg)
        print(write_table(cfg, rows))
        draw_figure(cfg, rows)
        draw_best_figure(cfg, rows)
        return 0
    if a.lever is None:
        print("rl_screening: give --lever NAME, --report or --list", file=sys.stderr)
        return 2
    return run_one(cfg, a.lever, a.seed)


if __name__ == "__main__":
    sys.exit(main())
