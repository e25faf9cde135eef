"""``swimenv render``: write an animated GIF of one episode of a swimmer env."""

from __future__ import annotations

import argparse
import json

import numpy as np

NAME = "render"
MAX_SECONDS = 60.0  # simulated; ~60k control steps of the single env, about a minute
MAX_FRAMES = 5000
HELP = ("Run one episode of a swimmer env under a policy (random, zero or the optimal-gait expert) and "
        "write it as an animated GIF: the chain, its centre-of-mass trail and the target direction.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--env", default="swimenv/Jellyfish-v0", help="Gymnasium id")
    p.add_argument("--policy", choices=["random", "zero", "expert", "expert-matched"], default="expert",
                   help="who acts: uniform random actions, zero action, or the tracking expert (swimenv.expert)")
    p.add_argument("--out", default="swimmer.gif", metavar="FILE.gif", help="output GIF")
    p.add_argument("--seconds", type=float, default=1.0, help=f"simulated seconds, in (0, {MAX_SECONDS:g}]")
    p.add_argument("--cost", default=None, help="Table I cost of the env (default: the env's, power)")
    p.add_argument("--dynamics", choices=["nonlinear", "bilinear"], default=None)
    p.add_argument("--action-mode", choices=["torque", "servo"], default=None)
    p.add_argument("--fps", type=float, default=25.0, help="frames per second of the GIF, in [0.1, 100]")
    p.add_argument("--slowdown", type=float, default=4.0,
                   help="playback slow-down, in [0.01, 1000]: the GIF shows seconds * slowdown of playback "
                        f"(seconds x fps x slowdown <= {MAX_FRAMES} frames)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--size", default="480x360", help="frame size WxH in pixels, 16 <= W, H <= 4096")
    p.add_argument("--json", action="store_true", help="print a JSON summary")


def run(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import swimenv  # noqa: F401  (registers ids)
    from swimenv.commands._checks import float_in, swimenv_env_id, writable_file
    from swimenv.envs.render import SwimmerRenderer, save_gif

    float_in("--seconds", args.seconds, 0.0, MAX_SECONDS, lo_open=True, unit="s")
    float_in("--fps", args.fps, 0.1, 100.0)  # a GIF frame lasts at most 655 s
    float_in("--slowdown", args.slowdown, 0.01, 1000.0)
    try:
        w, h = (int(x) for x in args.size.lower().split("x"))
    except ValueError:
        raise ValueError(f"--size must look like 480x360, got {args.size!r}") from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise ValueError(f"--size must be WxH with 16 <= W, H <= 4096 pixels, got {args.size!r}")
    if not str(args.out).lower().endswith(".gif"):
        raise ValueError(f"--out must be a .gif file (an animation), got {args.out!r}")
    if args.seconds * args.fps * args.slowdown > MAX_FRAMES:
        raise ValueError(f"--seconds x --fps x --slowdown = {args.seconds * args.fps * args.slowdown:.3g} frames; "
                         f"at most {MAX_FRAMES} fit in a GIF (shorten --seconds or lower --fps)")
    swimenv_env_id(args.env)
    writable_file(args.out, "--out")
    kw = {"episode_seconds": args.seconds}
    for key, val in (("cost", args.cost), ("dynamics", args.dynamics), ("action_mode", args.action_mode)):
        if val is not None:
            kw[key] = val
    env = gym.make(args.env, **kw)
    core = env.unwrapped.core
    obs, info = env.reset(seed=args.seed)
    policy = None
    if args.policy.startswith("expert"):
        try:
            from swimenv.expert import ExpertPolicy
        except ImportError as exc:  # pragma: no cover
            raise ValueError(f"the expert policy is not available ({exc}); use --policy random or zero") from None
        # best_effort: where the target is out of reach, the fastest amplitude (as evaluate and demos do)
        policy = ExpertPolicy.from_env(env, matched=args.policy == "expert-matched", best_effort=True)
        policy.reset()
    rng = np.random.default_rng(args.seed)
    renderer = SwimmerRenderer(core, width=w, height=h)
    every = max(1, int(round(1.0 / (args.fps * args.slowdown * core.dt))))
    frames = [renderer.draw(0)]
    ret, steps, term = 0.0, 0, False
    while True:
        if policy is not None:
            a, _ = policy.predict(obs)
        elif args.policy == "zero":
            a = np.zeros(env.action_space.shape, dtype=np.float32)
        else:
            a = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        obs, r, term, trunc, info = env.step(a)
        ret += r
        steps += 1
        if steps % every == 0 or term or trunc:
            frames.append(renderer.draw(0))
        if term or trunc:
            break
    save_gif(frames, args.out, args.fps)
    summary = {"env": args.env, "policy": args.policy, "out": args.out, "frames": len(frames), "steps": steps,
               "seconds": float(core.t[0]), "diverged": bool(term), "return": ret,
               "distance": info["distance"], "mean_speed_along_target": info["distance"] / max(core.t[0], 1e-12)}
    if args.policy == "expert-matched":  # says whether the matched amplitude reached the target speed
        summary.update(amplitude_scale=float(policy.scale), matched_reached_target=bool(policy.reached_target))
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"wrote {args.out}: {len(frames)} frames, {core.t[0]:.3f} s simulated"
              f"{' (diverged)' if term else ''}, return {ret:.4g}, distance {1e3 * info['distance']:.1f} mm")
    return 0
