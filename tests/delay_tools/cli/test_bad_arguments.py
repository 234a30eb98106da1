"""``run`` and ``sim`` refuse every bad number up front: exit 2, one line, no traceback, no bag.

The table is generated from the parsers themselves (every option of type float or int), so an
option added later is covered too; the values are the ones that used to overflow
(inf, 1e400, 1e308), NaN, and ones a node would only refuse after start-up (1e10 s, 1e9 Hz, a
20-digit seed).
"""

from __future__ import annotations

import argparse

import pytest

from delay_tools.cli import run as run_command
from delay_tools.cli import sim as sim_command
from delay_tools.cli.main import main

BAD = ['inf', '-inf', 'nan', '1e400', '1e308', '-1e308', '1e10', '12345678901234567890']


def numeric_options(add_parser) -> list[str]:
    sub = argparse.ArgumentParser().add_subparsers()
    parser = add_parser(sub)
    return [a.option_strings[-1] for a in parser._actions
            if a.option_strings and a.type in (float, int)
            and a.dest not in ('max_watchdog_fraction', 'max_rejected_fraction')]


RUN_OPTIONS = numeric_options(run_command.add_parser)
SIM_OPTIONS = numeric_options(sim_command.add_parser)
CASES = [('run', o, v) for o in RUN_OPTIONS for v in BAD] + \
    [('sim', o, v) for o in SIM_OPTIONS for v in BAD]


def test_the_table_covers_the_options_of_the_issue() -> None:
    for option in ('--duration', '--delay', '--rate', '--command-delay', '--jitter', '--seed'):
        assert option in RUN_OPTIONS and option in SIM_OPTIONS


@pytest.mark.parametrize('command,option,value', CASES)
def test_bad_numbers_are_refused_up_front(command, option, value, tmp_path, capsys) -> None:
    out = tmp_path / 'bag'
    argv = [command, f'{option}={value}'] + (['--out', str(out), '--no-analysis']
                                             if command == 'run' else [])
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse: not a number of the option's type
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert 'Traceback' not in err and err.strip()
    assert not out.exists()


@pytest.mark.parametrize('command', ['run', 'sim'])
def test_a_directory_or_binary_scenario_is_refused(command, tmp_path, capsys) -> None:
    binary = tmp_path / 'b.yaml'
    binary.write_bytes(b'\x89PNG\r\n\x1a\n\xff\xfe')
    for scenario, text in ((tmp_path, 'is a directory'), (binary, 'not UTF-8')):
        assert main([command, '--scenario', str(scenario)]) == 2
        assert text in capsys.readouterr().err


def test_bench_refuses_zero_steps_and_repeats(capsys) -> None:
    for argv in (['bench', '--steps', '0'], ['bench', '--repeats', '0']):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        assert 'must be >= 1' in capsys.readouterr().err


def test_bench_refuses_bad_realtime_options(capsys) -> None:
    for argv, text in ((['--realtime-rates', 'fast'], '--realtime-rates'),
                       (['--realtime-rates', '0'], '--realtime-rates > 0'),
                       (['--realtime-seconds', '-1'], '--realtime-seconds must be >= 0'),
                       (['--cases', 'realtime_graph_1000hz', '--realtime-seconds', '0'],
                        'needs --realtime-seconds > 0'),
                       (['--cases', 'realtime_graph_7hz'], 'its rate in --realtime-rates'),
                       (['--realtime-rates', 'inf'], '(finite)'),
                       (['--realtime-seconds', 'nan'], '(finite)'),
                       (['--cases', 'realtime_bogus'], 'unknown case')):
        assert main(['bench', *argv]) == 2, argv
        assert text in capsys.readouterr().err, argv


def test_analyze_refuses_a_huge_window(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(['analyze', str(tmp_path), '--window', '1e308:'])
    assert exc.value.code == 2 and 'must be a finite time' in capsys.readouterr().err


def test_margin_refuses_an_unknown_set_parameter(capsys) -> None:
    assert main(['margin', '--controller', 'computed_torque', '--set', 'bogus=1']) == 2
    assert "unknown computed_torque parameter(s) ['bogus']" in capsys.readouterr().err


def test_sim_takes_the_documented_one_value_gains_and_the_options_of_run(capsys) -> None:
    import json
    assert main(['sim', '--kp', '16', '--kd', '8', '--rate', '500', '--duration', '0.5',
                 '--reference-time', 'stamp', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['scenario']['controller_params']['kp'] == 16.0
    assert out['scenario']['rate_hz'] == 500.0 and out['ticks'] == 251


def test_recover_tells_a_cli_user_the_option(tmp_path, capsys) -> None:
    from delay_tools.bags.writer import BagWriter
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    (tmp_path / 'out').mkdir()
    (tmp_path / 'out' / 'notes.txt').write_text('keep')
    code = main(['recover', str(tmp_path / 'bag'), '--out', str(tmp_path / 'out')])
    err = capsys.readouterr().err
    assert code == 1 and 'overwrite=True' not in err
    assert (tmp_path / 'out' / 'notes.txt').read_text() == 'keep'


@pytest.mark.parametrize('option', ['--rate', '--duration'])
@pytest.mark.parametrize('value', BAD)
def test_margin_sim_refuses_bad_numbers(option, value, capsys) -> None:
    code = main(['margin', '--controller', 'computed_torque', '--sim', f'{option}={value}'])
    err = capsys.readouterr().err
    assert code == 2 and 'Traceback' not in err and err.startswith('margin: ')


def test_an_integer_channel_param_is_parsed_as_one(capsys) -> None:
    import json
    assert main(['sim', '--channel-param', 'seed=3', '--duration', '0.1', '--json']) == 0
    assert json.loads(capsys.readouterr().out)['scenario']['channel']['seed'] == 3
