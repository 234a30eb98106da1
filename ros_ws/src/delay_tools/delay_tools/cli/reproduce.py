"""``python -m delay_tools reproduce bahrami|gomez`` and ``experiment gomez``: run a paper's
orchestration (:mod:`delay_tools.papers`) and print its table or one JSON object.

Exit codes: 0 done, 1 a run or a computation failed (the message says which).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from delay_tools.errors import DelayToolsError

__all__ = ['experiment_gomez', 'reproduce_bahrami', 'reproduce_gomez']


def reproduce_bahrami(args: Any) -> int:
    """``python -m delay_tools reproduce bahrami [--no-experiment] [--json]`` (see
    :mod:`delay_tools.papers.bahrami`)."""
    from delay_tools.papers.bahrami import analytic_results, corrected_results, experiment, format_table
    out_dir = Path(args.out)
    try:
        res = analytic_results(out_dir)
        res['corrected'] = corrected_results(out_dir)
        if not args.no_experiment:
            res['experiment'] = experiment(out_dir, res['repaired_set']['gains_file'],
                                           overwrite=args.overwrite,
                                           corrected=res.get('corrected'))
    except (DelayToolsError, ValueError) as exc:
        print(f'reproduce: {exc}', file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(res, sort_keys=True, default=lambda o: None if o is None else float(o)))
    else:
        print(format_table(res))
        for path in res.get('experiment', {}).get('figures', []):
            print(f'figure: {path}')
    return 0


def reproduce_gomez(args: Any) -> int:
    """``python -m delay_tools reproduce gomez [--no-experiment] [--json]``.

    With the experiment, each joint also gets ``experiment``: ``tracking_rms`` per controller
    (rad) and ``feedback_voltage_rms_ratio_noise`` (PD / delay-based); the full experiment
    result (bags, figures, every metric) is under the top-level ``experiment``.
    """
    from delay_tools.papers.gomez import analytic_results, format_table
    results = analytic_results()
    if not args.no_experiment:
        from delay_tools.papers.gomez_experiment import format_experiment, run_experiment
        try:
            experiment = run_experiment(Path(args.out), overwrite=args.overwrite)
        except (DelayToolsError, ValueError) as exc:
            print(f'reproduce: experiment failed: {exc}', file=sys.stderr)
            return 1
        for joint, row in experiment['joints'].items():
            results[joint]['experiment'] = {
                'tracking_rms': row['tracking_rms'],
                'feedback_voltage_rms_ratio_noise': row['feedback_voltage_rms_ratio_noise'],
                'voltage_rms_ratio_noise': row['voltage_rms_ratio_noise'],
            }
        results['experiment'] = experiment
    if args.json:
        print(json.dumps(results, sort_keys=True, default=float))
        return 0
    print(format_table(results))
    if 'experiment' in results:
        print()
        print(format_experiment(results['experiment']))
        for path in results['experiment'].get('figures', []):
            print(f'figure: {path}')
    return 0


def experiment_gomez(args: Any) -> int:
    """``python -m delay_tools experiment gomez`` (:mod:`delay_tools.papers.gomez_experiment`)."""
    from delay_tools.papers.gomez_experiment import format_experiment, run_experiment
    try:
        result = run_experiment(Path(args.out), duration=args.duration, delay=args.delay,
                                through_ros=not args.offline, overwrite=args.overwrite)
    except (DelayToolsError, ValueError) as exc:
        print(f'experiment: {exc}', file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(result, sort_keys=True))
    else:
        print(format_experiment(result))
        for path in result.get('figures', []):
            print(f'figure: {path}')
    return 0
