"""The sum-of-squares program (cvxpy, Clarabel) behind the box certificate.

For a polynomial ``D(t)`` on the unit box ``[0, 1]^n`` the program maximises ``gamma`` with::

    D(t) - gamma = s0(t) + sum_h s_h(t) h(t),   h in {t_i, 1 - t_i} and their pairwise products

where ``s0`` and ``s_h`` are SOS (Gram matrices ``G >= 0``; order 1 uses scalar multipliers
``lambda >= 0`` for the products, a Handelman-type certificate). The Gram bases are the
monomials of total degree up to the order whose degree in coordinate ``i`` is at most
``ceil(deg_i(D) / 2)``; any basis gives a valid proof, and this one keeps the program small.

The program only *proposes* a certificate. :mod:`synth.analysis.box_certificate` re-checks the
returned Gram matrices and multipliers in exact rational arithmetic before anything is called
certified. One parametrised program per (n, order, caps) is built and cached per process.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from synth.model.multipoly import Poly

__all__ = ["SOSProgram", "SOSProof", "gram_caps", "solve_sos", "sos_program"]

def monomials(n: int, deg: int) -> list[tuple[int, ...]]:
    """Exponent tuples of the monomials in ``n`` variables of total degree at most ``deg``.

    Parameters
    ----------
    n : int
        Number of variables.
    deg : int
        Largest total degree.

    Returns
    -------
    list of tuple of int
        Sorted by degree, then lexicographically from the largest exponent.
    """
    out = [e for e in itertools.product(range(deg + 1), repeat=n) if sum(e) <= deg]
    return sorted(out, key=lambda e: (sum(e), tuple(-x for x in e)))


def _generators(n: int, order: int) -> list[Poly]:
    """Box constraints ``t_i >= 0``, ``1 - t_i >= 0`` and products of two of them.

    Order 1 (scalar multipliers) uses every distinct pairwise product (Handelman degree 2);
    higher orders, whose multipliers are SOS polynomials, use only ``t_i (1 - t_i)`` (Putinar),
    to keep the program small.
    """
    lin: list[Poly] = []
    for i in range(n):
        t = Poly.affine(0, 1, i, n)
        lin += [t, 1 - t]
    if order == 1:
        pairs = [lin[i] * lin[j] for i in range(len(lin)) for j in range(i + 1, len(lin))]
    else:
        pairs = [lin[2 * i] * lin[2 * i + 1] for i in range(n)]
    return lin + pairs


@dataclass(frozen=True)
class _Block:
    """One multiplier: ``h(t) * z(t)^T G z(t)`` (``size == 1``: a scalar ``lambda >= 0``)."""

    h: Poly
    basis: tuple[tuple[int, ...], ...]

    @property
    def size(self) -> int:
        return len(self.basis)


class SOSProgram:
    """The parametrised cvxpy program for a number of coordinates, an order and Gram caps.

    Parameters
    ----------
    n : int
        Number of box coordinates.
    order : int
        SOS order (multipliers of degree up to ``2 * order``).
    caps : tuple of int
        Largest degree of each coordinate in the Gram bases.
    """

    def __init__(self, n: int, order: int, caps: tuple[int, ...]) -> None:
        import cvxpy as cp
        import scipy.sparse as sp

        self.n, self.order = n, order

        def capped(deg: int) -> tuple[tuple[int, ...], ...]:
            return tuple(e for e in monomials(n, deg)
                         if all(x <= c for x, c in zip(e, caps, strict=True)))

        blocks = [_Block(Poly.constant(1, n), capped(order))]
        sub = capped(order - 1)
        blocks += [_Block(h, sub) for h in _generators(n, order)]
        self.blocks = blocks
        support = {(0,) * n}
        for blk in blocks:
            for zi in blk.basis:
                for zj in blk.basis:
                    for eh in blk.h.terms:
                        support.add(tuple(x + y + z for x, y, z in zip(zi, zj, eh, strict=True)))
        self.monos = sorted(support, key=lambda e: (sum(e), tuple(-x for x in e)))
        self.index = {e: i for i, e in enumerate(self.monos)}
        m = len(self.monos)
        self.fpar = cp.Parameter(m, name="d3")
        self.gamma = cp.Variable(name="gamma")
        self.grams: list[Any] = []
        self.A: list[Any] = []
        for blk in blocks:
            rows: list[int] = []
            cols: list[int] = []
            vals: list[int] = []
            s = blk.size
            for i, zi in enumerate(blk.basis):
                for j, zj in enumerate(blk.basis):
                    for eh, ch in blk.h.terms.items():
                        e = tuple(x + y + z for x, y, z in zip(zi, zj, eh, strict=True))
                        rows.append(self.index[e])
                        cols.append(i + j * s)
                        vals.append(ch)
            A = sp.coo_matrix((vals, (rows, cols)), shape=(m, s * s)).tocsr()
            self.A.append(A)
        expr = 0
        self.lam = None
        scalar = [i for i, b in enumerate(blocks) if b.size == 1 and i > 0]
        self.scalar = scalar
        if scalar:
            self.lam = cp.Variable(len(scalar), nonneg=True, name="lam")
            B = sp.hstack([self.A[i] for i in scalar]).tocsr()
            expr = expr + B @ self.lam
        self.gram_blocks = [i for i in range(len(blocks)) if i not in scalar]
        for i in self.gram_blocks:
            s = blocks[i].size
            G = cp.Variable((s, s), PSD=True, name=f"G{i}")
            self.grams.append(G)
            expr = expr + self.A[i] @ cp.vec(G, order="F")
        e0 = np.zeros(m)
        e0[self.index[(0,) * n]] = 1.0
        cons = [expr + self.gamma * e0 == self.fpar]
        self.problem = cp.Problem(cp.Maximize(self.gamma), cons)


@functools.lru_cache(maxsize=16)
def sos_program(n: int, order: int, caps: tuple[int, ...] | None = None) -> SOSProgram:
    """The process-wide :class:`SOSProgram` for these sizes.

    Parameters
    ----------
    n : int
        Number of box coordinates.
    order : int
        SOS order.
    caps : tuple of int, optional
        Largest degree of each coordinate in the Gram bases (default ``order`` each).

    Returns
    -------
    SOSProgram
        A cached program.
    """
    return SOSProgram(n, order, caps if caps is not None else (order,) * n)


def gram_caps(d: Poly, order: int) -> tuple[int, ...]:
    """Per-coordinate degree caps of the Gram bases: ``ceil(deg_i(d) / 2)``, at most ``order``.

    Any basis gives a valid proof; a smaller one a smaller program.

    Parameters
    ----------
    d : Poly
        The polynomial to certify.
    order : int
        SOS order.

    Returns
    -------
    tuple of int
        One cap per coordinate.
    """
    return tuple(min(order, -(-d.degree_in(i) // 2)) for i in range(d.n))


_CLARABEL_OPTIONS = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10,
                     "max_iter": 200}


def _run_solver(problem: Any) -> str:
    """Solve with Clarabel (explicitly) and return the cvxpy status string."""
    import warnings

    import cvxpy as cp

    with warnings.catch_warnings():
        # cvxpy warns on inaccurate solutions; their values are only candidates, re-checked.
        warnings.filterwarnings("ignore", message="Solution may be inaccurate")
        problem.solve(solver=cp.CLARABEL, **_CLARABEL_OPTIONS)
    return str(problem.status)


@dataclass(frozen=True)
class SOSProof:
    """A candidate certificate from the conic solver (floats; re-checked before any use).

    Parameters
    ----------
    gamma : float
        Lower bound of the scaled polynomial claimed by the solver.
    grams : tuple of numpy.ndarray
        Symmetrised Gram matrices, one per SOS block.
    lam : numpy.ndarray
        Scalar multipliers (order 1).
    scale : float
        Exact power of two the polynomial was scaled by.
    caps : tuple of int or None, optional
        Gram caps of the program used.
    """

    gamma: float
    grams: tuple[np.ndarray, ...]
    lam: np.ndarray
    scale: float
    caps: tuple[int, ...] | None = None


def solve_sos(d3: Poly, order: int) -> tuple[str, SOSProof | None, str]:
    """Solve the SOS program for ``d3`` (float coefficients).

    Parameters
    ----------
    d3 : Poly
        The polynomial whose lower bound on the unit box is wanted.
    order : int
        SOS order.

    Returns
    -------
    status : str
        The cvxpy status (or ``"degree"``, ``"zero"``, ``"error"``).
    proof : SOSProof or None
        The candidate certificate whenever the solver returned values, whatever its status
        (``optimal``, ``optimal_inaccurate``, ``user_limit``): a candidate is never a proof, the
        exact re-check of :mod:`synth.analysis.box_certificate` decides.
    reason : str
        Why there is no proof (empty otherwise).
    """
    import cvxpy as cp

    n = d3.n
    caps = gram_caps(d3, order)
    prog = sos_program(n, order, caps)
    vec = np.zeros(len(prog.monos))
    for e, c in d3.terms.items():
        i = prog.index.get(e)
        if i is None:
            return ("degree", None, f"D3 (degree {d3.degree}) has a monomial {e} outside "
                    f"the order-{order} SOS program; raise order")
        vec[i] = float(c)
    big = float(np.max(np.abs(vec))) if vec.size else 0.0
    if big == 0.0:
        return ("zero", None, "D3 vanishes identically")
    scale = 2.0 ** -math.ceil(math.log2(big))  # exact power of two
    prog.fpar.value = vec * scale
    for var in prog.problem.variables():  # values only ever from this solve
        var.value = None
    try:
        status = _run_solver(prog.problem)
    except (cp.error.SolverError, ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        return ("error", None, f"solver error: {exc}")
    if prog.gamma.value is None or any(G.value is None for G in prog.grams) or (
            prog.lam is not None and prog.lam.value is None):
        return (status, None, f"solver status {status!r} with no solution")
    grams = tuple(0.5 * (G.value + G.value.T) for G in prog.grams)
    lam = np.asarray(prog.lam.value, dtype=float) if prog.lam is not None else np.zeros(0)
    gamma = float(prog.gamma.value)
    if not (math.isfinite(gamma) and all(np.all(np.isfinite(G)) for G in grams)
            and np.all(np.isfinite(lam))):
        return ("error", None, "solver returned non-finite values")
    return (status, SOSProof(gamma, grams, lam, scale, caps), "")

