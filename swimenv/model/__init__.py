"""The physics of swimenv: body parameters, the nonlinear rectifier model (eq. 1), nominal
postures (eq. 2), integration, and (in :mod:`swimenv.model.bilinear`) the bilinear
approximation (eq. 3). Imports neither gymnasium nor torch."""

from swimenv.model.body import BodyParams, parse_actuated
from swimenv.model.chain import Chain, FluidForces
from swimenv.model.integrate import (
    DEFAULT_DT,
    EnforcedGait,
    Trajectory,
    enforced_gait,
    pack_state,
    rk4_step,
    simulate,
    simulate_reference,
    state_derivative,
    unpack_state,
)
from swimenv.model.posture import NominalPosture, PostureError, make_posture, nominal_posture, straight_posture, u_posture

__all__ = [
    "BodyParams", "parse_actuated", "Chain", "FluidForces", "DEFAULT_DT", "EnforcedGait", "Trajectory",
    "enforced_gait", "pack_state", "rk4_step", "simulate", "simulate_reference", "state_derivative",
    "unpack_state", "NominalPosture", "PostureError", "make_posture", "nominal_posture", "straight_posture",
    "u_posture",
]
