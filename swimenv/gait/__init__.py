"""The optimal harmonic gait (paper Sec. III): Lemma 2, Theorem 1, Pareto amplitude bound and the
symmetric reduction, for the bilinear model of :mod:`swimenv.model.bilinear` and the Table I
costs of :mod:`swimenv.costs`. Imports neither gymnasium nor torch."""

from swimenv.gait.lemma import (
    AmplitudeBoundError,
    GaitError,
    InfeasibleConstraintError,
    Lemma2Result,
    SymmetryError,
    UnboundedObjectiveError,
    lemma2,
)
from swimenv.gait.nonlinear import (
    NonlinearGait,
    UnreachableTargetError,
    clear_nonlinear_cache,
    profile_similarity,
    solve_nonlinear_gait,
)
from swimenv.gait.periodic import PeriodicProblem, PeriodicSolveError
from swimenv.gait.solver import (
    DEFAULT_GRID_POINTS,
    DEFAULT_OMEGA_RANGE,
    GaitProblem,
    GaitSolution,
    clear_cache,
    mirror_map,
    pareto_curve,
    phasor_constraint_residual,
    solve_gait,
)

__all__ = [
    "DEFAULT_GRID_POINTS",
    "DEFAULT_OMEGA_RANGE",
    "AmplitudeBoundError",
    "GaitError",
    "GaitProblem",
    "GaitSolution",
    "InfeasibleConstraintError",
    "Lemma2Result",
    "NonlinearGait",
    "PeriodicProblem",
    "PeriodicSolveError",
    "UnreachableTargetError",
    "clear_nonlinear_cache",
    "profile_similarity",
    "solve_nonlinear_gait",
    "SymmetryError",
    "UnboundedObjectiveError",
    "clear_cache",
    "lemma2",
    "mirror_map",
    "pareto_curve",
    "phasor_constraint_residual",
    "solve_gait",
]
