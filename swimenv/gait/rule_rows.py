"""The shape rules of :mod:`swimenv.gait.ipopt_solver` as smooth constraint rows on a dense grid of phases.

Two forms, both ``>= 0`` where the rule holds, with exact gradients in the programme's parameters p:

* :class:`_DenseRules`: one row per (pair, instant) near contact and per (joint, side, instant) near the
  limit, chosen around the current gait and exchanged between rounds (the module docstring of
  :mod:`swimenv.gait.ipopt_solver`). Exact at its instants, blind between its rows.
* :class:`_AggregateRules`: one row per pair of links and per joint side, the Kreisselmeier-Steinhauser
  soft minimum of that rule over **every** instant of the grid,

      KS(g) = -(1/rho) log sum_m exp(-rho g_m),   min_m g_m - log(M_c)/rho <= KS(g) <= min_m g_m,

  a smooth, conservative bound of the rule's minimum in time (Kreisselmeier & Steinhauser 1979; Martins &
  Poon 2005, "On structural optimization using constraint aggregation"). Its gradient is the softmax-weighted
  sum of the instants' gradients. It has no blind pair: a homotopy start far from the optimum keeps every
  pair apart on the grid, which the near-contact rows did not (issue 17: a K = 3 power solve from the
  bending-rate optimum folded pairs that had no row). It is conservative by at most log(M_c)/rho in the rule's
  units, so :func:`~swimenv.gait.ipopt_solver.solve_gait_ipopt` uses it for a first round only and certifies
  on the exact rows from its end.

Imports numpy only (and the model's geometry).
"""

from __future__ import annotations

import numpy as np

from swimenv.gait.nonlinear import _Programme
from swimenv.model.contact import segment_distances

_SAFETY = 1e-9  # relative margin on the rules at the constraint instants
_MINIMA_PER_COLUMN = 2  # rows after a round, per broken pair or joint side: its deepest instants (add_broken)
_JOINT_SELECT = 0.6  # rad: joints within this of the limit at a local extremum are constrained there


def _clearance_grad(prog: _Programme, theta: np.ndarray, s: np.ndarray, t: np.ndarray, pairs: np.ndarray,
                    tau: np.ndarray) -> np.ndarray:
    """d(distance)/dp of each row (pair at its instant), vectorised :meth:`_Programme._clearance_grad`
    (envelope theorem: the closest-point parameters s, t held fixed)."""
    prob = prog.prob
    K, l, n = prob.K, prob.l, prob.n
    L2 = 2.0 * prog.chain.l_i
    q = np.arange(n)[None, :]
    i, j = pairs[:, :1], pairs[:, 1:]
    coef = np.where((q > i) & (q < j), -L2[None, :], 0.0)
    coef = coef + np.where(q == i, -(1.0 - s[:, None]) * L2[None, :], 0.0) + np.where(q == j, -t[:, None] * L2[None, :], 0.0)
    c, sn = np.cos(theta), np.sin(theta)
    dx, dy = np.sum(coef * c, axis=1), np.sum(coef * sn, axis=1)
    d = np.hypot(dx, dy)
    dsafe = np.where(d > 0, d, 1.0)
    ux, uy = np.where(d > 0, dx / dsafe, 0.0), np.where(d > 0, dy / dsafe, 0.0)
    gphi = (coef * (ux[:, None] * (-sn) + uy[:, None] * c)) @ prog.P_phi  # (R, l)
    kk = np.arange(1, K + 1)
    ck, sk = np.cos(np.outer(tau, kk)), np.sin(np.outer(tau, kk))  # (R, K)
    G = np.zeros((pairs.shape[0], prob.n_params))
    G[:, :K * l] = (ck[:, :, None] * gphi[:, None, :]).reshape(-1, K * l)
    G[:, K * l:2 * K * l] = (-sk[:, :, None] * gphi[:, None, :]).reshape(-1, K * l)
    return G


def _deepest(q: np.ndarray, bound: float, per_column: int = _MINIMA_PER_COLUMN) -> np.ndarray:
    """The instants (rows of ``q`` (M, C), periodic in M) where column c breaks ``q >= bound`` most deeply: its
    ``per_column`` deepest local minima in time below ``bound``. A plateau (e.g. a distance 0 while two segments
    cross) counts once, at its first instant; a column below ``bound`` with no strict minimum (constant in time)
    at its first instant. A boolean mask like ``q``."""
    below = q < bound
    deep = below & (q < np.roll(q, 1, axis=0)) & (q <= np.roll(q, -1, axis=0))
    flat = np.nonzero(below.any(axis=0) & ~deep.any(axis=0))[0]
    deep[np.argmin(q[:, flat], axis=0), flat] = True
    for c in np.nonzero(deep.sum(axis=0) > per_column)[0]:
        m_c = np.nonzero(deep[:, c])[0]
        deep[m_c[np.argsort(q[m_c, c], kind="stable")[per_column:]], c] = False
    return deep


def _around(mask: np.ndarray, width: int) -> np.ndarray:
    """``mask`` (M, C), periodic in M, widened by ``width`` instants either side."""
    out = np.zeros_like(mask)
    for o in range(-width, width + 1):
        out |= np.roll(mask, o, axis=0)
    return out


class _DenseRules:
    """Rule rows at chosen instants, values >= 0 feasible, and their exact p-gradients."""

    def __init__(self, prog: _Programme, constraint_points: int, select_margin: float,
                 cover_margin: float = 0.0, lean: int = 0) -> None:
        self.prog = prog
        prob = prog.prob
        self.lmean = float(np.mean(prog.chain.l_i))
        self.safety = _SAFETY
        self.c = prog.clearance * (1.0 + self.safety)
        self.jl = prog.joint_limit * (1.0 - self.safety)
        self.tau_c = 2 * np.pi * np.arange(int(constraint_points)) / int(constraint_points)
        self.select_margin = float(select_margin) * self.lmean
        self.cover_margin = float(cover_margin) * self.lmean
        self.lean = int(lean)  # > 0: a near pair's rows at its deepest instants only, this many either side
        self.pairs = prog.pairs
        self.has_contact = prog.clearance > 0 and prob.n >= 3
        # rows: clearance (tau, pair index), joints (tau, joint, sign)
        self.c_tau = np.zeros(0)
        self.c_pair = np.zeros(0, dtype=int)
        self.j_tau = np.zeros(0)
        self.j_idx = np.zeros(0, dtype=int)
        self.j_sign = np.zeros(0)
        self.extra_c: list = []
        self.extra_j: list = []
        self.width = 2  # grid instants either side of each local extremum near the rule

    def phi_dev(self, ph: np.ndarray, tau: np.ndarray, order: int = 0) -> np.ndarray:
        return self.prog._phi_at(ph, tau, order)

    def select(self, p: np.ndarray, widen: float = 1.0) -> None:
        """Choose the rows near activity at p on the dense grid (margins x ``widen``), plus the exchange
        instants."""
        prob = self.prog.prob
        ph, _ = prob.split(p)
        dev = self.phi_dev(ph, self.tau_c)
        phi = prob.phi_eta + dev
        jt, ji, js = [], [], []
        for sign in (1.0, -1.0):
            m_, j_ = np.nonzero(sign * phi > self.jl - widen * _JOINT_SELECT)
            jt.append(self.tau_c[m_])
            ji.append(j_)
            js.append(np.full(m_.size, sign))
        self.j_tau, self.j_idx, self.j_sign = np.concatenate(jt), np.concatenate(ji).astype(int), np.concatenate(js)
        if self.has_contact:
            theta = prob.eta + dev @ self.prog.P_phi.T
            d = segment_distances(self.prog.chain, theta).d  # (Mc, P)
            if self.lean > 0:
                near = _around(_deepest(d, self.c + widen * self.select_margin), self.lean)
            else:
                near = d < self.c + widen * self.select_margin
            if self.cover_margin > 0:  # every pair within the cover: its deepest instants, two either side
                near |= _around(_deepest(d, self.c + self.cover_margin), 2)
            cm, ca_ = np.nonzero(near)
            self.c_tau, self.c_pair = self.tau_c[cm], ca_.astype(int)

    def add_broken(self, p: np.ndarray) -> None:
        """Add rows where p breaks a rule: each broken joint (per side) and each broken pair at its deepest
        instants only (:func:`_deepest`), with two grid instants either side.

        Every broken instant (the earlier rule) put 18,638 rows (1.9M Jacobian entries: the callbacks' Jacobian is
        dense) into a K = 3 power solve whose first round had ended folded: 8.5 s an IPOPT iteration against
        0.25 s with its first 233 rows. The deepest instants push the gait back as well, and the next round's
        check adds what stays broken."""
        prob = self.prog.prob
        ph, _ = prob.split(p)
        dev = self.phi_dev(ph, self.tau_c)
        phi = prob.phi_eta + dev
        Mc = self.tau_c.size
        off = np.arange(-2, 3)
        for sign in (1.0, -1.0):
            m_, j_ = np.nonzero(_deepest(-sign * phi, -self.jl))
            if m_.size:
                mm = ((m_[:, None] + off) % Mc).ravel()
                jj = np.repeat(j_, off.size)
                self.j_tau = np.concatenate([self.j_tau, self.tau_c[mm]])
                self.j_idx = np.concatenate([self.j_idx, jj]).astype(int)
                self.j_sign = np.concatenate([self.j_sign, np.full(mm.size, sign)])
        if self.has_contact:
            theta = prob.eta + dev @ self.prog.P_phi.T
            d = segment_distances(self.prog.chain, theta).d
            cm, ca_ = np.nonzero(_deepest(d, self.c))
            if cm.size:
                mm = ((cm[:, None] + off) % Mc).ravel()
                key = np.unique(np.concatenate([np.repeat(ca_, off.size) * Mc + mm,
                                                self.c_pair * Mc + np.rint(self.c_tau / (2 * np.pi) * Mc).astype(int)]))
                self.c_tau, self.c_pair = self.tau_c[key % Mc], (key // Mc).astype(int)

    def clearance_gap(self, p: np.ndarray, check_points: int) -> float:
        """min_t d - c at p (m): how far the closest pair is from contact."""
        prob = self.prog.prob
        ph, _ = prob.split(p)
        tf = 2 * np.pi * np.arange(int(check_points)) / int(check_points)
        theta = prob.eta + self.phi_dev(ph, tf) @ self.prog.P_phi.T
        return float(segment_distances(self.prog.chain, theta).d.min()) - self.prog.clearance

    def raise_margin(self, worst: float) -> None:
        """Tighten the rows by 1.5 x the relative breach ``worst`` found between the instants."""
        self.safety += 1.5 * worst + 1e-9
        self.c = self.prog.clearance * (1.0 + self.safety)
        self.jl = self.prog.joint_limit * (1.0 - self.safety)

    @property
    def n_rows(self) -> int:
        return int(self.j_tau.size + self.c_tau.size)

    def values(self, p: np.ndarray, gradient: bool):
        prob = self.prog.prob
        K, l = prob.K, prob.l
        ph, _ = prob.split(p)
        vals, grads = [], []
        if self.j_tau.size:
            dev = self.phi_dev(ph, self.j_tau)[np.arange(self.j_tau.size), self.j_idx]
            phi = prob.phi_eta[self.j_idx] + dev
            vals.append((self.jl - self.j_sign * phi) / self.prog.joint_limit)
            if gradient:
                G = np.zeros((self.j_tau.size, prob.n_params))
                r = np.arange(self.j_tau.size)
                for k in range(K):
                    ck, sk = np.cos((k + 1) * self.j_tau), np.sin((k + 1) * self.j_tau)
                    G[r, k * l + self.j_idx] = -self.j_sign * ck / self.prog.joint_limit
                    G[r, K * l + k * l + self.j_idx] = self.j_sign * sk / self.prog.joint_limit
                grads.append(G)
        if self.c_tau.size:
            pr = self.pairs[self.c_pair]
            d, s, t = (a[:, 0] for a in self.prog._pair_distance(ph, self.c_tau[:, None], pr[:, 0], pr[:, 1]))
            vals.append((d - self.c) / self.lmean)
            if gradient:
                theta = self.prog._theta_at(ph, self.c_tau)
                grads.append(_clearance_grad(self.prog, theta, s, t, pr, self.c_tau) / self.lmean)
        if not vals:
            return np.zeros(0), np.zeros((0, prob.n_params))
        v = np.concatenate(vals)
        return v, (np.concatenate(grads, axis=0) if gradient else None)

    def worst_violation(self, p: np.ndarray, check_points: int) -> float:
        """The largest relative breach of the joint limit or the clearance on ``check_points`` instants."""
        prob = self.prog.prob
        ph, _ = prob.split(p)
        tf = 2 * np.pi * np.arange(int(check_points)) / int(check_points)
        dev = self.phi_dev(ph, tf)
        worst = float(np.max(np.abs(prob.phi_eta + dev))) / self.prog.joint_limit - 1.0
        if self.has_contact:
            theta = prob.eta + dev @ self.prog.P_phi.T
            worst = max(worst, 1.0 - float(segment_distances(self.prog.chain, theta).d.min()) / self.prog.clearance)
        return worst


class _AggregateRules:
    """One smooth conservative row per pair of links and per joint side: the KS soft minimum over every instant
    of the grid (module docstring), in the rows' units of :class:`_DenseRules` (mean half-lengths, joint limits).

    :param prog: the programme. :param constraint_points: the grid's instants a period.
    :param rho: the KS sharpness (> 0): conservative by at most log(constraint_points)/rho.
    """

    def __init__(self, prog: _Programme, constraint_points: int, rho: float) -> None:
        self.prog = prog
        self.rho = float(rho)
        self.lmean = float(np.mean(prog.chain.l_i))
        self.c = prog.clearance * (1.0 + _SAFETY)
        self.jl = prog.joint_limit * (1.0 - _SAFETY)
        self.tau = 2 * np.pi * np.arange(int(constraint_points)) / int(constraint_points)
        self.has_contact = prog.clearance > 0 and prog.prob.n >= 3
        self.pairs = prog.pairs
        self.n_rows = 2 * prog.prob.l + (self.pairs.shape[0] if self.has_contact else 0)

    def _ks(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """KS over axis 0 of g (M, C) and its weights d KS / d g (M, C) (a softmax, columns summing to 1)."""
        gmin = g.min(axis=0)
        e = np.exp(-self.rho * (g - gmin))
        s = e.sum(axis=0)
        return gmin - np.log(s) / self.rho, e / s

    def values(self, p: np.ndarray, gradient: bool):
        prob = self.prog.prob
        K, l = prob.K, prob.l
        ph, _ = prob.split(p)
        dev = self.prog._phi_at(ph, self.tau, 0)  # (M, l)
        phi = prob.phi_eta + dev
        kk = np.arange(1, K + 1)
        ck, sk = np.cos(np.outer(self.tau, kk)), np.sin(np.outer(self.tau, kk))  # (M, K)
        vals, grads = [], []
        for sign in (1.0, -1.0):
            v, w = self._ks((self.jl - sign * phi) / self.prog.joint_limit)
            vals.append(v)
            if gradient:  # d g_m / d a_kj = -sign cos(k tau_m) / jl, d g_m / d b_kj = sign sin(k tau_m) / jl
                G = np.zeros((l, prob.n_params))
                A = -sign / self.prog.joint_limit * (ck.T @ w)  # (K, l)
                B = sign / self.prog.joint_limit * (sk.T @ w)  # (K, l)
                r = np.arange(l)
                for k in range(K):
                    G[r, k * l + r] = A[k]
                    G[r, K * l + k * l + r] = B[k]
                grads.append(G)
        if self.has_contact:
            theta = prob.eta + dev @ self.prog.P_phi.T  # (M, n)
            sd = segment_distances(self.prog.chain, theta)
            v, w = self._ks((sd.d - self.c) / self.lmean)  # (P,), (M, P)
            vals.append(v)
            if gradient:
                M, P = sd.d.shape
                rows = np.broadcast_to(self.pairs[None, :, :], (M, P, 2)).reshape(-1, 2)
                Gr = _clearance_grad(self.prog, np.repeat(theta, P, axis=0), sd.s.ravel(), sd.t.ravel(), rows,
                                     np.repeat(self.tau, P)) / self.lmean  # (M P, n_params)
                grads.append(np.einsum("mp,mpq->pq", w, Gr.reshape(M, P, -1)))
        v = np.concatenate(vals)
        return v, (np.concatenate(grads, axis=0) if gradient else None)
