"""Tests of delay_tools.cli.bahrami (``lmi max-delay``, ``lmi synth``, ``margin``) via main()."""

from __future__ import annotations

import argparse
import json

import pytest

from delay_tools.cli import bahrami as bahrami_cli

#: Pinned in tests/test_bahrami_lmi.py (Clarabel, eps 1e-6, tol 1e-3): beta2 = 0.01, h = 10.
REPAIRED = ['--beta2', '0.01', '--h', '10']
REPAIRED_DMAX = 0.5068


def _run(capsys, *argv: str) -> tuple[int, dict]:
    parser = argparse.ArgumentParser(prog='python -m delay_tools')
    bahrami_cli.add_parsers(parser.add_subparsers(dest='command', required=True))
    code = bahrami_cli.main(parser.parse_args(list(argv)))
    out = capsys.readouterr().out
    return code, (json.loads(out) if out.strip().startswith('{') else {'_text': out})


def test_max_delay_defaults_are_the_printed_set_and_infeasible(capsys):
    code, out = _run(capsys, 'lmi', 'max-delay', '--json')
    assert code == 1
    assert out['d_max'] is None and out['feasible'] is False
    assert out['solver'] == 'CLARABEL' and out['solves'] == 0 and 'N2' in out['status']
    assert out['seconds'] >= 0
    assert out['design'] == {'beta1': 1.7, 'beta2': 260.0, 'delta1': 100.0, 'delta2': 100.0,
                             'h': 0.1, 'eps': 1e-6}
    nc = out['necessary_conditions']
    assert nc['n1'] is False and nc['n2'] is False and nc['d_bound'] == pytest.approx(0.7 / 260)
    assert out['max_margin']['t'] == pytest.approx(-0.03848, abs=2e-4)   # as test_bahrami_lmi


def test_max_delay_repaired_set(capsys):
    code, out = _run(capsys, 'lmi', 'max-delay', *REPAIRED, '--json', '--no-margin')
    assert code == 0 and out['feasible'] is True
    assert out['d_max'] == pytest.approx(REPAIRED_DMAX, abs=2e-3)
    assert out['status'] == 'optimal' and out['solves'] == len(out['statuses']) > 5
    assert all(r['certified'] == (r['d'] <= out['d_max']) for r in out['statuses'])


def test_synth_writes_a_gains_file_and_margin_reads_it(capsys, tmp_path):
    from delay_controller.gains import read_gains
    path = tmp_path / 'lmi.yaml'
    code, out = _run(capsys, 'lmi', 'synth', '--d', '0.3', *REPAIRED, '--json',
                     '--gains-out', str(path))
    assert code == 0 and out['feasible'] is True and out['K_shape'] == [6, 12]
    assert max(out['certificate'].values()) < 0
    gf = read_gains(path, law='lmi_nonminimal', model='arm2dof')
    assert gf.measurement_delay == pytest.approx(0.3) and gf.matrices['K'].shape == (6, 12)
    code, out = _run(capsys, 'margin', '--controller', 'lmi_nonminimal', '--gains', str(path),
                     '--json')
    assert code == 0
    assert out['d_lmi_certified'] == pytest.approx(0.3)
    # The certified delay must not exceed the exact margin of the linear error system.
    assert out['d_exact_linear'] >= 0.3
    assert out['d_exact_linear_spectral'] == pytest.approx(out['d_exact_linear'], rel=1e-6)


def test_synth_infeasible_printed_set_writes_nothing(capsys, tmp_path):
    path = tmp_path / 'lmi.yaml'
    code, out = _run(capsys, 'lmi', 'synth', '--d', '0.43', '--json', '--gains-out', str(path))
    assert code == 1 and out['feasible'] is False and not path.exists()


def test_margin_computed_torque_exact_linear(capsys):
    code, out = _run(capsys, 'margin', '--controller', 'computed_torque', '--set', 'kp=16,16',
                     '--set', 'kd=8,8', '--json')
    assert code == 0
    assert out['d_exact_linear'] == pytest.approx(0.647409 / 4.0, abs=1e-4)
    assert out['d_closed_form'] == pytest.approx(out['d_exact_linear'], rel=1e-9)
    assert out['d_exact_linear_spectral'] == pytest.approx(out['d_exact_linear'], rel=1e-6)


def test_margin_computed_torque_sim_bisection(capsys):
    # 200 Hz keeps it short; the margin is within a few ms of the linear one.
    code, out = _run(capsys, 'margin', '--controller', 'computed_torque', '--set', 'kp=16',
                     '--set', 'kd=8', '--sim', '--rate', '200', '--json')
    assert code == 0
    sim = out['sim']
    assert sim['d_sim_unstable'] - out['d_sim'] <= 5e-3 + 1e-9
    assert abs(out['d_sim'] - out['d_exact_linear']) < 0.02
    assert any(r['tracks'] for r in sim['runs']) and not all(r['tracks'] for r in sim['runs'])


def test_bad_arguments_exit_2(capsys):
    code, _ = _run(capsys, 'margin', '--set', 'kp')
    assert code == 2
    code, _ = _run(capsys, 'lmi', 'synth', '--d', '-1')
    assert code == 2
    code, _ = _run(capsys, 'margin', '--controller', 'computed_torque', '--gains', 'x.yaml')
    assert code == 2
