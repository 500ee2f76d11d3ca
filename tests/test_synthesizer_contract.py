"""The same checks over every synthesizer (the cvxpy solver_test_helpers habit): re-certifying
the result gives the same number, the bounds are met, the rate is below the bound any gains
could reach, and the failure policy holds. A new synthesis method adds one entry to
SYNTHESIZERS and gets every check."""

from __future__ import annotations

import functools
import math
from dataclasses import replace

import pytest

import synth
from synth.errors import SolverError
from synth.problem import GainBounds, Problem, SolverOptions, load_problem
from synth.status import CONVERGED
from synth.synthesis.box import synthesize_box
from synth.synthesis.inner import inner_synthesis
from synth.synthesis.interval import synthesize_interval
from synth.synthesis.result import SynthesisResult


def _interval_problem() -> Problem:
    return Problem.paper()


def _box_problem() -> Problem:
    return load_problem("problems/paper_uncertain.toml")


def _goals_problem() -> Problem:
    return load_problem("problems/paper_deployable.toml")


def _sampled_problem() -> Problem:
    return load_problem("problems/paper_sampled_5ms.toml")


SYNTHESIZERS = {
    "synthesize (interval)": (synth.synthesize, _interval_problem, True),
    "synthesize (box)": (synth.synthesize, _box_problem, True),
    "synthesize_interval": (synthesize_interval, _interval_problem, True),
    "synthesize_box": (synthesize_box, _box_problem, True),
    "synthesize (goals)": (synth.synthesize, _goals_problem, True),
    "synthesize (sampled-data)": (synth.synthesize, _sampled_problem, True),
    # a short run of the convex inner approximation (its full run is in test_convex.py)
    "inner_synthesis": (functools.partial(inner_synthesis, max_rounds=2, rtol=1e-3),
                        _interval_problem, False),
}
"""name -> (function, problem builder, whether it has an NLP iteration limit)."""

_CACHE: dict[str, SynthesisResult] = {}


def _result(name: str) -> SynthesisResult:
    if name not in _CACHE:
        fn, build, _ = SYNTHESIZERS[name]
        _CACHE[name] = fn(build())
    return _CACHE[name]


@pytest.mark.parametrize("name", SYNTHESIZERS)
def test_recertifying_gives_the_same_number(name):
    res = _result(name)
    assert isinstance(res, SynthesisResult)
    again = synth.analyze(res.problem, res.gains)
    assert again.certified_decay_rate == res.certified_decay_rate
    assert again.method == res.certificate.method


@pytest.mark.parametrize("name", SYNTHESIZERS)
def test_result_is_consistent(name):
    res = _result(name)
    assert res.certificate.robustly_stable and res.converged
    assert 0.0 < res.certified_decay_rate <= res.upper_bound
    assert res.gap == pytest.approx(res.upper_bound - res.certified_decay_rate, rel=1e-12)
    assert res.method and res.stats.solves >= 0 and math.isfinite(res.stats.wall_time)
    assert res.gains == res.analysis.gains and res.problem is res.analysis.problem


@pytest.mark.parametrize("name", SYNTHESIZERS)
def test_active_bounds_are_met(name):
    fn, build, _ = SYNTHESIZERS[name]
    free = _result(name).gains
    # goals can turn infeasible under tight bounds (then a SolverError is right): cut less
    shrink = 0.999 if build().goals is not None else 0.97
    bounds = GainBounds(k_max=shrink * free.k, f2_max=(1 + shrink) / 2 * free.f2)
    res = fn(replace(build(), bounds=bounds))
    assert bounds.contains(res.gains)
    assert res.certified_decay_rate <= _result(name).certified_decay_rate * (1 + 1e-9)


# failure paths escalate (more starts and iterations, a global phase) before they fail: the box
# and sampled-data ones take 8-12 s each and run with -m slow; the expert box entry runs the
# same search as synth.synthesize
_SLOW_FAILURE = {"synthesize_box", "synthesize (box)", "synthesize (sampled-data)"}


@pytest.mark.parametrize("name", [
    pytest.param(n, marks=pytest.mark.slow) if n in _SLOW_FAILURE else n
    for n, v in SYNTHESIZERS.items() if v[2]])
def test_failure_policy(name):
    """A strict call raises on a solve that hit its limit; a limited call returns a result
    marked not converged, or raises when even that is not certified (the rockit policy)."""
    fn, build, _ = SYNTHESIZERS[name]
    p = replace(build(), solver=SolverOptions(max_iter=2, starts=1, exchange_rounds=0))
    if build().goals is not None:
        # the goal search escalates on its own (issue 16: more iterations before a failure);
        # a strict call then returns a design from a converged solve, or raises
        try:
            res = fn(p)
        except SolverError:
            pass
        else:
            assert res.converged and res.stats.status in CONVERGED
            assert res.stats.iterations > 2
    else:
        with pytest.raises(SolverError):
            fn(p)
    try:
        res = synth.synthesize_limited(p)
    except SolverError:
        return
    assert res.converged == (res.stats.status in CONVERGED)  # the marker is honest
    if build().goals is None:
        assert not res.converged
    assert synth.analyze(p, res.gains).certified_decay_rate == res.certified_decay_rate


def test_goal_synthesis_leaves_the_fragility_to_with_regions():
    """synthesize() certifies the goals and returns; with_regions() adds the fragility glance,
    the same certificates goal_analysis gives (and keeps the goal certificates)."""
    from synth.analysis.goals import FRAGILITY_TOLERANCES, fragility_certificates

    res = _result("synthesize (goals)")
    assert res.analysis.regions.fragility == () and res.analysis.regions.holds
    full = res.with_regions().analysis.regions
    assert tuple(c.tolerance for c in full.fragility) == FRAGILITY_TOLERANCES
    assert full.goals == res.analysis.regions.goals
    # the +-1 % entry is the goal's own gain-box certificate, reused as before
    want = fragility_certificates(res.problem, res.gains, reuse=res.analysis.regions.decay)
    assert [c.value for c in full.fragility] == [c.value for c in want]
    assert res.with_regions().with_regions().analysis.regions.fragility == full.fragility
