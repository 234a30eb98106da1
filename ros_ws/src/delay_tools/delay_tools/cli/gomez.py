"""``python -m delay_tools gomez …``: Theorem 4 of Gomez (LMI (9)) and the exact DDE analysis.

Sub-subcommands (one joint of the PUMA example, Table 1; defaults are the paper's Sec. 3 tuning
k1, k2 per joint, sigma = 0.2 1/s, h = 0.1 s):

    gomez check   LMI (9) at a given (P, r) (default: the paper's printed P, r)
    gomez solve   search (P, r) for LMI (9) (all joints by default), optionally write a gains file
    gomez max-h   largest h for which LMI (9) is feasible (bisection)
    gomez mu      Theorem 4's practical-stability radius mu at the printed P and its minimum
    gomez tune    the paper's tuning method (step 1: E + sigma I Hurwitz; steps 2-3: LMI (9))
    gomez exact   rightmost characteristic roots, exact stable h range, decay >= sigma h range

Every sub-subcommand parses its options, calls one ``*_result`` function of
:mod:`delay_tools.design.gomez` (a JSON-ready dict, numbers in SI units, listed under ``units``;
``reproduce gomez`` calls the same functions) and prints it. ``--json`` prints exactly one
JSON object on stdout; messages go to stderr.

Exit codes: 0 done (``check``: the (P, r) satisfies (9)); 1 the certificate asked for does not
exist (``check``: (P, r) violates (9); ``solve``/``tune``/``mu``: (9) infeasible; ``max-h``:
infeasible even for h -> 0), or a solver / gains-file failure; 2 bad arguments (the message
names the parameter). ``exact`` always exits 0 after a completed analysis.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from delay_plant.motor_joints import MODEL_NAME, PUMA_DELAY, PUMA_GAINS, PUMA_SIGMA
from delay_tools.cli.output import emit
from delay_tools.design.gomez import (
    DEFAULT_H_SCAN,
    DEFAULT_N_SCAN,
    DEFAULT_SOLVER,
    DEFAULT_TAU_BOUND,
    EXACT_EQUATION,
    LAW_NAME,
    SOLVERS,
    JointProblem,
    check_result,
    exact_result,
    gains_file_contents,
    joint_problem,
    max_h_result,
    mu_result,
    solve_result,
    tune_result,
)
from delay_tools.errors import ARGUMENT_ERRORS, ArgumentProblem, GainsFileError, LmiError

__all__ = ['UNITS', 'add_parsers', 'main']

FloatArray = NDArray[np.float64]

#: Units of the JSON fields (P, r and the LMI eigenvalues are scale-free: (9) is homogeneous).
UNITS: dict[str, str] = {
    'k1': 'V/rad', 'k2': 'V/rad', 'sigma': '1/s', 'h': 's', 'd': 's', 'eps': '1',
    'P': '1 (scale-free)', 'r': '1 (scale-free)', 'lmi_max_eig': '1 (scale of P)',
    'certificate': '1 (scale of P)', 'hurwitz_margin': '1/s', 'h_max': 's', 'seconds': 's',
    'tau_bound': 'N m', 'm': 'rad/s^2', 'mu': 'rad (bound on ||[e, de/dt]||)',
    'cond': '1', 'roots': '1/s', 'crossing_frequencies': 'rad/s', 'crossing_delays': 's',
    'K_min': 'V/rad', 'K_crit': 'V/rad', 'sigma_limit': '1/s',
}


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
    emit({'command': 'gomez check', **res, 'units': UNITS}, args.json, _text_check(res))
    return 0 if res['satisfies'] else 1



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
            contents = gains_file_contents(results, jps, sigma, h, opts['eps'], opts['solver'])
            try:
                g = write_gains(args.gains_out, overwrite=args.overwrite, **contents)
            except GainsFileError as exc:
                print(f'gomez solve: {exc}', file=sys.stderr)
                return 1
            out['gains_file'] = {'path': str(g.path), 'sha256': g.sha256,
                                 'certificate': dict(g.certificate)}
            lines.append(f'gains file {g.path} (sha256 {g.sha256[:16]}…): law {LAW_NAME}, '
                         f'model {MODEL_NAME}, delay h = {h:g} s')
    emit(out, args.json, lines)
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
    emit({'command': 'gomez max-h', **res, 'units': UNITS}, args.json, _text_max_h(res))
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
    emit({'command': 'gomez mu', **res, 'units': UNITS}, args.json, _text_mu(res))
    return 0 if res['feasible'] else 1


def _run_tune(args: argparse.Namespace) -> int:
    jp = _joint(args)
    sigma = _num('--sigma', args.sigma, PUMA_SIGMA, positive=True)
    h = _num('--h', args.h, PUMA_DELAY, positive=True)
    tau = _num('--tau-bound', args.tau_bound, DEFAULT_TAU_BOUND, nonneg=True)
    res = tune_result(jp, sigma=sigma, h=h, tau_bound=tau, **_solver_opts(args))
    emit({'command': 'gomez tune', **res, 'units': UNITS}, args.json, _text_tune(res))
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
    emit({'command': 'gomez exact', **res, 'units': UNITS}, args.json, _text_exact(res))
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
    except ARGUMENT_ERRORS as exc:
        print(f'gomez {name}: {exc}', file=sys.stderr)
        return 2
    except LmiError as exc:
        print(f'gomez {name}: {exc}', file=sys.stderr)
        return 1

