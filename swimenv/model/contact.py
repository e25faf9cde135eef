"""The task's rules on the body's shape, defined once for the envs and the gait optimisers.

A gait is admissible when, at every instant,

* every joint bends at most ``joint_limit`` (``max_j |phi_j| <= joint_limit``, phi = B^T theta the
  joint angles, straight = 0), and
* no two *non-adjacent* links come closer than ``contact_clearance``: the distance between the
  segments (the links as line segments of length 2 l_i, centre line) of links i and j with
  ``j >= i + 2`` stays ``>= contact_clearance``. Adjacent links share a joint and always touch.

The default clearance is half a link length (the mean half-length l_i, 2.98 mm for the 18-link
leech body): a thin body whose centre lines may not come closer than that. The rules are geometry
only; the env terminates an episode that breaks them, the optimisers constrain them.

The distance between two segments is computed exactly (the closest-point parameters s, t in
[0, 1] along each segment are returned too): since (s, t) minimise the distance, its gradient with
respect to the four end points is that of |p(s) - q(t)| at fixed (s, t) (the envelope theorem),
so exact derivatives with respect to the link angles follow by the chain rule through
:meth:`Chain.joint_positions`.

Imports numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from swimenv.model.body import BodyParams
from swimenv.model.chain import Chain

__all__ = ["TaskRules", "SegmentDistances", "DEFAULT_JOINT_LIMIT", "default_contact_clearance",
           "non_adjacent_pairs", "segment_distances", "min_clearance", "max_joint_angle", "shape_amplitude"]

DEFAULT_JOINT_LIMIT = 0.9 * math.pi  # rad: the env's divergence limit on |phi_j|


def default_contact_clearance(body: BodyParams) -> float:
    """Half a link length: the mean half-length l_i of ``body`` (m)."""
    return float(np.mean(body.half_lengths))


@dataclass(frozen=True)
class TaskRules:
    """The shape rules shared by the envs and the gait optimisers.

    :param joint_limit: largest admissible |phi_j| (rad), in (0, pi].
    :param contact_clearance: smallest admissible distance between non-adjacent link segments (m),
        >= 0 (0 disables the rule); ``None`` means :func:`default_contact_clearance` of the body.
    :param amplitude_bound: optional, the paper's amplitude bound ||theta_hat||^2 <= A (rad^2), > 0:
        the period mean of the squared link-angle deflection, 2 mean_t |vartheta(t) - mean_t vartheta|^2
        with vartheta = theta - eta (rotation of the whole body included; = sum_k |vartheta_hat_k|^2,
        ||theta_hat||^2 for one harmonic; :func:`shape_amplitude`). A rule on a whole period, not on an
        instant: the env checks it on the boxcar mean over its last ``amplitude_window`` seconds
        (``swimenv.envs.core``). ``None`` (default): no bound.
    """

    joint_limit: float = DEFAULT_JOINT_LIMIT
    contact_clearance: float | None = None
    amplitude_bound: float | None = None

    def __post_init__(self) -> None:
        jl = float(self.joint_limit)
        if not (math.isfinite(jl) and 0.0 < jl <= math.pi):
            raise ValueError(f"joint_limit must be in (0, pi] rad, got {self.joint_limit!r}")
        object.__setattr__(self, "joint_limit", jl)
        if self.contact_clearance is not None:
            c = float(self.contact_clearance)
            if not (math.isfinite(c) and 0.0 <= c <= 1.0):
                raise ValueError(f"contact_clearance must be in [0, 1] m (or None for half a link length), "
                                 f"got {self.contact_clearance!r}")
            object.__setattr__(self, "contact_clearance", c)
        if self.amplitude_bound is not None:
            a = float(self.amplitude_bound)
            if not (math.isfinite(a) and a > 0.0):
                raise ValueError(f"amplitude_bound must be a finite number > 0 (rad^2) or None, got {self.amplitude_bound!r}")
            object.__setattr__(self, "amplitude_bound", a)

    def clearance_for(self, body: BodyParams) -> float:
        """The clearance in m for ``body`` (resolves ``None`` to half a link length)."""
        if self.contact_clearance is None:
            return default_contact_clearance(body)
        return float(self.contact_clearance)


@dataclass(frozen=True)
class SegmentDistances:
    """Distances between the non-adjacent link segments of a batch of shapes.

    :ivar d: (N, P) distances (m).
    :ivar s: (N, P) closest-point parameter along link ``pairs[:, 0]`` (0 = its tail end, 1 = head).
    :ivar t: (N, P) closest-point parameter along link ``pairs[:, 1]``.
    :ivar pairs: (P, 2) link indices (i, j), j >= i + 2.
    """

    d: np.ndarray
    s: np.ndarray
    t: np.ndarray
    pairs: np.ndarray


@lru_cache(maxsize=64)
def _pairs(n: int) -> np.ndarray:
    p = np.array([(i, j) for i in range(n) for j in range(i + 2, n)], dtype=np.int64).reshape(-1, 2)
    p.flags.writeable = False
    return p


def non_adjacent_pairs(n: int) -> np.ndarray:
    """The (P, 2) link index pairs (i, j) with j >= i + 2 of an n-link chain, P = (n-1)(n-2)/2."""
    return _pairs(int(n))


def _closest(p0x, p0y, d1x, d1y, q0x, q0y, d2x, d2y):
    """Closest points of the segments p0 + s d1 and q0 + t d2 (s, t in [0, 1]); arrays broadcast.

    The standard clamped solution (Ericson, *Real-Time Collision Detection*, 5.1.9); links have
    positive length, so neither segment is degenerate.
    """
    rx, ry = p0x - q0x, p0y - q0y
    a = d1x * d1x + d1y * d1y
    e = d2x * d2x + d2y * d2y
    f = d2x * rx + d2y * ry
    c = d1x * rx + d1y * ry
    b = d1x * d2x + d1y * d2y
    denom = a * e - b * b
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(denom > 1e-14 * a * e, np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        t = (b * s + f) / e
        # t outside [0, 1]: clamp it and recompute s for the clamped t
        t_lo, t_hi = t < 0.0, t > 1.0
        t = np.clip(t, 0.0, 1.0)
        s = np.where(t_lo, np.clip(-c / a, 0.0, 1.0), s)
        s = np.where(t_hi, np.clip((b - c) / a, 0.0, 1.0), s)
    dx = p0x + s * d1x - (q0x + t * d2x)
    dy = p0y + s * d1y - (q0y + t * d2y)
    return np.sqrt(dx * dx + dy * dy), s, t


def segment_distances(chain: Chain, theta) -> SegmentDistances:
    """Distances between all non-adjacent link segments for link angles ``theta`` (N, n) or (n,).

    Translation does not matter, so the centre of mass is put at the origin.
    """
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    if theta.shape[-1] != chain.n:
        raise ValueError(f"theta must have {chain.n} link angles per row, got shape {theta.shape}")
    xs, ys = chain.joint_positions(theta)  # (N, n+1) end points, link i from point i to point i + 1
    pairs = non_adjacent_pairs(chain.n)
    i, j = pairs[:, 0], pairs[:, 1]
    d1x, d1y = xs[:, i + 1] - xs[:, i], ys[:, i + 1] - ys[:, i]
    d2x, d2y = xs[:, j + 1] - xs[:, j], ys[:, j + 1] - ys[:, j]
    d, s, t = _closest(xs[:, i], ys[:, i], d1x, d1y, xs[:, j], ys[:, j], d2x, d2y)
    return SegmentDistances(d, s, t, pairs)


def min_clearance(chain: Chain, theta) -> np.ndarray:
    """The smallest distance between non-adjacent link segments, (N,) in m (``inf`` for n < 3)."""
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    if chain.n < 3:
        return np.full(theta.shape[0], np.inf)
    return segment_distances(chain, theta).d.min(axis=1)


def max_joint_angle(chain: Chain, theta) -> np.ndarray:
    """The largest |phi_j| = |theta_j - theta_{j+1}| of each shape, (N,) in rad."""
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    return np.abs(theta @ chain.B).max(axis=1)


def shape_amplitude(vartheta) -> np.ndarray:
    """The amplitude rule's measure of samples ``vartheta`` (..., T, n) (link angles minus eta, rad):
    ``2 mean_t |vartheta - mean_t vartheta|^2`` = ``2 (mean_t |vartheta|^2 - |mean_t vartheta|^2)``, (...,) in rad^2.

    For vartheta(t) = Re[theta_hat e^{i w t}] sampled evenly over whole periods (more than two samples
    a period) it is ``||theta_hat||^2`` exactly; over a window of W samples dt apart that is not a whole
    number of periods it differs by at most ``||theta_hat||^2 (|D(2 w)| + 2 |D(w)|^2)``, with
    ``|D(x)| = |sin(W x dt / 2) / (W sin(x dt / 2))|`` the window's Dirichlet kernel (<= 2 / (x W dt) roughly):
    with |vartheta|^2 = ||theta_hat||^2 / 2 + Re[theta_hat^T theta_hat e^{2 i w t}] / 2, the window mean of the
    second term is at most ||theta_hat||^2 |D(2 w)| / 2, and |mean_t vartheta|^2 <= ||theta_hat||^2 |D(w)|^2.
    """
    x = np.asarray(vartheta, dtype=float)
    d = x - x.mean(axis=-2, keepdims=True)
    return 2.0 * np.mean(np.sum(d * d, axis=-1), axis=-1)
