"""``python -m delay_tools gomez …``: Theorem 4 of Gomez (LMI (9)) and the exact DDE analysis.

Sub-subcommands (one joint of the PUMA example, Table 1; defaults are the paper's Sec. 3 tuning
k1, k2 per joint, sigma = 0.2 1/s, h = 0.1 s):

    gomez check   LMI (9) at a given (P, r) (default: the paper's printed P, r)
    gomez solve   search (P, r) for LMI (9) (all joints by default), optionally write a gains file
    gomez max-h   largest h for which LMI (9) is feasible (bisection)
    gomez mu      Theorem 4's practical-stability radius mu at the printed P and its minimum
    gomez tune    the paper's tuning method (step 1: E + sigma I Hurwitz; steps 2-3: LMI (9))
    gomez exact   rightmost characteristic roots, exact stable h range, decay >= sigma h range

Every ``*_result`` function below is the ROS-free core of one sub-subcommand: it returns a
JSON-ready dict (numbers in SI units, listed under ``units``) and is what ``reproduce_gomez``
uses. ``--json`` prints exactly one JSON object on stdout; messages go to stderr.

Exit codes: 0 done (``check``: the (P, r) satisfies (9)); 1 the certificate asked for does not
exist (``check``: (P, r) violates (9); ``solve``/``tune``/``mu``: (9) infeasible; ``max-h``:
infeasible even for h -> 0), or a solver / gains-file failure; 2 bad arguments (the message
names the parameter). ``exact`` always exits 0 after a completed analysis.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
import time
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from delay_plant.motor_joints import (
    MODEL_NAME, PUMA_DELAY, PUMA_GAINS, PUMA_JOINTS, PUMA_SIGMA, MotorJointParams,
    disturbance_bound, error_dynamics_coefficients)

from delay_tools.errors import GainsFileError, LmiError

if TYPE_CHECKING:
    from delay_tools.dde import roots as dde_roots
    from delay_tools.lmi import gomez as gomez_lmi

__all__ = ['PAPER_PRINTED', 'add_parsers', 'check_result', 'crossing_analysis',
           'decay_h_intervals', 'exact_result', 'joint_problem', 'main', 'max_h_result',
           'mu_result', 'solve_result', 'tune_result']

FloatArray = NDArray[np.float64]


class _LazyModule:
    """A sibling module imported on first attribute access.

    ``gomez_lmi`` imports cvxpy (~2.5 s) and ``dde_roots`` scipy: building the project's parser
    (``add_parsers``) must not pay for that on every command.
    """

    def __init__(self, name: str) -> None:
        self._name = name
        self._module: ModuleType | None = None

    def __getattr__(self, attr: str) -> Any:
        if self._module is None:
            self._module = importlib.import_module(self._name)
        return getattr(self._module, attr)


if not TYPE_CHECKING:
    gomez_lmi = _LazyModule('delay_tools.lmi.gomez')
    dde_roots = _LazyModule('delay_tools.dde.roots')

#: (P, r) printed in Sec. 3 of the paper for joint 1 and joint 2 (sigma = 0.2, h = 0.1).
PAPER_PRINTED: dict[int, tuple[tuple[tuple[float, float], tuple[float, float]], float]] = {
    1: (((1.550, 0.5096), (0.5096, 0.4584)), 1.0665),
    2: (((4.3420, 0.1300), (0.1300, 0.4258)), 0.0265),
}
LAW_NAME = 'delay_based'
DEFAULT_SOLVER = 'CLARABEL'    #: = gomez_lmi.DEFAULT_SOLVER (not imported here: see _LazyModule)
DEFAULT_TAU_BOUND = 1.0        #: N m, sup |tau(t)| of the paper's tau(t) = sin(10 t)
DEFAULT_H_SCAN = 6.0           #: s, end of the exact decay-rate scan
DEFAULT_N_SCAN = 60            #: steps of that scan (0.1 s)
SOLVERS = ('CLARABEL', 'SCS')

#: Units of the JSON fields (P, r and the LMI eigenvalues are scale-free: (9) is homogeneous).
UNITS: dict[str, str] = {
    'k1': 'V/rad', 'k2': 'V/rad', 'sigma': '1/s', 'h': 's', 'd': 's', 'eps': '1',
    'P': '1 (scale-free)', 'r': '1 (scale-free)', 'lmi_max_eig': '1 (scale of P)',
    'certificate': '1 (scale of P)', 'hurwitz_margin': '1/s', 'h_max': 's', 'seconds': 's',
    'tau_bound': 'N m', 'm': 'rad/s^2', 'mu': 'rad (bound on ||[e, de/dt]||)',
    'cond': '1', 'roots': '1/s', 'crossing_frequencies': 'rad/s', 'crossing_delays': 's',
    'K_min': 'V/rad', 'K_crit': 'V/rad', 'sigma_limit': '1/s',
}

EXACT_EQUATION = ('x = [e, de/dt]; x\'(t) = A x(t) + B k1 C x(t - d) + B k2 C x(t - h - d), '
                  'A = [[0, 1], [a1, a2]], B = [0, b1]^T, C = [1, 0] (the controller\'s '
                  'position samples, current and intentionally delayed, both arrive d late; '
                  'd = 0 is eq. (5) x\' = A0 x + A1 x(t - h), A0 = A + B k1 C, A1 = B k2 C)')


class ArgumentProblem(ValueError):
    """A command-line value is out of range (the message names the parameter)."""


# ---------------------------------------------------------------------------------- core


@dataclass(frozen=True)
class JointProblem:
    """One PUMA joint's error dynamics (eq. (3)) and the gains/design of Theorem 4."""

    joint: int                  #: 1-based joint number (Table 1 row)
    params: MotorJointParams
    a1: float                   #: 1/s^2
    a2: float                   #: 1/s
    b1: float                   #: rad/(V s^2)

    @property
    def coeffs(self) -> dict[str, float]:
        """Keyword arguments a1, a2, b1 for :mod:`gomez_lmi`."""
        return {'a1': self.a1, 'a2': self.a2, 'b1': self.b1}

    @property
    def paper_gains(self) -> tuple[float, float]:
        """The paper's (k1, k2), V/rad."""
        return PUMA_GAINS[self.joint - 1]

    @property
    def printed(self) -> tuple[FloatArray, float]:
        """The paper's printed (P, r)."""
        P, r = PAPER_PRINTED[self.joint]
        return np.array(P, dtype=np.float64), float(r)

    def closed_loop(self, k1: float, k2: float) -> tuple[FloatArray, FloatArray]:
        """(A0, A1) of eq. (5)."""
        return gomez_lmi.closed_loop_matrices(k1, k2, **self.coeffs)


def joint_problem(joint: int) -> JointProblem:
    """The :class:`JointProblem` of PUMA joint ``joint`` (1 or 2, Table 1).

    Raises:
        ArgumentProblem: no such joint.
    """
    if joint not in (1, 2) or isinstance(joint, bool):
        raise ArgumentProblem(f'--joint must be 1 or 2, got {joint!r}')
    params = PUMA_JOINTS[joint - 1]
    a1, a2, b1 = error_dynamics_coefficients(params)
    return JointProblem(joint, params, a1, a2, b1)


def _f(x: float | None) -> float | None:
    """JSON-safe float (None for nan/inf)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _mat(P: FloatArray | None) -> list[list[float]] | None:
    return None if P is None else [[float(v) for v in row] for row in np.asarray(P)]


def check_result(jp: JointProblem, *, k1: float, k2: float, sigma: float, h: float,
                 P: FloatArray, r: float, source: str = 'paper') -> dict[str, Any]:
    """LMI (9) at a given (P, r): its largest eigenvalue and the verdict.

    Returns:
        dict with ``lmi_max_eig`` (< 0 needed), ``P_min_eig``, ``satisfies`` (bool: (9) holds
        with P > 0, r > 0), ``verdict`` ('satisfies' / 'violates') and ``reason``.
    """
    lmax = gomez_lmi.check_theorem4(P, r, k1, k2, sigma, h, **jp.coeffs)
    pmin = float(np.linalg.eigvalsh(np.asarray(P, dtype=np.float64)).min())
    reasons = []
    if not lmax < 0:
        reasons.append(f'largest eigenvalue of LMI (9) is {lmax:+.6g} >= 0')
    if not pmin > 0:
        reasons.append(f'P is not positive definite (smallest eigenvalue {pmin:.6g})')
    if not r > 0:
        reasons.append(f'r = {r:g} is not > 0')
    ok = not reasons
    return {'joint': jp.joint, 'k1': float(k1), 'k2': float(k2), 'sigma': float(sigma),
            'h': float(h), 'P': _mat(P), 'r': float(r), 'source': source,
            'lmi_max_eig': lmax, 'P_min_eig': pmin, 'satisfies': ok,
            'verdict': 'satisfies' if ok else 'violates',
            'reason': 'LMI (9) < 0 with P > 0, r > 0' if ok else '; '.join(reasons)}


def solve_result(jp: JointProblem, *, k1: float, k2: float, sigma: float, h: float,
                 eps: float = 1e-7, solver: str = DEFAULT_SOLVER) -> dict[str, Any]:
    """Solve LMI (9) for (P, r) (trace P = 1) and recompute its certificate in numpy.

    Raises:
        LmiError: the solver failed; LmiArgumentError: bad argument.
    """
    t0 = time.perf_counter()
    res = gomez_lmi.solve_theorem4(k1, k2, sigma, h, **jp.coeffs, eps=eps, solver=solver)
    seconds = time.perf_counter() - t0
    return {'joint': jp.joint, 'k1': float(k1), 'k2': float(k2), 'sigma': float(sigma),
            'h': float(h), 'eps': float(eps), 'feasible': bool(res.feasible), 'P': _mat(res.P),
            'r': _f(res.r), 'certificate': _f(res.certificate), 'margin': _f(res.margin),
            'P_min_eig': _f(res.min_eig_P), 'status': res.status, 'solver': res.solver,
            'seconds': seconds}


def max_h_result(jp: JointProblem, *, k1: float, k2: float, sigma: float,
                 eps: float = 1e-7, solver: str = DEFAULT_SOLVER,
                 h_start: float = 0.1, h_cap: float = 100.0, tol: float = 1e-4) -> dict[str, Any]:
    """Largest h (s) with LMI (9) feasible, with the number of solves and the time taken.

    The bracketing and bisection are those of :func:`gomez_lmi.max_h` (same steps, same
    result), counted here: halve/double from ``h_start``, then bisect to ``tol`` (s).
    ``h_max`` is the largest h found feasible, ``h_infeasible`` the smallest found infeasible
    (None if the cap was reached); 0.0 when (9) fails even at h = 1e-9 s.
    """
    h_start = float(h_start)
    h_cap = float(h_cap)
    count = 0
    last: dict[float, float] = {}

    def ok(h: float) -> bool:
        nonlocal count
        count += 1
        res = gomez_lmi.solve_theorem4(k1, k2, sigma, h, **jp.coeffs, eps=eps, solver=solver)
        last[h] = res.certificate
        return bool(res.feasible)

    t0 = time.perf_counter()
    lo, hi, capped = gomez_lmi.bracket_and_bisect(ok, start=h_start, cap=h_cap, tol=tol)
    seconds = time.perf_counter() - t0
    return {'joint': jp.joint, 'k1': float(k1), 'k2': float(k2), 'sigma': float(sigma),
            'eps': float(eps), 'solver': solver, 'tol': float(tol), 'h_cap': h_cap,
            'h_max': float(h_cap if capped else lo),
            'h_infeasible': None if capped or lo == 0.0 and hi <= 1e-9 else float(hi),
            'capped': capped, 'feasible': lo > 0.0,
            'certificate_at_h_max': _f(last.get(lo)) if lo > 0.0 else None,
            'solves': count, 'seconds': seconds}


def mu_result(jp: JointProblem, *, k1: float, k2: float, sigma: float, h: float,
              tau_bound: float = DEFAULT_TAU_BOUND, P: FloatArray | None = None,
              r: float | None = None, eps: float = 1e-7,
              solver: str = DEFAULT_SOLVER) -> dict[str, Any]:
    """Theorem 4's mu = m ||P|| / (sigma lambda_min(P)) at a given P and its minimum over (9).

    m = r_m^2 tau_bound / J_m (rad/s^2) bounds ||eta(t)|| (``disturbance_bound``). ``P``,
    ``r`` default to the paper's printed values; ``mu_given`` is reported even when that pair
    does not satisfy (9) (then ``given_is_certificate`` is false and it bounds nothing).
    """
    Pp, rp = jp.printed
    source = 'paper' if P is None and r is None else 'user'
    P = Pp if P is None else np.asarray(P, dtype=np.float64)
    r = rp if r is None else float(r)
    m = disturbance_bound(jp.params, tau_bound)
    chk = check_result(jp, k1=k1, k2=k2, sigma=sigma, h=h, P=P, r=r, source=source)
    mu_given = (gomez_lmi.mu_bound(P, r, m, sigma=sigma)
                if chk['P_min_eig'] > 0 and r > 0 else None)
    t0 = time.perf_counter()
    best = gomez_lmi.min_mu(k1, k2, sigma, h, m, **jp.coeffs, eps=eps, solver=solver)
    seconds = time.perf_counter() - t0
    return {'joint': jp.joint, 'k1': float(k1), 'k2': float(k2), 'sigma': float(sigma),
            'h': float(h), 'tau_bound': float(tau_bound), 'm': m,
            'given_source': source, 'P_given': _mat(P), 'r_given': float(r),
            'mu_given': _f(mu_given), 'given_lmi_max_eig': chk['lmi_max_eig'],
            'given_is_certificate': chk['satisfies'],
            'feasible': bool(best.feasible), 'mu_min': _f(best.mu), 'cond_min': _f(best.cond),
            'P_min': _mat(best.P), 'r_min': _f(best.r), 'certificate': _f(best.certificate),
            'status': best.status, 'solver': best.solver, 'seconds': seconds}


#: Tuning grid: total gain K = k1 + k2 as multiples of K_min, and the delayed share k2 / K.
TUNE_K_FACTORS = (1.25, 1.5, 2.0, 3.0, 4.0, 6.0, 10.0, 20.0)
TUNE_SHARES = (0.1, 0.2, 0.3, 0.4, 0.5)


def tune_result(jp: JointProblem, *, sigma: float, h: float,
                tau_bound: float = DEFAULT_TAU_BOUND, eps: float = 1e-7,
                solver: str = DEFAULT_SOLVER) -> dict[str, Any]:
    """The paper's tuning method (Sec. 3) as a small search.

    Step 1: E has characteristic polynomial s^2 - a2 s - a1 - b1 (k1 + k2), so E + sigma I is
    Hurwitz iff sigma < -a2/2 (= B_m / 2 J_m, trace E is fixed by the plant) and
    K = k1 + k2 > K_min = (sigma^2 + a2 sigma - a1) / b1 (b1 < 0). Candidates: K on
    ``TUNE_K_FACTORS`` x K_min plus the critically damped K_crit, each split as
    k2 = share K for ``TUNE_SHARES`` (k1, k2 > 0), kept if ``hurwitz_margin`` < 0.
    Steps 2-3: LMI (9) at the given h for each candidate (as min-mu problems: feasible iff (9)
    is). Chosen: the feasible candidate with the smallest Theorem-4 bound mu (tightest
    guaranteed error; the ranking does not depend on tau_bound), then re-solved by
    :func:`solve_result` for its (P, r).
    """
    t0 = time.perf_counter()
    sigma_limit = -jp.a2 / 2.0
    out: dict[str, Any] = {'joint': jp.joint, 'sigma': float(sigma), 'h': float(h),
                           'tau_bound': float(tau_bound), 'sigma_limit': sigma_limit,
                           'K_min': None, 'K_crit': None, 'candidates': 0, 'hurwitz': 0,
                           'feasible_candidates': 0, 'found': False, 'k1': None, 'k2': None,
                           'hurwitz_margin': None, 'mu_min': None, 'lmi': None}
    pk1, pk2 = jp.paper_gains
    out['paper_gains'] = {
        'k1': pk1, 'k2': pk2,
        'hurwitz_margin': gomez_lmi.hurwitz_margin(pk1, pk2, sigma, **jp.coeffs)}
    if not jp.b1 < 0:
        raise ArgumentProblem(f'tune needs b1 < 0, got {jp.b1!r}')
    if not sigma < sigma_limit:
        out['reason'] = (f'sigma = {sigma:g} 1/s >= B_m/(2 J_m) = {sigma_limit:.6g} 1/s: '
                         'E + sigma I cannot be Hurwitz for any gains (trace E = -B_m/J_m)')
        out['seconds'] = time.perf_counter() - t0
        return out
    K_min = (sigma * sigma + jp.a2 * sigma - jp.a1) / jp.b1
    K_crit = (jp.a2 * jp.a2 / 4.0 + jp.a1) / (-jp.b1)
    base = K_min if K_min > 0 else max(K_crit, 1e-6) / 4.0
    totals = sorted({base * f for f in TUNE_K_FACTORS} | ({K_crit} if K_crit > K_min else set()))
    m = disturbance_bound(jp.params, tau_bound)
    best: tuple[float, float, float, float] | None = None       # (mu, K, k1, k2)
    n_cand = n_hurwitz = n_feasible = 0
    for K in totals:
        for share in TUNE_SHARES:
            k1, k2 = (1.0 - share) * K, share * K
            n_cand += 1
            if not gomez_lmi.hurwitz_margin(k1, k2, sigma, **jp.coeffs) < 0:
                continue
            n_hurwitz += 1
            res = gomez_lmi.min_mu(k1, k2, sigma, h, m, **jp.coeffs, eps=eps, solver=solver)
            if not res.feasible:
                continue
            n_feasible += 1
            if best is None or res.mu < best[0]:
                best = (res.mu, K, k1, k2)
    out.update({'K_min': K_min, 'K_crit': K_crit, 'candidates': n_cand, 'hurwitz': n_hurwitz,
                'feasible_candidates': n_feasible})
    pm = gomez_lmi.min_mu(pk1, pk2, sigma, h, m, **jp.coeffs, eps=eps, solver=solver)
    out['paper_gains'].update({'lmi_feasible': bool(pm.feasible), 'mu_min': _f(pm.mu)})
    if best is None:
        out['reason'] = f'LMI (9) infeasible at h = {h:g} s for every candidate'
    else:
        mu, _, k1, k2 = best
        out.update({'found': True, 'k1': k1, 'k2': k2, 'mu_min': mu,
                    'hurwitz_margin': gomez_lmi.hurwitz_margin(k1, k2, sigma, **jp.coeffs),
                    'lmi': solve_result(jp, k1=k1, k2=k2, sigma=sigma, h=h, eps=eps,
                                        solver=solver)})
        if not out['lmi']['feasible']:
            out['found'] = False
            out['reason'] = 'the chosen gains passed min-mu but not solve_theorem4'
    out['seconds'] = time.perf_counter() - t0
    return out


# ---------------------------------------------------------------------------------- exact


def _exact_terms(jp: JointProblem, k1: float, k2: float, h: float, d: float
                 ) -> tuple[FloatArray, list[dde_roots.DelayTerm]]:
    A = np.array([[0.0, 1.0], [jp.a1, jp.a2]])
    T1 = np.array([[0.0, 0.0], [jp.b1 * k1, 0.0]])
    T2 = np.array([[0.0, 0.0], [jp.b1 * k2, 0.0]])
    return A, [(T1, float(d)), (T2, float(h) + float(d))]


def crossing_analysis(jp: JointProblem, *, k1: float, k2: float, d: float = 0.0,
                      h_cap: float = DEFAULT_H_SCAN, n_grid: int = 20000) -> dict[str, Any]:
    """Exact imaginary-axis crossings in h of the equation of ``EXACT_EQUATION``.

    Characteristic function p(s) + q(s) exp(-s h) with p(s) = s^2 - a2 s - a1 - b1 k1 e^{-s d},
    q(s) = -b1 k2 e^{-s d}. A root s = j w (w > 0) exists for some h iff |p(j w)| = |b1 k2|;
    such w lie in (0, W], W the positive root of W^2 - |a2| W - |a1| - |b1| (|k1| + |k2|) = 0.
    They are found as sign changes of |p(j w)|^2 - (b1 k2)^2 on ``n_grid`` points of (0, 1.05 W]
    refined by Brent's method (a tangential, double crossing frequency can be missed). Each w
    gives the crossing delays h_k = h_0 + 2 pi k / w >= 0 with exp(-j w h_0) = -p(j w)/q(j w),
    and the direction sign Re ds/dh there (+1: a root pair moves right). Counting unstable
    roots from h = 0 (new roots of a retarded equation come from Re s = -inf) gives the exact
    stable intervals in [0, h_cap] (Cooke and van den Driessche's method).

    Returns:
        dict: ``crossing_frequencies`` (rad/s), ``crossing_delays`` (s, sorted, <= h_cap),
        ``directions`` (+1/-1 per delay), ``unstable_at_h0`` (number of roots with Re s > 0 at
        h = 0), ``root_at_zero`` (s = 0 is a root for every h), ``stable_intervals`` (list of
        [start, end] s; an end equal to h_cap means "at least up to h_cap"), and
        ``h_stable_max`` (end of the interval starting at 0; None when the loop is stable for
        every h >= 0; 0.0 when it is not stable at h = 0).
    """
    from scipy.optimize import brentq

    a1, a2, b1 = jp.a1, jp.a2, jp.b1
    d = float(d)
    qabs = abs(b1 * k2)

    def p(s: complex | NDArray[np.complex128]) -> Any:
        return s * s - a2 * s - a1 - b1 * k1 * np.exp(-s * d)

    def f(w: float | FloatArray) -> Any:
        return np.abs(p(1j * np.asarray(w))) ** 2 - qabs ** 2

    c = abs(a1) + abs(b1) * (abs(k1) + abs(k2))
    W = 0.5 * (abs(a2) + math.sqrt(a2 * a2 + 4.0 * c))
    n = max(int(n_grid), int(40 * W * d) + 1)
    grid = np.linspace(W * 1e-9, 1.05 * W + 1e-9, n)
    vals = f(grid)
    freqs: list[float] = []
    for i in range(n - 1 if qabs > 0 else 0):        # k2 = 0: the loop does not depend on h
        if vals[i] == 0.0:
            freqs.append(float(grid[i]))
        elif vals[i] * vals[i + 1] < 0:
            freqs.append(float(brentq(lambda w: float(f(w)), grid[i], grid[i + 1],
                                      xtol=1e-14, rtol=1e-14)))
    root_at_zero = abs(a1 + b1 * (k1 + k2)) <= 1e-12 * (1.0 + abs(a1) + abs(b1 * (k1 + k2)))
    A, terms0 = _exact_terms(jp, k1, k2, 0.0, d)
    roots0 = dde_roots.rightmost_roots(A, terms0, n_roots=8, re_min=0.0)
    unstable0 = int(np.sum(roots0.real > 0))
    if root_at_zero:
        unstable0 = max(unstable0, 1)
    events: list[tuple[float, int, float]] = []      # (h, direction, w)
    first: float | None = None                       # smallest crossing delay (any h)
    for w in freqs:
        s = 1j * w
        qv = -b1 * k2 * np.exp(-s * d)
        h0 = float(np.mod(-np.angle(-p(s) / qv), 2.0 * np.pi) / w)   # exp(-s h0) = -p/q
        first = h0 if first is None else min(first, h0)
        dp = 2.0 * s - a2 + b1 * k1 * d * np.exp(-s * d)
        dq = b1 * k2 * d * np.exp(-s * d)
        k = 0
        while h0 + 2.0 * np.pi * k / w <= h_cap:
            hk = h0 + 2.0 * np.pi * k / w
            e = np.exp(-s * hk)
            dsdh = s * qv * e / (dp + (dq - hk * qv) * e)
            events.append((hk, 1 if dsdh.real > 0 else -1, w))
            k += 1
    events.sort()
    intervals: list[list[float]] = []
    count = unstable0
    start: float | None = 0.0 if count == 0 else None
    for hk, direction, _ in events:
        count = max(count + 2 * direction, 0)
        if count > 0 and start is not None:
            if hk > start:
                intervals.append([start, hk])
            start = None
        elif count == 0 and start is None:
            start = hk
    if start is not None:
        intervals.append([start, float(h_cap)])
    h_stable_max = 0.0 if unstable0 > 0 else first
    return {'equation': EXACT_EQUATION, 'crossing_frequencies': freqs,
            'crossing_delays': [e[0] for e in events], 'directions': [e[1] for e in events],
            'unstable_at_h0': unstable0, 'root_at_zero': bool(root_at_zero),
            'stable_intervals': intervals, 'h_stable_max': h_stable_max,
            'h_cap': float(h_cap), 'frequency_bound': W}


def decay_h_intervals(jp: JointProblem, *, k1: float, k2: float, d: float, sigma: float,
                      h_scan: float = DEFAULT_H_SCAN, n_scan: int = DEFAULT_N_SCAN,
                      tol: float = 1e-9, guard: float = 0.1) -> dict[str, Any]:
    """Delays h in [0, h_scan] with every root at Re s < -sigma (decay rate >= sigma).

    Scan of alpha(h) + sigma (alpha = spectral abscissa, ``dde_roots``) at n_scan + 1 equal
    steps, each sign change refined by Brent's method to ``tol`` (s); a window narrower than
    h_scan / n_scan can be missed (as in :func:`dde_roots.stability_h_range`, which this equals
    for d = 0). ``h_decay_sigma_max`` is the end of the interval that starts at h = 0 (0.0 if
    h = 0 already fails; h_scan if it reaches the end of the scan: a lower bound then).
    """
    from scipy.optimize import brentq

    re_min = -float(sigma) - float(guard)

    def g(h: float) -> float:
        A, terms = _exact_terms(jp, k1, k2, h, d)
        try:
            alpha = dde_roots.spectral_abscissa(A, terms, re_min=re_min)
        except dde_roots.DdeError:
            alpha = dde_roots.spectral_abscissa(A, terms)
        return alpha + sigma

    grid = np.linspace(0.0, float(h_scan), int(n_scan) + 1)
    vals = [g(float(h)) for h in grid]
    intervals: list[list[float]] = []
    start: float | None = 0.0 if vals[0] < 0 else None
    for i in range(1, grid.size):
        lo, hi = float(grid[i - 1]), float(grid[i])
        if (vals[i - 1] < 0) != (vals[i] < 0):
            cross = hi if vals[i] == 0.0 else lo if vals[i - 1] == 0.0 else float(
                brentq(g, lo, hi, xtol=tol))
            if vals[i] < 0:
                start = cross
            elif start is not None:
                intervals.append([start, cross])
                start = None
    if start is not None:
        intervals.append([start, float(h_scan)])
    first = intervals[0][1] if intervals and intervals[0][0] == 0.0 else 0.0
    return {'sigma': float(sigma), 'decay_intervals': intervals, 'h_decay_sigma_max': first,
            'reaches_scan_end': bool(intervals and intervals[-1][1] == float(h_scan)
                                     and first == float(h_scan)),
            'h_scan': float(h_scan), 'n_scan': int(n_scan), 'scan_step': float(h_scan) / n_scan}


def exact_result(jp: JointProblem, *, k1: float, k2: float, h: float, d: float = 0.0,
                 sigma: float = PUMA_SIGMA, h_scan: float = DEFAULT_H_SCAN,
                 n_scan: int = DEFAULT_N_SCAN, n_roots: int = 4) -> dict[str, Any]:
    """Rightmost roots at h, exact stable h range and the decay >= sigma h range.

    See ``EXACT_EQUATION``, :func:`crossing_analysis` and :func:`decay_h_intervals`.
    """
    t0 = time.perf_counter()
    A, terms = _exact_terms(jp, k1, k2, h, d)
    roots = dde_roots.rightmost_roots(A, terms, n_roots=n_roots)
    alpha = float(roots[0].real)
    cross = crossing_analysis(jp, k1=k1, k2=k2, d=d, h_cap=h_scan)
    decay = decay_h_intervals(jp, k1=k1, k2=k2, d=d, sigma=sigma, h_scan=h_scan, n_scan=n_scan)
    out = {'joint': jp.joint, 'k1': float(k1), 'k2': float(k2), 'h': float(h), 'd': float(d),
           'sigma': float(sigma), 'equation': EXACT_EQUATION,
           'roots': [[float(z.real), float(z.imag)] for z in roots],
           'spectral_abscissa': alpha, 'stable': alpha < 0, 'decay_at_least_sigma': alpha < -sigma}
    out.update({k: v for k, v in cross.items() if k != 'equation'})
    out.update({k: v for k, v in decay.items() if k != 'sigma'})
    out['seconds'] = time.perf_counter() - t0
    return out


# ---------------------------------------------------------------------------------- parsers


def _common(p: argparse.ArgumentParser, *, joint_all: bool = False, h: bool = True,
            solver: bool = True) -> None:
    if joint_all:
        p.add_argument('--joint', default='all', choices=('1', '2', 'all'),
                       help='PUMA joint of Table 1, or all (default all)')
        gains_help = (' (one value, or one per joint comma-separated with --joint all; write '
                      '--k1=-3,215 when the list starts with a minus sign)')
    else:
        p.add_argument('--joint', required=True, choices=('1', '2'),
                       help='PUMA joint of Table 1 (1 or 2)')
        gains_help = ''
    p.add_argument('--k1', metavar='V_PER_RAD',
                   help='gain on e(t), V/rad (default: the paper\'s, 3 for joint 1 and 215 for '
                   f'joint 2){gains_help}')
    p.add_argument('--k2', metavar='V_PER_RAD',
                   help='gain on e(t - h), V/rad (default: the paper\'s, 2 for joint 1 and 53 '
                   f'for joint 2){gains_help}')
    p.add_argument('--sigma', metavar='PER_S',
                   help=f'decay parameter sigma, 1/s, > 0 (default {PUMA_SIGMA:g})')
    if h:
        p.add_argument('--h', metavar='S',
                       help=f'intentional delay h, s, > 0 (default {PUMA_DELAY:g})')
    if solver:
        p.add_argument('--eps', metavar='EPS', help='strictness margin of LMI (9), >= 0 '
                       '(relative to the normalisation of P; default 1e-7)')
        p.add_argument('--solver', default=DEFAULT_SOLVER, type=str.upper,
                       choices=SOLVERS, help='cvxpy solver (default CLARABEL; SCS to '
                       'cross-check)')
    p.add_argument('--json', action='store_true', help='print one JSON object on stdout')


def _pr_options(p: argparse.ArgumentParser) -> None:
    p.add_argument('--P', dest='P', metavar='P11,P12,P22',
                   help='symmetric 2x2 P of the functional (8), comma-separated (default: the '
                   'paper\'s printed P for the joint)')
    p.add_argument('--r', dest='r', metavar='R', help='the functional\'s r > 0 (default: the '
                   'paper\'s printed r for the joint)')


def add_parsers(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``gomez`` subcommand (with its sub-subcommands) to ``subparsers``."""
    fmt = argparse.RawDescriptionHelpFormatter
    g = subparsers.add_parser(
        'gomez', help='Theorem 4 of Gomez (LMI (9)) and exact DDE analysis for the PUMA joints',
        formatter_class=fmt,
        description='Delay-based independent joint control (Gomez): LMI (9) of Theorem 4 for '
        'one PUMA joint (Table 1), its largest feasible delay, the practical-stability bound '
        'mu, the tuning method, a gains file for the delay_based controller, and the exact '
        'characteristic-root analysis. Defaults: the paper\'s Sec. 3 tuning (k1, k2) = (3, 2) '
        'for joint 1, (215, 53) for joint 2, sigma = 0.2 1/s, h = 0.1 s.',
        epilog='exit codes: 0 done / certificate holds, 1 certificate does not exist or '
        'failure, 2 bad arguments')
    sub = g.add_subparsers(dest='gomez_command', required=True, metavar='COMMAND')

    c = sub.add_parser('check', help='largest eigenvalue of LMI (9) at a given (P, r)',
                       description='Evaluate LMI (9) at a given (P, r) (default: the paper\'s '
                       'printed values) and say whether it is satisfied (all eigenvalues < 0, '
                       'P > 0, r > 0). Exit 0 satisfies, 1 violates.')
    _common(c, solver=False)
    _pr_options(c)

    s = sub.add_parser('solve', help='find (P, r) satisfying LMI (9); write a gains file',
                       description='Solve LMI (9) for (P, r) (trace P = 1) for one joint or all '
                       'joints; the certificate is the largest eigenvalue of (9) recomputed in '
                       'numpy. --gains-out (with --joint all) writes the gains file of the '
                       'delay_based controller: k1, k2 per joint (V/rad), h (s), sigma (1/s), '
                       'P_jointN, r_jointN and the certificates. Exit 1 if any joint is '
                       'infeasible (then no file is written).')
    _common(s, joint_all=True)
    s.add_argument('--gains-out', metavar='FILE', help='write the gains file (YAML) here '
                   '(needs --joint all)')
    s.add_argument('--overwrite', action='store_true', help='replace an existing gains file')

    m = sub.add_parser('max-h', help='largest h for which LMI (9) is feasible (bisection)',
                       description='Bracket by halving/doubling from --h-start, then bisect '
                       'to --tol. Reports h_max (s), the first infeasible h found, the number '
                       'of solves and the time taken (s).')
    _common(m, h=False)
    m.add_argument('--tol', metavar='S', help='bisection tolerance, s (default 1e-4)')
    m.add_argument('--h-start', metavar='S', help='first delay tried, s (default 0.1)')
    m.add_argument('--h-cap', metavar='S', help='largest delay tried, s (default 100)')

    u = sub.add_parser('mu', help='practical-stability bound mu at the printed P and its minimum',
                       description='Theorem 4: mu > m ||P|| / (sigma lambda_min(P)), rad (a '
                       'bound on ||[e, de/dt]||), with m = r_m^2 tau_bound / J_m (rad/s^2) '
                       'bounding the disturbance eta. Reports mu at the given (default printed) '
                       'P and the minimum over every (P, r) satisfying (9).')
    _common(u)
    _pr_options(u)
    u.add_argument('--tau-bound', metavar='NM', help='sup |tau(t)| of the load torque, N m '
                   f'(default {DEFAULT_TAU_BOUND:g}: the paper\'s sin(10 t))')

    t = sub.add_parser('tune', help="the paper's tuning method (E + sigma I Hurwitz, then (9))",
                       description='Step 1: candidate gains k1, k2 > 0 with E + sigma I Hurwitz '
                       '(k1 + k2 on a grid of multiples of the smallest such total gain K_min, '
                       'plus the critically damped K_crit; k2 / (k1 + k2) in 0.1 .. 0.5). '
                       'Steps 2-3: LMI (9) at h for each; report the feasible candidate with the '
                       'smallest guaranteed bound mu, its (P, r), and the paper\'s gains for '
                       'comparison. Exit 1 if nothing is found.')
    t.add_argument('--joint', required=True, choices=('1', '2'), help='PUMA joint (1 or 2)')
    t.add_argument('--sigma', required=True, metavar='PER_S', help='decay parameter, 1/s, > 0')
    t.add_argument('--h', metavar='S', help=f'intentional delay, s, > 0 (default {PUMA_DELAY:g})')
    t.add_argument('--tau-bound', metavar='NM', help='sup |tau(t)|, N m, for mu (default 1)')
    t.add_argument('--eps', metavar='EPS', help='strictness margin of (9), >= 0 (default 1e-7)')
    t.add_argument('--solver', default=DEFAULT_SOLVER, type=str.upper,
                   choices=SOLVERS, help='cvxpy solver (default CLARABEL)')
    t.add_argument('--json', action='store_true', help='print one JSON object on stdout')

    e = sub.add_parser('exact', help='rightmost roots, exact stable h range, decay >= sigma range',
                       formatter_class=fmt,
                       description='Exact analysis of the closed loop (beyond the paper):\n  '
                       + EXACT_EQUATION + '\nRightmost characteristic roots at h (1/s); the '
                       'exact stable h range from the imaginary-axis crossings (s); the h range '
                       'with decay rate >= sigma from a scan of [0, --h-scan] refined by Brent\'s '
                       'method (s).')
    _common(e, solver=False)
    e.add_argument('--d', metavar='S', help='extra measurement delay d, s, >= 0 (default 0)')
    e.add_argument('--h-scan', metavar='S', help='end of the h scan, s, > 0 (default '
                   f'{DEFAULT_H_SCAN:g})')
    e.add_argument('--n-scan', metavar='N', help='scan steps, >= 2 (default '
                   f'{DEFAULT_N_SCAN})')
    e.add_argument('--n-roots', metavar='N', help='roots to report, >= 1 (default 4)')


# ---------------------------------------------------------------------------------- parsing


def _num(name: str, text: str | None, default: float, *, positive: bool = False,
         nonneg: bool = False) -> float:
    if text is None:
        return float(default)
    try:
        x = float(text)
    except (TypeError, ValueError):
        raise ArgumentProblem(f'{name} must be a number, got {text!r}') from None
    if not math.isfinite(x):
        raise ArgumentProblem(f'{name} must be finite, got {text!r}')
    if positive and not x > 0:
        raise ArgumentProblem(f'{name} must be > 0, got {text!r}')
    if nonneg and x < 0:
        raise ArgumentProblem(f'{name} must be >= 0, got {text!r}')
    return x


def _int(name: str, text: str | None, default: int, minimum: int) -> int:
    if text is None:
        return default
    try:
        x = int(text)
    except (TypeError, ValueError):
        raise ArgumentProblem(f'{name} must be an integer, got {text!r}') from None
    if x < minimum:
        raise ArgumentProblem(f'{name} must be >= {minimum}, got {text!r}')
    return x


def _values(name: str, text: str | None, defaults: Sequence[float]) -> list[float]:
    """One value per entry of ``defaults`` from 'x' (broadcast) or 'x1,x2,...'."""
    if text is None:
        return [float(v) for v in defaults]
    parts = [t.strip() for t in str(text).split(',')]
    vals = [_num(name, t, 0.0) for t in parts]
    if len(vals) == 1:
        return vals * len(defaults)
    if len(vals) != len(defaults):
        raise ArgumentProblem(f'{name} needs 1 or {len(defaults)} comma-separated values, got '
                              f'{len(vals)} ({text!r})')
    return vals


def _gains(args: argparse.Namespace, joints: Sequence[int]) -> tuple[list[float], list[float]]:
    d1 = [PUMA_GAINS[j - 1][0] for j in joints]
    d2 = [PUMA_GAINS[j - 1][1] for j in joints]
    if len(joints) == 1:
        k1 = [_num('--k1', args.k1, d1[0])]
        k2 = [_num('--k2', args.k2, d2[0])]
    else:
        k1, k2 = _values('--k1', args.k1, d1), _values('--k2', args.k2, d2)
    return k1, k2


def _pr(args: argparse.Namespace, jp: JointProblem) -> tuple[FloatArray | None, float | None]:
    P = None
    if args.P is not None:
        parts = [t.strip() for t in str(args.P).split(',')]
        if len(parts) != 3:
            raise ArgumentProblem(f'--P needs 3 comma-separated values p11,p12,p22, got {args.P!r}')
        p11, p12, p22 = (_num('--P', t, 0.0) for t in parts)
        P = np.array([[p11, p12], [p12, p22]])
    r = None if args.r is None else _num('--r', args.r, 0.0, positive=True)
    return P, r


def _solver_opts(args: argparse.Namespace) -> dict[str, Any]:
    return {'eps': _num('--eps', getattr(args, 'eps', None), 1e-7, nonneg=True),
            'solver': getattr(args, 'solver', DEFAULT_SOLVER)}


# ---------------------------------------------------------------------------------- output


def _g(x: float | None, fmt: str = '.6g') -> str:
    return 'none' if x is None else format(x, fmt)


def _pstr(P: list[list[float]] | None) -> str:
    if P is None:
        return 'none'
    return f'[[{P[0][0]:.6g}, {P[0][1]:.6g}], [{P[1][0]:.6g}, {P[1][1]:.6g}]]'


def _head(r: dict[str, Any], *, h: bool = True) -> str:
    s = (f"joint {r['joint']}: k1 = {r['k1']:g} V/rad, k2 = {r['k2']:g} V/rad, "
         f"sigma = {r['sigma']:g} 1/s")
    return s + (f", h = {r['h']:g} s" if h else '')


def _text_check(r: dict[str, Any]) -> list[str]:
    return [_head(r),
            f"  (P, r) ({r['source']}): P = {_pstr(r['P'])} (scale-free), r = {r['r']:.6g} "
            '(scale-free)',
            f"  largest eigenvalue of LMI (9): {r['lmi_max_eig']:+.6g} (scale of P)",
            f"  smallest eigenvalue of P: {r['P_min_eig']:.6g} (scale-free)",
            f"  verdict: {r['verdict']} ({r['reason']})"]


def _text_solve(r: dict[str, Any]) -> list[str]:
    lines = [_head(r),
             f"  LMI (9): {'feasible' if r['feasible'] else 'INFEASIBLE'} "
             f"({r['solver']} status {r['status']}, {r['seconds']:.3f} s)"]
    if r['P'] is not None:
        lines += [f"  P = {_pstr(r['P'])} (trace 1, scale-free), r = {_g(r['r'])} (scale-free)",
                  '  certificate (largest eigenvalue of (9), numpy): '
                  f"{_g(r['certificate'], '+.6g')}"
                  f" (scale of P); smallest eigenvalue of P: {_g(r['P_min_eig'])}"]
    return lines


def _text_max_h(r: dict[str, Any]) -> list[str]:
    lines = [_head(r, h=False)]
    if not r['feasible']:
        lines.append('  LMI (9) infeasible even at h = 1e-9 s (is E + sigma I Hurwitz?)')
    elif r['capped']:
        lines.append(f"  LMI (9) feasible up to the cap h = {r['h_cap']:g} s")
    else:
        lines.append(f"  h_max = {r['h_max']:.6g} s (LMI (9) feasible; infeasible at "
                     f"{r['h_infeasible']:.6g} s; tolerance {r['tol']:g} s)")
    if r['certificate_at_h_max'] is not None:
        lines.append(f"  certificate at h_max: {r['certificate_at_h_max']:+.3g} (scale of P)")
    lines.append(f"  {r['solves']} solves ({r['solver']}) in {r['seconds']:.3f} s")
    return lines


def _text_mu(r: dict[str, Any]) -> list[str]:
    lines = [_head(r),
             f"  disturbance bound m = r_m^2 tau_bound / J_m = {r['m']:.6g} rad/s^2 "
             f"(tau_bound = {r['tau_bound']:g} N m)",
             f"  {r['given_source']} P = {_pstr(r['P_given'])}, r = {r['r_given']:.6g}: "
             f"mu = {_g(r['mu_given'])} rad; LMI (9) max eigenvalue "
             f"{r['given_lmi_max_eig']:+.6g}"
             + ('' if r['given_is_certificate'] else ' -> NOT a certificate, mu bounds nothing')]
    if r['feasible']:
        lines.append(f"  minimum over (P, r) satisfying (9): mu = {r['mu_min']:.6g} rad "
                     f"(cond P = {r['cond_min']:.6g}; P = {_pstr(r['P_min'])}, r = "
                     f"{r['r_min']:.6g}; certificate {r['certificate']:+.3g})")
    else:
        lines.append(f"  LMI (9) infeasible: no mu ({r['solver']} status {r['status']})")
    return lines


def _text_tune(r: dict[str, Any]) -> list[str]:
    pg = r['paper_gains']
    lines = [f"joint {r['joint']}: sigma = {r['sigma']:g} 1/s, h = {r['h']:g} s "
             f"(E + sigma I Hurwitz needs sigma < B_m/(2 J_m) = {r['sigma_limit']:.6g} 1/s)"]
    if r['K_min'] is not None:
        lines.append(f"  step 1: E + sigma I Hurwitz iff k1 + k2 > K_min = {r['K_min']:.6g} "
                     f"V/rad (critically damped at K_crit = {r['K_crit']:.6g} V/rad); "
                     f"{r['hurwitz']} of {r['candidates']} candidates")
        lines.append(f"  steps 2-3: LMI (9) feasible for {r['feasible_candidates']} of them")
    if r['found']:
        lmi = r['lmi']
        lines += [f"  chosen (smallest mu): k1 = {r['k1']:.6g} V/rad, k2 = {r['k2']:.6g} V/rad, "
                  f"max Re eig(E + sigma I) = {r['hurwitz_margin']:.6g} 1/s, mu_min = "
                  f"{r['mu_min']:.6g} rad (tau_bound {r['tau_bound']:g} N m)",
                  f"  (P, r) = ({_pstr(lmi['P'])}, {lmi['r']:.6g}) (scale-free), certificate "
                  f"{lmi['certificate']:+.6g} (scale of P)"]
    else:
        lines.append(f"  no gains found: {r.get('reason', '')}")
    line = (f"  paper's gains ({pg['k1']:g}, {pg['k2']:g}) V/rad: max Re eig(E + sigma I) = "
            f"{pg['hurwitz_margin']:.6g} 1/s")
    if 'lmi_feasible' in pg:
        line += (f", LMI (9) feasible, mu_min = {pg['mu_min']:.6g} rad" if pg['lmi_feasible']
                 else f", LMI (9) infeasible at h = {r['h']:g} s")
    lines.append(line)
    lines.append(f"  {r['seconds']:.2f} s")
    return lines


def _root(z: list[float]) -> str:
    re, im = z
    return f'{re:.6g}' if im == 0 else f'{re:.6g} {"+" if im > 0 else "-"} {abs(im):.6g}j'


def _text_exact(r: dict[str, Any]) -> list[str]:
    lines = [_head(r) + f", d = {r['d']:g} s",
             f"  equation: {r['equation']}",
             '  rightmost roots: ' + ', '.join(_root(z) for z in r['roots']) + ' (1/s)',
             f"  spectral abscissa {r['spectral_abscissa']:.6g} 1/s: "
             f"{'stable' if r['stable'] else 'UNSTABLE'}, decay rate "
             f"{'>=' if r['decay_at_least_sigma'] else '<'} sigma = {r['sigma']:g} 1/s"]
    iv = ', '.join(f'[{a:.6g}, {b:.6g})' for a, b in r['stable_intervals']) or 'none'
    if r['h_stable_max'] is None:
        lines.append('  exact stable h range: every h >= 0 s (no imaginary-axis crossing: '
                     'delay-independent in h)')
    elif r['h_stable_max'] == 0.0:
        lines.append(f"  exact stable h range: not stable at h = 0 s ({r['unstable_at_h0']} "
                     f"roots with Re s > 0); stable intervals in [0, {r['h_cap']:g}] s: {iv}")
    else:
        lines.append(f"  exact stable h range: [0, {r['h_stable_max']:.6g}) s; stable "
                     f"intervals in [0, {r['h_cap']:g}] s: {iv}")
        if r['crossing_frequencies']:
            lines.append('  crossing frequencies: ' + ', '.join(
                f'{w:.6g}' for w in r['crossing_frequencies']) + ' rad/s')
    iv = ', '.join(f'[{a:.6g}, {b:.6g})' for a, b in r['decay_intervals'])
    scan = f"scan of [0, {r['h_scan']:g}] s, step {r['scan_step']:g} s"
    if iv:
        lines.append(f"  decay rate >= sigma for h in {iv} s ({scan}); from h = 0 up to "
                     f"{r['h_decay_sigma_max']:.6g} s")
    else:
        lines.append(f'  decay rate >= sigma for no h ({scan})')
    lines.append(f"  {r['seconds']:.2f} s")
    return lines


def _emit(obj: dict[str, Any], lines: list[str], as_json: bool) -> None:
    if as_json:
        print(json.dumps(obj, sort_keys=True, allow_nan=False))
    else:
        print('\n'.join(lines))


# ---------------------------------------------------------------------------------- main


def _joint(args: argparse.Namespace) -> JointProblem:
    try:
        return joint_problem(int(args.joint))
    except (TypeError, ValueError):
        raise ArgumentProblem(f'--joint must be 1 or 2, got {args.joint!r}') from None


def _run_check(args: argparse.Namespace) -> int:
    jp = _joint(args)
    (k1,), (k2,) = _gains(args, [jp.joint])
    sigma = _num('--sigma', args.sigma, PUMA_SIGMA, positive=True)
    h = _num('--h', args.h, PUMA_DELAY, positive=True)
    P, r = _pr(args, jp)
    Pp, rp = jp.printed
    source = 'paper' if P is None and r is None else 'user'
    res = check_result(jp, k1=k1, k2=k2, sigma=sigma, h=h, P=Pp if P is None else P,
                       r=rp if r is None else r, source=source)
    _emit({'command': 'gomez check', **res, 'units': UNITS}, _text_check(res), args.json)
    return 0 if res['satisfies'] else 1


def _gains_file_contents(results: list[dict[str, Any]], jps: list[JointProblem], sigma: float,
                         h: float, eps: float, solver: str) -> dict[str, Any]:
    cert: dict[str, Any] = {}
    for res in results:
        j = res['joint']
        P = np.array(res['P'])
        cert[f'lmi9_joint{j}'] = res['certificate']
        cert[f'P_positive_joint{j}'] = float(np.linalg.eigvalsh(-P).max())
        cert[f'r_positive_joint{j}'] = -float(res['r'])
    cert['ok'] = all(v < 0 for v in cert.values())
    statuses = sorted({res['status'] for res in results})
    return {
        'law': LAW_NAME, 'model': MODEL_NAME,
        'joint_names': [f'joint{jp.joint}' for jp in jps], 'delay': h,
        'design': {'method': 'Gomez Theorem 4, LMI (9); k1, k2 given, (P, r) solved',
                   'sigma': sigma, 'h': h, 'eps': eps,
                   'J_m': [jp.params.J_m for jp in jps], 'B_m': [jp.params.B_m for jp in jps],
                   'K_m': [jp.params.K_m for jp in jps], 'r_m': [jp.params.r for jp in jps]},
        'matrices': {'k1': np.array([res['k1'] for res in results]),
                     'k2': np.array([res['k2'] for res in results]),
                     **{f"P_joint{res['joint']}": np.array(res['P']) for res in results}},
        'scalars': {'h': h, 'sigma': sigma,
                    **{f"r_joint{res['joint']}": float(res['r']) for res in results}},
        'solver': {'name': solver, 'status': ','.join(statuses),
                   'seconds': float(sum(res['seconds'] for res in results)),
                   'per_joint': {f"joint{res['joint']}": {'status': res['status'],
                                                          'seconds': res['seconds']}
                                 for res in results}},
        'certificate': cert,
    }


def _run_solve(args: argparse.Namespace) -> int:
    joints = [1, 2] if args.joint == 'all' else [int(args.joint)]
    jps = [joint_problem(j) for j in joints]
    k1s, k2s = _gains(args, joints)
    sigma = _num('--sigma', args.sigma, PUMA_SIGMA, positive=True)
    h = _num('--h', args.h, PUMA_DELAY, positive=True)
    opts = _solver_opts(args)
    if args.gains_out is not None and args.joint != 'all':
        raise ArgumentProblem('--gains-out needs --joint all: a gains file holds every joint of '
                              f'the {MODEL_NAME} model')
    results = [solve_result(jp, k1=k1, k2=k2, sigma=sigma, h=h, **opts)
               for jp, k1, k2 in zip(jps, k1s, k2s)]
    ok = all(res['feasible'] for res in results)
    out: dict[str, Any] = {'command': 'gomez solve', 'feasible': ok,
                           'joints': {f"joint{res['joint']}": res for res in results},
                           'gains_file': None, 'units': UNITS}
    lines = [line for res in results for line in _text_solve(res)]
    if args.gains_out is not None:
        if not ok:
            print(f'gomez solve: LMI (9) infeasible for some joint; no gains file written to '
                  f'{args.gains_out}', file=sys.stderr)
        else:
            from delay_controller.gains import write_gains
            contents = _gains_file_contents(results, jps, sigma, h, opts['eps'], opts['solver'])
            try:
                g = write_gains(args.gains_out, overwrite=args.overwrite, **contents)
            except GainsFileError as exc:
                print(f'gomez solve: {exc}', file=sys.stderr)
                return 1
            out['gains_file'] = {'path': str(g.path), 'sha256': g.sha256,
                                 'certificate': dict(g.certificate)}
            lines.append(f'gains file {g.path} (sha256 {g.sha256[:16]}…): law {LAW_NAME}, '
                         f'model {MODEL_NAME}, delay h = {h:g} s')
    _emit(out, lines, args.json)
    return 0 if ok else 1


def _run_max_h(args: argparse.Namespace) -> int:
    jp = _joint(args)
    (k1,), (k2,) = _gains(args, [jp.joint])
    sigma = _num('--sigma', args.sigma, PUMA_SIGMA, positive=True)
    tol = _num('--tol', args.tol, 1e-4, positive=True)
    h_start = _num('--h-start', args.h_start, 0.1, positive=True)
    h_cap = _num('--h-cap', args.h_cap, 100.0, positive=True)
    res = max_h_result(jp, k1=k1, k2=k2, sigma=sigma, tol=tol, h_start=h_start, h_cap=h_cap,
                       **_solver_opts(args))
    _emit({'command': 'gomez max-h', **res, 'units': UNITS}, _text_max_h(res), args.json)
    return 0 if res['feasible'] else 1


def _run_mu(args: argparse.Namespace) -> int:
    jp = _joint(args)
    (k1,), (k2,) = _gains(args, [jp.joint])
    sigma = _num('--sigma', args.sigma, PUMA_SIGMA, positive=True)
    h = _num('--h', args.h, PUMA_DELAY, positive=True)
    tau = _num('--tau-bound', args.tau_bound, DEFAULT_TAU_BOUND, nonneg=True)
    P, r = _pr(args, jp)
    res = mu_result(jp, k1=k1, k2=k2, sigma=sigma, h=h, tau_bound=tau, P=P, r=r,
                    **_solver_opts(args))
    _emit({'command': 'gomez mu', **res, 'units': UNITS}, _text_mu(res), args.json)
    return 0 if res['feasible'] else 1


def _run_tune(args: argparse.Namespace) -> int:
    jp = _joint(args)
    sigma = _num('--sigma', args.sigma, PUMA_SIGMA, positive=True)
    h = _num('--h', args.h, PUMA_DELAY, positive=True)
    tau = _num('--tau-bound', args.tau_bound, DEFAULT_TAU_BOUND, nonneg=True)
    res = tune_result(jp, sigma=sigma, h=h, tau_bound=tau, **_solver_opts(args))
    _emit({'command': 'gomez tune', **res, 'units': UNITS}, _text_tune(res), args.json)
    return 0 if res['found'] else 1


def _run_exact(args: argparse.Namespace) -> int:
    jp = _joint(args)
    (k1,), (k2,) = _gains(args, [jp.joint])
    sigma = _num('--sigma', args.sigma, PUMA_SIGMA, nonneg=True)
    h = _num('--h', args.h, PUMA_DELAY, nonneg=True)
    d = _num('--d', args.d, 0.0, nonneg=True)
    h_scan = _num('--h-scan', args.h_scan, DEFAULT_H_SCAN, positive=True)
    n_scan = _int('--n-scan', args.n_scan, DEFAULT_N_SCAN, 2)
    n_roots = _int('--n-roots', args.n_roots, 4, 1)
    res = exact_result(jp, k1=k1, k2=k2, h=h, d=d, sigma=sigma, h_scan=h_scan, n_scan=n_scan,
                       n_roots=n_roots)
    _emit({'command': 'gomez exact', **res, 'units': UNITS}, _text_exact(res), args.json)
    return 0


_COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    'check': _run_check, 'solve': _run_solve, 'max-h': _run_max_h, 'mu': _run_mu,
    'tune': _run_tune, 'exact': _run_exact,
}


def main(args: argparse.Namespace) -> int:
    """Run one ``gomez`` sub-subcommand from parsed arguments; returns the exit code (0/1/2)."""
    name = getattr(args, 'gomez_command', None)
    run = _COMMANDS.get(str(name))
    if run is None:
        print(f'gomez: unknown command {name!r}; known: {", ".join(_COMMANDS)}', file=sys.stderr)
        return 2
    try:
        return run(args)
    except (ArgumentProblem, gomez_lmi.LmiArgumentError, dde_roots.DdeError) as exc:
        print(f'gomez {name}: {exc}', file=sys.stderr)
        return 2
    except LmiError as exc:
        print(f'gomez {name}: {exc}', file=sys.stderr)
        return 1

