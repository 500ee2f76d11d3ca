"""Check that every certified number in a results table is backed by the exact test.

For each row with gains, :func:`recertify` rebuilds the robot, interval and gains from the
stored float64 values and

1. runs the exact interval test (:func:`~synth.analysis.certificate.shifted_hurwitz_on_interval`,
   rational arithmetic) at the stored ``certified_decay_rate``: it must pass, i.e. every
   closed-loop root lies left of ``-certified_decay_rate`` for every K in the interval;
2. runs it at the stored ``refuted_decay_rate``: it must fail;
3. for ``certified``/``limited`` rows, checks the rate is positive (robust stability).

So the stored rate is proven for exactly the stored gains, independently of how the row was
produced.

A row with an actuator or sensor lag (a finite ``ta`` or ``ts``) states a loop of order 5 or
6: its rates are re-derived by the exact any-order certificate
(:func:`~synth.analysis.certificate.certify_interval`) from the stored numbers, and the stored
``certified_decay_rate`` must not exceed the re-derived certified rate (so every root lies
left of it too), nor the stored ``refuted_decay_rate`` fall below the re-derived refuted rate
(so some root lies at or right of it).

The check sees only the row: the robot, interval, gains and time constants it stores. Rows of
a base problem with an ``[uncertainty]`` box, a lag interval or an ``[implementation]`` are
certified over more than the row states and are not re-checked faithfully here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pyarrow as pa

__all__ = ["RecertifyReport", "recertify"]


@dataclass(frozen=True, slots=True)
class RecertifyReport:
    """Outcome of :func:`recertify`.

    Parameters
    ----------
    checked : int
        Rows with gains that were checked.
    failures : tuple of (int, str)
        ``(case, reason)`` for every row whose stored numbers the exact test does not back.
    """

    checked: int
    failures: tuple[tuple[int, str], ...]

    @property
    def ok(self) -> bool:
        """Whether every checked row is backed by the exact test."""
        return not self.failures


def recertify(table: pa.Table) -> RecertifyReport:
    """Re-run the exact test on every row that has gains.

    Parameters
    ----------
    table : pyarrow.Table
        Rows (columns of :data:`~synth.studies.results.SCHEMA`).

    Returns
    -------
    RecertifyReport
        Rows checked and the failures (empty when all are backed).
    """
    from synth.analysis.certificate import certify_interval, shifted_hurwitz_on_interval
    from synth.model.loop import Loop
    from synth.model.parameters import ROBOT_PARAMETERS, Gains, Robot, StiffnessInterval

    failures = []
    checked = 0
    for r in table.to_pylist():
        if not all(math.isfinite(r[k]) for k in ("f1", "f2", "k", "certified_decay_rate")):
            continue
        checked += 1
        robot = Robot(**{p.name: r[p.name] for p in ROBOT_PARAMETERS})
        interval = StiffnessInterval(r["K_min"], r["K_max"])
        gains = Gains(f1=r["f1"], f2=r["f2"], k=r["k"])
        ta, ts = (_lag(r.get(name)) for name in ("ta", "ts"))
        if ta is not None or ts is not None:
            cert = certify_interval(Loop.compliant_sole(robot, actuator=ta, sensor=ts), gains,
                                    interval)
            if not r["certified_decay_rate"] <= cert.decay_rate:
                failures.append((r["case"], "the exact certificate of the row's loop proves "
                                            "less than the stored certified rate"))
                continue
            if not r["refuted_decay_rate"] >= cert.refuted_rate:
                failures.append((r["case"], "the exact certificate of the row's loop does not "
                                            "refute the stored refuted rate"))
                continue
        elif not shifted_hurwitz_on_interval(robot, gains, interval, r["certified_decay_rate"]):
            failures.append((r["case"], "exact test fails at the stored certified rate"))
            continue
        elif shifted_hurwitz_on_interval(robot, gains, interval, r["refuted_decay_rate"]):
            failures.append((r["case"], "exact test passes at the stored refuted rate"))
            continue
        if r["status"] in ("certified", "limited") and not r["certified_decay_rate"] > 0.0:
            failures.append((r["case"], "status says certified but the rate is not positive"))
    return RecertifyReport(checked=checked, failures=tuple(failures))


def _lag(x: float | None) -> float | None:
    """A stored time constant, s, or None (NaN or null: no lag)."""
    return None if x is None or math.isnan(x) else float(x)
