"""The least-cost periodic gait of the nonlinear model (eq. 1), or of the bilinear eq. (3), under the
task's rules: a nonlinear programme over K-harmonic joint-angle gaits.

Variables: the joint phasors phi_hat (K, l) of phi(t) = phi_eta + sum_k Re[phi_hat_k e^{j k w t}]
(every joint actuated) and the frequency w. The body's rotation and velocity are not prescribed:
they are the periodic solution of the dynamics given phi(t) (:mod:`swimenv.gait.periodic`: Fourier
collocation over one period, Newton's method, adjoint gradients). The programme is

    minimise    mean_t Pi(t)                         (a Table I integrand, from the exact inverse
                                                      dynamics torques, or from the shape)
    subject to  mean_t v_x = v_target (0.1 %),  mean_t v_y = 0,  mean turning rate = 0,
                max_t |phi_j(t)| <= joint_limit                  (every joint, sampled on a grid),
                min_t dist(link i, link j) >= contact_clearance  (every pair j >= i + 2, sampled),
                optionally 2 mean |vartheta - mean vartheta|^2 <= amplitude_bound (the paper's ||theta_hat||^2),

solved by SLSQP (scipy) with exact gradients. The rules are :class:`~swimenv.model.contact.TaskRules`,
the same object the envs use. Distances between segments come from
:func:`~swimenv.model.contact.segment_distances`; their gradients follow from the closest-point
parameters by the envelope theorem. The mean heading is the nominal one (the heading is the mean
link angle, as the env observes it), so "along" and "across" are those of the target.

Unactuated joints are not supported (:class:`~swimenv.gait.lemma.GaitError`): their angles would
follow the dynamics, which this optimiser does not model.

Several starts are run: the bilinear optimum (Theorem 1, bound 10) frequency-scaled to the target
speed on the chosen dynamics, a large slow stroke (x1.6 amplitude, x0.65 frequency), and the first
with a small mirror-breaking perturbation; K > 1 starts from the best K = 1 optimum. The result
records every start's end (:attr:`NonlinearGait.starts`).
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq, lsq_linear, minimize

from swimenv.costs import Cost, get_cost
from swimenv.gait.lemma import GaitError
from swimenv.gait.periodic import DYNAMICS, PeriodicProblem, PeriodicSolveError, reconstruction_matrix
from swimenv.model.chain import Chain
from swimenv.model.contact import TaskRules, _closest, non_adjacent_pairs, segment_distances

__all__ = ["NonlinearGait", "StartResult", "UnreachableTargetError", "solve_nonlinear_gait", "one_harmonic_starts", "profile_similarity",
           "KKT_TOLERANCE", "DEFAULT_STARTS", "clear_nonlinear_cache"]

KKT_TOLERANCE = 1e-4  # relative projected-gradient residual accepted at a returned optimum
SPEED_RTOL = 1e-3  # the target speed is met to 0.1 %
DEFAULT_STARTS = ("frequency-scaled", "large-slow", "asymmetric")
_DEBUG = False


class UnreachableTargetError(GaitError):
    """No gait found reaches the target speed under the rules; carries the closest speed found."""

    def __init__(self, message: str, best_speed: float) -> None:
        super().__init__(message)
        self.best_speed = best_speed


@dataclass(frozen=True)
class StartResult:
    """Where one start ended: name, mean cost, omega, mean v_x, constraint violation, SLSQP status."""

    name: str
    mean_cost: float
    omega: float
    v_x: float
    violation: float
    success: bool
    iterations: int
    mirror_symmetric: bool


@dataclass(frozen=True)
class NonlinearGait:
    """The least-cost periodic gait under the task's rules (see the module docstring). SI units.

    :ivar cost, dynamics, harmonics: the problem; :ivar omega: frequency (rad/s); :ivar period: 2 pi / omega.
    :ivar joint_phasors: (K, l) complex phi_hat_k; :ivar phi_eta: (l,) nominal joint angles; :ivar eta: (n,).
    :ivar mean_cost: period mean of the cost integrand; :ivar v_mean: (2,) period-mean velocity (m/s).
    :ivar target_speed: v_target (m/s, signed, along x).
    :ivar peak_joint_angle: max_t max_j |phi_j(t)| (rad, on a fine grid).
    :ivar min_clearance: min_t of the smallest distance between non-adjacent segments (m, fine grid).
    :ivar amplitude: 2 mean |vartheta - mean vartheta|^2 (rad^2; the paper's ||theta_hat||^2 for K = 1).
    :ivar rho: mean turning rate (rad/s). :ivar kkt_residual: relative projected-gradient residual.
    :ivar joint_limit, contact_clearance, amplitude_bound: the rules imposed.
    :ivar symmetric: the search was restricted to mirror-symmetric gaits; :ivar mirror_symmetric: the result is.
    :ivar start: name of the winning start; :ivar starts: every start's end.
    :ivar tau: (M,) phase grid; :ivar alpha: (M,) periodic rotation of the whole body (rad);
        :ivar rate: (M,) its rate; :ivar v: (M, 2) periodic velocity; :ivar u: (M, l) joint torques.
    :ivar solve_seconds: wall time.
    """

    cost: str
    dynamics: str
    harmonics: int
    omega: float
    period: float
    joint_phasors: np.ndarray
    phi_eta: np.ndarray
    eta: np.ndarray
    mean_cost: float
    v_mean: np.ndarray
    target_speed: float
    peak_joint_angle: float
    min_clearance: float
    amplitude: float
    rho: float
    kkt_residual: float
    joint_limit: float
    contact_clearance: float
    amplitude_bound: float | None
    symmetric: bool
    mirror_symmetric: bool
    start: str
    starts: tuple
    tau: np.ndarray = field(repr=False)
    alpha: np.ndarray = field(repr=False)
    rate: np.ndarray = field(repr=False)
    v: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    solve_seconds: float = 0.0

    # ---------------------------------------------------------------- time functions
    def _series(self, y: np.ndarray, t, order: int) -> np.ndarray:
        """Fourier interpolation of samples y (M, ...) on the phase grid, d^order/dt^order, at times t."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        M = y.shape[0]
        c = np.fft.fft(y, axis=0) / M
        kk = np.fft.fftfreq(M, 1.0 / M)
        ph = np.exp(1j * np.outer(self.omega * t, kk)) * (1j * kk * self.omega) ** order  # (T, M)
        return np.real(ph @ c)

    def joint_angles(self, t) -> np.ndarray:
        """phi(t), shape (T, l)."""
        return self.phi_eta + self._joint(t, 0)

    def _joint(self, t, order: int) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k = np.arange(1, self.harmonics + 1)
        e = np.exp(1j * self.omega * np.outer(t, k)) * (1j * k * self.omega) ** order
        return np.real(e @ self.joint_phasors)

    def _links(self, t, order: int) -> np.ndarray:
        P = reconstruction_matrix(self.eta.shape[0])
        return self._joint(t, order) @ P.T + self._series(self.alpha, t, order)[:, None]

    def theta(self, t) -> np.ndarray:
        """Link angles eta + P_phi (phi - phi_eta) + alpha(t) 1 (the periodic rotation included), (T, n)."""
        return self.eta + self._links(t, 0)

    def dtheta(self, t) -> np.ndarray:
        """Link angular rates, (T, n)."""
        return self._links(t, 1)

    def ddtheta(self, t) -> np.ndarray:
        """Link angular accelerations, (T, n)."""
        return self._links(t, 2)

    def velocity(self, t) -> np.ndarray:
        """The periodic centre-of-mass velocity at times t, (T, 2)."""
        return self._series(self.v, t, 0)

    @property
    def joint_phasor(self) -> np.ndarray:
        """The first harmonic phi_hat_1 (l,)."""
        return self.joint_phasors[0]


def profile_similarity(a: np.ndarray, b: np.ndarray) -> float:
    """|<a, b>| / (|a| |b|) of two complex joint-phasor profiles: 1 for the same shape up to scale and phase."""
    a, b = np.asarray(a, dtype=complex).ravel(), np.asarray(b, dtype=complex).ravel()
    return float(abs(np.vdot(a, b)) / (np.linalg.norm(a) * np.linalg.norm(b)))


# ------------------------------------------------------------------------------ the programme
class _Programme:
    """Objective and constraints of the NLP in scaled variables z (p = T z * scale)."""

    def __init__(self, prob: PeriodicProblem, target: float, rules: TaskRules, amplitude_bound: float | None,
                 symmetric: bool, geometry_points: int, omega_scale: float, cost_scale: float) -> None:
        self.prob = prob
        ch = prob.chain
        self.chain = ch
        self.target = float(target)
        self.rules = rules
        self.joint_limit = float(rules.joint_limit)
        self.clearance = float(rules.clearance_for(ch.body))
        self.bound = amplitude_bound
        self.symmetric = symmetric
        K, l = prob.K, prob.l
        # parameter map p = T q (mirror-symmetric subspace or identity), then scaling
        if symmetric:
            cols = []
            for j in range(l):
                m = l - 1 - j
                if m < j:
                    continue
                c = np.zeros(l)
                c[j] = c[m] = 1.0
                cols.append(c)
            Tj = np.stack(cols, axis=1)
        else:
            Tj = np.eye(l)
        r = Tj.shape[1]
        T = np.zeros((prob.n_params, 2 * K * r + 1))
        for blk in range(2 * K):
            # harmonic k enters the rates k times as strongly: z = k phi_hat_k balances the variables
            k = blk % K + 1
            T[blk * l:(blk + 1) * l, blk * r:(blk + 1) * r] = Tj / k
        T[-1, -1] = omega_scale
        self.T = T
        self.cost_scale = cost_scale
        self.omega_scale = omega_scale
        # geometry grid
        Mg = int(geometry_points)
        self.tau_g = 2 * np.pi * np.arange(Mg) / Mg
        k = np.arange(1, K + 1)
        self.cg, self.sg = np.cos(np.outer(self.tau_g, k)), np.sin(np.outer(self.tau_g, k))
        self.P_phi = reconstruction_matrix(prob.n)
        self.pairs = non_adjacent_pairs(prob.n)
        self._cache: OrderedDict = OrderedDict()
        self._x_last = None
        self.n_eval = 0

    def p_of(self, z: np.ndarray) -> np.ndarray:
        return self.T @ z

    def z_of(self, p: np.ndarray) -> np.ndarray:
        return np.linalg.lstsq(self.T, p, rcond=None)[0]

    # ------------------------------------------------------------ dynamics-dependent values
    def evaluate(self, z: np.ndarray):
        key = np.asarray(z, dtype=float).tobytes()
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        p = self.p_of(z)
        if not p[-1] > 0:
            raise PeriodicSolveError(f"omega must stay > 0, got {p[-1]}")
        x0 = self._x_last
        try:
            x, lu = self.prob.solve(p, x0)
        except PeriodicSolveError:
            if x0 is None:
                raise
            x, lu = self.prob.solve(p, None)
        self._x_last = x
        vals, grads = self.prob.functionals(p, x, lu)
        self.n_eval += 1
        out = (vals, {k: g @ self.T for k, g in grads.items()}, x)
        self._cache[key] = out
        while len(self._cache) > 8:
            self._cache.popitem(last=False)
        return out

    def f(self, z):
        return self.evaluate(z)[0]["cost"] / self.cost_scale

    def df(self, z):
        return self.evaluate(z)[1]["cost"] / self.cost_scale

    def _eq_all(self, z):
        v, g, _ = self.evaluate(z)
        vals = [(v["vx"] - self.target) / abs(self.target)]
        rows = [g["vx"] / abs(self.target)]
        if not self.symmetric:
            vals += [v["vy"] / abs(self.target)]
            rows += [g["vy"] / abs(self.target)]
            if self.prob.nonlinear:  # the bilinear body has no free rotation: alpha is periodic by construction
                vals += [v["rho"] / self.omega_scale]
                rows += [g["rho"] / self.omega_scale]
        return np.array(vals), np.array(rows)

    def drop_identities(self, z) -> None:
        """Drop the across-speed and turning constraints where a symmetry makes them hold identically
        (zero value and gradient, e.g. one harmonic on the straight chain): SLSQP needs independent rows."""
        vals, rows = self._eq_all(z)
        keep = (np.abs(vals) > 1e-12) | (np.linalg.norm(rows, axis=1) > 1e-9)
        keep[0] = True
        self._keep = keep

    def eq(self, z):
        vals = self._eq_all(z)[0]
        return vals[getattr(self, "_keep", np.ones(vals.size, bool))]

    def deq(self, z):
        rows = self._eq_all(z)[1]
        return rows[getattr(self, "_keep", np.ones(rows.shape[0], bool))]

    # ------------------------------------------------------------ shape-only constraints
    def _joints(self, p):
        prob = self.prob
        ph, _ = prob.split(p)
        dev = self.cg @ ph.real - self.sg @ ph.imag  # (Mg, l)
        return prob.phi_eta + dev

    def _phi_at(self, ph: np.ndarray, tau: np.ndarray, order: int) -> np.ndarray:
        """d^order phi_dev / dtau^order at phases tau (...,) for every joint: (..., l)."""
        k = np.arange(1, self.prob.K + 1)
        e = np.exp(1j * tau[..., None] * k) * (1j * k) ** order  # (..., K)
        return np.real(e @ ph)

    def _theta_at(self, ph: np.ndarray, tau: np.ndarray) -> np.ndarray:
        prob = self.prob
        return prob.eta + self._phi_at(ph, tau, 0) @ self.P_phi.T

    def geometry(self, p, *, gradient: bool):
        """Joint-limit and clearance constraint values (>= 0 feasible) and their p-gradients.

        Each joint's max and min over the period, and each pair's smallest distance over the period,
        are located on the grid and refined to the continuous extremum (Newton for the joint angles, a
        bracketing search for the distances of the pairs near contact), so the constraints are smooth
        functions of p and their gradients are those at the extremal instant (envelope theorem).
        """
        prob = self.prob
        K, l, n = prob.K, prob.l, prob.n
        ph, _ = prob.split(p)
        phi = self._joints(p)
        lj = np.arange(l)
        jl = self.joint_limit
        h = self.tau_g[1] - self.tau_g[0]
        taus = []
        for idx in (np.argmax(phi, axis=0), np.argmin(phi, axis=0)):
            t = self.tau_g[idx].copy()
            for _ in range(8):  # Newton on phi_j'(tau) = 0 for each joint j
                d1 = self._phi_at(ph, t, 1)[lj, lj]
                d2 = self._phi_at(ph, t, 2)[lj, lj]
                step = np.where(np.abs(d2) > 0, d1 / np.where(d2 == 0, 1.0, d2), 0.0)
                t = t - np.clip(step, -h, h)
            taus.append(t)
        tmax, tmin = taus
        vmax = prob.phi_eta + self._phi_at(ph, tmax, 0)[lj, lj]
        vmin = prob.phi_eta + self._phi_at(ph, tmin, 0)[lj, lj]
        vals = [np.concatenate([jl - vmax, jl + vmin])]
        grads = []
        if gradient:
            G = np.zeros((2 * l, prob.n_params))
            k = np.arange(1, K + 1)
            for s, t, sign in ((0, tmax, -1.0), (l, tmin, 1.0)):
                ck, sk = np.cos(np.outer(t, k)), np.sin(np.outer(t, k))  # (l, K)
                for kk in range(K):
                    G[s + lj, kk * l + lj] = sign * ck[:, kk]
                    G[s + lj, K * l + kk * l + lj] = -sign * sk[:, kk]
            grads.append(G)
        lmean = float(np.mean(self.chain.l_i))
        if self.clearance > 0 and n >= 3:
            theta = prob.eta + (phi - prob.phi_eta) @ self.P_phi.T  # (Mg, n)
            sd = segment_distances(self.chain, theta)
            ig = np.argmin(sd.d, axis=0)  # (P,)
            Pn = sd.pairs.shape[0]
            ar = np.arange(Pn)
            dmin = sd.d[ig, ar].copy()
            tstar = self.tau_g[ig].copy()
            s_, t_ = sd.s[ig, ar].copy(), sd.t[ig, ar].copy()
            near = np.flatnonzero(dmin < self.clearance + 0.5 * lmean)
            if near.size:  # bracketing search of each near pair's distance over [tau_g - h, tau_g + h]
                lo, hi = tstar[near] - h, tstar[near] + h
                q = 9
                frac = np.linspace(0.0, 1.0, q)
                pi_, pj = sd.pairs[near, 0], sd.pairs[near, 1]
                for _ in range(10):  # the bracket shrinks 4x a round: 2h / 4^10 ~ 1e-7 rad
                    tt = lo[:, None] + (hi - lo)[:, None] * frac[None, :]  # (m, q)
                    dd = self._pair_distance(ph, tt, pi_, pj)[0]
                    j = np.clip(np.argmin(dd, axis=1), 1, q - 2)
                    rows = np.arange(near.size)
                    lo, hi = tt[rows, j - 1], tt[rows, j + 1]
                tm = 0.5 * (lo + hi)
                dm, sm, tm_ = (a[:, 0] for a in self._pair_distance(ph, tm[:, None], pi_, pj))
                better = dm < dmin[near]
                sel = near[better]
                dmin[sel] = dm[better]
                tstar[sel] = tm[better]
                s_[sel] = sm[better]
                t_[sel] = tm_[better]
            vals.append((dmin - self.clearance) / lmean)
            if gradient:
                Gc = self._clearance_grad(self._theta_at(ph, tstar), s_, t_, sd.pairs, tstar) / lmean
                grads.append(Gc)
        if not gradient:
            return np.concatenate(vals), None
        return np.concatenate(vals), np.concatenate(grads, axis=0)

    def _pair_distance(self, ph, tt, pi_, pj):
        """Distance (and closest-point parameters) of link pi_[a] to link pj[a] at the phases tt[a, :]."""
        m, q = tt.shape
        theta = self._theta_at(ph, tt.reshape(-1))  # (m q, n)
        xs, ys = self.chain.joint_positions(theta)
        xs, ys = xs.reshape(m, q, -1), ys.reshape(m, q, -1)
        i, j = pi_[:, None], pj[:, None]
        r = np.arange(m)[:, None]
        c = np.arange(q)[None, :]
        p0x, p0y = xs[r, c, i], ys[r, c, i]
        d1x, d1y = xs[r, c, i + 1] - p0x, ys[r, c, i + 1] - p0y
        q0x, q0y = xs[r, c, j], ys[r, c, j]
        d2x, d2y = xs[r, c, j + 1] - q0x, ys[r, c, j + 1] - q0y
        return _closest(p0x, p0y, d1x, d1y, q0x, q0y, d2x, d2y)

    def _clearance_grad(self, theta, s, t, pairs, tstar):
        """d(distance)/dp for each pair at its closest instant (envelope theorem)."""
        prob = self.prob
        K, l, n = prob.K, prob.l, prob.n
        L2 = 2.0 * self.chain.l_i
        Pn = pairs.shape[0]
        c, sn = np.cos(theta), np.sin(theta)  # (P, n)
        # weights of each link's direction in Delta = p(s) - q(t) = -sum_q coef_q e_q
        coef = np.zeros((Pn, n))
        for a, (i, j) in enumerate(pairs):
            coef[a, i] = -(1.0 - s[a]) * L2[i]
            coef[a, i + 1:j] = -L2[i + 1:j]
            coef[a, j] = -t[a] * L2[j]
        dx = np.sum(coef * c, axis=1)
        dy = np.sum(coef * sn, axis=1)
        d = np.hypot(dx, dy)
        dsafe = np.where(d > 0, d, 1.0)  # crossing segments (d = 0): no direction, zero gradient
        ux, uy = np.where(d > 0, dx / dsafe, 0.0), np.where(d > 0, dy / dsafe, 0.0)
        gth = coef * (ux[:, None] * (-sn) + uy[:, None] * c)  # (P, n): d d / d theta_q
        gphi = gth @ self.P_phi  # (P, l)
        G = np.zeros((Pn, prob.n_params))
        kk = np.arange(1, K + 1)
        ck, sk = np.cos(np.outer(tstar, kk)), np.sin(np.outer(tstar, kk))
        for k in range(K):
            G[:, k * l:(k + 1) * l] = gphi * ck[:, k][:, None]
            G[:, K * l + k * l:K * l + (k + 1) * l] = -gphi * sk[:, k][:, None]
        return G

    def _geometry_cached(self, p):
        key = p.tobytes()
        if getattr(self, "_geo_key", None) != key:
            self._geo = self.geometry(p, gradient=True)
            self._geo_key = key
        return self._geo

    def ineq(self, z):
        p = self.p_of(z)
        g, _ = self._geometry_cached(p)
        if self.bound is not None:
            v, _, _ = self.evaluate(z)
            g = np.concatenate([g, [(self.bound - v["amplitude"]) / self.bound]])
        return g

    def dineq(self, z):
        p = self.p_of(z)
        _, G = self._geometry_cached(p)
        G = G @ self.T
        if self.bound is not None:
            _, gr, _ = self.evaluate(z)
            G = np.vstack([G, -gr["amplitude"] / self.bound])
        return G

    def kkt(self, z, *, active_tol: float = 1e-7) -> float:
        """Relative projected-gradient residual: min over multipliers (>= 0 for active inequalities) of
        |grad f - A^T mu| / |grad f|."""
        gf = self.df(z)
        E = self.deq(z)
        gi = self.ineq(z)
        Gi = self.dineq(z)
        act = gi <= active_tol
        A = np.vstack([E, Gi[act]]).T
        lb = np.concatenate([np.full(E.shape[0], -np.inf), np.zeros(int(act.sum()))])
        res = lsq_linear(A, gf, bounds=(lb, np.full(lb.shape, np.inf)), lsq_solver="exact")
        return float(np.linalg.norm(gf - A @ res.x) / max(np.linalg.norm(gf), 1e-300))


# ------------------------------------------------------------------------------ driver
_CACHE: OrderedDict = OrderedDict()


def clear_nonlinear_cache() -> None:
    """Forget cached optima."""
    _CACHE.clear()


def _speed(prob: PeriodicProblem, phasors, omega: float) -> tuple[float, np.ndarray]:
    p = prob.join(phasors, omega)
    x, _ = prob.solve(p)
    st = prob.state(p, x)
    return float(st.v_mean[0]), st.v_mean


def _frequency_scaled(prob: PeriodicProblem, phasors, omega0: float, target: float) -> float:
    """The frequency at which the shape swims at the target speed on prob's dynamics (closest if none)."""
    sign = np.sign(target)
    facs = [1.0, 1.25, 1.5, 0.8, 1.75, 2.0, 2.5, 0.6, 3.0, 4.0]
    vals = {}
    for f in facs:
        try:
            vals[f] = sign * _speed(prob, phasors, f * omega0)[0]
        except PeriodicSolveError:
            continue
        fs = sorted(vals)
        for a, b in zip(fs[:-1], fs[1:]):
            if (vals[a] - abs(target)) * (vals[b] - abs(target)) <= 0:
                return omega0 * brentq(lambda q: sign * _speed(prob, phasors, q * omega0)[0] - abs(target), a, b,
                                       xtol=1e-6)
    best = min(vals, key=lambda q: abs(vals[q] - abs(target)))
    return best * omega0


def _mirror_symmetric(ph: np.ndarray, atol: float = 1e-6) -> bool:
    return bool(np.max(np.abs(ph - ph[:, ::-1])) <= atol * max(np.max(np.abs(ph)), 1e-300))


def one_harmonic_starts(bm, cost, prob1: PeriodicProblem, target: float, starts, symmetric: bool):
    """The named one-harmonic starts, ``[(name, phasors (1, l), omega), ...]``, and the paper's gait they derive
    from: the bilinear optimum of Theorem 1 (bound 10) frequency-scaled to the target speed on ``prob1``'s
    dynamics, a large slow stroke (x1.6 amplitude, x0.65 frequency), a larger one (x1.3, x0.9), and the
    first with a small mirror-breaking perturbation (fixed seed). Shared by the SLSQP and IPOPT solves."""
    from swimenv.gait.solver import solve_gait

    paper = solve_gait(bm, cost, amplitude_bound=10.0)
    ph0 = paper.joint_phasor[None, :]
    w_fs = _frequency_scaled(prob1, ph0, paper.omega, target)
    rng = np.random.default_rng(12345)
    cand = []
    if "frequency-scaled" in starts:
        cand.append(("frequency-scaled", ph0, w_fs))
    if "large-slow" in starts:
        cand.append(("large-slow", 1.6 * ph0, 0.65 * w_fs))
    if "amplitude" in starts:
        cand.append(("amplitude", 1.3 * ph0, 0.9 * w_fs))
    if "asymmetric" in starts and not symmetric:
        pert = 0.05 * np.abs(ph0).max() * (rng.standard_normal(ph0.shape) + 1j * rng.standard_normal(ph0.shape))
        cand.append(("asymmetric", ph0 + pert, w_fs))
    return cand, paper


def solve_nonlinear_gait(posture, cost: str | Cost, *, target_speed: float | None = None, dynamics: str = "nonlinear",
                         harmonics: int = 1, rules: TaskRules | None = None, amplitude_bound: float | None = None,
                         symmetric: bool = False, starts: tuple[str, ...] = DEFAULT_STARTS, points: int | None = None,
                         geometry_points: int | None = None, max_iter: int = 300, ftol: float = 1e-10,
                         steady_velocity: bool = False, initial: NonlinearGait | None = None,
                         use_cache: bool = True) -> NonlinearGait:
    """The least-cost K-harmonic periodic gait under the task's rules (module docstring).

    :param posture: a :class:`~swimenv.model.posture.NominalPosture` (its body, springs and eta).
    :param cost: Table I cost.
    :param target_speed: signed target v_x (m/s); default the posture's speed.
    :param dynamics: ``"nonlinear"`` (eq. 1) or ``"bilinear"`` (eq. 3 at the posture).
    :param harmonics: K >= 1.
    :param rules: :class:`TaskRules` (joint limit, contact clearance); default ``TaskRules()``.
    :param amplitude_bound: the paper's bound on ||theta_hat||^2 (rad^2), None (default): ``rules.amplitude_bound``.
    :param symmetric: search only mirror-symmetric gaits (needs a mirror-symmetric posture).
    :param starts: names among ``"frequency-scaled"``, ``"large-slow"``, ``"asymmetric"``, ``"amplitude"``.
    :param points: collocation points per period (default 12 K + 13; the cost of the K = 1 power optimum
        agrees between 25 and 65 points to 1e-13 relative, the collocation converges spectrally).
    :param geometry_points: grid of the shape constraints (default max(128, 32 K)).
    :param max_iter, ftol: SLSQP settings.
    :param steady_velocity: with ``dynamics="bilinear"``, hold v constant over the period (Theorem 1's
        model, :class:`~swimenv.gait.periodic.PeriodicProblem`); the optimiser then returns Theorem 1's gait.
    :param initial: start from this gait (its phasors, padded to K harmonics, and frequency) instead of
        the one-harmonic starts.
    :raises UnreachableTargetError: no start reaches the target speed under the rules.
    :raises GaitError: unactuated joints, or a symmetric search on an asymmetric posture.
    """
    from swimenv.gait.solver import _as_bilinear, mirror_map

    t0 = time.perf_counter()
    cost = get_cost(cost)
    if dynamics not in DYNAMICS:
        raise ValueError(f"dynamics must be one of {DYNAMICS}, got {dynamics!r}")
    rules = TaskRules() if rules is None else rules
    if amplitude_bound is None:  # the rules' own bound (TaskRules.amplitude_bound) applies
        amplitude_bound = getattr(rules, "amplitude_bound", None)
    target = float(posture.speed if target_speed is None else target_speed)
    if not (np.isfinite(target) and target != 0):
        raise ValueError(f"target_speed must be a finite non-zero speed in m/s, got {target_speed!r}")
    if amplitude_bound is not None and not (np.isfinite(amplitude_bound) and amplitude_bound > 0):
        raise ValueError(f"amplitude_bound must be > 0 (rad^2) or None, got {amplitude_bound!r}")
    K = int(harmonics)
    if K < 1:
        raise ValueError(f"harmonics must be an integer >= 1, got {harmonics!r}")
    unknown = set(starts) - {"frequency-scaled", "large-slow", "asymmetric", "amplitude"}
    if unknown or not starts:
        raise ValueError(f"unknown starts {sorted(unknown)}; choose from frequency-scaled, large-slow, asymmetric, "
                         "amplitude")
    if symmetric and mirror_map(posture.eta) is None:
        raise GaitError("symmetric=True needs a mirror-symmetric posture (e.g. the U posture)")
    key = (posture.body.cache_key(), posture.eta.tobytes(), float(posture.speed), cost.name, target, dynamics, K,
           rules.joint_limit, rules.clearance_for(posture.body), amplitude_bound, bool(symmetric), tuple(starts),
           points, geometry_points, max_iter, ftol, bool(steady_velocity),
           None if initial is None else (initial.joint_phasors.tobytes(), initial.omega))
    if use_cache and key in _CACHE:
        return _CACHE[key]
    chain = Chain(posture.body)
    bm = _as_bilinear(posture)
    M = int(points) if points is not None else 12 * K + 13
    Mg = int(geometry_points) if geometry_points is not None else max(128, 32 * K)
    prob1 = PeriodicProblem(chain, posture.eta, cost, harmonics=1, points=M if K == 1 else 25,
                            dynamics=dynamics, bilinear=bm, steady_velocity=steady_velocity)
    # ---- starts (one harmonic)
    cand, paper = one_harmonic_starts(bm, cost, prob1, target, starts or ("frequency-scaled",), symmetric)
    if not cand:  # only "asymmetric" asked for with symmetric=True
        cand, paper = one_harmonic_starts(bm, cost, prob1, target, ("frequency-scaled",), symmetric)

    def run(prob, name, ph, w):
        c_scale = abs(paper.mean_cost)
        prog = _Programme(prob, target, rules, amplitude_bound, symmetric, Mg, omega_scale=w, cost_scale=c_scale)
        z0 = prog.z_of(prob.join(ph, w))
        try:
            prog.drop_identities(z0)
        except PeriodicSolveError:
            return None
        cons = [{"type": "eq", "fun": prog.eq, "jac": prog.deq},
                {"type": "ineq", "fun": prog.ineq, "jac": prog.dineq}]
        try:
            # bounds keep SLSQP's trial points physical: a phasor component beyond 2 pi rad, or the
            # frequency off the start's by more than x20, is never an optimum under a joint limit <= pi
            nz = z0.size
            lb = np.full(nz, -2 * np.pi)
            ub = np.full(nz, 2 * np.pi)
            lb[-1], ub[-1] = 0.05, 20.0
            def violation(zz):
                return float(max(np.max(np.abs(prog.eq(zz))), max(0.0, -float(np.min(prog.ineq(zz))))))

            kept = {"f": np.inf, "z": None}

            def keep(zk):  # the best feasible iterate, in case SLSQP ends elsewhere (iteration limit)
                try:
                    if violation(zk) <= 0.1 * SPEED_RTOL and prog.f(zk) < kept["f"]:
                        kept["f"], kept["z"] = prog.f(zk), np.array(zk)
                except PeriodicSolveError:
                    pass

            zs = np.clip(z0, lb, ub)
            keep(zs)
            left, nit = max_iter, 0
            for _restart in range(4):
                res = minimize(prog.f, zs, jac=prog.df, constraints=cons, method="SLSQP",
                               bounds=list(zip(lb, ub)), options={"maxiter": left, "ftol": ftol}, callback=keep)
                nit += int(res.nit)
                left = max_iter - nit
                if _DEBUG:
                    print(name, res.message, res.nit, res.fun)
                # SLSQP's QP subproblem can fail (status 3-8: LSQ iteration limit, incompatible or singular
                # constraints, line search); restart it (a fresh quasi-Newton matrix) from where it stopped
                if res.status not in (3, 4, 5, 6, 7, 8) or left <= 0:
                    break
                zs = np.clip(res.x, lb, ub)
            res.nit = nit
            z = res.x
            viol = violation(z)
            if kept["z"] is not None and (viol > SPEED_RTOL or prog.f(z) > kept["f"]):
                z = kept["z"]
                viol = violation(z)
            vals, _, x = prog.evaluate(z)
        except PeriodicSolveError as exc:
            if _DEBUG:
                print(name, "failed:", exc)
            return None
        return prog, z, vals, x, res, viol

    ends = []
    best = None  # (record, feasible)

    def consider(name, out):
        nonlocal best
        if out is None:
            ends.append(StartResult(name, np.nan, np.nan, np.nan, np.inf, False, 0, False))
            return
        prog, z, vals, x, res, viol = out
        ph, w = prog.prob.split(prog.p_of(z))
        ends.append(StartResult(name, float(vals["cost"]), w, float(vals["vx"]), viol, bool(res.success),
                                int(res.nit), _mirror_symmetric(ph)))
        ok = viol <= SPEED_RTOL
        if best is None:
            take = True
        elif ok != best[1]:
            take = ok
        elif ok:
            take = vals["cost"] < best[0][2]["cost"]
        else:
            take = viol < best[0][5]
        if take:
            best = ((prog, z, vals, x, res, viol, name), ok)

    if initial is not None:
        probK = PeriodicProblem(chain, posture.eta, cost, harmonics=K, points=M, dynamics=dynamics, bilinear=bm,
                                steady_velocity=steady_velocity)
        consider(f"initial gait (K = {initial.harmonics})", run(probK, "initial", initial.joint_phasors, initial.omega))
        cand = []
    for name, ph, w in cand:
        consider(name, run(prob1, name, ph, w))
    if K > 1 and best is not None and initial is None:
        probK = PeriodicProblem(chain, posture.eta, cost, harmonics=K, points=M, dynamics=dynamics, bilinear=bm,
                                steady_velocity=steady_velocity)
        (prog, z, *_, name1), _ = best
        ph1, w1 = prog.prob.split(prog.p_of(z))
        best = None
        consider(f"K=1 optimum ({name1})", run(probK, "K", ph1, w1))
    if best is None or not best[1]:
        closest = np.nan if best is None else float(best[0][2]["vx"])
        raise UnreachableTargetError(
            f"no {K}-harmonic gait found reaching target_speed = {target} m/s on the {dynamics} body under the rules "
            f"(joint limit {rules.joint_limit:.4g} rad, clearance {rules.clearance_for(posture.body) * 1e3:.3g} mm"
            f"{'' if amplitude_bound is None else f', amplitude bound {amplitude_bound:g}'}); closest mean v_x "
            f"{closest:.4g} m/s", closest)
    (prog, z, vals, x, res, viol, name), _ = best
    kkt = prog.kkt(z)
    prob = prog.prob
    p = prog.p_of(z)
    ph, w = prob.split(p)
    st = prob.state(p, x)
    # fine-grid geometry for the report
    tf = np.linspace(0.0, 2 * np.pi, 2048, endpoint=False)
    kk = np.arange(1, prob.K + 1)
    phi_f = prob.phi_eta + np.real(np.exp(1j * np.outer(tf, kk)) @ ph)
    th_f = posture.eta + (phi_f - prob.phi_eta) @ prob.P_phi.T
    clear = float(segment_distances(chain, th_f).d.min()) if chain.n >= 3 else np.inf
    out = NonlinearGait(
        cost=cost.name, dynamics=dynamics, harmonics=prob.K, omega=w, period=2 * np.pi / w, joint_phasors=ph,
        phi_eta=prob.phi_eta.copy(), eta=np.asarray(posture.eta, dtype=float).copy(), mean_cost=float(vals["cost"]),
        v_mean=st.v_mean.copy(), target_speed=target, peak_joint_angle=float(np.abs(phi_f).max()),
        min_clearance=clear, amplitude=float(vals["amplitude"]), rho=float(vals["rho"]), kkt_residual=kkt,
        joint_limit=float(rules.joint_limit), contact_clearance=float(rules.clearance_for(posture.body)),
        amplitude_bound=amplitude_bound, symmetric=bool(symmetric), mirror_symmetric=_mirror_symmetric(ph),
        start=name, starts=tuple(ends), tau=prob.tau.copy(), alpha=st.alpha.copy(), rate=st.rate.copy(),
        v=st.v.copy(), u=st.u.copy(), solve_seconds=time.perf_counter() - t0)
    if use_cache:
        _CACHE[key] = out
        while len(_CACHE) > 32:
            _CACHE.popitem(last=False)
    return out
