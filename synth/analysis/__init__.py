"""Analysis: stability conditions, decay rates and the exact interval certificate."""

from synth.analysis.certificate import (
    IntervalCertificate,
    certify_interval,
    shifted_hurwitz_on_interval,
)
from synth.analysis.conditions import (
    ZeroDynamicsCheck,
    check_zero_dynamics,
    eq20_f1_bound,
    eq30_K_boundary,
    routh_hurwitz_stable,
)
from synth.analysis.decay import decay_rate_at, decay_rates, nominal_optimum, upper_bound

__all__ = [
    "IntervalCertificate",
    "ZeroDynamicsCheck",
    "certify_interval",
    "check_zero_dynamics",
    "decay_rate_at",
    "decay_rates",
    "eq20_f1_bound",
    "eq30_K_boundary",
    "nominal_optimum",
    "routh_hurwitz_stable",
    "shifted_hurwitz_on_interval",
    "upper_bound",
]
