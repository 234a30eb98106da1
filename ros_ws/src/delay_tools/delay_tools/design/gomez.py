"""Gomez's delay-based joint control, one PUMA joint (Table 1): Theorem 4 (LMI (9)) and the exact
DDE analysis, as JSON-ready results.

Every ``*_result`` function is the ROS-free core of one ``python -m delay_tools gomez …``
sub-subcommand and of ``reproduce gomez``: it returns a JSON-ready dict (numbers in SI units).
The LMI work is :mod:`delay_tools.lmi.gomez`, the root/crossing work
:mod:`delay_tools.dde.crossings`; both are imported on first use (cvxpy takes ~2.5 s to load and
the command-line parser reads this module's constants).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from delay_plant.motor_joints import (
    MODEL_NAME,
    PUMA_GAINS,
    PUMA_JOINTS,
    PUMA_SIGMA,
    MotorJointParams,
    disturbance_bound,
    error_dynamics_coefficients,
)
from delay_tools.errors import ArgumentProblem
from delay_tools.jsonable import finite_or_none, jsonable

if TYPE_CHECKING:
    from types import ModuleType

__all__ = ['DEFAULT_H_SCAN', 'DEFAULT_N_SCAN', 'DEFAULT_SOLVER', 'DEFAULT_TAU_BOUND',
           'EXACT_EQUATION', 'LAW_NAME', 'PAPER_PRINTED', 'SOLVERS', 'TUNE_K_FACTORS',
           'TUNE_SHARES', 'JointProblem', 'check_result', 'crossing_analysis',
           'decay_h_intervals', 'exact_result', 'gains_file_contents', 'joint_problem',
           'max_h_result', 'mu_result', 'solve_result', 'tune_result']

FloatArray = NDArray[np.float64]


def _lmi() -> ModuleType:
    """:mod:`delay_tools.lmi.gomez` (imported on first use: it loads cvxpy)."""
    from delay_tools.lmi import gomez as gomez_lmi
    return gomez_lmi


def _dde() -> ModuleType:
    """:mod:`delay_tools.dde.crossings` (imported on first use: it loads scipy)."""
    from delay_tools.dde import crossings
    return crossings


def _roots() -> ModuleType:
    """:mod:`delay_tools.dde.roots` (imported on first use: it loads scipy)."""
    from delay_tools.dde import roots
    return roots


def _mat(P: FloatArray | None) -> list[list[float]] | None:
    """A matrix as nested lists of floats (None stays None)."""
    return None if P is None else jsonable(np.asarray(P, dtype=np.float64))


PAPER_PRINTED: dict[int, tuple[tuple[tuple[float, float], tuple[float, float]], float]] = {
    1: (((1.550, 0.5096), (0.5096, 0.4584)), 1.0665),
    2: (((4.3420, 0.1300), (0.1300, 0.4258)), 0.0265),
}
LAW_NAME = 'delay_based'
DEFAULT_SOLVER = 'CLARABEL'    #: = lmi.gomez.DEFAULT_SOLVER (not imported here: see _lmi)
DEFAULT_TAU_BOUND = 1.0        #: N m, sup |tau(t)| of the paper's tau(t) = sin(10 t)
DEFAULT_H_SCAN = 6.0           #: s, end of the exact decay-rate scan
DEFAULT_N_SCAN = 60            #: steps of that scan (0.1 s)
SOLVERS = ('CLARABEL', 'SCS')

EXACT_EQUATION = ('x = [e, de/dt]; x\'(t) = A x(t) + B k1 C x(t - d) + B k2 C x(t - h - d), '
                  'A = [[0, 1], [a1, a2]], B = [0, b1]^T, C = [1, 0] (the controller\'s '
                  'position samples, current and intentionally delayed, both arrive d late; '
                  'd = 0 is eq. (5) x\' = A0 x + A1 x(t - h), A0 = A + B k1 C, A1 = B k2 C)')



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
        return _lmi().closed_loop_matrices(k1, k2, **self.coeffs)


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


def check_result(jp: JointProblem, *, k1: float, k2: float, sigma: float, h: float,
                 P: FloatArray, r: float, source: str = 'paper') -> dict[str, Any]:
    """LMI (9) at a given (P, r): its largest eigenvalue and the verdict.

    Returns:
        dict with ``lmi_max_eig`` (< 0 needed), ``P_min_eig``, ``satisfies`` (bool: (9) holds
        with P > 0, r > 0), ``verdict`` ('satisfies' / 'violates') and ``reason``.
    """
    lmax = _lmi().check_theorem4(P, r, k1, k2, sigma, h, **jp.coeffs)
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
    res = _lmi().solve_theorem4(k1, k2, sigma, h, **jp.coeffs, eps=eps, solver=solver)
    seconds = time.perf_counter() - t0
    return {'joint': jp.joint, 'k1': float(k1), 'k2': float(k2), 'sigma': float(sigma),
            'h': float(h), 'eps': float(eps), 'feasible': bool(res.feasible), 'P': _mat(res.P),
            'r': finite_or_none(res.r), 'certificate': finite_or_none(res.certificate),
            'margin': finite_or_none(res.margin),
            'P_min_eig': finite_or_none(res.min_eig_P), 'status': res.status, 'solver': res.solver,
            'seconds': seconds}


def max_h_result(jp: JointProblem, *, k1: float, k2: float, sigma: float,
                 eps: float = 1e-7, solver: str = DEFAULT_SOLVER,
                 h_start: float = 0.1, h_cap: float = 100.0, tol: float = 1e-4) -> dict[str, Any]:
    """Largest h (s) with LMI (9) feasible, with the number of solves and the time taken.

    The search is :func:`delay_tools.lmi.gomez.max_h_search` (the bisection of ``max_h``):
    halve/double from ``h_start``, then bisect to ``tol`` (s). ``h_max`` is the largest h found
    feasible, ``h_infeasible`` the smallest found infeasible (None if the cap was reached);
    0.0 when (9) fails even at h = 1e-9 s.
    """
    h_start = float(h_start)
    h_cap = float(h_cap)
    t0 = time.perf_counter()
    res = _lmi().max_h_search(k1, k2, sigma, **jp.coeffs, h_start=h_start, h_cap=h_cap, tol=tol,
                              eps=eps, solver=solver)
    seconds = time.perf_counter() - t0
    lo, hi, capped = res.h_feasible, res.h_infeasible, res.capped
    return {'joint': jp.joint, 'k1': float(k1), 'k2': float(k2), 'sigma': float(sigma),
            'eps': float(eps), 'solver': solver, 'tol': float(tol), 'h_cap': h_cap,
            'h_max': float(res.h_max),
            'h_infeasible': None if capped or lo == 0.0 and hi <= 1e-9 else float(hi),
            'capped': capped, 'feasible': lo > 0.0,
            'certificate_at_h_max': (finite_or_none(res.certificates.get(lo)) if lo > 0.0
                                     else None),
            'solves': res.solves, 'seconds': seconds}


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
    mu_given = (_lmi().mu_bound(P, r, m, sigma=sigma)
                if chk['P_min_eig'] > 0 and r > 0 else None)
    t0 = time.perf_counter()
    best = _lmi().min_mu(k1, k2, sigma, h, m, **jp.coeffs, eps=eps, solver=solver)
    seconds = time.perf_counter() - t0
    return {'joint': jp.joint, 'k1': float(k1), 'k2': float(k2), 'sigma': float(sigma),
            'h': float(h), 'tau_bound': float(tau_bound), 'm': m,
            'given_source': source, 'P_given': _mat(P), 'r_given': float(r),
            'mu_given': finite_or_none(mu_given), 'given_lmi_max_eig': chk['lmi_max_eig'],
            'given_is_certificate': chk['satisfies'],
            'feasible': bool(best.feasible), 'mu_min': finite_or_none(best.mu),
            'cond_min': finite_or_none(best.cond), 'P_min': _mat(best.P),
            'r_min': finite_or_none(best.r), 'certificate': finite_or_none(best.certificate),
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
        'hurwitz_margin': _lmi().hurwitz_margin(pk1, pk2, sigma, **jp.coeffs)}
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
            if not _lmi().hurwitz_margin(k1, k2, sigma, **jp.coeffs) < 0:
                continue
            n_hurwitz += 1
            res = _lmi().min_mu(k1, k2, sigma, h, m, **jp.coeffs, eps=eps, solver=solver)
            if not res.feasible:
                continue
            n_feasible += 1
            if best is None or res.mu < best[0]:
                best = (res.mu, K, k1, k2)
    out.update({'K_min': K_min, 'K_crit': K_crit, 'candidates': n_cand, 'hurwitz': n_hurwitz,
                'feasible_candidates': n_feasible})
    pm = _lmi().min_mu(pk1, pk2, sigma, h, m, **jp.coeffs, eps=eps, solver=solver)
    out['paper_gains'].update({'lmi_feasible': bool(pm.feasible), 'mu_min': finite_or_none(pm.mu)})
    if best is None:
        out['reason'] = f'LMI (9) infeasible at h = {h:g} s for every candidate'
    else:
        mu, _, k1, k2 = best
        out.update({'found': True, 'k1': k1, 'k2': k2, 'mu_min': mu,
                    'hurwitz_margin': _lmi().hurwitz_margin(k1, k2, sigma, **jp.coeffs),
                    'lmi': solve_result(jp, k1=k1, k2=k2, sigma=sigma, h=h, eps=eps,
                                        solver=solver)})
        if not out['lmi']['feasible']:
            out['found'] = False
            out['reason'] = 'the chosen gains passed min-mu but not solve_theorem4'
    out['seconds'] = time.perf_counter() - t0
    return out



def crossing_analysis(jp: JointProblem, *, k1: float, k2: float, d: float = 0.0,
                      h_cap: float = DEFAULT_H_SCAN, n_grid: int = 20000) -> dict[str, Any]:
    """Exact imaginary-axis crossings in h of the equation of ``EXACT_EQUATION`` for joint ``jp``.

    :func:`delay_tools.dde.crossings.crossing_analysis` (see there for the method and the keys)
    plus ``equation``.
    """
    out = _dde().crossing_analysis(jp.a1, jp.a2, jp.b1, k1=k1, k2=k2, d=d, h_cap=h_cap,
                                   n_grid=n_grid)
    return {'equation': EXACT_EQUATION, **out}


def decay_h_intervals(jp: JointProblem, *, k1: float, k2: float, d: float, sigma: float,
                      h_scan: float = DEFAULT_H_SCAN, n_scan: int = DEFAULT_N_SCAN,
                      tol: float = 1e-9, guard: float = 0.1) -> dict[str, Any]:
    """Delays h in [0, h_scan] (s) with decay rate >= sigma (1/s) for joint ``jp``.

    :func:`delay_tools.dde.crossings.decay_h_intervals` (see there for the method and the keys).
    """
    return _dde().decay_h_intervals(jp.a1, jp.a2, jp.b1, k1=k1, k2=k2, d=d, sigma=sigma,
                                    h_scan=h_scan, n_scan=n_scan, tol=tol, guard=guard)


def exact_result(jp: JointProblem, *, k1: float, k2: float, h: float, d: float = 0.0,
                 sigma: float = PUMA_SIGMA, h_scan: float = DEFAULT_H_SCAN,
                 n_scan: int = DEFAULT_N_SCAN, n_roots: int = 4) -> dict[str, Any]:
    """Rightmost roots at h, exact stable h range and the decay >= sigma h range.

    See ``EXACT_EQUATION``, :func:`crossing_analysis` and :func:`decay_h_intervals`.
    """
    t0 = time.perf_counter()
    A, terms = _dde().joint_loop_terms(jp.a1, jp.a2, jp.b1, k1, k2, h, d)
    roots = _roots().rightmost_roots(A, terms, n_roots=n_roots)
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


def gains_file_contents(results: list[dict[str, Any]], jps: list[JointProblem], sigma: float,
                        h: float, eps: float, solver: str) -> dict[str, Any]:
    """Keyword arguments of ``delay_controller.gains.write_gains`` for the delay_based law.

    Args:
        results: one :func:`solve_result` per joint (all feasible), in joint order.
        jps: the matching :class:`JointProblem` s; sigma (1/s), h (s), eps: the design values;
        solver: the cvxpy solver used.
    """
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

