"""Every exception synth raises on purpose.

Input errors subclass :class:`ValueError`; failures of a numerical method subclass
:class:`RuntimeError`. Each message says what was expected, what arrived and how to fix it.
"""

from __future__ import annotations

__all__ = [
    "CertificateError",
    "ExecutionError",
    "GoalsNotMetError",
    "InfeasibleIntervalError",
    "ParameterError",
    "ProblemFileError",
    "SolverError",
    "SynthError",
    "SynthInputError",
]


class SynthError(Exception):
    """Base class of every error synth raises on purpose."""


class SynthInputError(SynthError, ValueError):
    """Bad input: a parameter, option or file that synth cannot use as given."""


class ParameterError(SynthInputError):
    """A robot parameter, gain, interval or option has a value synth cannot use."""


class InfeasibleIntervalError(ParameterError):
    """A stiffness interval reaches down to M*g*l or below, where no gains stabilise the loop."""


class ProblemFileError(SynthInputError):
    """A problem or study file is missing, unreadable or has the wrong shape."""


class SolverError(SynthError, RuntimeError):
    """A numerical solver did not produce a usable answer.

    Parameters
    ----------
    message : str
        What failed and what to try.
    status : object, optional
        The :class:`synth.status.SolverStatus` (or other status) that caused the failure.
    """

    def __init__(self, message: str, *, status: object = None) -> None:
        super().__init__(message)
        self.status = status


class GoalsNotMetError(SolverError):
    """No gains were found that meet every design goal; the message and :attr:`achievable` say
    what is achievable (each failing goal optimised with the other goals held, certified).

    Parameters
    ----------
    message : str
        What failed, the best achievable values, and what to relax.
    achievable : tuple, optional
        One record per failing goal (:class:`synth.synthesis.goals.Achievable`).
    status : object, optional
        The solver status.
    """

    def __init__(self, message: str, *, achievable: tuple = (), status: object = None) -> None:
        super().__init__(message, status=status)
        self.achievable = achievable


class CertificateError(SynthError, RuntimeError):
    """An exact or convex certificate could not be established for numbers synth meant to report."""


class ExecutionError(SynthError, RuntimeError):
    """The machinery that runs the work failed, not the mathematics: a worker process died, a
    Dask task or scheduler failed, or a results folder is locked or cannot be written.

    Parameters
    ----------
    message : str
        What failed and what to try.
    """
