"""synth: certified robust gain synthesis for ZMP balance control on compliant soles.

The public names are re-exported here explicitly and imported lazily, so that ``synth --help``
does not pay for numpy, CasADi or cvxpy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from synth.version import __version__

_EXPORTS = {
    "Robot": "synth.model.parameters",
    "StiffnessInterval": "synth.model.parameters",
    "Gains": "synth.model.parameters",
    "Problem": "synth.problem.problem",
    "GainBounds": "synth.problem.problem",
    "SolverOptions": "synth.problem.problem",
    "load_problem": "synth.problem.problem",
    "UncertaintyBox": "synth.problem.uncertainty",
    "Implementation": "synth.problem.implementation",
    "Goals": "synth.problem.goals",
    "goal_analysis": "synth.analysis.goals",
    "GoalAnalysis": "synth.analysis.goals",
    "synthesize_goals": "synth.synthesis.goals",
    "synthesize": "synth.synthesis",
    "synthesize_limited": "synth.synthesis",
    "SynthesisResult": "synth.synthesis.result",
    "synthesize_interval": "synth.synthesis.interval",
    "synthesize_box": "synth.synthesis.box",
    "synthesize_sampled": "synth.synthesis.sampled",
    "inner_synthesis": "synth.synthesis.inner",
    "analyze": "synth.analysis.analyze",
    "Analysis": "synth.analysis.analyze",
    "certify_interval": "synth.analysis.certificate",
    "IntervalCertificate": "synth.analysis.certificate",
    "certify_box": "synth.analysis.box_certificate",
    "BoxCertificate": "synth.analysis.box_certificate",
    "certify_sampled": "synth.analysis.sampled_certificate",
    "SampledCertificate": "synth.analysis.sampled_certificate",
    "max_stable_period": "synth.analysis.sampled_certificate",
    "check_zero_dynamics": "synth.analysis.conditions",
    "SolverStatus": "synth.status",
    "SolverStats": "synth.status",
    "load_study": "synth.studies.spec",
    "run_study": "synth.studies.runner",
    "time_response": "synth.analysis.time_response",
    "foot_limits": "synth.analysis.time_response",
    "TimeResponse": "synth.analysis.time_response",
    "Disturbance": "synth.analysis.time_response",
    "FootLimits": "synth.analysis.time_response",
    "Foot": "synth.problem.foot",
    "load_gains": "synth.problem.gains_file",
    "closed_loop": "synth.analysis.closed_loop",
    "loop_transfer": "synth.analysis.closed_loop",
}

__all__ = [*sorted(_EXPORTS), "__version__"]

if TYPE_CHECKING:
    from synth.analysis.analyze import Analysis, analyze
    from synth.analysis.box_certificate import BoxCertificate, certify_box
    from synth.analysis.certificate import IntervalCertificate, certify_interval
    from synth.analysis.closed_loop import closed_loop, loop_transfer
    from synth.analysis.conditions import check_zero_dynamics
    from synth.analysis.goals import GoalAnalysis, goal_analysis
    from synth.analysis.sampled_certificate import (
        SampledCertificate,
        certify_sampled,
        max_stable_period,
    )
    from synth.analysis.time_response import (
        Disturbance,
        FootLimits,
        TimeResponse,
        foot_limits,
        time_response,
    )
    from synth.model.parameters import Gains, Robot, StiffnessInterval
    from synth.problem import GainBounds, Problem, SolverOptions, load_problem
    from synth.problem.foot import Foot
    from synth.problem.gains_file import load_gains
    from synth.problem.goals import Goals
    from synth.problem.implementation import Implementation
    from synth.problem.uncertainty import UncertaintyBox
    from synth.status import SolverStats, SolverStatus
    from synth.studies.runner import run_study
    from synth.studies.spec import load_study
    from synth.synthesis import synthesize, synthesize_limited
    from synth.synthesis.box import synthesize_box
    from synth.synthesis.goals import synthesize_goals
    from synth.synthesis.inner import inner_synthesis
    from synth.synthesis.interval import synthesize_interval
    from synth.synthesis.result import SynthesisResult
    from synth.synthesis.sampled import synthesize_sampled


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'synth' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
