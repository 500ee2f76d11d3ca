"""Problem builders shared by the tests (the rockit habit): one place that makes robots,
intervals and problems, so every test file draws from the same, realistic families."""

from __future__ import annotations

import math
import os
import random
import sys

import pytest

# Some CI images set PYTHONDONTWRITEBYTECODE=1. A test run starts many Python processes
# (pytest-xdist workers, `synth` subprocesses, study fork servers); without bytecode caches
# each one compiles synth from source again, and pytest rewrites every test module's asserts
# again in each worker: about 6 s of CPU per worker and 0.4 s per subprocess. The caches land
# in the clone's __pycache__ folders (ignored by git).
sys.dont_write_bytecode = False
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)

from synth.model.parameters import Robot, StiffnessInterval  # noqa: E402
from synth.problem import Problem  # noqa: E402


def random_robot(rng: random.Random) -> Robot:
    """A plausible humanoid: 20-120 kg, COM 0.5-1.3 m high, link inertia near M l^2."""
    M = rng.uniform(20.0, 120.0)
    l = rng.uniform(0.5, 1.3)
    return Robot(M=M, g=9.81, l=l, J1=M * l * l * rng.uniform(0.8, 1.2), J2=rng.uniform(0.05, 2.0))


def random_problem(rng: random.Random, *, max_ratio: float = 30.0) -> Problem:
    """A random robot on a random feasible interval: K_min in (1.05, 5) Mgl, K_max/K_min up to
    ``max_ratio``."""
    robot = random_robot(rng)
    lo = robot.Mgl * rng.uniform(1.05, 5.0)
    hi = lo * math.exp(rng.uniform(0.0, math.log(max_ratio)))
    return Problem(robot, StiffnessInterval(lo, hi), name="random")


@pytest.fixture
def paper_problem() -> Problem:
    """The seed paper's robot on K in [1000, 10000] N m/rad."""
    return Problem.paper()


@pytest.fixture
def paper_robot() -> Robot:
    """The seed paper's robot (Table 1)."""
    return Robot.paper()
