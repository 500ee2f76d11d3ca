"""The plant: robot parameters, the linearised state space and its polynomials."""

from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.plant import (
    closed_loop_matrix,
    closed_loop_polynomial,
    closed_loop_ss,
    compliance_mode_poles,
    open_loop_matrices,
    open_loop_poles,
    open_loop_ss,
    output_matrix,
    rigid_mode_zeros,
    zero_dynamics_polynomial,
)

__all__ = [
    "Gains",
    "Robot",
    "StiffnessInterval",
    "closed_loop_matrix",
    "closed_loop_polynomial",
    "closed_loop_ss",
    "compliance_mode_poles",
    "open_loop_matrices",
    "open_loop_poles",
    "open_loop_ss",
    "output_matrix",
    "rigid_mode_zeros",
    "zero_dynamics_polynomial",
]
