"""Theorem 4 of Gomez: LMI (9) for the delay-based joint controller, its h_max and the bound mu.

One joint's error dynamics (eq. (3)) x' = A x + B u + eta, x = [e, e'], with

    A = [[0, 1], [a1, a2]],  B = [0, b1]^T,  ||eta(t)|| <= m,

closed by u = k1 x1(t) + k2 x1(t - h) (eq. (4)/(12)) gives eq. (5) with

    A0 = [[0, 1], [a1 + b1 k1, a2]],  A1 = [[0, 0], [b1 k2, 0]],  E = A0 + A1.

Theorem 4: if P > 0 and r > 0 satisfy

    L(P, r) := M(P, r) + 2 sigma diag(P, 0) < 0,                                        (9)
    M(P, r) = [[E^T P + P E + R, -P B], [-B^T P, -r exp(-2 sigma h)]],  R = diag(0, h^2 r k2^2),

the closed loop is mu-practically stable for every mu > m ||P|| / (sigma lambda_min(P)).

Facts used below (all follow from the form of L):
  * L is linear and *homogeneous* in (P, r): (P, r) feasible => (c P, c r) feasible for c > 0.
    So a normalisation (trace P = 1, or P >= I) loses nothing.
  * For fixed (P, r, k1, k2, sigma), L is non-decreasing in h (R grows with h^2 and
    -r exp(-2 sigma h) grows with h), so the set of h where (9) is feasible is an interval
    (0, h_max): bisection on h is exact up to its tolerance.
  * The bound m ||P|| / (sigma lambda_min(P)) = m cond(P) / sigma does not involve r and is
    invariant under scaling, so min over feasible (P, r) of cond(P) is the convex SDP
    min gamma s.t. I <= P <= gamma I, L(P, r) <= -eps I (no bisection needed).

For the motor joints of Sec. 3: a1 = 0, a2 = -B_m/J_m, b1 = -r_m K_m/J_m and
eta = [0, r_m^2 tau / J_m], so m = r_m^2 sup|tau| / J_m (see delay_plant.motor_joints).

Solvers: Clarabel by default; SCS as an independent cross-check. Each solve builds a fresh
problem; every result's certificate is the largest eigenvalue of L recomputed in numpy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import cvxpy as cp
import numpy as np
from numpy.typing import ArrayLike, NDArray

from delay_tools.dde.search import bracket_and_bisect
from delay_tools.errors import LmiArgumentError, LmiError

FloatArray = NDArray[np.float64]

DEFAULT_SOLVER = 'CLARABEL'
_OK = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


def _real(name: str, value: float, *, positive: bool = False, nonneg: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise LmiArgumentError(f'{name} must be a real number, got {value!r}') from None
    if not np.isfinite(x):
        raise LmiArgumentError(f'{name} must be finite, got {value!r}')
    if positive and not x > 0:
        raise LmiArgumentError(f'{name} must be > 0, got {value!r}')
    if nonneg and x < 0:
        raise LmiArgumentError(f'{name} must be >= 0, got {value!r}')
    return x


def _sym2(name: str, P: ArrayLike) -> FloatArray:
    arr = np.asarray(P, dtype=np.float64)
    if arr.shape != (2, 2) or not np.all(np.isfinite(arr)):
        raise LmiArgumentError(f'{name} must be a finite 2x2 matrix, got shape {arr.shape}')
    if abs(arr[0, 1] - arr[1, 0]) > 1e-9 * (1.0 + np.abs(arr).max()):
        raise LmiArgumentError(f'{name} must be symmetric, got {arr.tolist()}')
    return 0.5 * (arr + arr.T)


def closed_loop_matrices(
    k1: float, k2: float, *, a1: float, a2: float, b1: float
) -> tuple[FloatArray, FloatArray]:
    """(A0, A1) of eq. (5), each (2, 2), for gains k1, k2 and plant coefficients a1, a2, b1."""
    k1, k2 = _real('k1', k1), _real('k2', k2)
    a1, a2, b1 = _real('a1', a1), _real('a2', a2), _real('b1', b1)
    A0 = np.array([[0.0, 1.0], [a1 + b1 * k1, a2]])
    A1 = np.array([[0.0, 0.0], [b1 * k2, 0.0]])
    return A0, A1


def theorem4_matrices(
    k1: float, k2: float, *, a1: float, a2: float, b1: float
) -> tuple[FloatArray, FloatArray]:
    """(E, B) of Theorem 4: E = A0 + A1 (2, 2), B = [0, b1]^T (2, 1)."""
    A0, A1 = closed_loop_matrices(k1, k2, a1=a1, a2=a2, b1=b1)
    return A0 + A1, np.array([[0.0], [float(b1)]])


def hurwitz_margin(k1: float, k2: float, sigma: float, *, a1: float, a2: float, b1: float) -> float:
    """max Re eig(E + sigma I), 1/s; E + sigma I is Hurwitz iff the result is < 0."""
    sigma = _real('sigma', sigma)
    E, _ = theorem4_matrices(k1, k2, a1=a1, a2=a2, b1=b1)
    return float(np.max(np.linalg.eigvals(E).real) + sigma)


def lmi_matrix(
    P: ArrayLike, r: float, k1: float, k2: float, sigma: float, h: float,
    *, a1: float, a2: float, b1: float,
) -> FloatArray:
    """The 3x3 matrix L(P, r) = M(P, r) + 2 sigma diag(P, 0) of LMI (9), in numpy.

    Args:
        P: 2x2 symmetric matrix.
        r: the functional's scalar r (not the gear ratio).
        k1, k2: gains (V/rad for the motor joints).
        sigma: decay parameter, 1/s (> 0).
        h: delay, s (> 0).
        a1, a2, b1: plant coefficients of eq. (3).
    """
    P = _sym2('P', P)
    r = _real('r', r)
    sigma, h = _real('sigma', sigma, positive=True), _real('h', h, positive=True)
    E, B = theorem4_matrices(k1, k2, a1=a1, a2=a2, b1=b1)
    k2 = float(k2)
    top = E.T @ P + P @ E + 2.0 * sigma * P + np.diag([0.0, h * h * r * k2 * k2])
    off = -P @ B
    corner = np.array([[-r * np.exp(-2.0 * sigma * h)]])
    L = np.block([[top, off], [off.T, corner]])
    return np.asarray(0.5 * (L + L.T), dtype=np.float64)


def check_theorem4(
    P: ArrayLike, r: float, k1: float, k2: float, sigma: float, h: float,
    *, a1: float, a2: float, b1: float,
) -> float:
    """Largest eigenvalue of L(P, r) (LMI (9)); (9) holds iff it is < 0 (and P > 0, r > 0).

    Use it to check a printed (P, r). See :func:`lmi_matrix` for the arguments.
    """
    return float(np.linalg.eigvalsh(lmi_matrix(P, r, k1, k2, sigma, h, a1=a1, a2=a2, b1=b1)).max())


@dataclass(frozen=True)
class Theorem4Result:
    """Outcome of :func:`solve_theorem4`."""

    feasible: bool            #: status optimal, certificate < -eps and P > 0, r > 0
    P: FloatArray | None      #: 2x2, normalised to trace(P) = 1 (None if the solver gave none)
    r: float | None           #: the functional's r for that P
    status: str               #: cvxpy status
    solver: str               #: solver used
    certificate: float        #: largest eigenvalue of L(P, r) recomputed in numpy (inf if none)
    margin: float             #: solver's optimal t (L <= t I); nan if not solved
    min_eig_P: float          #: smallest eigenvalue of P (nan if none)


def _lmi_expr(P: cp.Variable, r: cp.Variable, E: FloatArray, B: FloatArray, k2: float,
              sigma: float, h: float) -> Any:
    e22 = np.array([[0.0, 0.0], [0.0, 1.0]])
    top = E.T @ P + P @ E + 2.0 * sigma * P + (h * h * k2 * k2) * r * e22
    off = -P @ B
    corner = cp.reshape(-np.exp(-2.0 * sigma * h) * r, (1, 1), order='C')
    L = cp.bmat([[top, off], [off.T, corner]])
    return 0.5 * (L + L.T)


def _solve(problem: cp.Problem, solver: str, solver_opts: Mapping[str, Any] | None) -> None:
    try:
        problem.solve(solver=solver, **dict(solver_opts or {}))
    except cp.error.SolverError as exc:
        raise LmiError(f'solver {solver} failed: {exc}') from exc


def solve_theorem4(
    k1: float, k2: float, sigma: float, h: float, *, a1: float, a2: float, b1: float,
    eps: float = 1e-7, solver: str = DEFAULT_SOLVER, solver_opts: Mapping[str, Any] | None = None,
) -> Theorem4Result:
    """Search (P, r) satisfying LMI (9) by maximising its margin.

    Solves  min t  s.t.  L(P, r) <= t I,  P >= eps I,  trace(P) = 1  (the normalisation loses
    nothing because L is homogeneous in (P, r)). (9) is declared feasible when the solver reports
    an optimum and the numpy certificate lambda_max(L(P, r)) < -eps with P > 0, r > 0.

    Args:
        k1, k2: gains; sigma: decay parameter (1/s, > 0); h: delay (s, > 0).
        a1, a2, b1: plant coefficients of eq. (3).
        eps: strictness margin (relative to trace(P) = 1), >= 0.
        solver: cvxpy solver name ('CLARABEL' default, 'SCS' for a cross-check).
        solver_opts: extra keyword arguments for ``problem.solve``.

    Raises:
        LmiArgumentError: bad argument; LmiError: the solver raised.
    """
    sigma, h = _real('sigma', sigma, positive=True), _real('h', h, positive=True)
    eps = _real('eps', eps, nonneg=True)
    E, B = theorem4_matrices(k1, k2, a1=a1, a2=a2, b1=b1)
    P = cp.Variable((2, 2), symmetric=True)
    r = cp.Variable()
    t = cp.Variable()
    L = _lmi_expr(P, r, E, B, float(k2), sigma, h)
    problem = cp.Problem(cp.Minimize(t), [L << t * np.eye(3), P >> eps * np.eye(2), cp.trace(P) == 1])
    _solve(problem, solver, solver_opts)
    status = str(problem.status)
    if status not in _OK or P.value is None or r.value is None:
        return Theorem4Result(False, None, None, status, solver, float('inf'), float('nan'),
                              float('nan'))
    Pv = 0.5 * (np.asarray(P.value) + np.asarray(P.value).T)
    rv = float(r.value)
    cert = check_theorem4(Pv, rv, k1, k2, sigma, h, a1=a1, a2=a2, b1=b1)
    min_eig = float(np.linalg.eigvalsh(Pv).min())
    feasible = status == cp.OPTIMAL and cert < -eps and min_eig > 0 and rv > 0
    return Theorem4Result(feasible, Pv, rv, status, solver, cert, float(t.value),  # type: ignore[arg-type]
                          min_eig)


@dataclass(frozen=True)
class MaxHSearch:
    """Outcome of :func:`max_h_search` (delays in s)."""

    h_max: float              #: the answer of :func:`max_h`: h_cap if capped, else h_feasible
    h_feasible: float         #: largest h found feasible (0.0 if not even 1e-9 s is)
    h_infeasible: float       #: smallest h found infeasible (h_cap when capped)
    capped: bool              #: (9) is still feasible at h_cap
    solves: int               #: LMI solves made
    certificates: Mapping[float, float]   #: h -> numpy certificate of the solve at h


def max_h_search(
    k1: float, k2: float, sigma: float, *, a1: float, a2: float, b1: float,
    h_start: float = 0.1, h_cap: float = 100.0, tol: float = 1e-4, eps: float = 1e-7,
    solver: str = DEFAULT_SOLVER,
) -> MaxHSearch:
    """The bisection of :func:`max_h`, with its bracket, its solve count and the certificates.

    Brackets by halving/doubling from ``h_start`` (s), then bisects until the bracket is < tol
    (s) (:func:`delay_tools.dde.search.bracket_and_bisect`).

    Raises:
        LmiArgumentError: bad argument; LmiError: the solver raised.
    """
    h_start = _real('h_start', h_start, positive=True)
    h_cap = _real('h_cap', h_cap, positive=True)
    tol = _real('tol', tol, positive=True)
    certificates: dict[float, float] = {}
    solves = 0

    def ok(h: float) -> bool:
        nonlocal solves
        solves += 1
        res = solve_theorem4(k1, k2, sigma, h, a1=a1, a2=a2, b1=b1, eps=eps, solver=solver)
        certificates[h] = res.certificate
        return bool(res.feasible)

    lo, hi, capped = bracket_and_bisect(ok, start=h_start, cap=h_cap, tol=tol)
    return MaxHSearch(h_cap if capped else lo, lo, hi, capped, solves, certificates)


def max_h(
    k1: float, k2: float, sigma: float, *, a1: float, a2: float, b1: float,
    h_start: float = 0.1, h_cap: float = 100.0, tol: float = 1e-4, eps: float = 1e-7,
    solver: str = DEFAULT_SOLVER,
) -> float:
    """Largest delay h (s) for which LMI (9) is feasible, by bisection (feasible set is (0, h_max)).

    Brackets by halving/doubling from ``h_start``, then bisects until the bracket is < tol
    (absolute, s). Returns the largest h found feasible (a lower bound within tol of h_max),
    0.0 when (9) is infeasible even at h = 1e-9 s (e.g. E + sigma I not Hurwitz), and h_cap when
    it is still feasible there (see :func:`max_h_search` for the bracket and the solve count).

    Raises:
        LmiArgumentError: bad argument; LmiError: the solver raised.
    """
    return max_h_search(k1, k2, sigma, a1=a1, a2=a2, b1=b1, h_start=h_start, h_cap=h_cap,
                        tol=tol, eps=eps, solver=solver).h_max


def mu_bound(P: ArrayLike, r: float, m_bound: float, *, sigma: float) -> float:
    """Theorem 4's practical-stability radius: mu > m ||P|| / (sigma lambda_min(P)).

    Returns the infimum m lambda_max(P) / (sigma lambda_min(P)) (units of x, rad for e).
    r does not enter the bound; it is checked (> 0) because (P, r) is one certificate.
    The bound is meaningful only if (P, r) satisfies LMI (9) (see :func:`check_theorem4`).

    Args:
        P: 2x2 symmetric positive definite; r: the functional's r (> 0);
        m_bound: bound m on ||eta(t)|| (>= 0); sigma: decay parameter (1/s, > 0).

    Raises:
        LmiArgumentError: P not positive definite, r <= 0, m_bound < 0 or sigma <= 0.
    """
    P = _sym2('P', P)
    _real('r', r, positive=True)
    m_bound = _real('m_bound', m_bound, nonneg=True)
    sigma = _real('sigma', sigma, positive=True)
    eig = np.linalg.eigvalsh(P)
    if not eig[0] > 0:
        raise LmiArgumentError(f'P must be positive definite, eigenvalues {eig.tolist()}')
    return float(m_bound * eig[-1] / (sigma * eig[0]))


@dataclass(frozen=True)
class MinMuResult:
    """Outcome of :func:`min_mu`."""

    feasible: bool            #: status optimal and certificate < 0 with P > 0
    mu: float                 #: m cond(P) / sigma for the returned P (inf if infeasible)
    cond: float               #: cond(P) recomputed in numpy (inf if infeasible)
    P: FloatArray | None      #: 2x2, normalised to lambda_min(P) >= 1
    r: float | None
    status: str
    solver: str
    certificate: float        #: lambda_max(L(P, r)) recomputed in numpy


def min_mu(
    k1: float, k2: float, sigma: float, h: float, m_bound: float,
    *, a1: float, a2: float, b1: float, eps: float = 1e-7, solver: str = DEFAULT_SOLVER,
    solver_opts: Mapping[str, Any] | None = None,
) -> MinMuResult:
    """Smallest Theorem-4 bound mu = m cond(P) / sigma over (P, r) satisfying LMI (9).

    Convex formulation (exact by homogeneity of (9) and scale invariance of cond(P)):
    min gamma  s.t.  I <= P <= gamma I,  L(P, r) <= -eps I.  Then mu_min = m gamma* / sigma
    (reported from the returned P, recomputed in numpy). eps is relative to lambda_min(P) >= 1.

    Raises:
        LmiArgumentError: bad argument; LmiError: the solver raised.
    """
    sigma, h = _real('sigma', sigma, positive=True), _real('h', h, positive=True)
    m_bound = _real('m_bound', m_bound, nonneg=True)
    eps = _real('eps', eps, nonneg=True)
    E, B = theorem4_matrices(k1, k2, a1=a1, a2=a2, b1=b1)
    P = cp.Variable((2, 2), symmetric=True)
    r = cp.Variable()
    gamma = cp.Variable()
    L = _lmi_expr(P, r, E, B, float(k2), sigma, h)
    eye2 = np.eye(2)
    problem = cp.Problem(cp.Minimize(gamma),
                         [P >> eye2, P << gamma * eye2, L << -eps * np.eye(3)])
    _solve(problem, solver, solver_opts)
    status = str(problem.status)
    if status not in _OK or P.value is None or r.value is None:
        return MinMuResult(False, float('inf'), float('inf'), None, None, status, solver,
                           float('inf'))
    Pv = 0.5 * (np.asarray(P.value) + np.asarray(P.value).T)
    rv = float(r.value)
    cert = check_theorem4(Pv, rv, k1, k2, sigma, h, a1=a1, a2=a2, b1=b1)
    eig = np.linalg.eigvalsh(Pv)
    feasible = status == cp.OPTIMAL and cert < 0 and eig[0] > 0 and rv > 0
    if not feasible:
        return MinMuResult(False, float('inf'), float('inf'), Pv, rv, status, solver, cert)
    cond = float(eig[-1] / eig[0])
    return MinMuResult(True, m_bound * cond / sigma, cond, Pv, rv, status, solver, cert)
