"""``python -m delay_tools <subcommand>``: the top-level parser and the dispatch to each command."""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from delay_tools import progress
from delay_tools.cli import run as run_command
from delay_tools.cli import sim as sim_command
from delay_tools.cli import sweep as sweep_command
from delay_tools.cli.options import positive_int

#: Commands that can take more than a few seconds: they show a progress bar on a terminal
#: (``sweep`` draws its own, per grid point, in :mod:`delay_tools.sweep.engine`).
LONG_COMMANDS = frozenset({'reproduce', 'experiment', 'margin', 'lmi', 'design', 'recover',
                           'bench', 'gomez', 'view'})


def main(argv: Sequence[str] | None = None) -> int:
    """Dispatch to a subcommand; exit code 0 ok, 1 failure, 2 bad arguments."""
    parser = argparse.ArgumentParser(prog='python -m delay_tools',
                                     description='Delayed-measurement robot control loop tools.')
    sub = parser.add_subparsers(dest='command', required=True)
    run_p = run_command.add_parser(sub)
    sim_command.add_parser(sub)
    sweep_command.add_parser(sub)
    bench_p = sub.add_parser('bench', help='benchmark: graph steps/s vs the transport floor',
                             description='Measure lockstep steps/s in-process and multi-process, '
                             'a bare three-hop ping-pong (the floor), and the offline simulator.')
    bench_p.add_argument('suite', nargs='?', default='graph', choices=('graph', 'sweep'),
                         help='graph (default): the graph cases; sweep: the batched simulator '
                         'and the sweep engines on the 40 x 40 delay x wn map')
    bench_p.add_argument('--size', type=positive_int, help='sweep: grid points per axis (40)')
    bench_p.add_argument('--duration', type=float, help='sweep: simulated time per point, s (10)')
    bench_p.add_argument('--no-dask', action='store_true', help='sweep: skip the Dask cluster')
    bench_p.add_argument('--map', help='sweep: also draw the 40 x 40 map (PNG) to this path')
    bench_p.add_argument('--steps', type=positive_int, default=3000,
                         help='ticks per measurement (>= 1)')
    bench_p.add_argument('--repeats', type=positive_int, default=3,
                         help='repetitions (medians reported; >= 1)')
    bench_p.add_argument('--json', action='store_true', help='print one JSON object')
    bench_p.add_argument('--cases', help='comma-separated subset, e.g. '
                         'multiprocess_graph,multiprocess_floor (default: all)')
    bench_p.add_argument('--realtime-seconds', type=float, default=60.0,
                         help='wall seconds of each realtime case: the main job in --mode '
                         'realtime and the pacing floor, once per rate (60; 0 = none)')
    bench_p.add_argument('--realtime-rates', default='1000,2000',
                         help='comma-separated rates of the realtime cases, Hz (1000,2000)')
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
                             'the Fig. 1-3 runs through the ROS graph. robust: the delay '
                             'compensators with model errors (table, largest tracked delays, '
                             'Fig. 1-style plots; unless --no-experiment the best law through '
                             'the ROS graph).')
    repro_p.add_argument('paper', choices=('gomez', 'bahrami', 'robust'))
    repro_p.add_argument('--no-experiment', action='store_true',
                         help='skip the ROS graph runs (analytic numbers only)')
    repro_p.add_argument('--out', default=None,
                         help='directory for the experiment bags and figures')
    repro_p.add_argument('--overwrite', action='store_true', help='replace existing bags')
    repro_p.add_argument('--json', action='store_true', help='print one JSON object')
    from delay_tools.cli.reproduce import add_robust_arguments
    add_robust_arguments(repro_p)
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
    from delay_tools.cli.view import add_parser as add_view_parser
    add_view_parser(sub)
    argv = list(sys.argv[1:] if argv is None else argv)
    args, _ = parser.parse_known_args(argv)
    if args.command == 'run':
        return run_command.main(argv[1:], parser=run_p)
    args = parser.parse_args(argv)
    # A bar on stderr for the long commands, on a terminal and without --json only.
    label = ' '.join(a for a in argv[:2] if not a.startswith('-'))
    show = args.command in LONG_COMMANDS and progress.enabled(
        json_output=bool(getattr(args, 'json', False)))
    with progress.task(label, show=show):
        return _dispatch(parser, args)


def _dispatch(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """Run the parsed subcommand (every one but ``run``); its exit code."""
    if args.command == 'sim':
        return sim_command.main(args)
    if args.command == 'sweep':
        return sweep_command.main(args)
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
        if args.paper == 'robust':
            from delay_tools.cli.reproduce import reproduce_robust
            return reproduce_robust(args)
        from delay_tools.cli.reproduce import refuse_robust_options
        if refuse_robust_options(args):
            return 2
        if args.paper == 'bahrami':
            from delay_tools.cli.reproduce import reproduce_bahrami as bahrami_reproduce
            return bahrami_reproduce(args)
        from delay_tools.cli.reproduce import reproduce_gomez as reproduce_main
        return reproduce_main(args)
    if args.command == 'experiment':
        from delay_tools.cli.reproduce import experiment_gomez as experiment_main
        return experiment_main(args)
    if args.command == 'recover':
        from delay_tools.cli.recover import recover_main
        return recover_main(args)
    if args.command == 'view':
        from delay_tools.cli.view import view_main
        return view_main(args)
    if args.command == 'bench' and args.suite == 'sweep':
        from delay_tools.bench.sweep import sweep_bench_main
        return sweep_bench_main(args)
    if args.command == 'bench':
        from delay_tools.bench.graph import bench_main
        return bench_main(args)
    parser.error(f'unknown command {args.command}')
    return 2


if __name__ == '__main__':
    sys.exit(main())
