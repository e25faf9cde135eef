"""The least-cost K-harmonic periodic gait (:mod:`swimenv.gait.nonlinear`'s programme) solved by IPOPT.

The objective, the speed and turning constraints and their exact adjoint gradients are those of
:class:`swimenv.gait.nonlinear._Programme` (Fourier collocation of eq. (1), or of eq. (3)). What
changes is the solver and the form of the shape rules:

* **Solver.** IPOPT (an interior-point method with a filter line search), through CasADi's bundled
  IPOPT: the programme is wrapped as CasADi callbacks that return the values and the exact Jacobians
  (``cyipopt`` has no wheels for this machine). The Hessian of the Lagrangian is approximated by
  L-BFGS (``hessian_approximation = limited-memory``); the tolerances are tight (``tol`` 1e-10) so the
  returned point is a KKT point, not an iteration limit.
* **Shape rules as smooth constraints on a dense set of times.** Instead of the period-extremum
  constraints (a max over time: not differentiable where the extremal instant jumps), every rule is
  imposed at each instant of a dense phase grid tau_m (m = 0 .. M_c - 1, M_c = max(256, 64 K)):

      (d_ij(tau_m) - c (1 + s)) / l_mean >= 0     for the pairs j >= i + 2 near contact,
      (phi_max (1 - s) -+ phi_j(tau_m)) / phi_max >= 0   for the joints near the limit,
      (A - amplitude) / A >= 0                  optional: the paper's ||theta_hat||^2 <= A,

  with d_ij the segment distance of :func:`swimenv.model.contact.segment_distances` (its gradient by
  the envelope theorem through the closest-point parameters), c the clearance and s = 1e-9 a relative
  safety margin. Only the (pair, instant) rows within ``select_margin`` of contact (and joints within
  0.35 rad of the limit) are kept; the rest cannot be active.
* **Exchange (semi-infinite programming).** After a solve, the gait is checked on a finer grid
  (``check_points`` = 2048 samples a period). Every pair or joint that breaks a rule between the grid
  instants gets its continuous extremal instant (a bracketing search) added to the constraint set,
  the near set is re-selected, and IPOPT is restarted from the solution. A returned gait is
  admissible on the check grid.
* **Aggregated first rounds** (``aggregate_rho``). The near-contact rows are blind to pairs far from
  contact at the start; from a start far from the optimum (another cost's optimum) the iterates folded
  such pairs, and every exchange round restarted with more rows. Optionally the first rounds impose every
  pair and joint at every grid instant through one Kreisselmeier-Steinhauser soft minimum each
  (:mod:`swimenv.gait.rule_rows`), and the exchange on the exact rows starts from their end.

Starts (:func:`solve_gait_ipopt`): for K = 1 the one-harmonic starts of
:func:`~swimenv.gait.nonlinear.solve_nonlinear_gait`; for K > 1 continuation in K (the K - 1
optimum, padded with a zero harmonic) plus, optionally, that optimum with a small random K-th
harmonic. The best admissible KKT point over the starts is returned; every start's end is recorded.

KKT measures reported (:class:`IpoptSolution`): IPOPT's final scaled dual infeasibility, primal
infeasibility and barrier parameter; the complementarity max_i lambda_i g_i from IPOPT's multipliers;
``kkt_residual``: the relative projected-gradient residual |grad f - A^T mu| / |grad f| (least squares
over the equality rows and the active inequality rows, mu >= 0 on the latter) of the solved
constraint set, i.e. the formula of :meth:`_Programme.kkt`; and ``kkt_programme``: that same method
on the project's own period-extremum constraints.

The speed constraint's multiplier is returned as dC*/dv_target (W per m/s for power, the cost's unit
per m/s in general): the derivative of the optimal mean cost with respect to the signed target v_x
(negative when swimming faster in -x costs more), by the sensitivity theorem (dC*/db = -lambda).

Imports numpy, scipy and casadi only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from swimenv.costs import Cost, get_cost
from swimenv.gait.lemma import GaitError
from swimenv.gait.nonlinear import (
    SPEED_RTOL,
    NonlinearGait,
    StartResult,
    UnreachableTargetError,
    _mirror_symmetric,
    _Programme,
    one_harmonic_starts,
)
from swimenv.gait.periodic import DYNAMICS, PeriodicProblem, PeriodicSolveError
from swimenv.model.chain import Chain
from swimenv.gait.rule_rows import _AggregateRules, _DenseRules
from swimenv.model.contact import TaskRules, segment_distances

__all__ = ["IpoptSolution", "solve_gait_ipopt", "solve_in_k", "admissibility", "Admissibility", "KKT_TARGET",
           "ONE_HARMONIC_STARTS"]

KKT_TARGET = 1e-6  # the residual every reported optimum must reach
ONE_HARMONIC_STARTS = ("frequency-scaled", "large-slow", "asymmetric")
_DEBUG = False


@dataclass(frozen=True)
class Admissibility:
    """A gait checked against the rules on ``samples`` equispaced instants of one period.

    :ivar samples: instants checked; :ivar min_clearance: smallest non-adjacent segment distance (m);
    :ivar peak_joint_angle: max_t max_j |phi_j| (rad); :ivar amplitude: 2 mean |theta - mean theta - eta|^2
        of the shape (rad^2, the rotation of the whole body excluded; None if not measured);
    :ivar admissible: clearance >= the rule's and peak joint angle <= the limit (and the amplitude bound).
    """

    samples: int
    min_clearance: float
    peak_joint_angle: float
    clearance_rule: float
    joint_limit: float
    admissible: bool


def admissibility(posture, joint_phasors: np.ndarray, rules: TaskRules, samples: int = 400) -> Admissibility:
    """Check a K-harmonic joint-angle gait against the env's rules on ``samples`` instants of a period,
    with :func:`swimenv.model.contact.segment_distances` (the env's own geometry).

    :param posture: the nominal posture (eta, body). :param joint_phasors: (K, l) complex phi_hat.
    :param rules: the :class:`TaskRules`. :param samples: instants per period (>= 1).
    """
    from swimenv.gait.periodic import reconstruction_matrix

    if int(samples) < 1:
        raise ValueError(f"samples must be >= 1, got {samples!r}")
    ph = np.atleast_2d(np.asarray(joint_phasors, dtype=complex))
    chain = Chain(posture.body)
    tau = 2 * np.pi * np.arange(int(samples)) / int(samples)
    k = np.arange(1, ph.shape[0] + 1)
    dev = np.real(np.exp(1j * np.outer(tau, k)) @ ph)
    eta = np.asarray(posture.eta, dtype=float)
    phi = eta @ chain.B + dev
    theta = eta + dev @ reconstruction_matrix(chain.n).T
    clear = float(segment_distances(chain, theta).d.min()) if chain.n >= 3 else np.inf
    peak = float(np.abs(phi).max())
    c = rules.clearance_for(posture.body)
    ok = clear >= c and peak <= rules.joint_limit
    return Admissibility(int(samples), clear, peak, float(c), float(rules.joint_limit), bool(ok))


@dataclass(frozen=True)
class IpoptSolution:
    """An IPOPT optimum and its certificates.

    :ivar gait: the :class:`~swimenv.gait.nonlinear.NonlinearGait` (``kkt_residual`` is this
        solution's ``kkt_residual``), usable wherever the SLSQP result is (the expert's reference).
    :ivar status: IPOPT's return status of the last solve; :ivar iterations: IPOPT iterations (all rounds).
    :ivar rounds: exchange rounds; :ivar n_constraints: rows of the last NLP (equalities included).
    :ivar dual_infeasibility: IPOPT's final scaled dual infeasibility; :ivar primal_infeasibility:
        its final constraint violation; :ivar barrier: final barrier parameter mu;
    :ivar complementarity: max_i |lambda_i g_i| over the inequality rows (scaled units);
    :ivar kkt_residual: relative projected-gradient residual on the solved constraint set;
    :ivar kkt_programme: :meth:`_Programme.kkt` on the period-extremum constraints (active tol 1e-6);
    :ivar speed_multiplier: dC*/dv_target (cost unit per m/s, signed target v_x): the speed
        constraint's Lagrange multiplier in the cost's units;
    :ivar admissible_400, admissible_2048: the rules checked on 400 and 2048 instants a period;
    :ivar rule_margin: the relative margin s the rows were tightened by (clearance c (1 + s), joint limit
        phi_max (1 - s)) so that the gait keeps the rules between the instants too;
    :ivar start: the winning start; :ivar starts: every start's end; :ivar solve_seconds: wall time.
    """

    gait: NonlinearGait
    status: str
    iterations: int
    rounds: int
    n_constraints: int
    dual_infeasibility: float
    primal_infeasibility: float
    barrier: float
    complementarity: float
    kkt_residual: float
    kkt_programme: float
    speed_multiplier: float
    admissible_400: Admissibility
    admissible_2048: Admissibility
    rule_margin: float
    start: str
    starts: tuple
    solve_seconds: float

    @property
    def mean_cost(self) -> float:
        return self.gait.mean_cost

    @property
    def omega(self) -> float:
        return self.gait.omega

    @property
    def converged(self) -> bool:
        """KKT residual <= KKT_TARGET and admissible on 2048 instants."""
        return bool(self.kkt_residual <= KKT_TARGET and self.admissible_2048.admissible)


# ------------------------------------------------------------------------------ CasADi callbacks
def _callbacks(n: int, m: int, fg, jac):
    """CasADi callbacks for x -> (f, g) with exact Jacobians (kept alive by the returned tuple)."""
    import casadi as ca

    class _Jac(ca.Callback):
        def __init__(self, name, opts):
            ca.Callback.__init__(self)
            self.construct(name, opts)

        def get_n_in(self):
            return 3

        def get_n_out(self):
            return 2

        def get_sparsity_in(self, i):
            return [ca.Sparsity.dense(n, 1), ca.Sparsity.dense(1, 1), ca.Sparsity.dense(m, 1)][i]

        def get_sparsity_out(self, i):
            return [ca.Sparsity.dense(1, n), ca.Sparsity.dense(m, n)][i]

        def eval(self, arg):
            gf, J = jac(np.asarray(arg[0], dtype=float).ravel())
            return [gf.reshape(1, n), J.reshape(m, n)]

    class _FG(ca.Callback):
        def __init__(self, name, opts):
            ca.Callback.__init__(self)
            self.construct(name, opts)

        def get_n_in(self):
            return 1

        def get_n_out(self):
            return 2

        def get_sparsity_in(self, i):
            return ca.Sparsity.dense(n, 1)

        def get_sparsity_out(self, i):
            return [ca.Sparsity.dense(1, 1), ca.Sparsity.dense(m, 1)][i]

        def eval(self, arg):
            f, g = fg(np.asarray(arg[0], dtype=float).ravel())
            return [np.array([[f]]), g.reshape(m, 1)]

        def has_jacobian(self):
            return True

        def get_jacobian(self, name, inames, onames, opts):
            self._jac = _Jac(name, opts)
            return self._jac

    cb = _FG("swim_fg", {"enable_fd": False})
    return cb


@dataclass(frozen=True)
class _Run:
    prog: _Programme
    rules_rows: _DenseRules
    z: np.ndarray
    lam_g: np.ndarray
    g: np.ndarray
    n_eq: int
    has_amp: bool
    status: str
    iterations: int
    rounds: int
    inf_du: float
    inf_pr: float
    mu: float
    seconds: float
    omega_at_bound: bool = False  # the frequency sits on an ``omega_bounds`` limit (an active constraint)


def _ipopt_run(prog: _Programme, z0: np.ndarray, *, constraint_points: int, check_points: int, select_margin: float,
               max_iter: int, max_cpu_time: float, tol: float, max_rounds: int = 5, print_level: int = 0,
               cover_margin: float = 0.0, aggregate_rho: tuple[float, ...] = (), lean_rows: int = 0,
               mu_init: float | None = None, omega_bounds: tuple[float, float] | None = None,
               mu_strategy: str = "adaptive", ipopt_options: dict | None = None) -> _Run:
    """Solve prog from z0 with IPOPT. Rounds: re-select the rows where the solution left the selected
    set behind (cold start from it); then raise the rows' margin by what the gait dips below a rule
    between the instants on the check grid (warm start, same rows), until admissible."""
    import casadi as ca

    t0 = time.perf_counter()
    rows = _DenseRules(prog, constraint_points, select_margin, cover_margin, lean_rows)
    aggs = [_AggregateRules(prog, constraint_points, r) for r in aggregate_rho]  # the first rounds, in turn
    prog.drop_identities(z0)
    z = np.array(z0, dtype=float)
    nz = z.size
    lb = np.full(nz, -2 * np.pi)
    ub = np.full(nz, 2 * np.pi)
    lb[-1], ub[-1] = 0.05, 20.0
    if omega_bounds is not None:  # rad/s -> the programme's scaled frequency (z[-1] = omega / omega_scale)
        lb[-1], ub[-1] = omega_bounds[0] / prog.omega_scale, omega_bounds[1] / prog.omega_scale
    z = np.clip(z, lb + 1e-9 * (ub - lb), ub - 1e-9 * (ub - lb))
    has_amp = prog.bound is not None
    total_it, status, inf_du, inf_pr, mu = 0, "not run", np.nan, np.nan, np.nan
    lam_g = lam_x = None
    rounds = 0
    # the first selection reaches at least the closest pair at the start
    if rows.has_contact:
        gap = rows.clearance_gap(prog.p_of(z), check_points)
        widen = max(1.0, gap / rows.select_margin + 0.5)
        if widen <= 1.0:  # a start on the rules (an optimum): rows a little wider, so a new harmonic does not
            rows.select_margin *= 2.0  # break them at once
    else:
        widen = 1.0
    reselect = True
    n_eq = int(prog.eq(z).size)
    for rounds in range(1, max_rounds + 1 + len(aggs)):  # noqa: B007 - read after the loop
        first_agg = rounds <= len(aggs)  # every pair and joint, aggregated over the grid (rule_rows)
        active = aggs[rounds - 1] if first_agg else rows
        if reselect and not first_agg:
            rows.select(prog.p_of(z), widen)
            lam_g = lam_x = None
        m = n_eq + int(has_amp) + active.n_rows
        geo_cache: dict = {}

        def geo(zz, gradient, geo_cache=geo_cache, active=active):
            key = (zz.tobytes(), gradient)
            if key not in geo_cache:
                geo_cache.clear()
                geo_cache[key] = active.values(prog.p_of(zz), gradient)
            return geo_cache[key]

        def fg(zz, m=m):
            try:
                f = prog.f(zz)
                g = [prog.eq(zz)]
                if has_amp:
                    v, _, _ = prog.evaluate(zz)
                    g.append([(prog.bound - v["amplitude"]) / prog.bound])
                g.append(geo(zz, False)[0])
                return f, np.concatenate(g)
            except PeriodicSolveError:
                return np.nan, np.full(m, np.nan)

        def jac(zz, m=m):
            try:
                gf = prog.df(zz)
                J = [prog.deq(zz)]
                if has_amp:
                    _, gr, _ = prog.evaluate(zz)
                    J.append(-gr["amplitude"][None, :] / prog.bound)
                J.append(geo(zz, True)[1] @ prog.T)
                return gf, np.vstack(J)
            except PeriodicSolveError:
                return np.full(nz, np.nan), np.full((m, nz), np.nan)

        cb = _callbacks(nz, m, fg, jac)
        X = ca.MX.sym("z", nz)
        f_sym, g_sym = cb(X)
        opts = {"print_time": False, "ipopt.print_level": print_level, "ipopt.sb": "yes",
                "ipopt.hessian_approximation": "limited-memory", "ipopt.limited_memory_max_history": 30,
                "ipopt.tol": tol, "ipopt.dual_inf_tol": tol, "ipopt.constr_viol_tol": 1e-12,
                "ipopt.compl_inf_tol": tol, "ipopt.acceptable_tol": 10 * tol,
                "ipopt.max_iter": int(max_iter), "ipopt.max_cpu_time": float(max_cpu_time),
                "ipopt.mu_strategy": mu_strategy, "ipopt.bound_relax_factor": 0.0}
        if first_agg:  # short first steps: from IPOPT's default curvature guess (scalar1) the first step of a K = 3
            # power solve from the bending-rate optimum lost the speed row (primal infeasibility 1.01 from
            # iteration 1 on, then restoration); with 100 it descended 2.04 -> 0.55 in 150 iterations, admissible
            opts.update({"ipopt.limited_memory_initialization": "constant", "ipopt.limited_memory_init_val": 100.0})
        opts.update({f"ipopt.{k}": v for k, v in (ipopt_options or {}).items()})
        if widen > 1.0 or first_agg:  # far from the optimum: only get near it, the rows are chosen anew there
            opts.update({"ipopt.tol": 1e-6, "ipopt.dual_inf_tol": 1e-6, "ipopt.compl_inf_tol": 1e-6,
                         "ipopt.acceptable_tol": 1e-4, "ipopt.constr_viol_tol": 1e-8})
        kw = {}
        if mu_init is not None and lam_g is None:  # a start near an optimum: a small first barrier parameter
            opts["ipopt.mu_init"] = float(mu_init)
        if lam_g is not None:  # same rows, shifted bounds: warm start from the last KKT point
            opts.update({"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-8,
                         "ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_mult_bound_push": 1e-9,
                         "ipopt.mu_strategy": "monotone"})
            kw = {"lam_g0": lam_g, "lam_x0": lam_x}
        solver = ca.nlpsol("swim", "ipopt", {"x": X, "f": f_sym, "g": g_sym}, opts)
        lbg = np.zeros(m)
        ubg = np.concatenate([np.zeros(n_eq), np.full(m - n_eq, np.inf)])
        sol = solver(x0=z, lbx=lb, ubx=ub, lbg=lbg, ubg=ubg, **kw)
        st = solver.stats()
        its = st.get("iterations", {})
        total_it += int(st.get("iter_count", 0))
        status = str(st.get("return_status", "?"))
        if its.get("inf_du"):
            inf_du, inf_pr, mu = float(its["inf_du"][-1]), float(its["inf_pr"][-1]), float(its["mu"][-1])
        z_new = np.asarray(sol["x"], dtype=float).ravel()
        if _DEBUG:
            print(f"round {rounds}: rows {active.n_rows}{f' (aggregate, rho {active.rho:g})' if first_agg else ''}, widen {widen:.2f}, warm {lam_g is not None}, {status}, "
                  f"{int(st.get('iter_count', 0))} it, f {float(sol['f']):.6g}, {time.perf_counter() - t0:.1f} s",
                  flush=True)
        if first_agg:  # from its end (if it kept the rules), the exact rows chosen near activity
            worst = rows.worst_violation(prog.p_of(z_new), check_points) if np.all(np.isfinite(z_new)) else np.inf
            if worst <= 1e-2:
                z, widen, mu_init = z_new, 1.0, 1e-6
            if _DEBUG:
                print(f"round {rounds} (aggregate): worst violation {worst:.3g}, {'kept' if worst <= 1e-2 else 'dropped'}",
                      flush=True)
            reselect, lam_g = True, None
            continue
        if not np.all(np.isfinite(z_new)):
            break
        worst = rows.worst_violation(prog.p_of(z_new), check_points)
        if _DEBUG:
            print(f"round {rounds}: worst violation {worst:.3g}, status {status}", flush=True)
        if worst > 1e-2:  # the iterates broke rules the rows did not carry: add them, restart from z
            rows.add_broken(prog.p_of(z_new))
            reselect, lam_g = False, None
            continue
        z = z_new
        if widen > 1.0:  # the first rows were chosen far from the optimum: choose them anew near it
            widen, reselect = 1.0, True
            mu_init = 1e-6
            continue
        lam_g = np.asarray(sol["lam_g"], dtype=float).ravel()
        lam_x = np.asarray(sol["lam_x"], dtype=float).ravel()
        if worst <= 0.0:
            break
        rows.raise_margin(worst)  # dips between the instants: tighten the rows by what is missing
        reselect = False
    g_final = fg(z)[1]
    at_bound = omega_bounds is not None and bool(min(abs(z[-1] - lb[-1]), abs(ub[-1] - z[-1])) <= 1e-9 * abs(z[-1]))
    return _Run(prog, rows, z, lam_g, g_final, n_eq, has_amp, status, total_it, rounds, inf_du, inf_pr, mu,
                time.perf_counter() - t0, at_bound)


def _certify(run: _Run) -> tuple[float, float, float, float]:
    """(kkt_residual, kkt_programme, complementarity, speed multiplier in scaled units)."""
    from scipy.optimize import lsq_linear

    prog, z = run.prog, run.z
    gf = prog.df(z)
    E = prog.deq(z)
    Gi = [np.zeros((0, z.size))]
    if run.has_amp:
        _, gr, _ = prog.evaluate(z)
        Gi.append(-gr["amplitude"][None, :] / prog.bound)
    Gi.append(run.rules_rows.values(prog.p_of(z), True)[1] @ prog.T)
    Gi = np.vstack(Gi)
    gi = run.g[run.n_eq:]
    lam_i = run.lam_g[run.n_eq:] if run.lam_g is not None else np.zeros(gi.size)
    compl = float(np.max(np.abs(lam_i * gi))) if gi.size else 0.0
    act = gi <= 1e-6
    if run.omega_at_bound:  # the frequency bound as one more active row (its sign left free)
        e = np.zeros((1, z.size))
        e[0, -1] = 1.0
        E = np.vstack([E, e])
    A = np.vstack([E, Gi[act]]).T
    lbd = np.concatenate([np.full(E.shape[0], -np.inf), np.zeros(int(act.sum()))])
    res = lsq_linear(A, gf, bounds=(lbd, np.full(lbd.shape, np.inf)), lsq_solver="exact")
    kkt = float(np.linalg.norm(gf - A @ res.x) / max(np.linalg.norm(gf), 1e-300))
    try:  # the programme's own measure, on the rules as solved (the rows' margin s included)
        rr = run.rules_rows
        shifted = replace(prog.rules, joint_limit=min(rr.jl, np.pi), contact_clearance=rr.c)
        prog_s = _Programme(prog.prob, prog.target, shifted, prog.bound, prog.symmetric, prog.tau_g.size,
                            omega_scale=prog.omega_scale, cost_scale=prog.cost_scale)
        prog_s._keep = getattr(prog, "_keep", None)
        if prog_s._keep is None:
            del prog_s._keep
        kkt_p = float(prog_s.kkt(z, active_tol=1e-6))
    except PeriodicSolveError:
        kkt_p = np.nan
    # grad f = A mu with mu_0 the speed row's: L = f - mu_0 e_0, e_0 = (v_x - target)/|target|;
    # d f*/d target = -mu_0 d e_0/d target ... = mu_0 / |target| (f in cost_scale units)
    mu0 = float(res.x[0])
    return kkt, kkt_p, compl, mu0


# ------------------------------------------------------------------------------ driver
def _starts_k1(posture, cost, prob1, target, starts, symmetric):
    from swimenv.gait.solver import _as_bilinear

    cand, paper = one_harmonic_starts(_as_bilinear(posture), cost, prob1, target, starts, symmetric)
    return cand, abs(paper.mean_cost)


def _sharpnesses(aggregate_rho) -> tuple[float, ...]:
    """``aggregate_rho`` as a non-empty tuple of finite sharpnesses > 0, else ValueError."""
    items = aggregate_rho if isinstance(aggregate_rho, (tuple, list)) else (aggregate_rho,)
    ok = len(items) > 0 and all(isinstance(r, (int, float)) and not isinstance(r, bool) and np.isfinite(r) and r > 0
                                for r in items)
    if not ok:
        raise ValueError(f"aggregate_rho must be > 0, a sequence of such sharpnesses, or None, got {aggregate_rho!r}")
    return tuple(float(r) for r in items)


def solve_gait_ipopt(posture, cost: str | Cost, *, target_speed: float | None = None, dynamics: str = "nonlinear",
                     harmonics: int = 1, rules: TaskRules | None = None, amplitude_bound: float | None = None,
                     symmetric: bool = False, starts: tuple[str, ...] = ONE_HARMONIC_STARTS,
                     initial: list | tuple | None = None, perturbed_starts: int = 1, seed: int = 0,
                     points: int | None = None, constraint_points: int | None = None, check_points: int = 2048,
                     select_margin: float = 0.3, max_iter: int = 1500, max_cpu_time: float = 600.0,
                     tol: float = 1e-9, steady_velocity: bool = False, print_level: int = 0,
                     mu_init: float | None = None, omega_bounds: tuple[float, float] | None = None,
                     restarts: int = 2, mu_strategy: str = "adaptive",
                     ipopt_options: dict | None = None, cover_margin: float = 0.0,
                     aggregate_rho: float | tuple[float, ...] | None = None, lean_rows: int = 0) -> IpoptSolution:
    """The least-cost K-harmonic periodic gait under the task's rules, by IPOPT (module docstring).

    :param posture: a :class:`~swimenv.model.posture.NominalPosture`.
    :param cost: Table I cost. :param target_speed: signed target v_x (m/s); default the posture's.
    :param dynamics: ``"nonlinear"`` (eq. 1) or ``"bilinear"`` (eq. 3).
    :param harmonics: K >= 1.
    :param rules: :class:`TaskRules`; its ``amplitude_bound`` applies unless ``amplitude_bound`` is given.
    :param amplitude_bound: the paper's bound on ||theta_hat||^2 (rad^2) or None.
    :param symmetric: search only mirror-symmetric gaits.
    :param starts: one-harmonic starts (as :func:`~swimenv.gait.nonlinear.solve_nonlinear_gait`), used
        when ``initial`` is None and K = 1 (for K > 1 with no ``initial``: continuation from the K = 1
        optimum of these starts, K = 2, ..., K).
    :param initial: starting gaits: a sequence of (name, phasors (K', l), omega) with K' <= K (padded with
        zero harmonics), or of :class:`NonlinearGait` / :class:`IpoptSolution`.
    :param perturbed_starts: for K > 1, this many more starts: each initial gait with a random K-th
        harmonic of 5 % of its stroke.
    :param seed: the perturbations' seed.
    :param points: collocation points (default 12 K + 13). :param constraint_points: dense instants of
        the rules (default max(256, 64 K)). :param check_points: instants of the admissibility check.
    :param select_margin: rows within this many mean half-lengths of contact are constrained.
    :param max_iter, max_cpu_time, tol: IPOPT's settings, per start and exchange round.
    :param steady_velocity: Theorem 1's steady-velocity bilinear model (with ``dynamics="bilinear"``).
    :param print_level: IPOPT's print level (0 silent, 5 its iteration log).
    :param mu_init: IPOPT's first barrier parameter (default IPOPT's 0.1); small (1e-6) for a start that is
        already close to the optimum (continuation in the target speed).
    :param omega_bounds: (low, high) rad/s, 0 < low <= high: the frequency confined to this range (low ==
        high: the least-cost gait at that frequency; a bound the optimum sits on counts as an active
        constraint in ``kkt_residual``). None (default): free.
    :param restarts: an admissible end whose KKT residual is above :data:`KKT_TARGET` (an iteration or
        time limit) is solved again from itself, with a small first barrier (``mu_init=1e-6``), up to this
        many times; the certified or, failing that, the least-residual end is returned (session 7: the
        K = 2 Jellyfish power solve stopped at KKT 1.2e-2 after 231 s and certified from its end in 129 s).
    :param mu_strategy: IPOPT's barrier update, ``"adaptive"`` (default) or ``"monotone"``. From a start that is
        a KKT point of a nearby problem (a homotopy in the cost, with a small ``mu_init``), the adaptive rule
        raised mu from 1e-7.7 to 0.3 at iteration 16 of a K = 3 power solve started from the bending-rate K = 3
        optimum, and the iterates left the feasible set for good (primal infeasibility ~1 for 400 iterations);
        monotone keeps mu decreasing.
    :param ipopt_options: more IPOPT options by name (without the ``ipopt.`` prefix), set after the solver's own,
        e.g. ``{"theta_max_fact": 0.1}`` (the filter refuses iterates whose constraint violation exceeds 0.1);
        the first round's and the warm starts' settings still apply over them.
    :param cover_margin: >= 0, in mean half-lengths: besides the rows near contact, every pair of links that comes
        within this distance of the clearance rule at the start (and at each re-selection) gets rows at its
        two deepest instants (two grid instants either side). 0 (default): rows near contact only. A start far
        from the optimum (a homotopy in the cost) can fold pairs that had no row, and the exchange then restarts
        from the start with more rows, round after round.
    :param aggregate_rho: a sharpness > 0, a sequence of them (e.g. ``(200, 2000)``), or None (default). Given,
        each start's first rounds, one per sharpness in turn, impose every pair's clearance and every joint side's
        limit on all ``constraint_points`` instants at once, as one smooth row each: the Kreisselmeier-Steinhauser
        soft minimum of :class:`~swimenv.gait.rule_rows._AggregateRules` (conservative by at most
        log(constraint_points)/rho mean half-lengths or joint limits). The exchange rounds on the exact rows then
        start from the last one's end (each end is kept if it keeps the rules within 1 %). For a start far from the
        optimum, e.g. another cost's optimum; the restarts from an end do not use it.
    :param lean_rows: >= 0. 0 (default): every instant within ``select_margin`` of contact gets a row. k > 0: a pair
        near contact gets rows at its (at most two) deepest instants in time only, k grid instants either side; the
        exchange adds what breaks between them. A K = 3 power solve from the aggregate end had 1,245 rows at 2.7 s
        an IPOPT iteration (IPOPT's factorisation of the dense rows), and 411-426 rows at 0.29 s with k = 3.
    :raises UnreachableTargetError: no start reaches an admissible point at the target speed.
    """
    from swimenv.gait.solver import _as_bilinear, mirror_map

    t0 = time.perf_counter()
    cost = get_cost(cost)
    if dynamics not in DYNAMICS:
        raise ValueError(f"dynamics must be one of {DYNAMICS}, got {dynamics!r}")
    rules = TaskRules() if rules is None else rules
    if amplitude_bound is None:
        amplitude_bound = getattr(rules, "amplitude_bound", None)
    if amplitude_bound is not None and not (np.isfinite(amplitude_bound) and amplitude_bound > 0):
        raise ValueError(f"amplitude_bound must be > 0 (rad^2) or None, got {amplitude_bound!r}")
    target = float(posture.speed if target_speed is None else target_speed)
    if not (np.isfinite(target) and target != 0):
        raise ValueError(f"target_speed must be a finite non-zero speed in m/s, got {target_speed!r}")
    if omega_bounds is not None:
        lo, hi = (float(x) for x in omega_bounds)
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= hi):
            raise ValueError(f"omega_bounds must be (low, high) rad/s with 0 < low <= high, got {omega_bounds!r}")
        omega_bounds = (lo, hi)
    K = int(harmonics)
    if K < 1:
        raise ValueError(f"harmonics must be an integer >= 1, got {harmonics!r}")
    if int(restarts) != restarts or restarts < 0:
        raise ValueError(f"restarts must be an integer >= 0, got {restarts!r}")
    if mu_strategy not in ("adaptive", "monotone"):
        raise ValueError(f"mu_strategy must be 'adaptive' or 'monotone', got {mu_strategy!r}")
    if ipopt_options is not None and not (isinstance(ipopt_options, dict) and all(
            isinstance(k, str) and isinstance(v, (int, float, str)) and not isinstance(v, bool)
            for k, v in ipopt_options.items())):
        raise ValueError(f"ipopt_options must be a dict of IPOPT option names to numbers or strings, got "
                         f"{ipopt_options!r}")
    rhos = () if aggregate_rho is None else _sharpnesses(aggregate_rho)
    if isinstance(lean_rows, bool) or not isinstance(lean_rows, (int, np.integer)) or lean_rows < 0:
        raise ValueError(f"lean_rows must be an integer >= 0 (grid instants), got {lean_rows!r}")
    if not (np.isfinite(cover_margin) and cover_margin >= 0):
        raise ValueError(f"cover_margin must be >= 0 (mean half-lengths), got {cover_margin!r}")
    if symmetric and mirror_map(posture.eta) is None:
        raise GaitError("symmetric=True needs a mirror-symmetric posture (e.g. the U posture)")
    unknown = set(starts) - {"frequency-scaled", "large-slow", "asymmetric", "amplitude"}
    if unknown or not starts:
        raise ValueError(f"unknown starts {sorted(unknown)}; choose from frequency-scaled, large-slow, asymmetric, "
                         "amplitude")
    if K > 1 and initial is None:  # continuation in K from the K = 1 optimum
        prev = None
        for k in range(1, K):
            prev = solve_gait_ipopt(posture, cost, target_speed=target, dynamics=dynamics, harmonics=k, rules=rules,
                                    amplitude_bound=amplitude_bound, symmetric=symmetric, starts=starts,
                                    initial=None if prev is None else [prev], perturbed_starts=perturbed_starts,
                                    seed=seed, check_points=check_points, select_margin=select_margin,
                                    max_iter=max_iter, max_cpu_time=max_cpu_time, tol=tol,
                                    steady_velocity=steady_velocity)
        initial = [prev]
    chain = Chain(posture.body)
    bm = _as_bilinear(posture)
    M = int(points) if points is not None else 12 * K + 13
    Mc = int(constraint_points) if constraint_points is not None else max(256, 64 * K)
    prob = PeriodicProblem(chain, posture.eta, cost, harmonics=K, points=M, dynamics=dynamics, bilinear=bm,
                           steady_velocity=steady_velocity)
    cand, c_scale = _starts_k1(posture, cost, prob, target, starts if initial is None else (), symmetric)
    if initial is not None:
        cand = []
        rng = np.random.default_rng(seed)
        for item in initial:
            if isinstance(item, IpoptSolution):
                item = item.gait
            if isinstance(item, NonlinearGait):
                name, ph, w = f"K={item.harmonics} optimum ({item.start})", item.joint_phasors, item.omega
            else:
                name, ph, w = item
            ph = np.atleast_2d(np.asarray(ph, dtype=complex))
            if ph.shape[0] > K:
                raise ValueError(f"an initial gait has {ph.shape[0]} harmonics, more than harmonics = {K}")
            cand.append((name, ph, float(w)))
            if K > 1 and ph.shape[0] < K:
                for r in range(int(perturbed_starts)):
                    pad = np.zeros((K, ph.shape[1]), dtype=complex)
                    pad[:ph.shape[0]] = ph
                    scale = 0.05 * np.abs(ph).max()
                    pad[K - 1] = scale * (rng.standard_normal(ph.shape[1]) + 1j * rng.standard_normal(ph.shape[1]))
                    if symmetric:
                        pad[K - 1] = 0.5 * (pad[K - 1] + pad[K - 1][::-1])
                    cand.append((f"{name} + random K={K} harmonic #{r}", pad, float(w)))
    ends, best = [], None
    for name, ph, w in cand:
        prog = _Programme(prob, target, rules, amplitude_bound, symmetric, max(128, 32 * K), omega_scale=w,
                          cost_scale=c_scale)
        try:
            z0 = prog.z_of(prob.join(ph, w))
            run = _ipopt_run(prog, z0, constraint_points=Mc, check_points=check_points, select_margin=select_margin,
                             max_iter=max_iter, max_cpu_time=max_cpu_time, tol=tol, print_level=print_level,
                             mu_init=mu_init, omega_bounds=omega_bounds, mu_strategy=mu_strategy,
                             ipopt_options=ipopt_options, cover_margin=cover_margin,
                             aggregate_rho=rhos, lean_rows=int(lean_rows))
            vals, _, x = prog.evaluate(run.z)
        except PeriodicSolveError:
            ends.append(StartResult(name, np.nan, np.nan, np.nan, np.inf, False, 0, False))
            continue
        viol = float(max(np.max(np.abs(prog.eq(run.z))), max(0.0, -float(np.min(run.g[run.n_eq:], initial=0.0)))))
        phz, wz = prob.split(prog.p_of(run.z))
        adm = admissibility(posture, phz, rules, check_points)
        ok = viol <= SPEED_RTOL * 1e-3 and adm.admissible
        ends.append(StartResult(name, float(vals["cost"]), wz, float(vals["vx"]), viol, bool(ok), run.iterations,
                                _mirror_symmetric(phz)))
        if ok and (best is None or vals["cost"] < best[1]["cost"]):
            best = (run, vals, x, name)
    if best is None:
        raise UnreachableTargetError(
            f"no admissible {K}-harmonic gait found at target_speed = {target} m/s on the {dynamics} body "
            f"(joint limit {rules.joint_limit:.4g} rad, clearance {rules.clearance_for(posture.body) * 1e3:.3g} mm"
            f"{'' if amplitude_bound is None else f', amplitude bound {amplitude_bound:g}'})", np.nan)
    run, vals, x, name = best
    prog = run.prog
    kkt, kkt_p, compl, mu0 = _certify(run)
    p = prog.p_of(run.z)
    ph, w = prob.split(p)
    st = prob.state(p, x)
    a400 = admissibility(posture, ph, rules, 400)
    a2048 = admissibility(posture, ph, rules, check_points)
    tf = np.linspace(0.0, 2 * np.pi, check_points, endpoint=False)
    phi_f = prob.phi_eta + np.real(np.exp(1j * np.outer(tf, np.arange(1, K + 1))) @ ph)
    gait = NonlinearGait(
        cost=cost.name, dynamics=dynamics, harmonics=K, omega=w, period=2 * np.pi / w, joint_phasors=ph,
        phi_eta=prob.phi_eta.copy(), eta=np.asarray(posture.eta, dtype=float).copy(), mean_cost=float(vals["cost"]),
        v_mean=st.v_mean.copy(), target_speed=target, peak_joint_angle=float(np.abs(phi_f).max()),
        min_clearance=a2048.min_clearance, amplitude=float(vals["amplitude"]), rho=float(vals["rho"]),
        kkt_residual=kkt, joint_limit=float(rules.joint_limit), contact_clearance=float(rules.clearance_for(posture.body)),
        amplitude_bound=amplitude_bound, symmetric=bool(symmetric), mirror_symmetric=_mirror_symmetric(ph),
        start=name, starts=tuple(ends), tau=prob.tau.copy(), alpha=st.alpha.copy(), rate=st.rate.copy(),
        v=st.v.copy(), u=st.u.copy(), solve_seconds=time.perf_counter() - t0)
    mult = mu0 * c_scale / abs(target)  # d C* / d target (cost units per m/s)
    sol = IpoptSolution(gait=gait, status=run.status, iterations=run.iterations, rounds=run.rounds,
                         n_constraints=int(run.g.size), dual_infeasibility=run.inf_du, primal_infeasibility=run.inf_pr,
                         barrier=run.mu, complementarity=compl, kkt_residual=kkt, kkt_programme=kkt_p,
                         speed_multiplier=float(mult), admissible_400=a400, admissible_2048=a2048,
                         rule_margin=float(run.rules_rows.safety), start=name,
                         starts=tuple(ends), solve_seconds=time.perf_counter() - t0)
    if kkt > KKT_TARGET and int(restarts) > 0:  # an iteration / time limit: again from its own end
        try:
            again = solve_gait_ipopt(posture, cost, target_speed=target, dynamics=dynamics, harmonics=K, rules=rules,
                                     amplitude_bound=amplitude_bound, symmetric=symmetric,
                                     initial=[(f"{name} end (KKT {kkt:.1e})", ph, w)], perturbed_starts=0,
                                     points=points, constraint_points=constraint_points, check_points=check_points,
                                     select_margin=select_margin, max_iter=max_iter, max_cpu_time=max_cpu_time,
                                     tol=tol, steady_velocity=steady_velocity, print_level=print_level, mu_init=1e-6,
                                     omega_bounds=omega_bounds, restarts=int(restarts) - 1, mu_strategy=mu_strategy,
                                     ipopt_options=ipopt_options, cover_margin=cover_margin, lean_rows=lean_rows)
        except (UnreachableTargetError, PeriodicSolveError):
            again = None
        if again is not None and again.kkt_residual < kkt:
            sol = replace(again, starts=tuple(ends) + again.starts, solve_seconds=time.perf_counter() - t0,
                          gait=replace(again.gait, starts=tuple(ends) + again.gait.starts,
                                       solve_seconds=time.perf_counter() - t0))
    return sol


def solve_in_k(posture, cost: str | Cost, k_max: int, *, gain_stop: float | None = 0.01, **kwargs) -> list:
    """Continuation in K: the K = 1 optimum, then each K from the K - 1 optimum (and its perturbed starts),
    up to ``k_max`` or until the relative gain (C_{K-1} - C_K) / C_{K-1} falls below ``gain_stop``.

    :param kwargs: passed to :func:`solve_gait_ipopt`. :returns: the :class:`IpoptSolution` list, K = 1, 2, ...
    """
    out: list = []
    for k in range(1, int(k_max) + 1):
        sol = solve_gait_ipopt(posture, cost, harmonics=k, initial=None if not out else [out[-1]], **kwargs)
        if out and sol.mean_cost > out[-1].mean_cost:  # the K search contains K - 1's optimum: keep it
            sol = replace(sol, start=f"{sol.start} (K-1 kept: no better point found)")
        out.append(sol)
        if gain_stop is not None and len(out) > 1:
            gain = (out[-2].mean_cost - out[-1].mean_cost) / abs(out[-2].mean_cost)
            if gain < gain_stop:
                break
    return out
