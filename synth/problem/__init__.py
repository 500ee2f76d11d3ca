"""What a problem file can state: the robot, the stiffness interval, gain bounds, solver options
and the optional tables (``[uncertainty]``, ...), each validated on construction.

One module per table: :mod:`synth.problem.problem` (the :class:`Problem` and the file reader),
:mod:`synth.problem.uncertainty` (``[uncertainty]`` boxes).
"""

from synth.problem.problem import (
    GainBounds,
    Problem,
    SolverOptions,
    load_problem,
    problem_from_dict,
)
from synth.problem.uncertainty import UncertaintyBox

__all__ = [
    "GainBounds",
    "Problem",
    "SolverOptions",
    "UncertaintyBox",
    "load_problem",
    "problem_from_dict",
]
