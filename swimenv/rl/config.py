"""Hyperparameters in rl-baselines3-zoo's YAML format (``baselines/*.yml``).

An rl-zoo hyperparameter file maps an environment id to a dict of settings::

    swimenv/Jellyfish-v0:
      n_timesteps: !!float 2e6
      policy: MlpPolicy
      n_envs: 4
      normalize: "{'norm_obs': True, 'norm_reward': False}"
      gamma: 0.9997
      policy_kwargs: "dict(log_std_init=-3.5, net_arch=dict(pi=[128, 128], vf=[128, 128]))"
      env_kwargs: {action_mode: torque}

Keys that rl-zoo handles itself (``n_timesteps``, ``policy``, ``n_envs``, ``normalize``,
``normalize_kwargs``, ``env_kwargs``, ``env_wrapper``, ``vec_env_wrapper``, ``callback``,
``frame_stack``, ``policy_kwargs`` as a Python-expression string, ``lin_<x>`` schedules for
``learning_rate`` / ``clip_range``) are understood here the same way; every other key goes to the
algorithm's constructor, exactly as in rl-zoo. YAML anchors / merge keys (``<<: *defaults``) work.

rl-zoo has one entry per env id. We need one per env id *and* mode, so an entry may also be keyed
``<env id>:<mode>`` (e.g. ``swimenv/Jellyfish-v0:servo``), or ``<env id>:<mode>:<cost>`` for
settings that depend on the Table I cost (e.g. ``swimenv/Jellyfish-v0:servo:bending_rate``);
:func:`load_hyperparams` looks up ``id:mode:cost``, then ``id:mode``, then ``id``. The plain-id entries are the torque-mode agents and
can be used by rl-zoo unchanged (``python -m rl_zoo3.train --algo ppo --env swimenv/Jellyfish-v0
--gym-packages swimenv --conf-file baselines/ppo.yml``).

This module imports neither torch nor stable-baselines3 (only :func:`build_policy_kwargs` needs
torch, and imports it lazily).
"""

from __future__ import annotations

import ast
import copy
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swimenv.rl.registry import DEFAULT_ALGO

__all__ = [
    "HYPER_RANGES",
    "Hyperparams",
    "LinearSchedule",
    "default_config_path",
    "check_hyper_ranges",
    "horizon_gamma",
    "load_hyperparams",
    "parse_dict_string",
    "parse_schedule",
    "zoo_action_noise",
]

# Keys consumed by the training script rather than passed to the algorithm (as in rl-zoo).
_ZOO_KEYS = ("n_timesteps", "policy", "n_envs", "normalize", "normalize_kwargs", "env_kwargs", "env_wrapper",
             "vec_env_wrapper", "callback", "frame_stack", "policy_kwargs", "eval_freq", "n_eval_episodes",
             "save_freq", "noise_type", "noise_std", "noise_seq_len")


def default_config_path(algo: str = DEFAULT_ALGO) -> Path:
    """``baselines/<algo>.yml`` of the source checkout (the repository root holds ``baselines/``)."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        cand = parent / "baselines" / f"{algo}.yml"
        if cand.is_file():
            return cand
    env = os.environ.get("SWIMENV_BASELINES")
    if env:
        return Path(env) / f"{algo}.yml"
    raise FileNotFoundError(f"no baselines/{algo}.yml found above {here.parent}; pass --config FILE.yml "
                            "or set SWIMENV_BASELINES to the folder that holds it")


def horizon_gamma(horizon_seconds: float, control_dt: float) -> float:
    """The discount whose effective horizon 1/(1 - gamma) steps spans ``horizon_seconds``."""
    steps = horizon_seconds / control_dt
    if not steps > 1:
        raise ValueError(f"the horizon must span more than one control period, got {steps:.3g} steps")
    return 1.0 - 1.0 / steps


@dataclass(frozen=True)
class LinearSchedule:
    """rl-zoo's ``lin_<x>``: ``x * progress_remaining``, from x at the start to 0 at the end.

    A module-level class (not a closure), so a model that holds it pickles it by reference: the
    saved archive carries no source file path of the machine that wrote it.

    :param start: the value at the start of training.
    """

    start: float

    def __call__(self, progress_remaining: float) -> float:
        return float(progress_remaining) * self.start


def parse_schedule(value):
    """rl-zoo's ``lin_<x>`` (linear decay from x to 0) -> a callable of progress_remaining; numbers pass."""
    if isinstance(value, str):
        if value.startswith("lin_"):
            return LinearSchedule(float(value[4:]))
        return float(value)
    return value


def _safe_eval(expr: str, names: dict[str, Any]):
    """Evaluate rl-zoo's ``"dict(...)"`` strings without ``eval``: literals, dict(), lists, names."""
    tree = ast.parse(expr.strip().replace("\n", " "), mode="eval")

    def ev(node):
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, (ast.List, ast.Tuple)):
            vals = [ev(e) for e in node.elts]
            return vals if isinstance(node, ast.List) else tuple(vals)
        if isinstance(node, ast.Dict):
            return {ev(k): ev(v) for k, v in zip(node.keys, node.values)}
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = ev(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" and not node.args:
            return {kw.arg: ev(kw.value) for kw in node.keywords}
        if isinstance(node, ast.Attribute):  # nn.ReLU, th.nn.Tanh ...
            parts = []
            cur = node
            while isinstance(cur, ast.Attribute):
                parts.append(cur.attr)
                cur = cur.value
            if isinstance(cur, ast.Name):
                parts.append(cur.id)
            dotted = ".".join(reversed(parts))
            if dotted in names:
                return names[dotted]
            return _Symbol(dotted)
        if isinstance(node, ast.Name):
            if node.id in names:
                return names[node.id]
            if node.id in ("True", "False", "None"):
                return {"True": True, "False": False, "None": None}[node.id]
            return _Symbol(node.id)
        raise ValueError(f"unsupported expression in hyperparameter string: {ast.dump(node)[:80]}")

    return ev(tree)


@dataclass(frozen=True)
class _Symbol:
    """A dotted name (e.g. ``nn.ReLU``) kept symbolic until torch is imported."""

    name: str

    def __repr__(self) -> str:
        return self.name


def parse_dict_string(value) -> dict:
    """``"dict(a=1)"`` / ``"{'a': 1}"`` / a mapping / None -> a plain dict (symbols left symbolic)."""
    if value is None:
        return {}
    if isinstance(value, dict):
        return copy.deepcopy(value)
    if isinstance(value, str):
        out = _safe_eval(value, {})
        if not isinstance(out, dict):
            raise ValueError(f"expected a dict expression, got {value!r}")
        return out
    raise ValueError(f"expected a dict or a dict expression string, got {type(value).__name__}")


def _resolve_symbols(obj):
    if isinstance(obj, _Symbol):
        from torch import nn  # lazy: only training needs torch

        name = obj.name.split(".")[-1]
        if hasattr(nn, name):
            return getattr(nn, name)
        raise ValueError(f"unknown name {obj.name!r} in policy_kwargs (torch.nn classes are allowed)")
    if isinstance(obj, dict):
        return {k: _resolve_symbols(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_resolve_symbols(v) for v in obj]
    if isinstance(obj, tuple):
        return tuple(_resolve_symbols(v) for v in obj)
    return obj


def _jsonable(obj):
    if isinstance(obj, _Symbol):
        return obj.name
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj


@dataclass(frozen=True)
class Hyperparams:
    """One rl-zoo entry, split into what the trainer consumes and what the algorithm receives.

    :param key: the YAML key that was used (``id`` or ``id:mode``).
    :param n_timesteps: training budget in env steps.
    :param policy: SB3 policy name.
    :param n_envs: bodies stepped in one batch by the native vector env.
    :param normalize: whether to wrap in VecNormalize; ``normalize_kwargs`` its arguments.
    :param env_kwargs: keyword arguments for ``gymnasium.make_vec`` / ``gymnasium.make``.
    :param vec_env_wrapper: list of ``(dotted class name, kwargs)`` applied to the VecEnv in order
        (below VecNormalize), rl-zoo's ``vec_env_wrapper``.
    :param policy_kwargs: symbolic policy kwargs (see :meth:`resolved_policy_kwargs`).
    :param algo_kwargs: everything else, passed to the algorithm (``gamma``, ``n_steps`` ...).
    :param noise_type, noise_std: rl-zoo's action-noise keys (``normal`` | ``ornstein-uhlenbeck``
        and its sd, see :func:`zoo_action_noise`); ``noise_std`` is also the sd of TD3's pink noise.
    :param noise_seq_len: length of a coloured-noise sequence in control steps (None: the episode's).
    """

    key: str
    n_timesteps: int
    policy: str = "MlpPolicy"
    n_envs: int = 4
    normalize: bool = True
    normalize_kwargs: dict = field(default_factory=dict)
    env_kwargs: dict = field(default_factory=dict)
    vec_env_wrapper: tuple = ()
    policy_kwargs: dict = field(default_factory=dict)
    algo_kwargs: dict = field(default_factory=dict)
    eval_freq: int = 20_000
    n_eval_episodes: int = 4
    save_freq: int = 50_000
    noise_type: str | None = None
    noise_std: float | None = None
    noise_seq_len: int | None = None

    def resolved_policy_kwargs(self) -> dict:
        """policy_kwargs with ``nn.ReLU``-style names replaced by torch classes."""
        return _resolve_symbols(self.policy_kwargs)

    def resolved_algo_kwargs(self) -> dict:
        """algo kwargs with ``lin_<x>`` schedules turned into callables."""
        out = dict(self.algo_kwargs)
        for k in ("learning_rate", "clip_range", "clip_range_vf"):
            if k in out:
                out[k] = parse_schedule(out[k])
        return out

    def with_overrides(self, **changes) -> Hyperparams:
        """A copy with top-level fields replaced; unknown names go to ``algo_kwargs``."""
        fields = {f for f in self.__dataclass_fields__}
        top = {k: v for k, v in changes.items() if k in fields}
        for k in ("policy_kwargs", "normalize_kwargs", "env_kwargs"):
            if k in top:  # "dict(net_arch=[16])" as in the YAML
                top[k] = parse_dict_string(top[k])
        if "vec_env_wrapper" in top:
            top["vec_env_wrapper"] = _parse_wrappers(top["vec_env_wrapper"])
        if top.get("noise_std") is not None:
            try:
                top["noise_std"] = float(top["noise_std"])
            except (TypeError, ValueError):
                raise ValueError(f"hyperparameter noise_std must be a number, got {top['noise_std']!r}") from None
        for k in ("n_timesteps", "n_envs", "eval_freq", "n_eval_episodes", "save_freq", "noise_seq_len"):
            if k in top and not (k == "noise_seq_len" and top[k] is None):
                v = top[k]
                if isinstance(v, str):
                    try:
                        v = float(v)
                    except ValueError:
                        raise ValueError(f"hyperparameter {k} must be a number, got {top[k]!r}") from None
                if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v or v in (float("inf"), -float("inf")) \
                        or int(v) != v:
                    raise ValueError(f"hyperparameter {k} must be an integer, got {top[k]!r}")
                top[k] = int(v)
        algo = {k: v for k, v in changes.items() if k not in fields}
        new = dict(self.__dict__)
        new.update(top)
        if algo:
            new["algo_kwargs"] = {**self.algo_kwargs, **algo}
        return Hyperparams(**new)

    def to_json(self) -> dict:
        """A JSON-able record (for run.json)."""
        return _jsonable({
            "key": self.key, "n_timesteps": self.n_timesteps, "policy": self.policy, "n_envs": self.n_envs,
            "normalize": self.normalize, "normalize_kwargs": self.normalize_kwargs, "env_kwargs": self.env_kwargs,
            "vec_env_wrapper": [list(w) for w in self.vec_env_wrapper], "policy_kwargs": self.policy_kwargs,
            "algo_kwargs": self.algo_kwargs, "eval_freq": self.eval_freq, "n_eval_episodes": self.n_eval_episodes,
            "save_freq": self.save_freq,
            **{k: getattr(self, k) for k in ("noise_type", "noise_std", "noise_seq_len") if getattr(self, k) is not None},
        })


def _parse_wrappers(value) -> tuple:
    """rl-zoo's wrapper spec: a name, a ``{name: kwargs}``, or a list of either."""
    if value is None:
        return ()
    items = value if isinstance(value, list) else [value]
    out = []
    for item in items:
        if isinstance(item, str):
            out.append((item, {}))
        elif isinstance(item, dict) and len(item) == 1:
            (name, kw), = item.items()
            out.append((name, dict(kw or {})))
        else:
            raise ValueError(f"bad wrapper spec {item!r}: expected 'module.Class' or {{module.Class: {{kwargs}}}}")
    return tuple(out)


def entry_to_hyperparams(key: str, entry: dict) -> Hyperparams:
    """Split one rl-zoo entry (a mapping) into :class:`Hyperparams`."""
    if not isinstance(entry, dict):
        raise ValueError(f"entry {key!r} must be a mapping, got {type(entry).__name__}")
    e = dict(entry)
    if "n_timesteps" not in e:
        raise ValueError(f"entry {key!r} has no n_timesteps")
    normalize = e.pop("normalize", False)
    norm_kwargs = parse_dict_string(e.pop("normalize_kwargs", None))
    if isinstance(normalize, str):  # rl-zoo: normalize: "{'norm_obs': True, 'norm_reward': False}"
        norm_kwargs = {**parse_dict_string(normalize), **norm_kwargs}
        normalize = True
    for k in ("env_wrapper", "frame_stack", "callback"):
        if e.get(k):
            raise ValueError(f"entry {key!r}: {k!r} is not supported by swimenv train (use vec_env_wrapper)")
        e.pop(k, None)
    return Hyperparams(
        key=key,
        n_timesteps=int(float(e.pop("n_timesteps"))),
        policy=str(e.pop("policy", "MlpPolicy")),
        n_envs=int(e.pop("n_envs", 4)),
        normalize=bool(normalize),
        normalize_kwargs=norm_kwargs,
        env_kwargs=parse_dict_string(e.pop("env_kwargs", None)),
        vec_env_wrapper=_parse_wrappers(e.pop("vec_env_wrapper", None)),
        policy_kwargs=parse_dict_string(e.pop("policy_kwargs", None)),
        eval_freq=int(float(e.pop("eval_freq", 20_000))),
        n_eval_episodes=int(e.pop("n_eval_episodes", 4)),
        save_freq=int(float(e.pop("save_freq", 50_000))),
        noise_type=None if e.get("noise_type") is None else str(e.pop("noise_type")).strip(),
        noise_std=None if e.get("noise_std") is None else float(e.pop("noise_std")),
        noise_seq_len=None if e.get("noise_seq_len") is None else int(float(e.pop("noise_seq_len"))),
        algo_kwargs={k: v for k, v in e.items() if k not in ("noise_type", "noise_std", "noise_seq_len")},
    )


def load_hyperparams(env_id: str, mode: str | None = None, path: str | os.PathLike | None = None,
                     algo: str = DEFAULT_ALGO, cost: str | None = None) -> Hyperparams:
    """The entry for ``env_id:mode:cost``, ``env_id:mode`` or ``env_id`` (the first that exists) in
    ``path`` (default ``baselines/<algo>.yml``).

    :param env_id: Gymnasium id.
    :param mode: training mode of the agent (one of :data:`swimenv.rl.registry.MODES`), or None.
    :param path: the YAML file.
    :param algo: algorithm name, for the default file.
    :param cost: Table I cost name, or None (a cost-keyed entry needs ``mode`` too).
    """
    import yaml

    path = Path(path) if path is not None else default_config_path(algo)
    try:
        with open(path) as fh:
            data = yaml.safe_load(fh)
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of env ids to hyperparameters")
    keys = ([f"{env_id}:{mode}:{cost}"] if mode and cost else []) + ([f"{env_id}:{mode}"] if mode else []) + [env_id]
    for key in keys:
        if key in data:
            return entry_to_hyperparams(key, data[key])
    known = ", ".join(k for k in data if not str(k).startswith("_"))
    raise ValueError(f"{path}: no entry {' or '.join(repr(k) for k in keys)} (known: {known})")


def zoo_action_noise(noise_type: str, noise_std: float | None, n_actions: int):
    """rl-zoo's ``noise_type`` / ``noise_std`` keys -> an SB3 action noise, as rl-zoo's ExpManager builds it:
    ``normal`` -> ``NormalActionNoise(0, noise_std)``, ``ornstein-uhlenbeck`` ->
    ``OrnsteinUhlenbeckActionNoise(0, noise_std)``, per action dimension.

    :param noise_type: the YAML's ``noise_type``.
    :param noise_std: the YAML's ``noise_std`` (> 0).
    :param n_actions: action dimension.
    :raises ValueError: an unknown type or a missing / non-positive sd.
    """
    import numpy as np
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    if noise_std is None or not float(noise_std) > 0:
        raise ValueError(f"noise_type {noise_type!r} needs noise_std > 0, got {noise_std!r}")
    mean, sigma = np.zeros(n_actions), float(noise_std) * np.ones(n_actions)
    kind = str(noise_type).strip()
    if "normal" in kind:  # rl-zoo matches by substring too
        return NormalActionNoise(mean=mean, sigma=sigma)
    if "ornstein-uhlenbeck" in kind:
        return OrnsteinUhlenbeckActionNoise(mean=mean, sigma=sigma)
    raise ValueError(f"unknown noise_type {noise_type!r} (rl-zoo's: normal, ornstein-uhlenbeck)")


# ---------------------------------------------------------------------------- allowed ranges
# name -> (kind, lower bound, lower open, upper bound, upper open, what else is allowed); the algorithm's
# own checks come later (PPO's batch_size > 1 ...), these catch values that train into overflow or nonsense
_REAL, _INT = "a number", "an integer"
_INF = float("inf")
HYPER_RANGES: dict[str, tuple] = {
    "gamma": (_REAL, 0.0, True, 1.0, False, ()),
    "gae_lambda": (_REAL, 0.0, True, 1.0, False, ()),
    "tau": (_REAL, 0.0, True, 1.0, False, ()),
    "learning_rate": (_REAL, 0.0, True, _INF, True, ("lin_<x>",)),
    "clip_range": (_REAL, 0.0, True, _INF, True, ("lin_<x>",)),
    "clip_range_vf": (_REAL, 0.0, True, _INF, True, ("lin_<x>", None)),
    "max_grad_norm": (_REAL, 0.0, True, _INF, True, ()),
    "target_kl": (_REAL, 0.0, True, _INF, True, (None,)),
    "noise_std": (_REAL, 0.0, True, _INF, True, (None,)),
    "vf_coef": (_REAL, 0.0, False, _INF, True, ()),
    "ent_coef": (_REAL, 0.0, False, _INF, True, ("auto", "auto_<x>")),
    "target_policy_noise": (_REAL, 0.0, False, _INF, True, ()),
    "target_noise_clip": (_REAL, 0.0, False, _INF, True, ()),
    "n_steps": (_INT, 1, False, _INF, True, ()),
    "batch_size": (_INT, 1, False, _INF, True, ()),
    "n_epochs": (_INT, 1, False, _INF, True, ()),
    "buffer_size": (_INT, 1, False, _INF, True, ()),
    "policy_delay": (_INT, 1, False, _INF, True, ()),
    "n_quantiles": (_INT, 1, False, _INF, True, ()),
    "n_critics": (_INT, 1, False, _INF, True, ()),
    "learning_starts": (_INT, 0, False, _INF, True, ()),
    "top_quantiles_to_drop_per_net": (_INT, 0, False, _INF, True, ()),
    "gradient_steps": (_INT, -1, False, _INF, True, ()),  # -1: as many as env steps
    "sde_sample_freq": (_INT, -1, False, _INF, True, ()),  # -1: once per rollout
    "train_freq": (_INT, 1, False, _INF, True, ("[n, 'step' | 'episode']",)),
}


def _range_text(name: str) -> str:
    kind, lo, lo_open, hi, hi_open, extra = HYPER_RANGES[name]
    if hi == _INF:
        text = f"{kind} {'>' if lo_open else '>='} {lo:g}"
    else:
        text = f"{kind} in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    others = [repr(e) if e is None else e for e in extra]
    return text + (f" (or {', '.join(str(o) for o in others)})" if others else "")


def _in_range(name: str, value) -> bool:
    kind, lo, lo_open, hi, hi_open, extra = HYPER_RANGES[name]
    if value is None:
        return None in extra
    if isinstance(value, str):
        v = value.strip()
        if "lin_<x>" in extra and v.startswith("lin_"):
            return _in_range(name, _to_float(v[4:]))
        if "auto" in extra and v == "auto":
            return True
        if "auto_<x>" in extra and v.startswith("auto_"):
            x = _to_float(v[5:])
            return x is not None and x > 0 and x != _INF
        value = _to_float(v)
        if value is None:
            return False
    if name == "train_freq" and isinstance(value, (list, tuple)):
        return len(value) == 2 and _in_range(name, value[0]) and value[1] in ("step", "episode")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value or abs(value) == _INF:
        return False
    if kind == _INT and int(value) != value:
        return False
    above = value > lo if lo_open else value >= lo
    below = value < hi if hi_open else value <= hi
    return above and below


def _to_float(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def check_hyper_ranges(hp: Hyperparams) -> None:
    """Refuse hyperparameter values outside their allowed range (:data:`HYPER_RANGES`): the entry's
    and the overrides' (``--hyper``), algorithm kwargs and ``noise_std``.

    :raises ValueError: one line naming the hyperparameter, its allowed range and the value.
    """
    values = {**hp.algo_kwargs, "noise_std": hp.noise_std}
    for name, value in values.items():
        if name in HYPER_RANGES and not _in_range(name, value):
            raise ValueError(f"--hyper {name} must be {_range_text(name)}, got {value!r} (entry {hp.key!r})")
