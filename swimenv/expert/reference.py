"""The optimal gait as a reference trajectory, its inverse-dynamics feedforward, and the
speed-matched amplitude. Pure numpy (no gymnasium, no torch); :mod:`swimenv.expert` wraps this
into a policy that acts through an environment's action interface.

The reference is theta*(t) = eta + s(t) Re[a theta_hat e^{j w t}] with the amplitude scale a
(1 for the paper's gait, the speed-matched value otherwise) and a smooth start-up ramp s(t)
(C^2 "smootherstep" from 0 to 1 over ``ramp_periods`` periods) so that tracking starts from the
nominal posture without a jump. The feedforward torque is the exact inverse dynamics of the
model along theta*(t) (eq. 1 for the nonlinear body, eq. 3 for the bilinear one), projected on
the actuated joints with pinv(B_a) (exact for a gait the actuated joints can produce, e.g. the
mirror-symmetric ones with all joints actuated, docs/physics.md §7).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from swimenv.model.bilinear import BilinearModel
from swimenv.model.chain import Chain
from swimenv.model.integrate import enforced_gait

__all__ = ["GaitReference", "feedforward_torque", "speed_matched_scale", "enforced_speed", "SpeedUnreachableError"]


def _smootherstep(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s, ds/dx, d2s/dx2 of 6x^5 - 15x^4 + 10x^3 on [0, 1] (0 before, 1 after)."""
    x = np.clip(x, 0.0, 1.0)
    s = x**3 * (10 - 15 * x + 6 * x * x)
    ds = 30 * x * x * (1 - x) ** 2
    dds = 60 * x * (1 - x) * (1 - 2 * x)
    return s, ds, dds


def ramped(t, ramp_time, g, dg, ddg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(t) g(t) and its first two derivatives for the start-up ramp s = smootherstep(t / ramp_time).

    :param t: times (N,); :param ramp_time: ramp length (s), scalar or (N,); 0 means no ramp (s = 1).
    :param g, dg, ddg: the unramped offset and its derivatives, (N, m) each.
    """
    t = np.asarray(t, dtype=float)
    T = np.broadcast_to(np.asarray(ramp_time, dtype=float), t.shape)
    on = T > 0
    Ts = np.where(on, T, 1.0)
    s, ds, dds = _smootherstep(np.where(on, t / Ts, 1.0))
    ds = np.where(on, ds / Ts, 0.0)[:, None]
    dds = np.where(on, dds / Ts**2, 0.0)[:, None]
    s = s[:, None]
    return s * g, ds * g + s * dg, dds * g + 2 * ds * dg + s * ddg


@dataclass(frozen=True)
class GaitReference:
    """theta*(t) = eta + s(t) Re[scale * theta_hat e^{j omega t}] (see the module docstring).

    :param eta: nominal link angles (n,).
    :param theta_hat: link-angle phasor (n,).
    :param omega: gait frequency (rad/s).
    :param scale: amplitude scale (1 = the solver's gait).
    :param ramp_periods: length of the start-up ramp in periods (0 = no ramp).
    """

    eta: np.ndarray
    theta_hat: np.ndarray
    omega: float
    scale: float = 1.0
    ramp_periods: float = 1.0

    @property
    def period(self) -> float:
        return 2 * np.pi / self.omega

    def at(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(theta*, theta*_dot, theta*_ddot) at times t (shape (N,)), each (N, n)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w = self.omega
        e = np.exp(1j * w * t)[:, None] * (self.scale * self.theta_hat)[None, :]
        g, dg, ddg = ramped(t, self.ramp_periods * self.period, np.real(e), np.real(1j * w * e),
                            np.real(-w * w * e))
        return self.eta + g, dg, ddg


_KERNEL_CONSTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _compiled_inverse_dynamics(model: Chain | BilinearModel):
    """The compiled inverse dynamics (swimenv.model.compiled) bound to ``model``, or None without numba."""
    fn = _KERNEL_CONSTS.get(model)
    if fn is None:
        try:
            from swimenv.model import compiled as cm
        except ImportError:  # pragma: no cover - numba is a core dependency
            return None
        ch = model.chain if isinstance(model, BilinearModel) else model
        pinv = np.ascontiguousarray(ch.B_act_pinv)
        if isinstance(model, BilinearModel):
            vec = cm.pack_chain(ch, model.eta)
            mats, kj, eta = cm.pack_bilinear(model)[0], np.ascontiguousarray(vec[7]), model.eta

            def fn(th, dth, ddth, v):
                return cm.inverse_dynamics_bilinear(th - eta, dth, ddth, v, mats, kj, pinv)
        else:
            vec = cm.pack_chain(ch, np.zeros(ch.n))

            def fn(th, dth, ddth, v):
                return cm.inverse_dynamics_nonlinear(th, dth, ddth, v, vec, pinv)
        _KERNEL_CONSTS[model] = fn
    return fn


def feedforward_torque(model: Chain | BilinearModel, ref: GaitReference, t, v, backend: str = "numba") -> np.ndarray:
    """Actuated joint torques (N, l) that realise the reference at times t (N,) with velocity v (N, 2).

    For a :class:`Chain`: the inverse dynamics of eq. (1); for a :class:`BilinearModel`: of
    eq. (3), u = pinv(B_a) (J vartheta_ddot + D vartheta_dot + K vartheta + L_vartheta v).

    :param backend: ``"numba"`` (the compiled inverse dynamics of :mod:`swimenv.model.compiled`,
        when numba imports) or ``"numpy"`` (the reference formulas); they agree to ~1e-15
        (tests/test_backend.py).
    """
    if backend not in ("numba", "numpy"):
        raise ValueError(f"backend must be 'numba' or 'numpy', got {backend!r}")
    fn = _compiled_inverse_dynamics(model) if backend == "numba" else None
    if fn is not None and type(ref) is GaitReference:  # the reference compiled too
        from swimenv.model.compiled import reference_states

        hat = ref.scale * np.asarray(ref.theta_hat, dtype=complex)
        ramp = ref.ramp_periods * ref.period if ref.ramp_periods > 0 else 0.0
        th, dth, ddth = reference_states(np.require(np.atleast_1d(np.asarray(t, dtype=float)), requirements=("C", "W")),
                                         np.require(ref.eta, dtype=float, requirements=("C", "W")),
                                         np.ascontiguousarray(hat.real), np.ascontiguousarray(hat.imag),
                                         float(ref.omega), float(ramp))
    else:
        th, dth, ddth = ref.at(t)
    v = np.atleast_2d(v)
    if fn is not None:
        def f(x):  # C-contiguous, writeable float64: one compiled signature (numba types read-only arrays apart)
            return np.require(x, dtype=float, requirements=("C", "W"))

        return fn(f(th), f(dth), f(ddth), f(np.broadcast_to(v, th.shape[:1] + (2,))))
    if isinstance(model, BilinearModel):
        vt = th - model.eta
        tau = ddth @ model.J.T + dth @ model.D.T + vt @ model.K.T + np.einsum("inm,bm,bi->bn", model.Lam, vt, v)
        return tau @ model.chain.B_act_pinv.T
    _, u = model.inverse_dynamics(th, dth, ddth, v)
    return u


class SpeedUnreachableError(ValueError):
    """No amplitude scale of the gait makes the nonlinear body reach the target speed."""

    def __init__(self, message: str, best_scale: float, best_speed: float) -> None:
        super().__init__(message)
        self.best_scale = best_scale
        self.best_speed = best_speed


def enforced_speed(chain: Chain, eta, theta_hat, omega: float, scale: float, terms=None) -> float:
    """Mean v_x (m/s) of the enforced gait ``scale * theta_hat``: on the nonlinear body (eq. 1), or
    with ``terms=BilinearModel.velocity_terms`` on the bilinear one (eq. 3)."""
    res = enforced_gait(chain, np.asarray(eta, dtype=float), scale * np.asarray(theta_hat, dtype=complex), omega,
                        periods=1, steps_per_period=600, terms=terms)
    return float(res.periodic_mean_velocity[0])


def speed_matched_scale(chain: Chain, eta, theta_hat, omega: float, target_speed: float, *,
                        max_scale: float = 4.0, xtol: float = 1e-6, model: BilinearModel | None = None) -> float:
    """Amplitude scale a such that the enforced gait a * theta_hat swims at ``target_speed``.

    The speed is that of the nonlinear body (eq. 1), or of the bilinear one (eq. 3) when
    ``model`` is given.

    The speed of the enforced gait on the nonlinear body is not monotonic in the amplitude: it
    grows like a^2 for small a, peaks, and falls again (large strokes fold the arms back). We
    locate the peak of the speed towards the target on a grid of scales in (0, ``max_scale``],
    then root-find (Brent) on the rising branch below the peak, so the smallest scale that
    reaches the target is returned.

    :raises SpeedUnreachableError: when even the fastest scale does not reach the target; the
        exception carries ``best_scale`` and ``best_speed``.
    """
    if not (np.isfinite(target_speed) and target_speed != 0):
        raise ValueError(f"target_speed must be a finite non-zero speed in m/s, got {target_speed!r}")
    sign = np.sign(target_speed)

    def along(a: float) -> float:  # speed in the target direction
        return sign * enforced_speed(chain, eta, theta_hat, omega, a,
                                     terms=None if model is None else model.velocity_terms)

    grid = np.linspace(0.0, max_scale, 25)[1:]
    speeds = np.array([along(a) for a in grid])
    k = int(np.argmax(speeds))
    best_scale, best_speed = float(grid[k]), float(sign * speeds[k])
    goal = abs(target_speed)
    if speeds[k] < goal:
        raise SpeedUnreachableError(
            f"no amplitude scale in (0, {max_scale}] of this gait reaches target_speed = {target_speed} m/s on the "
            f"{'bilinear' if model is not None else 'nonlinear'} body: the fastest is {best_speed:.4g} m/s at scale {best_scale:.3g}",
            best_scale, best_speed)
    j = int(np.argmax(speeds >= goal))  # first grid scale at or past the target
    lo = 0.0 if j == 0 else float(grid[j - 1])
    return float(brentq(lambda a: along(a) - goal, lo, float(grid[j]), xtol=xtol))
