"""Formulations: the CasADi nonlinear programs (and, later, the cvxpy convex programs)."""
