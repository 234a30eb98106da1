"""The analytic part of ``python -m delay_tools reproduce gomez``: paper vs project numbers.

:func:`analytic_results` recomputes every checkable statement of the Gomez paper's Sec. 3
example (PUMA joints 1 and 2, Table 1; (k1, k2) = (3, 2) and (215, 53) V/rad, sigma = 0.2 1/s,
h = 0.1 s) and the exact-analysis figures beyond it; :func:`format_table` prints them beside
what the paper prints or claims. Users script against the key names: keep them stable.

Per joint (``joint1``, ``joint2``), exactly these keys:

    hurwitz_margin            max Re eig(E + sigma I), 1/s (< 0: step 1 of the tuning holds)
    printed_lmi_max_eig       largest eigenvalue of LMI (9) at the printed (P, r) (< 0 needed)
    lmi_feasible_at_h         bool: (9) solved feasible at h (Clarabel, numpy certificate)
    h_max_lmi                 s, largest h with (9) feasible (bisection, tolerance 1e-4 s)
    mu_printed                rad, m ||P|| / (sigma lambda_min(P)) at the printed P (computed
                              even where that P is not a certificate: see details)
    mu_min                    rad, the minimum of that bound over (P, r) satisfying (9)
    exact_h_stable_max        s, the loop is exponentially stable for every h in [0, this);
                              None when it is stable for every h >= 0 (exact: imaginary-axis
                              crossing frequencies, not a scan)
    exact_h_decay_sigma_max   s, every root has Re s < -sigma for all h in [0, this); from a
                              scan of h in [0, 6] s in 60 steps of 0.1 s, each sign change
                              refined by Brent's method to 1e-9 s (6.0 would mean "at least")
    rightmost_root            [re, im], 1/s, the rightmost characteristic root at h
    paper                     the paper's values: k1, k2, sigma, h, P, r as printed, and its
                              claims (booleans) or None where it states nothing

plus top-level ``settings`` (parameters, scan ranges, units) and ``details`` (per joint: the
disturbance bound m, whether the printed pair is a certificate, the full decay intervals, the
solver certificates). mu uses m = r_m^2 sup|tau| / J_m with the paper's tau(t) = sin(10 t).
"""

from __future__ import annotations

import time
from typing import Any

from delay_plant.motor_joints import PUMA_DELAY, PUMA_SIGMA
from delay_tools.dde.roots import rightmost_roots
from delay_tools.design.gomez import (
    DEFAULT_H_SCAN,
    DEFAULT_N_SCAN,
    DEFAULT_TAU_BOUND,
    EXACT_EQUATION,
    check_result,
    crossing_analysis,
    decay_h_intervals,
    joint_problem,
    max_h_result,
    mu_result,
    solve_result,
)
from delay_tools.lmi import gomez as gomez_lmi

__all__ = ['JOINT_KEYS', 'analytic_results', 'format_table']

#: The keys of each joint's dict (besides ``paper``), in table order.
JOINT_KEYS = ('hurwitz_margin', 'printed_lmi_max_eig', 'lmi_feasible_at_h', 'h_max_lmi',
              'mu_printed', 'mu_min', 'exact_h_stable_max', 'exact_h_decay_sigma_max',
              'rightmost_root')

MAX_H_TOL = 1e-4       #: s, bisection tolerance of h_max_lmi


def _paper(jp: Any, sigma: float, h: float) -> dict[str, Any]:
    P, r = jp.printed
    k1, k2 = jp.paper_gains
    return {
        'k1': k1, 'k2': k2, 'sigma': sigma, 'h': h,
        'P': [[float(v) for v in row] for row in P], 'r': r,
        # claims of Sec. 3 (True) and quantities the paper does not state (None)
        'hurwitz': True,                   # "ensures that ... E + sigma I is Hurwitz stable"
        'printed_satisfies_lmi': True,     # "LMI (9) is found to be feasible with P = ..., r = ..."
        'lmi_feasible_at_h': True,
        'h_max_lmi': None, 'mu': None, 'exact_h_stable_max': None,
        'exact_h_decay_sigma_max': None, 'rightmost_root': None,
    }


def analytic_results(*, sigma: float = PUMA_SIGMA, h: float = PUMA_DELAY,
                     tau_bound: float = DEFAULT_TAU_BOUND, solver: str = gomez_lmi.DEFAULT_SOLVER,
                     h_scan: float = DEFAULT_H_SCAN, n_scan: int = DEFAULT_N_SCAN
                     ) -> dict[str, Any]:
    """Every analytic figure of the Gomez example, per PUMA joint (see the module docstring).

    Takes about 3 s on the idle 2-core machine with single-threaded BLAS (the joint-2 decay
    scan and the two bisections dominate); several times longer with multi-threaded BLAS.

    Args:
        sigma: decay parameter, 1/s; h: intentional delay, s (defaults: the paper's).
        tau_bound: sup |tau(t)|, N m, for m and mu (default 1: tau = sin(10 t)).
        solver: cvxpy solver for the LMIs.
        h_scan, n_scan: range [0, h_scan] s and steps of the decay >= sigma scan.

    Returns:
        ``{'joint1': {...}, 'joint2': {...}, 'settings': {...}, 'details': {...}}``; JSON-ready
        (floats, bools, None, lists).
    """
    t0 = time.perf_counter()
    out: dict[str, Any] = {}
    details: dict[str, Any] = {}
    for j in (1, 2):
        jp = joint_problem(j)
        k1, k2 = jp.paper_gains
        P, r = jp.printed
        chk = check_result(jp, k1=k1, k2=k2, sigma=sigma, h=h, P=P, r=r)
        sol = solve_result(jp, k1=k1, k2=k2, sigma=sigma, h=h, solver=solver)
        mh = max_h_result(jp, k1=k1, k2=k2, sigma=sigma, solver=solver, tol=MAX_H_TOL)
        mu = mu_result(jp, k1=k1, k2=k2, sigma=sigma, h=h, tau_bound=tau_bound, solver=solver)
        cross = crossing_analysis(jp, k1=k1, k2=k2, d=0.0, h_cap=h_scan)
        decay = decay_h_intervals(jp, k1=k1, k2=k2, d=0.0, sigma=sigma, h_scan=h_scan,
                                  n_scan=n_scan)
        A0, A1 = jp.closed_loop(k1, k2)
        z = rightmost_roots(A0, [(A1, h)], n_roots=2)[0]
        out[f'joint{j}'] = {
            'hurwitz_margin': gomez_lmi.hurwitz_margin(k1, k2, sigma, **jp.coeffs),
            'printed_lmi_max_eig': chk['lmi_max_eig'],
            'lmi_feasible_at_h': bool(sol['feasible']),
            'h_max_lmi': mh['h_max'],
            'mu_printed': mu['mu_given'],
            'mu_min': mu['mu_min'],
            'exact_h_stable_max': cross['h_stable_max'],
            'exact_h_decay_sigma_max': decay['h_decay_sigma_max'],
            'rightmost_root': [float(z.real), float(z.imag)],
            'paper': _paper(jp, sigma, h),
        }
        details[f'joint{j}'] = {
            'disturbance_bound_m': mu['m'],
            'printed_is_certificate': chk['satisfies'],
            'printed_P_min_eig': chk['P_min_eig'],
            'lmi_certificate_at_h': sol['certificate'], 'lmi_P_at_h': sol['P'],
            'lmi_r_at_h': sol['r'],
            'h_max_lmi_infeasible_at': mh['h_infeasible'], 'h_max_lmi_solves': mh['solves'],
            'mu_min_P': mu['P_min'], 'mu_min_r': mu['r_min'], 'mu_min_cond': mu['cond_min'],
            'exact_stable_intervals': cross['stable_intervals'],
            'exact_crossing_frequencies': cross['crossing_frequencies'],
            'exact_h_decay_sigma_intervals': decay['decay_intervals'],
            'exact_h_decay_sigma_reaches_scan_end': decay['reaches_scan_end'],
        }
    out['settings'] = {
        'sigma': sigma, 'h': h, 'tau_bound': tau_bound, 'solver': solver,
        'max_h_tol': MAX_H_TOL, 'exact_equation': EXACT_EQUATION,
        'decay_scan': {'h_min': 0.0, 'h_max': float(h_scan), 'n_scan': int(n_scan),
                       'step': float(h_scan) / int(n_scan), 'brent_tol': 1e-9},
        'units': {'hurwitz_margin': '1/s', 'printed_lmi_max_eig': '1 (scale of P)',
                  'h_max_lmi': 's', 'mu_printed': 'rad', 'mu_min': 'rad',
                  'exact_h_stable_max': 's', 'exact_h_decay_sigma_max': 's',
                  'rightmost_root': '1/s', 'disturbance_bound_m': 'rad/s^2',
                  'sigma': '1/s', 'h': 's', 'tau_bound': 'N m'},
        'seconds': time.perf_counter() - t0,
    }
    out['details'] = details
    return out


def _root(z: list[float]) -> str:
    re, im = z
    return f'{re:.4f}' if im == 0 else f'{re:.4f} ± {abs(im):.4f}j'


def _yes(flag: bool) -> str:
    return 'yes' if flag else 'NO'


def format_table(results: dict[str, Any]) -> str:
    """The paper-vs-project table of :func:`analytic_results` (plain text, units in column 2)."""
    s = results.get('settings', {})
    j1, j2 = results['joint1'], results['joint2']
    d = results.get('details', {})

    def printed_cell(jr: dict[str, Any]) -> str:
        v = jr['printed_lmi_max_eig']
        return f'{v:+.4f} ({"holds" if v < 0 else "VIOLATED"})'

    def mu_printed(jr: dict[str, Any], name: str) -> str:
        v = jr['mu_printed']
        if v is None:
            return 'n/a (P not > 0)'
        cert = d.get(name, {}).get('printed_is_certificate', jr['printed_lmi_max_eig'] < 0)
        return f'{v:.4e}' + ('' if cert else ' (not a certificate)')

    def stable(v: float | None) -> str:
        return 'every h' if v is None else f'{v:.4f}'

    def decay(v: float, name: str) -> str:
        cell = f'{v:.4f}'
        ivs = d.get(name, {}).get('exact_h_decay_sigma_intervals', [])
        if len(ivs) > 1:
            cell += ' (+' + ', '.join(f'{a:.3f}-{b:.3f}' for a, b in ivs[1:]) + ')'
        return cell

    h = s.get('h', j1['paper']['h'])
    sigma = s.get('sigma', j1['paper']['sigma'])
    scan = s.get('decay_scan', {})
    rows: list[tuple[str, str, str, str, str]] = [
        ('quantity', 'unit', 'paper', 'joint 1', 'joint 2'),
        ('gains (k1, k2)', 'V/rad', '(3, 2); (215, 53)',
         f"({j1['paper']['k1']:g}, {j1['paper']['k2']:g})",
         f"({j2['paper']['k1']:g}, {j2['paper']['k2']:g})"),
        ('max Re eig(E + sigma I)', '1/s', '< 0 (claimed)', f"{j1['hurwitz_margin']:.4f}",
         f"{j2['hurwitz_margin']:.4f}"),
        ('lambda_max LMI (9) at printed (P, r)', '1', '< 0 (claimed)',
         printed_cell(j1), printed_cell(j2)),
        (f'LMI (9) feasible at h = {h:g} s', '-', 'yes (claimed)',
         _yes(j1['lmi_feasible_at_h']), _yes(j2['lmi_feasible_at_h'])),
        ('largest h with LMI (9) feasible', 's', 'not stated', f"{j1['h_max_lmi']:.4f}",
         f"{j2['h_max_lmi']:.4f}"),
        ('mu at printed P (tau = sin 10t)', 'rad', 'not stated', mu_printed(j1, 'joint1'),
         mu_printed(j2, 'joint2')),
        ('min mu over (P, r) of (9)', 'rad', 'not stated', f"{j1['mu_min']:.4e}",
         f"{j2['mu_min']:.4e}"),
        ('exact: stable for h in [0, x)', 's', 'not stated', stable(j1['exact_h_stable_max']),
         stable(j2['exact_h_stable_max'])),
        ('exact: decay >= sigma for h in [0, x)', 's', 'not stated',
         decay(j1['exact_h_decay_sigma_max'], 'joint1'),
         decay(j2['exact_h_decay_sigma_max'], 'joint2')),
        (f'rightmost root at h = {h:g} s', '1/s', 'not stated', _root(j1['rightmost_root']),
         _root(j2['rightmost_root'])),
    ]
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    lines = [f'Gomez, delay-based joint control (Theorem 4, Sec. 3): paper vs project; '
             f'sigma = {sigma:g} 1/s, h = {h:g} s']
    for n, row in enumerate(rows):
        lines.append('  '.join(c.ljust(w) for c, w in zip(row, widths)).rstrip())
        if n == 0:
            lines.append('  '.join('-' * w for w in widths))
    notes = []
    for name in ('joint1', 'joint2'):
        if results[name]['printed_lmi_max_eig'] >= 0:
            notes.append(f'{name}: the printed (P, r) does not satisfy LMI (9) (a slip of the '
                         'paper; the LMI itself is feasible, so the claim stands).')
    if scan:
        notes.append(f"decay >= sigma: scan of h in [{scan.get('h_min', 0):g}, "
                     f"{scan.get('h_max', 0):g}] s, step {scan.get('step', 0):g} s, Brent "
                     f"{scan.get('brent_tol', 0):g} s; stable range: exact crossing analysis.")
    notes.append('LMI (9) guarantees decay rate sigma for h < h_max; the exact decay bound '
                 'shows its conservatism.')
    return '\n'.join(lines + ['note: ' + n for n in notes])
