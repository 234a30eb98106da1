"""``gomez`` subcommands (delay_tools.cli.gomez) and ``reproduce_gomez.analytic_results``.

Pinned numbers are those of the paper's Sec. 3 example as recomputed in test_gomez_lmi.py and
test_dde_roots.py (which hold the evidence, e.g. for the joint-2 erratum of the printed P).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from delay_controller.gains import read_gains
from delay_plant.motor_joints import PUMA_GAINS, PUMA_JOINTS, error_dynamics_coefficients
from delay_tools.cli.gomez import add_parsers, main
from delay_tools.dde import roots as dde_roots
from delay_tools.design.gomez import crossing_analysis, decay_h_intervals, joint_problem
from delay_tools.lmi import gomez as gomez_lmi
from delay_tools.papers.gomez import JOINT_KEYS, analytic_results, format_table


@pytest.fixture(autouse=True, scope='module')
def _blas(single_threaded_openblas: None) -> None:
    """Small dense eigenproblems: single-threaded BLAS (conftest)."""


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='python -m delay_tools')
    add_parsers(p.add_subparsers(dest='command', required=True))
    return p


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    args = parser().parse_args(['gomez', *argv])
    rc = main(args)
    out, err = capsys.readouterr()
    return rc, out, err


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, dict[str, Any], str]:
    rc, out, err = run(capsys, *argv, '--json')
    assert out.count('\n') == 1 and out.endswith('\n'), out     # exactly one JSON object
    obj = json.loads(out)
    assert isinstance(obj, dict)
    return rc, obj, err


def coeffs(i: int) -> dict[str, float]:
    a1, a2, b1 = error_dynamics_coefficients(PUMA_JOINTS[i])
    return {'a1': a1, 'a2': a2, 'b1': b1}


# ---------------------------------------------------------------------------------- check


def test_check_printed_pairs(capsys: pytest.CaptureFixture[str]) -> None:
    rc, obj, _ = run_json(capsys, 'check', '--joint', '1')
    assert rc == 0
    assert obj['command'] == 'gomez check' and obj['source'] == 'paper'
    assert obj['lmi_max_eig'] == pytest.approx(-0.681949, abs=1e-5)
    assert obj['verdict'] == 'satisfies' and obj['satisfies'] is True
    assert obj['P'] == [[1.55, 0.5096], [0.5096, 0.4584]] and obj['r'] == 1.0665
    assert (obj['k1'], obj['k2'], obj['sigma'], obj['h']) == (3.0, 2.0, 0.2, 0.1)
    assert obj['units']['k1'] == 'V/rad' and obj['units']['h'] == 's'
    # joint 2's printed pair violates (9) (erratum, see test_gomez_lmi.py): exit 1
    rc, obj, _ = run_json(capsys, 'check', '--joint', '2')
    assert rc == 1
    assert obj['lmi_max_eig'] == pytest.approx(0.273721, abs=1e-5)
    assert obj['verdict'] == 'violates' and '>= 0' in obj['reason']


def test_check_user_pair_and_text(capsys: pytest.CaptureFixture[str]) -> None:
    # r = 0.00265 (a dropped zero) makes the printed joint-2 P pass
    rc, obj, _ = run_json(capsys, 'check', '--joint', '2', '--r', '0.00265')
    assert rc == 0 and obj['source'] == 'user'
    assert obj['lmi_max_eig'] == pytest.approx(-0.0016855, abs=1e-6)
    rc, obj, _ = run_json(capsys, 'check', '--joint', '1', '--P', '1,0,-1', '--r', '1')
    assert rc == 1 and 'not positive definite' in obj['reason']
    rc, out, err = run(capsys, 'check', '--joint', '1')
    assert rc == 0 and err == ''
    assert 'k1 = 3 V/rad' in out and 'sigma = 0.2 1/s' in out and 'h = 0.1 s' in out
    assert '-0.681949' in out and 'verdict: satisfies' in out


@pytest.mark.parametrize('argv, name', [
    (('check', '--joint', '1', '--P', '1,2'), '--P'),
    (('check', '--joint', '1', '--P', '1,x,2'), '--P'),
    (('check', '--joint', '1', '--r', '-1'), '--r'),
    (('check', '--joint', '1', '--r', 'nan'), '--r'),
    (('check', '--joint', '1', '--h', '0'), '--h'),
    (('check', '--joint', '1', '--sigma', '-0.2'), '--sigma'),
    (('check', '--joint', '1', '--k1', 'abc'), '--k1'),
    (('check', '--joint', '1', '--k1', '3,215'), '--k1'),
    (('solve', '--k2', '2,53,1'), '--k2'),
    (('solve', '--joint', '1', '--gains-out', 'x.yaml'), '--gains-out'),
    (('solve', '--eps', '-1'), '--eps'),
    (('max-h', '--joint', '1', '--tol', '0'), '--tol'),
    (('max-h', '--joint', '1', '--h-cap', 'inf'), '--h-cap'),
    (('mu', '--joint', '1', '--tau-bound', '-1'), '--tau-bound'),
    (('tune', '--joint', '1', '--sigma', '0'), '--sigma'),
    (('exact', '--joint', '1', '--d', '-0.1'), '--d'),
    (('exact', '--joint', '1', '--n-scan', '1'), '--n-scan'),
    (('exact', '--joint', '1', '--n-roots', 'two'), '--n-roots'),
])
def test_bad_arguments_exit_2_naming_the_parameter(capsys: pytest.CaptureFixture[str],
                                                   argv: tuple[str, ...], name: str) -> None:
    rc, out, err = run(capsys, *argv, '--json')
    assert rc == 2
    assert out == ''
    assert name in err, err


@pytest.mark.parametrize('argv', [
    ('check',), ('check', '--joint', '3'), ('solve', '--solver', 'MOSEK'), ('tune', '--joint', '1'),
    ('nope',),
])
def test_argparse_errors_exit_2(capsys: pytest.CaptureFixture[str], argv: tuple[str, ...]) -> None:
    with pytest.raises(SystemExit) as info:
        parser().parse_args(['gomez', *argv])
    assert info.value.code == 2
    assert capsys.readouterr().out == ''


def test_exact_help_states_the_equation(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        parser().parse_args(['gomez', 'exact', '--help'])
    assert info.value.code == 0
    text = capsys.readouterr().out
    assert "x'(t) = A x(t) + B k1 C x(t - d) + B k2 C x(t - h - d)" in ' '.join(text.split())


# ---------------------------------------------------------------------------------- solve


def test_solve_all_writes_a_gains_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / 'gomez_gains.yaml'
    rc, obj, _ = run_json(capsys, 'solve', '--gains-out', str(path))
    assert rc == 0 and obj['feasible'] is True
    for j, name in enumerate(('joint1', 'joint2')):
        res = obj['joints'][name]
        assert res['feasible'] and res['certificate'] < 0 and res['r'] > 0
        assert (res['k1'], res['k2']) == PUMA_GAINS[j]
        assert np.trace(np.array(res['P'])) == pytest.approx(1.0, abs=1e-9)
    assert obj['joints']['joint1']['certificate'] == pytest.approx(-0.3884, abs=1e-3)
    g = read_gains(path, law='delay_based', model='motor_joints',
                   joint_names=('joint1', 'joint2'), delay=0.1)
    assert obj['gains_file']['sha256'] == g.sha256
    assert g.matrix('k1').tolist() == [3.0, 215.0] and g.matrix('k2').tolist() == [2.0, 53.0]
    assert g.scalar('h') == 0.1 and g.scalar('sigma') == 0.2
    assert g.certificate['ok'] is True
    for j in (1, 2):
        P, r = g.matrix(f'P_joint{j}'), g.scalar(f'r_joint{j}')
        cert = gomez_lmi.check_theorem4(P, r, *PUMA_GAINS[j - 1], 0.2, 0.1, **coeffs(j - 1))
        assert cert == g.certificate[f'lmi9_joint{j}'] < 0        # recomputed, identical
        assert g.certificate[f'P_positive_joint{j}'] < 0
        assert g.certificate[f'r_positive_joint{j}'] == -r
    assert g.design['J_m'] == [1.1407, 4.7142]
    # a second run refuses to overwrite, --overwrite replaces
    rc, out, err = run(capsys, 'solve', '--gains-out', str(path))
    assert rc == 1 and 'exists' in err
    rc, out, err = run(capsys, 'solve', '--gains-out', str(path), '--overwrite')
    assert rc == 0 and 'gains file' in out and 'delay h = 0.1 s' in out


def test_solve_infeasible_exits_1_without_file(capsys: pytest.CaptureFixture[str],
                                               tmp_path: Path) -> None:
    rc, obj, _ = run_json(capsys, 'solve', '--joint', '1', '--k1', '-3', '--k2', '1')
    assert rc == 1 and obj['feasible'] is False
    path = tmp_path / 'g.yaml'
    rc, obj, err = run_json(capsys, 'solve', '--k1=-3,215', '--k2', '1,53', '--gains-out',
                            str(path))
    assert rc == 1 and not path.exists() and 'no gains file' in err
    assert obj['joints']['joint2']['feasible'] is True and obj['gains_file'] is None


def test_solve_scs_cross_check(capsys: pytest.CaptureFixture[str]) -> None:
    rc, obj, _ = run_json(capsys, 'solve', '--joint', '1', '--solver', 'scs')
    assert rc == 0
    res = obj['joints']['joint1']
    assert res['solver'] == 'SCS' and res['feasible']
    assert res['margin'] == pytest.approx(-0.3884, abs=1e-3)


# ---------------------------------------------------------------------------------- max-h, mu


def test_max_h(capsys: pytest.CaptureFixture[str]) -> None:
    # (h_max at tolerance 1e-4 s is pinned in test_analytic_results_values)
    rc, obj, _ = run_json(capsys, 'max-h', '--joint', '1', '--tol', '1e-3')
    assert rc == 0 and obj['feasible'] and not obj['capped']
    assert obj['h_max'] == pytest.approx(2.4394, abs=2e-3)
    assert 0 < obj['h_infeasible'] - obj['h_max'] <= obj['tol'] == 1e-3
    assert obj['solves'] >= 10 and obj['seconds'] > 0
    assert obj['certificate_at_h_max'] < 0
    # same bracketing and bisection as gomez_lmi.max_h
    assert obj['h_max'] == gomez_lmi.max_h(*PUMA_GAINS[0], 0.2, **coeffs(0), tol=1e-3)
    rc, obj, _ = run_json(capsys, 'max-h', '--joint', '2', '--tol', '1e-3')
    assert rc == 0 and obj['h_max'] == pytest.approx(0.52382, abs=2e-3)
    rc, obj, _ = run_json(capsys, 'max-h', '--joint', '1', '--k1', '-3', '--k2', '1',
                          '--tol', '1e-2')
    assert rc == 1 and obj['h_max'] == 0.0 and obj['feasible'] is False
    rc, obj, _ = run_json(capsys, 'max-h', '--joint', '1', '--h-cap', '0.5')
    assert rc == 0 and obj['capped'] and obj['h_max'] == 0.5
    rc, out, _ = run(capsys, 'max-h', '--joint', '2', '--tol', '1e-2')
    assert 'h_max = ' in out and ' s (LMI (9) feasible' in out and 'solves' in out


def test_mu(capsys: pytest.CaptureFixture[str]) -> None:
    rc, obj, _ = run_json(capsys, 'mu', '--joint', '1')
    assert rc == 0
    assert obj['m'] == pytest.approx(2.2358e-4, rel=1e-4)
    assert obj['mu_given'] == pytest.approx(7.6020e-3, rel=1e-4)
    assert obj['given_is_certificate'] is True
    assert obj['mu_min'] == pytest.approx(1.66356e-3, rel=1e-3)
    assert obj['certificate'] < 0 and obj['cond_min'] == pytest.approx(1.48809, rel=1e-3)
    rc, obj, _ = run_json(capsys, 'mu', '--joint', '2')
    assert rc == 0
    assert obj['given_is_certificate'] is False
    assert obj['mu_min'] == pytest.approx(8.481e-4, rel=1e-3)
    rc, obj, _ = run_json(capsys, 'mu', '--joint', '1', '--tau-bound', '2')
    assert obj['mu_min'] == pytest.approx(2 * 1.66356e-3, rel=1e-3)       # linear in m
    rc, out, _ = run(capsys, 'mu', '--joint', '2')
    assert 'rad/s^2' in out and 'NOT a certificate' in out and ' rad ' in out


# ---------------------------------------------------------------------------------- tune


def test_tune(capsys: pytest.CaptureFixture[str]) -> None:
    rc, obj, _ = run_json(capsys, 'tune', '--joint', '1', '--sigma', '0.2')
    assert rc == 0 and obj['found'] is True
    assert obj['K_min'] == pytest.approx(1.744817, rel=1e-6)      # sigma (sigma + a2) / b1
    assert obj['K_crit'] == pytest.approx(7.063502, rel=1e-6)
    assert obj['candidates'] == obj['hurwitz'] == 45
    assert obj['k1'] > 0 and obj['k2'] > 0 and obj['hurwitz_margin'] < 0
    assert obj['lmi']['feasible'] and obj['lmi']['certificate'] < 0
    # the rule picks the smallest mu over the grid (deterministic): K = 3 K_min, k2 share 0.1
    assert obj['k1'] == pytest.approx(0.9 * 3 * 1.744817, rel=1e-6)
    assert obj['k2'] == pytest.approx(0.1 * 3 * 1.744817, rel=1e-6)
    assert obj['mu_min'] <= obj['paper_gains']['mu_min'] * 1.01
    assert obj['paper_gains']['hurwitz_margin'] == pytest.approx(-0.4948755, abs=1e-6)
    # step 1 is impossible when sigma >= B_m / (2 J_m) (trace of E is fixed by the plant)
    rc, obj, _ = run_json(capsys, 'tune', '--joint', '1', '--sigma', '2')
    assert rc == 1 and obj['found'] is False and 'B_m/(2 J_m)' in obj['reason']
    assert obj['sigma_limit'] == pytest.approx(3.45 / (2 * 1.1407))


# ---------------------------------------------------------------------------------- exact


def test_exact_paper_joints(capsys: pytest.CaptureFixture[str]) -> None:
    # (the full default scan, [0, 6] s in 60 steps, is pinned in test_analytic_results_values)
    rc, obj, _ = run_json(capsys, 'exact', '--joint', '1', '--h-scan', '4', '--n-scan', '40')
    assert rc == 0
    assert obj['roots'][0] == pytest.approx([-0.725233, 0.0], abs=1e-6)
    assert obj['roots'][1] == pytest.approx([-2.224116, 0.0], abs=1e-6)
    assert obj['stable'] and obj['decay_at_least_sigma']
    assert obj['h_stable_max'] is None and obj['crossing_frequencies'] == []
    assert obj['h_decay_sigma_max'] == pytest.approx(3.470109, abs=1e-6)
    rc, obj, _ = run_json(capsys, 'exact', '--joint', '2', '--h-scan', '3', '--n-scan', '30')
    assert obj['roots'][0] == pytest.approx([-0.776542, 3.386874], abs=1e-6)
    assert obj['h_stable_max'] is None
    np.testing.assert_allclose(obj['decay_intervals'], [[0.0, 2.792294]], atol=1e-6)
    assert obj['h_decay_sigma_max'] == pytest.approx(2.792294, abs=1e-6)
    rc, out, _ = run(capsys, 'exact', '--joint', '2', '--h-scan', '1', '--n-scan', '5')
    assert 'every h >= 0 s' in out and '(1/s)' in out and '3.38687j' in out


def test_exact_crossing_delay_has_a_root_on_the_axis(capsys: pytest.CaptureFixture[str]) -> None:
    # joint 1 with k2 = 8 V/rad: |p(j w)| = |b1 k2| has a solution, so stability ends at a finite h
    rc, obj, _ = run_json(capsys, 'exact', '--joint', '1', '--k2', '8', '--h', '1.0')
    assert rc == 0 and obj['stable']
    hc = obj['h_stable_max']
    assert hc == pytest.approx(1.953354951, abs=1e-8)
    w = obj['crossing_frequencies'][0]
    jp = joint_problem(1)
    A0, A1 = jp.closed_loop(3.0, 8.0)
    z = dde_roots.rightmost_roots(A0, [(A1, hc)], n_roots=2)
    assert abs(z[0].real) < 1e-9 and abs(abs(z[0].imag) - w) < 1e-8
    # the independent scan (collocation roots + Brent) finds the same boundary
    scan = decay_h_intervals(jp, k1=3.0, k2=8.0, d=0.0, sigma=0.0, h_scan=3.0, n_scan=30)
    assert scan['decay_intervals'][0][1] == pytest.approx(hc, abs=1e-8)
    rc, obj, _ = run_json(capsys, 'exact', '--joint', '1', '--k2', '8', '--h', '2.5')
    assert obj['stable'] is False


def test_exact_measurement_delay_stability_switches() -> None:
    """Joint 2 with d = 0.15 s: stability switches in h; the exact crossings match a scan."""
    jp = joint_problem(2)
    cross = crossing_analysis(jp, k1=215.0, k2=53.0, d=0.15, h_cap=4.0)
    expected = [[0.0, 0.023064183], [0.890054524, 1.944534185], [3.290208748, 3.866004187]]
    np.testing.assert_allclose(cross['stable_intervals'], expected, atol=1e-8)
    assert cross['h_stable_max'] == pytest.approx(0.023064183, abs=1e-8)
    scan = decay_h_intervals(jp, k1=215.0, k2=53.0, d=0.15, sigma=0.0, h_scan=4.0, n_scan=80)
    np.testing.assert_allclose(scan['decay_intervals'], expected, atol=1e-8)
    # with d = 0.3 s the loop is unstable at h = 0 but stabilised by h in a window
    cross = crossing_analysis(jp, k1=215.0, k2=53.0, d=0.3, h_cap=4.0)
    assert cross['unstable_at_h0'] == 2 and cross['h_stable_max'] == 0.0
    np.testing.assert_allclose(cross['stable_intervals'], [[1.413121579, 1.555568808]], atol=1e-8)


# ---------------------------------------------------------------------------------- reproduce


@pytest.fixture(scope='module')
def results() -> dict[str, Any]:
    return analytic_results()  # speed is a benchmark matter, not asserted here


def test_analytic_results_keys(results: dict[str, Any]) -> None:
    assert set(results) == {'joint1', 'joint2', 'settings', 'details'}
    for name in ('joint1', 'joint2'):
        assert set(results[name]) == set(JOINT_KEYS) | {'paper'}
        assert set(JOINT_KEYS) == {
            'hurwitz_margin', 'printed_lmi_max_eig', 'lmi_feasible_at_h', 'h_max_lmi',
            'mu_printed', 'mu_min', 'exact_h_stable_max', 'exact_h_decay_sigma_max',
            'rightmost_root'}
    json.dumps(results, allow_nan=False)
    assert results['settings']['decay_scan'] == {'h_min': 0.0, 'h_max': 6.0, 'n_scan': 60,
                                                 'step': 0.1, 'brent_tol': 1e-9}


def test_analytic_results_values(results: dict[str, Any]) -> None:
    j1, j2 = results['joint1'], results['joint2']
    assert j1['hurwitz_margin'] == pytest.approx(-0.4948755, abs=1e-6)
    assert j2['hurwitz_margin'] == pytest.approx(-0.7047134, abs=1e-6)
    assert j1['printed_lmi_max_eig'] == pytest.approx(-0.681949, abs=1e-5)
    assert j2['printed_lmi_max_eig'] == pytest.approx(0.273721, abs=1e-5)
    assert j1['lmi_feasible_at_h'] is True and j2['lmi_feasible_at_h'] is True
    assert j1['h_max_lmi'] == pytest.approx(2.4394, abs=2e-4)
    assert j2['h_max_lmi'] == pytest.approx(0.52382, abs=2e-4)
    assert j1['mu_printed'] == pytest.approx(7.6020e-3, rel=1e-4)
    assert j2['mu_printed'] == pytest.approx(9.4594e-4, rel=1e-4)      # not a certificate
    assert j1['mu_min'] == pytest.approx(1.66356e-3, rel=1e-3)
    assert j2['mu_min'] == pytest.approx(8.481e-4, rel=1e-3)
    assert j1['exact_h_stable_max'] is None and j2['exact_h_stable_max'] is None
    assert j1['exact_h_decay_sigma_max'] == pytest.approx(3.470109, abs=1e-6)
    assert j2['exact_h_decay_sigma_max'] == pytest.approx(2.792294, abs=1e-6)
    assert j1['rightmost_root'] == pytest.approx([-0.725233, 0.0], abs=1e-6)
    assert j2['rightmost_root'] == pytest.approx([-0.776542, 3.386874], abs=1e-6)
    # the LMI is conservative: its h_max is below the exact decay >= sigma bound
    assert j1['h_max_lmi'] < j1['exact_h_decay_sigma_max']
    assert j2['h_max_lmi'] < j2['exact_h_decay_sigma_max']
    assert j1['paper']['P'] == [[1.55, 0.5096], [0.5096, 0.4584]] and j2['paper']['r'] == 0.0265
    assert j1['paper']['printed_satisfies_lmi'] is True and j1['paper']['h_max_lmi'] is None
    assert results['details']['joint2']['printed_is_certificate'] is False
    np.testing.assert_allclose(results['details']['joint2']['exact_h_decay_sigma_intervals'],
                               [[0.0, 2.792294], [3.505539, 3.985769]], atol=1e-6)


def test_format_table(results: dict[str, Any]) -> None:
    text = format_table(results)
    for fragment in ('paper', 'joint 1', 'joint 2', '-0.4949', '-0.7047', '-0.6819 (holds)',
                     '+0.2737 (VIOLATED)', '2.4394', '0.5237', '7.6020e-03',
                     '(not a certificate)', '1.6636e-03', '8.4810e-04', 'every h', '3.4701',
                     '2.7923 (+3.506-3.986)', '-0.7252', '-0.7765 ± 3.3869j', '1/s', 'rad'):
        assert fragment in text, fragment


def test_building_the_parser_does_not_import_cvxpy() -> None:
    """``add_parsers`` runs for every project command: cvxpy (~2.5 s) must load only on use."""
    import subprocess
    import sys
    code = ('import argparse, sys\n'
            'from delay_tools.cli.gomez import DEFAULT_SOLVER, add_parsers\n'
            'add_parsers(argparse.ArgumentParser().add_subparsers())\n'
            "assert 'cvxpy' not in sys.modules and 'delay_tools.lmi.gomez' not in sys.modules\n"
            "assert DEFAULT_SOLVER == 'CLARABEL'\n")
    subprocess.run([sys.executable, '-c', code], check=True, timeout=60)
    assert gomez_lmi.DEFAULT_SOLVER == 'CLARABEL'
