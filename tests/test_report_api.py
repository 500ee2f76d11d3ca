"""The Python API beside the report: ``synth.load_gains``, ``synth.closed_loop`` (and the loop
transfer and margins built on it), and the roots of the loop that runs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import control
import numpy as np
import pytest

import synth
from synth.analysis.closed_loop import INPUTS, OUTPUTS, loop_polynomials
from synth.analysis.margins import loop_margins
from synth.analysis.roots import (
    decay_rate_function,
    loop_decay_rates,
    loop_roots,
    outside_curve,
    poles_at,
    worst_damping,
)
from synth.errors import ParameterError, ProblemFileError
from synth.model.loop import Loop
from synth.model.sampled import sampled_closed_loop_matrix, sampled_decay_rates
from synth.problem.gains_file import gains_toml

ROOT = Path(__file__).resolve().parents[1]
TABLE1 = synth.load_problem(ROOT / "problems" / "paper_table1.toml")
SAMPLED = synth.load_problem(ROOT / "problems" / "paper_sampled_5ms.toml")
UNCERTAIN = synth.load_problem(ROOT / "problems" / "paper_uncertain.toml")
G = synth.Gains(1458.4923667137575, 619.5665561646837, 0.02037171178816546)
GS = synth.Gains(1433.6722827585988, 605.6447693059298, 0.020723527156118714)


# --------------------------------------------------------------------------------------------
# load_gains
# --------------------------------------------------------------------------------------------


def _record(tmp_path: Path, data: object, name: str = "g.json") -> Path:
    p = tmp_path / name
    p.write_text(json.dumps(data) if not isinstance(data, str) else data, encoding="utf-8")
    return p


def test_load_gains_reads_run_json_and_report_toml(tmp_path):
    rec = {"problem": "paper_table1", "gains": {"f1": G.f1, "f2": G.f2, "k": G.k}}
    assert synth.load_gains(_record(tmp_path, rec)) == G
    assert synth.load_gains(_record(tmp_path, rec), problem=TABLE1) == G
    toml = tmp_path / "g.toml"
    toml.write_text(gains_toml(G, problem="pa\"per\nx", comment="a\nb"), encoding="utf-8")
    assert synth.load_gains(toml) == G  # exact floats back, odd names quoted


@pytest.mark.parametrize(("content", "error", "match"), [
    ("{", ProblemFileError, "not valid JSON"),
    ("[1, 2]", ParameterError, "has no gains.f1"),
    ({"gains": {"f1": 1.0, "f2": 2.0}}, ParameterError, "has no gains.f1"),
    ({"gains": {"f1": "1", "f2": 2.0, "k": 0.1}}, ParameterError, "must be a number"),
    ({"gains": {"f1": True, "f2": 2.0, "k": 0.1}}, ParameterError, "must be a number"),
    ('{"gains": {"f1": 1e999, "f2": 2.0, "k": 0.1}}', ParameterError, "finite"),
    ('{"gains": {"f1": 1' + "0" * 400 + ', "f2": 2.0, "k": 0.1}}', ParameterError, "too large"),
    ("[" * 100000 + "]" * 100000, ProblemFileError, "not valid JSON"),
    ({"problem": "other", "gains": {"f1": 1.0, "f2": 2.0, "k": 0.1}}, ParameterError,
     "for problem 'other'"),
])
def test_load_gains_refuses_bad_files_in_one_line(tmp_path, content, error, match):
    p = _record(tmp_path, content)
    with pytest.raises(error, match=match) as info:
        synth.load_gains(p, problem="paper_table1")
    assert "\n" not in str(info.value)


def test_load_gains_refuses_missing_files_and_folders(tmp_path):
    with pytest.raises(ProblemFileError, match="cannot read"):
        synth.load_gains(tmp_path / "none.json")
    with pytest.raises(ProblemFileError, match="not a regular file"):
        synth.load_gains(tmp_path)
    big = tmp_path / "big.json"
    big.write_bytes(b" " * (2 << 20))
    with pytest.raises(ProblemFileError, match="more than"):
        synth.load_gains(big)


# --------------------------------------------------------------------------------------------
# closed_loop
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("K", [1000.0, 3000.0, 10000.0])
def test_closed_loop_is_the_loop_of_the_certificates(K):
    sys = synth.closed_loop(TABLE1, G, K)
    assert isinstance(sys, control.StateSpace) and sys.dt == 0
    assert list(sys.input_labels) == list(INPUTS) and list(sys.output_labels) == list(OUTPUTS)
    np.testing.assert_allclose(np.sort_complex(sys.poles()),
                               np.sort_complex(TABLE1.loop.roots(G, K)), rtol=1e-9)
    # a push of v rad/s is an impulse of area v on theta_dot: the same as theta_dot(0) = v
    t = np.linspace(0.0, 4.0, 801)
    by_ic = control.initial_response(sys, T=t, X0=[0.0, 0.1, 0.0, 0.0])
    by_impulse = control.impulse_response(sys[:, 0] * 0.1, T=t)
    np.testing.assert_allclose(np.squeeze(by_impulse.outputs), by_ic.outputs, atol=1e-12)
    zmp = by_ic.outputs[OUTPUTS.index("zmp")]
    assert zmp.max() > 0.0  # a forward push moves the ZMP towards the toe


def test_closed_loop_matches_the_time_response():
    from synth.analysis.time_response import Disturbance, time_response

    K = 1000.0
    r = time_response(TABLE1, G, K, disturbance=Disturbance(push=0.1), model="linear",
                      duration=3.0, samples=601)
    out = control.initial_response(synth.closed_loop(TABLE1, G, K), T=r.t,
                                   X0=[0.0, 0.1, 0.0, 0.0]).outputs
    for name in ("theta", "zmp", "ankle_torque"):
        np.testing.assert_allclose(out[OUTPUTS.index(name)], getattr(r, name), rtol=1e-7,
                                   atol=1e-9 * np.abs(getattr(r, name)).max())
    np.testing.assert_allclose(out[OUTPUTS.index("u")], r.acceleration, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("K", [1000.0, 1003.7159051303345, 10000.0])
def test_sampled_closed_loop_is_discrete_and_exact(K):
    sys = synth.closed_loop(SAMPLED, GS, K)
    assert sys.dt == SAMPLED.implementation.period
    assert list(sys.state_labels)[-1] == "u_prev"
    Phi = sampled_closed_loop_matrix(SAMPLED.robot, GS, K, SAMPLED.implementation)
    np.testing.assert_allclose(sys.A, Phi)
    rho = np.abs(sys.poles()).max()
    rate = sampled_decay_rates(SAMPLED.robot, GS, [K], SAMPLED.implementation)[0]
    assert -math.log(rho) / sys.dt == pytest.approx(rate, rel=1e-9)
    # the continuous closed loop sampled with its push: close to the held loop after a push
    t = np.arange(0, 601) * sys.dt
    u = np.zeros((2, t.size))
    u[0, 0] = 0.1
    held = control.forced_response(sys, T=t, U=u).outputs[OUTPUTS.index("zmp")]
    cont = control.initial_response(synth.closed_loop(TABLE1, GS, K), T=t,
                                    X0=[0.0, 0.1, 0.0, 0.0]).outputs[OUTPUTS.index("zmp")]
    assert abs(held.max() - cont.max()) < 0.15 * cont.max()


def test_closed_loop_with_lags_and_boxes():
    lagged = TABLE1.__class__(TABLE1.robot, TABLE1.interval, name="lagged",
                              actuator=synth.problem.lags.Lag(0.02, table="actuator"))
    sys = synth.closed_loop(lagged, G, 2000.0)
    assert sys.nstates == 5 and "u" in sys.state_labels
    np.testing.assert_allclose(np.sort_complex(sys.poles()),
                               np.sort_complex(Loop.compliant_sole(TABLE1.robot, actuator=0.02)
                                               .roots(G, 2000.0)), rtol=1e-8)
    with pytest.raises(ParameterError, match="states intervals"):
        synth.closed_loop(UNCERTAIN, G, 2000.0)
    sys = synth.closed_loop(UNCERTAIN, G, 2000.0, parameters={"M": 50.0, "l": 1.0})
    np.testing.assert_allclose(np.sort_complex(sys.poles()),
                               np.sort_complex(TABLE1.loop.roots(G, 2000.0)), rtol=1e-9)
    with pytest.raises(ParameterError, match="outside the problem's interval"):
        synth.closed_loop(UNCERTAIN, G, 2000.0, parameters={"M": 60.0, "l": 1.0})
    with pytest.raises(ParameterError, match="not intervals"):
        synth.closed_loop(TABLE1, G, 2000.0, parameters={"M": 50.0})
    with pytest.raises(ParameterError, match="positive stiffness"):
        synth.closed_loop(TABLE1, G, -1.0)


@pytest.mark.parametrize("problem", [TABLE1, SAMPLED], ids=["continuous", "sampled"])
def test_loop_transfer_closes_into_the_closed_loop(problem):
    K = 2500.0
    L = synth.loop_transfer(problem, G, K)
    closed = control.feedback(L, 1)
    np.testing.assert_allclose(np.sort_complex(closed.poles()),
                               np.sort_complex(synth.closed_loop(problem, G, K).poles()),
                               rtol=1e-7, atol=1e-9)
    num, den, dt = loop_polynomials(problem, G, K)
    assert dt == L.dt
    x = 0.3 + 0.7j
    assert np.polyval(num, x) / np.polyval(den, x) == pytest.approx(complex(L(x)), rel=1e-8)


def test_margins_agree_with_python_control_and_the_eigenvalues():
    m = loop_margins(TABLE1, G, n=6)
    for K, pm in zip(m.K, m.phase_margin, strict=True):
        assert pm == pytest.approx(control.stability_margins(synth.loop_transfer(TABLE1, G, K))[1],
                                   abs=1e-6)
    assert m.gain_down == 0.0 and math.isinf(m.gain_up)  # any loop gain is stable here
    ms = loop_margins(SAMPLED, GS, n=6)
    assert 0.0 < ms.gain_down < 1.0 < ms.gain_up < math.inf  # the held loop has both limits
    K = ms.gain_up_K
    for factor, stable in ((0.999, True), (1.001, False)):
        g = synth.Gains(GS.f1, GS.f2, GS.k * ms.gain_up * factor)
        assert (loop_decay_rates(SAMPLED, g, [K])[0] > 0) == stable


# --------------------------------------------------------------------------------------------
# roots of the loop that runs
# --------------------------------------------------------------------------------------------


def test_sampled_roots_are_the_equivalent_roots():
    Ks = np.array([1000.0, 4000.0, 10000.0])
    s = loop_roots(SAMPLED, GS, Ks)
    rates = sampled_decay_rates(SAMPLED.robot, GS, Ks, SAMPLED.implementation)
    np.testing.assert_allclose(-np.max(s.real, axis=-1), rates, rtol=1e-9)
    np.testing.assert_allclose(decay_rate_function(SAMPLED, Ks)(GS), rates, rtol=1e-6)
    pd = poles_at(SAMPLED, GS, 1003.7159051303345)
    assert pd.period == SAMPLED.implementation.period
    assert -pd.roots[0].real == pytest.approx(2.7497, abs=2e-4)  # the certified headline
    d = worst_damping(SAMPLED, GS, n=40)
    assert d.ratio < worst_damping(TABLE1, GS, n=40).ratio  # the hold and delay cost damping


def test_outside_curve_locates_the_boundary():
    c = outside_curve(TABLE1, G, label="s", n=60)
    assert c.boundary_K == pytest.approx(737.9110918, rel=1e-8)  # Eq. 30 of these gains
    assert c.stiff_rate == pytest.approx(3.1253, abs=1e-3)
    assert c.rate_at(1000.0) == pytest.approx(3.1264, abs=1e-3)
