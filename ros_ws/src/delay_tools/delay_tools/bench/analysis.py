"""Benchmark of ``analyze``: messages per second read and analysed from a synthetic bag.

``python -m delay_tools.bench.analysis [--ticks N] [--repeats R] [--json] [--keep DIR]`` writes a
lockstep-shaped bag with :class:`delay_tools.bags.writer.BagWriter` (zstd chunks, as the recorder writes
them): per tick one ``/clock``, ``/joint_states``, ``/joint_states/delayed`` (constant delay
0.1 s), ``/joint_command`` and ``/reference`` message, plus the plant's final ``/diagnostics``
and a manifest; the default 20 000 ticks make 100 001 messages. It then times
:func:`delay_tools.analysis.analyze_bag` (read + decode + every metric, in this process, imports
excluded) ``R`` times and prints the medians.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from delay_tools.analysis.analyze import analyze_bag
from delay_tools.bags.cdr import clock_cdr, diagnostic_array_cdr, joint_state_cdr
from delay_tools.bags.writer import MANIFEST_NAME, BagWriter

__all__ = ['main', 'write_synthetic_bag']

JS = 'sensor_msgs/msg/JointState'
DELAY_S = 0.1
DT_NS = 1_000_000
NAMES = ('joint1', 'joint2')


def write_synthetic_bag(path: Path, ticks: int, *, overwrite: bool = False) -> int:
    """Write the benchmark bag (``ticks`` lockstep ticks); returns the number of messages."""
    delay_ticks = round(DELAY_S * 1e9) // DT_NS
    t = np.arange(ticks) * DT_NS
    q = np.column_stack((np.sin(t * 1e-9) * 0.9, np.cos(2e-9 * t) * 0.9))
    wall0 = 1_800_000_000 * 1_000_000_000
    with BagWriter(path, overwrite=overwrite) as bag:
        for topic, msgtype in (('/clock', 'rosgraph_msgs/msg/Clock'), ('/joint_states', JS),
                               ('/joint_states/delayed', JS), ('/joint_command', JS),
                               ('/reference', JS),
                               ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray')):
            bag.add_topic(topic, msgtype)
        scenario = {'controller': 'computed_torque', 'delay': DELAY_S, 'duration':
                    (ticks - 1) * DT_NS / 1e9, 'rate_hz': 1e9 / DT_NS,
                    'effort_limit': [50.0, 50.0]}
        bag.add_metadata(MANIFEST_NAME, {
            'scenario': json.dumps(scenario), 'mode': 'lockstep',
            'delay_model': json.dumps({'kind': 'constant', 'delay': DELAY_S})})
        for k in range(ticks):
            s = int(t[k])
            wall = wall0 + k * 300_000
            pos = q[k].tolist()
            bag.write('/clock', clock_cdr(s), wall)
            bag.write('/joint_states', joint_state_cdr(s, NAMES, pos, (0.1, -0.2), (1.0, -2.0)),
                      wall + 10_000, s)
            j = max(k - delay_ticks, 0)
            bag.write('/joint_states/delayed',
                      joint_state_cdr(int(t[j]), NAMES, q[j].tolist(), (0.1, -0.2), (1.0, -2.0)),
                      wall + 60_000, s)
            bag.write('/joint_command', joint_state_cdr(s, NAMES, (), (), (1.5, -2.5)),
                      wall + 100_000, s)
            ref = (np.sin(s * 1e-9), np.cos(2e-9 * s))
            bag.write('/reference', joint_state_cdr(s, NAMES, ref, (0.0, 0.0), (0.0, 0.0)),
                      wall + 110_000, s)
        wall_s = ticks * 300e-6
        bag.write('/diagnostics', diagnostic_array_cdr(int(t[-1]), [(0, 'plant', 'finished', 'sim', {
            'ticks_published': str(ticks), 'periods_integrated': str(ticks - 1),
            'commands_rejected': '0', 'wall_seconds': f'{wall_s:.6f}',
            'sim_seconds': f'{t[-1] * 1e-9:.9f}'})]), wall0 + ticks * 300_000)
        return sum(bag.message_counts.values())


def main(argv: list[str] | None = None) -> int:
    """Entry point; exit code 0, or 1 if the analysis result is wrong, 2 on bad arguments."""
    parser = argparse.ArgumentParser(prog='python -m delay_tools.bench.analysis',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--ticks', type=int, default=20_000,
                        help='lockstep ticks in the synthetic bag (5 messages each; default '
                        '20000 = 100001 messages)')
    parser.add_argument('--repeats', type=int, default=3, help='timed runs (median; default 3)')
    parser.add_argument('--keep', type=Path, help='write the bag here and keep it (default: a '
                        'temporary directory)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    args = parser.parse_args(argv)
    if args.ticks < 2 or args.repeats < 1:
        parser.error('--ticks must be >= 2 and --repeats >= 1')
    tmp = None
    if args.keep is not None:
        bag = args.keep
    else:
        tmp = Path(tempfile.mkdtemp(prefix='analysis_bench_'))
        bag = tmp / 'bench'
    try:
        started = time.perf_counter()
        messages = write_synthetic_bag(bag, args.ticks, overwrite=args.keep is not None)
        write_s = time.perf_counter() - started
        size = sum(f.stat().st_size for f in bag.iterdir())
        totals, reads = [], []
        result = None
        for _ in range(args.repeats):
            started = time.perf_counter()
            result = analyze_bag(bag)
            totals.append(time.perf_counter() - started)
            reads.append(result.summary['timing']['read_seconds'])
        assert result is not None
        delay = result.summary['delay']
        ok = delay['mean'] == DELAY_S and delay['max'] == DELAY_S and delay['dropped'] == 0 \
            and result.summary['loop']['ticks'] == args.ticks
        median = statistics.median(totals)
        out = {
            'messages': messages, 'bag_bytes': size, 'write_seconds': write_s,
            'repeats': args.repeats, 'seconds_median': median,
            'read_seconds_median': statistics.median(reads),
            'analysis_seconds_median': median - statistics.median(reads),
            'messages_per_second': messages / median, 'all_seconds': totals, 'result_ok': ok,
        }
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{messages} messages ({size / 1e6:.1f} MB, zstd), median of {args.repeats}: "
              f"{median:.3f} s read + analysed ({out['read_seconds_median']:.3f} s reading) -> "
              f"{out['messages_per_second']:,.0f} msg/s; result {'ok' if ok else 'WRONG'}")
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
