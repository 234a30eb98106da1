"""``python -m delay_tools <subcommand>``: the project's command line."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Sequence


def _run_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser('run', help='run one experiment through the ROS graph and record it',
                       description='Start recorder, relay, controller and plant as separate '
                       'processes (lockstep), record a rosbag2 MCAP bag, print a summary.')
    p.add_argument('--scenario', help='scenario YAML (default: the built-in default experiment)')
    p.add_argument('--duration', type=float, help='simulated time, s (default 10)')
    p.add_argument('--delay', type=float, help='measurement delay d, s (default 0.1)')
    p.add_argument('--rate', type=float, help='control rate, Hz (default 1000)')
    p.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep',
                   help='lockstep (deterministic, default) or realtime (wall-clock timer, ZOH, '
                   'watchdog)')
    p.add_argument('--controller', choices=('computed_torque', 'delay_based', 'pd',
                                            'lmi_nonminimal', 'predictor', 'joint_feedforward'),
                   help='control law (default from the scenario: computed_torque)')
    p.add_argument('--model', choices=('arm2dof', 'motor_joints'),
                   help='plant model (default from the scenario: arm2dof)')
    p.add_argument('--gains', help='gains file the law takes its gains from (from the LMI tools)')
    p.add_argument('--kp', help='computed_torque kp, 1/s^2: one value or comma-separated per joint')
    p.add_argument('--kd', help='computed_torque kd, 1/s: one value or comma-separated per joint')
    p.add_argument('--reference-time', choices=('now', 'stamp'),
                   help="compare the delayed measurement with q_r 'now' (standard) or at its stamp")
    add_channel_arguments(p)
    p.add_argument('--out', help='bag directory to create (default runs/<time>_<controller>_d<d>)')
    p.add_argument('--overwrite', action='store_true', help='replace an existing bag directory')
    p.add_argument('--json', action='store_true', help='print the summary as one JSON object')
    p.add_argument('--no-analysis', action='store_true',
                   help='skip the analysis report (<bag>_analysis/report.md + plots) at the end')
    return p


def add_channel_arguments(p: argparse.ArgumentParser) -> None:
    """The relay's channel model (see README "When the network is worse")."""
    g = p.add_argument_group('channel (relay)')
    g.add_argument('--channel', choices=('constant', 'uniform', 'gamma'),
                   help='delay model (default constant d)')
    g.add_argument('--jitter', type=float, help='uniform: half-width around d, s')
    g.add_argument('--delay-min', type=float, help='lower clip of a varying delay, s')
    g.add_argument('--delay-max', type=float, help='upper clip of a varying delay, s')
    g.add_argument('--gamma-shape', type=float, help='gamma: shape k (mean = d)')
    g.add_argument('--dropout', choices=('none', 'bernoulli', 'gilbert_elliott'),
                   help='sample loss model (default none)')
    g.add_argument('--drop-probability', type=float, help='bernoulli: loss probability')
    g.add_argument('--order', choices=('stamp', 'overtake'),
                   help='stamp: never release an older sample (default); overtake: allow it')
    g.add_argument('--seed', type=int, help="seed of the channel's random generator (default 0)")
    g.add_argument('--channel-param', action='append', default=[], metavar='KEY=VALUE',
                   help='any other channel parameter, e.g. p_good_to_bad=0.02 (repeatable)')
    g.add_argument('--command-delay', type=float,
                   help='constant delay of a second relay on the command path (input delay), s')


def channel_from_args(args: argparse.Namespace, base: dict) -> dict:
    """The scenario's channel dict updated with the command-line options."""
    channel = dict(base)
    for key in ('channel', 'jitter', 'delay_min', 'delay_max', 'gamma_shape', 'dropout',
                'drop_probability', 'order', 'seed'):
        value = getattr(args, key, None)
        if value is not None:
            channel['kind' if key == 'channel' else key] = value
    for item in getattr(args, 'channel_param', []):
        key, sep, value = item.partition('=')
        if not sep:
            raise ValueError(f'--channel-param expects KEY=VALUE, got {item!r}')
        try:
            channel[key] = float(value)
        except ValueError:
            channel[key] = value
    return channel


def _sim_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser('sim', help='run a scenario offline (no ROS), same step functions',
                       description='Offline simulation of a scenario; prints the tracking summary.')
    p.add_argument('--scenario', help='scenario YAML')
    p.add_argument('--duration', type=float, help='simulated time, s')
    p.add_argument('--delay', type=float, help='measurement delay d, s')
    p.add_argument('--controller', choices=('computed_torque', 'delay_based', 'pd',
                                            'lmi_nonminimal', 'predictor', 'joint_feedforward'),
                   help='control law (default from the scenario)')
    p.add_argument('--model', choices=('arm2dof', 'motor_joints'), help='plant model')
    p.add_argument('--gains', help='gains file the law takes its gains from')
    add_channel_arguments(p)
    p.add_argument('--json', action='store_true', help='print one JSON object')
    return p


def _sim_main(args: argparse.Namespace) -> int:
    import numpy as np

    from delay_tools.errors import DelayToolsError
    from delay_tools.launch.launcher import default_scenario
    from delay_tools.loop.scenario import Scenario
    from delay_tools.loop.simulator import simulate
    try:
        scenario = Scenario.from_yaml(args.scenario) if args.scenario else default_scenario()
        changes = {k: v for k, v in (('duration', args.duration), ('delay', args.delay))
                   if v is not None}
        changes['channel'] = channel_from_args(args, scenario.channel)
        if args.command_delay is not None:
            changes['command_delay'] = args.command_delay
        for key, field_name in (('controller', 'controller'), ('model', 'model'),
                                ('gains', 'gains_file')):
            if getattr(args, key) is not None:
                changes[field_name] = getattr(args, key)
        if 'controller' in changes and changes['controller'] != scenario.controller:
            changes['controller_params'] = {}  # the scenario's gains belong to its own law
        scenario = scenario.replace(**changes)
        scenario.channel_model()
        result = simulate(scenario)
    except (DelayToolsError, ValueError) as exc:
        print(f'sim: {exc}', file=sys.stderr)
        return 2
    err = result.tracking_error
    joints = {name: {'rms_error': float(np.sqrt(np.mean(err[:, j] ** 2))),
                     'max_error': float(np.max(np.abs(err[:, j]))),
                     'effort_peak': float(np.max(np.abs(result.applied_effort[:, j])))}
              for j, name in enumerate(result.joint_names)}
    out = {'scenario': scenario.to_dict(), 'joints': joints, 'ticks': len(result.stamp_ns)}
    if args.json:
        print(json.dumps(out, sort_keys=True))
    else:
        for name, row in joints.items():
            print(f"{name}: rms {row['rms_error']:.5f} rad, max {row['max_error']:.5f} rad, "
                  f"peak effort {row['effort_peak']:.3f}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Dispatch to a subcommand; exit code 0 ok, 1 failure, 2 bad arguments."""
    parser = argparse.ArgumentParser(prog='python -m delay_tools',
                                     description='Delayed-measurement robot control loop tools.')
    sub = parser.add_subparsers(dest='command', required=True)
    run_p = _run_parser(sub)
    _sim_parser(sub)
    bench_p = sub.add_parser('bench', help='benchmark: graph steps/s vs the transport floor',
                             description='Measure lockstep steps/s in-process and multi-process, '
                             'a bare three-hop ping-pong (the floor), and the offline simulator.')
    bench_p.add_argument('--steps', type=int, default=3000, help='ticks per measurement')
    bench_p.add_argument('--repeats', type=int, default=3, help='repetitions (medians reported)')
    bench_p.add_argument('--json', action='store_true', help='print one JSON object')
    bench_p.add_argument('--cases', help='comma-separated subset, e.g. '
                         'multiprocess_graph,multiprocess_floor (default: all)')
    from delay_tools.cli.analyze import add_parsers as add_analysis_parsers
    add_analysis_parsers(sub)
    from delay_tools.cli.gomez import add_parsers as add_gomez_parsers
    add_gomez_parsers(sub)
    from delay_tools.cli.bahrami import add_parsers as add_bahrami_parsers
    add_bahrami_parsers(sub)
    repro_p = sub.add_parser('reproduce', help="a paper's numbers: paper vs project table",
                             description='gomez: Theorem 4 LMI checks, margins, exact DDE '
                             'analysis, and (unless --no-experiment) the noise experiment '
                             'through the ROS graph. bahrami: d_ana (LMIs), d_sim, the standard '
                             "controller's limit, exact margins, and (unless --no-experiment) "
                             'the Fig. 1-3 runs through the ROS graph.')
    repro_p.add_argument('paper', choices=('gomez', 'bahrami'))
    repro_p.add_argument('--no-experiment', action='store_true',
                         help='skip the ROS graph runs (analytic numbers only)')
    repro_p.add_argument('--out', default=None,
                         help='directory for the experiment bags and figures')
    repro_p.add_argument('--overwrite', action='store_true', help='replace existing bags')
    repro_p.add_argument('--json', action='store_true', help='print one JSON object')
    exp_p = sub.add_parser('experiment', help="a paper's experiment through the ROS graph",
                           description='gomez: delay-based vs PD on both PUMA joints under the '
                           'chirp noise, one lockstep 1 kHz run each, table + Figs. 1-2.')
    exp_p.add_argument('paper', choices=('gomez',))
    exp_p.add_argument('--out', default='runs/gomez_experiment',
                       help='directory for the bags and figures (default runs/gomez_experiment)')
    exp_p.add_argument('--duration', type=float, default=8.0, help='simulated time, s (8)')
    exp_p.add_argument('--delay', type=float, default=0.0,
                       help='extra measurement delay of the relay, s (0, as in the paper)')
    exp_p.add_argument('--offline', action='store_true',
                       help='use the offline simulator instead of the ROS graph')
    exp_p.add_argument('--overwrite', action='store_true', help='replace existing bags')
    exp_p.add_argument('--json', action='store_true', help='print one JSON object')
    rec_p = sub.add_parser('recover', help='rebuild a readable bag after the recorder was killed',
                           description='Copy every complete chunk of a cut-short MCAP bag into '
                           'a new bag (default: BAG_recovered) and say how many messages were '
                           'saved. The original is not modified.')
    rec_p.add_argument('bag', help='bag directory or .mcap file')
    rec_p.add_argument('--out', help='output bag directory (default: <BAG>_recovered)')
    rec_p.add_argument('--overwrite', action='store_true', help='replace the output if it exists')
    rec_p.add_argument('--json', action='store_true', help='print one JSON object')
    argv = list(sys.argv[1:] if argv is None else argv)
    args, _ = parser.parse_known_args(argv)
    if args.command == 'run':
        from delay_tools.launch.launcher import run_main
        return run_main(argv[1:], parser=run_p)
    args = parser.parse_args(argv)
    if args.command == 'sim':
        return _sim_main(args)
    if args.command in ('analyze', 'compare'):
        from delay_tools.cli.analyze import main as analysis_main
        return analysis_main(args)
    if args.command in ('lmi', 'margin', 'design'):
        from delay_tools.cli.bahrami import main as bahrami_main
        return bahrami_main(args)
    if args.command == 'gomez':
        from delay_tools.cli.gomez import main as gomez_main
        return gomez_main(args)
    if args.command == 'reproduce':
        if args.out is None:
            args.out = f'runs/reproduce_{args.paper}'
        if args.paper == 'bahrami':
            from delay_tools.cli.reproduce import reproduce_bahrami as bahrami_reproduce
            return bahrami_reproduce(args)
        from delay_tools.cli.reproduce import reproduce_gomez as reproduce_main
        return reproduce_main(args)
    if args.command == 'experiment':
        from delay_tools.cli.reproduce import experiment_gomez as experiment_main
        return experiment_main(args)
    if args.command == 'recover':
        from delay_tools.bags.recover import recover_main
        return recover_main(args)
    if args.command == 'bench':
        from delay_tools.bench.graph import bench_main
        return bench_main(args)
    parser.error(f'unknown command {args.command}')
    return 2


if __name__ == '__main__':
    sys.exit(main())
