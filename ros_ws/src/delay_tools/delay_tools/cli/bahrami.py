"""``python -m delay_tools lmi …`` and ``python -m delay_tools margin …`` (Bahrami & Namvar).

* ``lmi max-delay``: bisection (to ``--tol``, default 1 ms) of the largest d for which LMIs
  (9)-(13) are certified feasible (delay_tools.lmi.bahrami.max_delay), with the necessary
  conditions (N1)/(N2) and the maximum-margin optimum t* at a probe delay (``--probe-d``).
* ``lmi synth --d D``: one solve at d; ``--gains-out FILE`` writes the ``lmi_nonminimal`` gains
  file (model arm2dof, measurement_delay = d, matrices K and D) when the certificate holds.
* ``margin --controller computed_torque|lmi_nonminimal``: the exact delay margin of the
  linearised error system e' = A e + BK e(t-d) (delay_tools.dde.margin, Kronecker crossings,
  cross-checked by the spectral method), and with ``--sim`` the nonlinear margin by bisection of
  the offline simulator (criterion in :func:`tracks`).

Defaults are the paper's printed values (beta1 = 1.7, beta2 = 260, delta1 = delta2 = 100,
h = 0.1), for which the LMIs are infeasible for every d > 0 (necessary condition (N2) h > 1
fails), so the default ``max-delay`` answer is ``d_max: null``.

Exit codes: 0 done (feasible / margin found), 1 infeasible or failure, 2 bad arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any, Sequence

import numpy as np

from delay_tools.errors import LmiError
from delay_tools.cli.jensen import (add_design_parser, add_formulation_options, jensen_max_delay, jensen_synth,
                         spectral)

#: Stability criterion of the nonlinear margin (``margin --sim``): over a run of
#: ``SIM_DURATION`` s, max |q - q_r| over the last ``SIM_WINDOW`` s is below ``SIM_BOUND`` rad and
#: not growing: at most ``SIM_GROWTH`` x the max over [``SIM_WINDOW``, T - ``SIM_WINDOW``) (after
#: the start-up transient; that span covers about one period 2 pi s of the Bahrami reference, whose
#: steady tracking error under delay is periodic, not decaying), or below ``SIM_SETTLED`` rad.
SIM_DURATION = 10.0
SIM_WINDOW = 2.0
SIM_BOUND = 0.5
SIM_GROWTH = 1.2
SIM_SETTLED = 1e-3
SIM_TOL = 5e-3   #: bisection tolerance of d_sim, s


class ArgumentProblem(ValueError):
    """A bad command-line value (exit 2)."""


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    return obj


def _emit(obj: dict[str, Any], as_json: bool) -> None:
    obj = _jsonable(obj)
    if as_json:
        print(json.dumps(obj, sort_keys=True, allow_nan=False))
        return
    for key in sorted(obj):
        print(f'{key}: {obj[key]}')


# ----------------------------------------------------------------------------------------------
# Parsers
# ----------------------------------------------------------------------------------------------

def _design_options(p: argparse.ArgumentParser) -> None:
    from delay_tools.lmi.bahrami import (DEFAULT_EPS, PAPER_BETA1, PAPER_BETA2, PAPER_DELTA1,
                              PAPER_DELTA2, PAPER_H)
    p.add_argument('--beta1', type=float, default=PAPER_BETA1,
                   help=f'beta1 > 1 (default the paper\'s {PAPER_BETA1})')
    p.add_argument('--beta2', type=float, default=PAPER_BETA2,
                   help=f'beta2 (default the paper\'s {PAPER_BETA2})')
    p.add_argument('--delta1', type=float, default=PAPER_DELTA1,
                   help=f'delta1 (default {PAPER_DELTA1})')
    p.add_argument('--delta2', type=float, default=PAPER_DELTA2,
                   help=f'delta2 (default {PAPER_DELTA2})')
    p.add_argument('--h', type=float, default=PAPER_H,
                   help=f'h, entering as N = h^-1 D exactly as printed (default {PAPER_H})')
    p.add_argument('--eps', type=float, default=DEFAULT_EPS,
                   help=f'strictness margin of every inequality (default {DEFAULT_EPS:g})')
    p.add_argument('--model', choices=('planar', '3d'), default='planar',
                   help='non-minimal model variant: planar (m = 6, default) or 3d (m = 12)')
    p.add_argument('--inertia-fill', choices=('isotropic', 'zz'), default='isotropic',
                   help='3d only: I_i^i = I_i eye(3) (default) or diag(0, 0, I_i) (singular, '
                   'refused by the LMI)')
    p.add_argument('--solver', choices=('CLARABEL', 'SCS'), default='CLARABEL',
                   help='SDP solver (default CLARABEL)')
    p.add_argument('--structure', choices=('reduced', 'full'), default='reduced',
                   help='reduced (exact block decomposition, default) or full (dense, as printed)')
    p.add_argument('--json', action='store_true', help='print one JSON object')


def add_parsers(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``lmi`` (sub-subcommands ``synth``, ``max-delay``) and ``margin`` subcommands."""
    fmt = argparse.RawDescriptionHelpFormatter
    lmi = subparsers.add_parser(
        'lmi', help='LMIs (9)-(13) of Bahrami & Namvar: synthesis and largest feasible delay',
        formatter_class=fmt, description=__doc__,
        epilog='exit codes: 0 feasible, 1 infeasible or failure, 2 bad arguments')
    sub = lmi.add_subparsers(dest='lmi_command', required=True, metavar='COMMAND')
    m = sub.add_parser('max-delay', help='largest d with (9)-(13) certified feasible (bisection)',
                       description='Bisection on d from 1e-4 s up to the (N1) bound '
                       '(beta1-1)/beta2; a solve counts as feasible only when the numpy '
                       'certificate confirms it. d_max is null when infeasible for every d. '
                       'Also reports the necessary conditions and the maximum-margin optimum '
                       't* (> 0 feasible, < 0: how far from feasible) at --probe-d.')
    _design_options(m)
    m.add_argument('--tol', type=float, default=1e-3, help='bisection tolerance, s (default 1e-3)')
    m.add_argument('--probe-d', type=float, default=0.43,
                   help='delay of the necessary-condition and max-margin probe, s (default 0.43, '
                   'the paper\'s d_ana)')
    m.add_argument('--no-margin', action='store_true', help='skip the max-margin probe')
    m.add_argument('--d-lo', type=float, default=1e-4,
                   help='paper: lower end of the bisection, s (default 1e-4; with SCS use e.g. '
                   '0.05: at 1e-4 s SCS ends optimal_inaccurate and its point fails the numpy '
                   'certificate)')
    add_formulation_options(m)
    s = sub.add_parser('synth', help='solve (9)-(13) at d; K = X Z^-1 and its certificate',
                       description='One solve at --d. --gains-out writes the gains file of the '
                       'lmi_nonminimal controller (model arm2dof, measurement_delay = d, matrices '
                       'K and D, the certificate) if the certificate holds; exit 1 otherwise.')
    s.add_argument('--d', type=float, required=True, help='measurement delay, s (> 0)')
    _design_options(s)
    s.add_argument('--gains-out', metavar='FILE', help='write the gains file (YAML) here')
    s.add_argument('--overwrite', action='store_true', help='replace an existing gains file')
    add_formulation_options(s)
    add_design_parser(subparsers)

    g = subparsers.add_parser(
        'margin', help='exact delay margin of the linearised loop, and nonlinear by simulation',
        formatter_class=fmt,
        description='d_exact_linear: delay margin of e\' = A e + BK e(t-d) (Kronecker '
        'imaginary-axis crossings, cross-checked by the spectral method). computed_torque: '
        'e = [q~; q~\'], A = [[0, I], [0, 0]], BK = [[0, 0], [-Kp, -Kd]]; lmi_nonminimal: '
        'e = [pi~; v~], BK = B K from --gains. --sim: d_sim, the largest d for which the offline '
        f'simulator still tracks: max |q - q_r| over the last {SIM_WINDOW:g} s of a '
        f'--duration s run below {SIM_BOUND:g} rad and not growing (at most {SIM_GROWTH:g}x the '
        f'max over [{SIM_WINDOW:g} s, T - {SIM_WINDOW:g} s), or below {SIM_SETTLED:g} rad); '
        f'bisection to '
        f'{SIM_TOL * 1e3:g} ms.',
        epilog='exit codes: 0 done, 1 failure, 2 bad arguments')
    g.add_argument('--controller', choices=('computed_torque', 'lmi_nonminimal', 'predictor',
                                            'joint_feedforward'),
                   default='computed_torque', help='control law (default computed_torque)')
    g.add_argument('--gains', metavar='FILE',
                   help='gains file (lmi_nonminimal, joint_feedforward: K)')
    g.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                   help='law parameter, e.g. kp=16,16 (repeatable; comma-separated = per joint)')
    g.add_argument('--sim', action='store_true', help='also bisect the nonlinear margin d_sim')
    g.add_argument('--duration', type=float, default=SIM_DURATION,
                   help=f'--sim: simulated time per run, s (default {SIM_DURATION:g})')
    g.add_argument('--rate', type=float, default=1000.0, help='--sim: control rate, Hz (1000)')
    g.add_argument('--d-max', type=float, default=2.0,
                   help='--sim: largest delay searched, s (default 2)')
    g.add_argument('--tol', type=float, default=SIM_TOL,
                   help=f'--sim: bisection tolerance, s (default {SIM_TOL:g})')
    g.add_argument('--map-wn', metavar='LIST',
                   help='computed_torque: also map the margins over wn (rad/s, comma-separated) '
                        'with kp = wn^2, kd = 2 zeta wn')
    g.add_argument('--map-zeta', metavar='LIST', default='1.0',
                   help='damping ratios of the map (default 1.0)')
    g.add_argument('--json', action='store_true', help='print one JSON object')


# ----------------------------------------------------------------------------------------------
# lmi
# ----------------------------------------------------------------------------------------------

def _design(args: argparse.Namespace) -> dict[str, float]:
    return dict(beta1=args.beta1, beta2=args.beta2, delta1=args.delta1, delta2=args.delta2,
                h=args.h, eps=args.eps)


def _D(args: argparse.Namespace) -> Any:
    from delay_tools.lmi.bahrami import arm_inertia
    if args.model == '3d' and args.inertia_fill != 'isotropic':
        return arm_inertia('3d', inertia_fill=args.inertia_fill)
    return args.model


def _max_delay(args: argparse.Namespace) -> int:
    if args.formulation == 'jensen':
        return jensen_max_delay(args)
    from delay_tools.lmi.bahrami import max_delay, max_margin, necessary_conditions
    design = _design(args)
    if not args.tol > 0:
        raise ArgumentProblem(f'--tol must be > 0, got {args.tol}')
    if not (math.isfinite(args.d_lo) and args.d_lo > 0):
        raise ArgumentProblem(f'--d-lo must be a finite number > 0, got {args.d_lo}')
    res = max_delay(_D(args), **design, tol=args.tol, solver=args.solver,
                    structure=args.structure, d_lo=args.d_lo)
    nc = necessary_conditions(args.probe_d, beta1=args.beta1, beta2=args.beta2, h=args.h)
    if res.best is not None:
        status = res.best.status
    elif res.statuses:
        status = res.statuses[-1][1]
    else:
        status = ('not solved: necessary condition (N2) h > 1 fails (infeasible for every d)'
                  if not nc['n2'] else 'not solved: (N1) bound (beta1-1)/beta2 <= 1e-4 s')
    out: dict[str, Any] = {
        'd_max': res.d_max, 'feasible': res.d_max is not None, 'solver': args.solver,
        'status': status, 'solves': res.solves, 'seconds': res.seconds, 'model': args.model,
        'structure': args.structure, 'design': design, 'tol': args.tol,
        'statuses': [{'d': d, 'status': st, 'certified': ok} for d, st, ok in res.statuses],
        'necessary_conditions': {'d': args.probe_d, **nc},
    }
    if res.best is not None:
        out['worst_margin'] = res.best.worst_margin
    if not args.no_margin:
        t0 = time.perf_counter()
        mm = max_margin(args.probe_d, _D(args), **design, solver=args.solver,
                        structure=args.structure)
        out['max_margin'] = {'d': args.probe_d, 't': mm.t, 'status': mm.status,
                             'bound': mm.bound, 'seconds': time.perf_counter() - t0,
                             'reading': 't > 0: strictly feasible; t < 0: the common eigenvalue '
                             'violation of (9)-(13) at best'}
    _emit(out, args.json)
    return 0 if res.d_max is not None else 1


def _synth(args: argparse.Namespace) -> int:
    if args.formulation == 'jensen':
        return jensen_synth(args)
    from delay_tools.lmi.bahrami import necessary_conditions, synthesize
    if not (math.isfinite(args.d) and args.d > 0):
        raise ArgumentProblem(f'--d must be a finite number > 0, got {args.d}')
    design = _design(args)
    res = synthesize(args.d, _D(args), **design, solver=args.solver, structure=args.structure)
    out: dict[str, Any] = {
        'd': args.d, 'status': res.status, 'feasible': res.feasible, 'solver': args.solver,
        'certificate': res.certificate, 'worst_margin': res.worst_margin,
        'K_shape': list(res.K.shape) if res.K is not None else None, 'model': args.model,
        'seconds': res.solve_seconds, 'design': design,
        'necessary_conditions': necessary_conditions(args.d, beta1=args.beta1,
                                                     beta2=args.beta2, h=args.h),
    }
    code = 0 if res.feasible else 1
    if args.gains_out:
        if not res.feasible:
            out['gains_file'] = None
            out['gains_error'] = 'not written: the certificate does not hold'
        else:
            from delay_controller.errors import GainsFileError
            from delay_controller.gains import write_gains
            from delay_plant.arm2dof import JOINT_NAMES
            fields = res.gains_fields()
            fields['design'] = {**fields['design'], 'variant': args.model,
                                'inertia_fill': args.inertia_fill, 'solver': args.solver}
            try:
                gf = write_gains(args.gains_out, model='arm2dof', joint_names=JOINT_NAMES,
                                 measurement_delay=args.d, overwrite=args.overwrite, **fields)
            except GainsFileError as exc:
                print(f'lmi synth: {exc}', file=sys.stderr)
                return 1
            out['gains_file'] = str(gf.path)
            out['sha256'] = gf.sha256
    _emit(out, args.json)
    return code


# ----------------------------------------------------------------------------------------------
# margin
# ----------------------------------------------------------------------------------------------

def _parse_sets(items: Sequence[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition('=')
        if not sep or not key:
            raise ArgumentProblem(f'--set expects KEY=VALUE, got {item!r}')
        parts = [v.strip() for v in value.split(',')]
        try:
            nums = [float(v) for v in parts]
            out[key] = nums if len(nums) > 1 else nums[0]
        except ValueError:
            out[key] = value
    return out


def tracks(result: Any, *, window: float = SIM_WINDOW, bound: float = SIM_BOUND,
           growth: float = SIM_GROWTH, settled: float = SIM_SETTLED) -> tuple[bool, float]:
    """The stability criterion of ``margin --sim`` on a SimulationResult: (ok, last-window peak)."""
    err = np.abs(result.tracking_error)
    t = result.stamp_ns * 1e-9
    t_end = float(t[-1])
    last = err[t >= t_end - window]
    before = err[(t >= window) & (t < t_end - window)]
    if not np.all(np.isfinite(err)):
        return False, math.inf
    peak = float(last.max())
    prev = float(before.max()) if before.size else math.inf
    ok = peak < bound and (peak <= growth * prev or peak < settled)
    return ok, peak


def _simulate_ok(controller: str, params: dict[str, Any], d: float, *, duration: float,
                 rate: float, gains: str | None) -> tuple[bool, float]:
    from delay_tools.loop.scenario import Scenario
    from delay_tools.loop.simulator import simulate
    scenario = Scenario(controller=controller, controller_params=dict(params), duration=duration,
                        delay=d, rate_hz=rate, gains_file=gains)
    from delay_controller.errors import ControllerError
    from delay_tools.errors import DelayToolsError
    try:
        res = simulate(scenario)
    except (ControllerError, DelayToolsError):
        raise
    except (ValueError, ArithmeticError, np.linalg.LinAlgError):
        return False, math.inf   # e.g. a non-finite command (CommandError): diverged
    return tracks(res)


def _sim_margin(controller: str, params: dict[str, Any], *, d_guess: float, duration: float,
                rate: float, d_max: float, tol: float, gains: str | None) -> dict[str, Any]:
    """Bracket then bisect the largest d that still tracks (assumed monotone; runs returned)."""
    runs: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    period = 1.0 / rate

    def ok(d: float) -> tuple[bool, float]:
        d = round(round(d / period) * period, 9)   # whole ticks: the relay delays by whole ticks
        good, peak = _simulate_ok(controller, params, d, duration=duration, rate=rate,
                                  gains=gains)
        runs.append({'d': d, 'tracks': good, 'peak_last_window': peak})
        return good, d

    if not ok(0.0)[0]:
        return {'d_sim': None, 'reason': 'does not track even at d = 0', 'runs': runs,
                'seconds': time.perf_counter() - t0}
    lo, hi = 0.0, None
    d = min(max(d_guess, 2 * tol), d_max) if math.isfinite(d_guess) and d_guess > 0 else 0.1
    while True:
        good, d = ok(d)
        if not good:
            hi = d
            break
        lo = d
        if d >= d_max:
            return {'d_sim': lo, 'reason': f'tracks up to --d-max {d_max} s', 'runs': runs,
                    'seconds': time.perf_counter() - t0, 'censored': True}
        d = min(2.0 * d, d_max)
    while hi - lo > tol:
        good, mid = ok(0.5 * (lo + hi))
        if mid <= lo or mid >= hi:
            break                                  # tolerance below one tick
        if good:
            lo = mid
        else:
            hi = mid
    return {'d_sim': lo, 'd_sim_unstable': hi, 'runs': runs, 'tol': tol,
            'seconds': time.perf_counter() - t0}


def _linear_matrices(controller: str, params: dict[str, Any], gains: str | None
                     ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    from delay_tools.dde.margin import computed_torque_matrices
    info: dict[str, Any] = {}
    if controller in ('computed_torque', 'predictor'):
        from delay_controller.registry import law_defaults
        COMPUTED_TORQUE_DEFAULTS = law_defaults('computed_torque')
        kp = np.broadcast_to(np.asarray(params.get('kp', COMPUTED_TORQUE_DEFAULTS['kp']),
                                        dtype=np.float64), (2,))
        kd = np.broadcast_to(np.asarray(params.get('kd', COMPUTED_TORQUE_DEFAULTS['kd']),
                                        dtype=np.float64), (2,))
        info.update(kp=kp.tolist(), kd=kd.tolist(), state='e = [q~; q~\']')
        A, BK = computed_torque_matrices(kp, kd)
        if controller == 'predictor':
            info['note'] = ('predictor: with an exact model the delay leaves the loop, so the '
                            'linearised margin of the predicted loop is inf; the value below is '
                            'that of computed torque on the raw delayed error (for reference)')
        return A, BK, info
    if controller in ('lmi_nonminimal', 'joint_feedforward'):
        from delay_controller.laws.lmi_nonminimal import gain_matrix
        from delay_controller.registry import law_defaults
        JOINT_FEEDFORWARD_DEFAULTS = law_defaults('joint_feedforward')
        NONMINIMAL_DEFAULTS = law_defaults('lmi_nonminimal')

        from delay_tools.design.linearization import double_integrator, input_matrix
        nonminimal = controller == 'lmi_nonminimal'
        defaults = NONMINIMAL_DEFAULTS if nonminimal else JOINT_FEEDFORWARD_DEFAULTS
        K_value = params.get('K', defaults['K'])
        variant = str(params.get('variant', NONMINIMAL_DEFAULTS['variant']))
        if gains:
            from delay_controller.gains import read_gains
            gf = read_gains(gains, law=controller, model='arm2dof')
            if 'K' not in gf.matrices:
                raise ArgumentProblem(f'{gains}: no matrix K')
            K_value = np.asarray(gf.matrices['K'])
            variant = 'planar' if K_value.shape[0] == 6 else '3d'
            certified = gf.delay if gf.certificate.get('ok') else None
            if nonminimal:
                info['d_lmi_certified'] = certified
            elif gf.design.get('formulation') == 'jensen':
                info['d_certified'] = certified
            else:
                info['d_design'] = gf.delay      # spectral: a frozen-time design, no certificate
            info['gains_design'] = dict(gf.design)
            info['gains_sha256'] = gf.sha256
        if nonminimal:
            m = {'planar': 6, '3d': 12}.get(variant)
            if m is None:
                raise ArgumentProblem(f"variant must be 'planar' or '3d', got {variant!r}")
            info.update(variant=variant, state='e = [pi~; v~]')
        else:
            m = 2
            info.update(state='e = [q~; q~\']',
                        d_exact_linear_model='double integrator: the A0(t) terms along q_r are '
                        'ignored; d_frozen_linear includes them')
        K = gain_matrix(K_value, m)
        info.update(K_shape=list(K.shape), **({} if nonminimal else {'K': K.tolist()}))
        return double_integrator(m), input_matrix(m) @ K, info
    raise ArgumentProblem(f'unknown controller {controller!r}')


def _frozen_margin(K: np.ndarray, *, samples: int = 16, tol: float = 1e-3) -> dict[str, Any]:
    """Largest d with every frozen system (A0(t_i), B K, d) along q_r decaying (bisection)."""
    from delay_tools.lmi.gomez import bracket_and_bisect
    from delay_tools.lmi.jensen import bahrami_vertices
    from delay_tools.design.linearization import frozen_abscissa
    t0 = time.perf_counter()
    A0s = bahrami_vertices(samples)
    if frozen_abscissa(A0s, K, 0.0) >= 0:
        return {'d_frozen_linear': None, 'reason': 'a frozen system is unstable even at d = 0',
                'samples': samples, 'seconds': time.perf_counter() - t0}
    lo, hi, capped = bracket_and_bisect(lambda d: frozen_abscissa(A0s, K, d) < 0, start=0.1,
                                        cap=5.0, tol=tol, floor=tol)
    return {'d_frozen_linear': lo, 'd_frozen_unstable': None if capped else hi,
            'samples': samples, 'tol': tol, 'seconds': time.perf_counter() - t0}


def _margin(args: argparse.Namespace) -> int:
    from delay_tools.dde.margin import computed_torque_margin, exact_delay_margin
    params = _parse_sets(args.set)
    if args.gains and args.controller not in ('lmi_nonminimal', 'joint_feedforward'):
        raise ArgumentProblem('--gains is only used with --controller lmi_nonminimal or '
                              'joint_feedforward')
    t0 = time.perf_counter()
    A, BK, info = _linear_matrices(args.controller, params, args.gains)
    d_lin = exact_delay_margin(A, BK)
    d_spec = exact_delay_margin(A, BK, method='spectral')
    out: dict[str, Any] = {
        'controller': args.controller, 'params': params, 'd_exact_linear': d_lin,
        'd_exact_linear_spectral': d_spec, 'linear_seconds': time.perf_counter() - t0, **info,
    }
    if args.controller == 'joint_feedforward':
        frozen = _frozen_margin(np.asarray(info['K']))
        out['d_frozen_linear'] = frozen['d_frozen_linear']
        out['frozen'] = {**frozen, 'reading': 'largest d with every frozen linearisation along '
                         'q_r (A0(t_i) + B K e^{-s d}) decaying; d_exact_linear ignores A0\'s '
                         'gravity/inertia terms (double integrator)'}
    if args.controller in ('computed_torque', 'predictor'):
        out['d_closed_form'] = min(computed_torque_margin(p, d)
                                   for p, d in zip(info['kp'], info['kd']))
    if args.sim:
        sim_params = dict(params)
        if args.controller == 'computed_torque':
            sim_params.setdefault('reference_time', 'stamp')
        if args.controller == 'predictor':
            sim_params.setdefault('rate_hz', args.rate)
        if not (args.duration > 2 * SIM_WINDOW):
            raise ArgumentProblem(f'--duration must be > {2 * SIM_WINDOW:g} s')
        from delay_controller.errors import GainsFileError, LawError
        if args.gains:
            # the bisection runs the file's K at every delay it tries: hand K over as a
            # parameter (the law refuses a gains file designed for another delay, by design)
            from delay_controller.gains import read_gains
            gf = read_gains(args.gains, law=args.controller, model='arm2dof')
            K_file = np.asarray(gf.matrices['K'])
            taken = {'K': K_file.tolist()}
            if args.controller == 'lmi_nonminimal':
                taken['variant'] = 'planar' if K_file.shape[0] == 6 else '3d'
                if 'inertia_fill' in gf.design:
                    taken['inertia_fill'] = str(gf.design['inertia_fill'])
            clash = sorted(set(taken) & set(sim_params))
            if clash:
                raise ArgumentProblem(f'--set {", ".join(clash)} conflicts with --gains '
                                      f'{args.gains}: set one of them')
            sim_params.update(taken)
        try:
            guess = out.get('d_frozen_linear') or d_lin
            sim = _sim_margin(args.controller, sim_params, d_guess=guess if args.controller !=
                              'predictor' else 0.5, duration=args.duration, rate=args.rate,
                              d_max=args.d_max, tol=args.tol, gains=None)
        except (LawError, GainsFileError) as exc:
            print(f'margin --sim: {exc} (is {args.controller!r} registered in '
                  f'delay_controller.factory.LAW_FACTORIES?)', file=sys.stderr)
            return 1
        out['d_sim'] = sim['d_sim']
        out['sim'] = {**sim, 'criterion': (
            f'max |q - q_r| over the last {SIM_WINDOW:g} s of a {args.duration:g} s run < '
            f'{SIM_BOUND:g} rad and <= {SIM_GROWTH:g} x the max over [{SIM_WINDOW:g} s, T - '
            f'{SIM_WINDOW:g} s) '
            f'(or < {SIM_SETTLED:g} rad)'), 'rate_hz': args.rate, 'duration': args.duration,
            'controller_params': sim_params}
    if getattr(args, 'map_wn', None):
        if args.controller != 'computed_torque':
            raise ArgumentProblem('--map-wn is for --controller computed_torque')
        out['map'] = _margin_map(args)
    _emit(out, args.json)
    return 0


def _margin_map(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Exact linear (and with --sim nonlinear) margins of computed torque over (wn, zeta)."""
    from delay_tools.dde.margin import computed_torque_margin
    try:
        wns = [float(v) for v in args.map_wn.split(',')]
        zetas = [float(v) for v in args.map_zeta.split(',')]
    except ValueError:
        raise ArgumentProblem('--map-wn and --map-zeta take comma-separated numbers') from None
    if not all(v > 0 for v in wns + zetas):
        raise ArgumentProblem('--map-wn and --map-zeta must be > 0')
    rows = []
    for zeta in zetas:
        for wn in wns:
            kp, kd = wn * wn, 2.0 * zeta * wn
            row: dict[str, Any] = {'wn': wn, 'zeta': zeta, 'kp': kp, 'kd': kd,
                                   'd_exact_linear': computed_torque_margin(kp, kd)}
            if args.sim:
                sim = _sim_margin('computed_torque', {'kp': [kp, kp], 'kd': [kd, kd],
                                                      'reference_time': 'stamp'},
                                  d_guess=row['d_exact_linear'], duration=args.duration,
                                  rate=args.rate, d_max=args.d_max, tol=args.tol, gains=None)
                row['d_sim'] = sim['d_sim']
            rows.append(row)
    return rows


_COMMANDS = {'max-delay': _max_delay, 'synth': _synth}


def main(args: argparse.Namespace) -> int:
    """Run ``lmi <command>`` or ``margin`` from parsed arguments; returns the exit code."""
    if getattr(args, 'command', None) == 'design':
        name = 'design ' + str(args.design_command)
        run = {'design spectral': spectral}.get(name)
        label = name
    else:
        name = 'margin' if getattr(args, 'command', None) == 'margin' or \
            not hasattr(args, 'lmi_command') else str(args.lmi_command)
        run = _margin if name == 'margin' else _COMMANDS.get(name)
        label = 'margin' if name == 'margin' else f'lmi {name}'

    if run is None:
        print(f'lmi: unknown command {name!r}; known: {", ".join(_COMMANDS)}', file=sys.stderr)
        return 2
    from delay_controller.errors import ControllerError
    try:
        return run(args)
    except ArgumentProblem as exc:
        print(f'{label}: {exc}', file=sys.stderr)
        return 2
    except (ControllerError, LmiError) as exc:   # gains file / law problems, solver missing
        print(f'{label}: {exc}', file=sys.stderr)
        return 1
    except ValueError as exc:   # bad design values (bahrami_lmi), bad scenario values
        print(f'{label}: {exc}', file=sys.stderr)
        return 2

