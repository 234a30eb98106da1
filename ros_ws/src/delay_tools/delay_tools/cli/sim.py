"""``python -m delay_tools sim``: a scenario offline (no ROS), the same step functions."""

from __future__ import annotations

import argparse
import json
import sys

from delay_controller.errors import ControllerError
from delay_plant.errors import PlantError
from delay_tools.analysis.metrics import max_abs, rms
from delay_tools.cli.options import add_scenario_arguments, scenario_from_args
from delay_tools.errors import DelayToolsError


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """The ``sim`` subcommand's parser."""
    p = sub.add_parser('sim', help='run a scenario offline (no ROS), same step functions',
                       description='Offline simulation of a scenario; prints the tracking summary.')
    add_scenario_arguments(p)  # the same options as run
    p.add_argument('--json', action='store_true', help='print one JSON object')
    return p


def main(args: argparse.Namespace) -> int:
    """``python -m delay_tools sim``: see ``--help``. Exit 0 ok, 2 bad input."""

    from delay_tools.loop.simulator import simulate
    try:
        scenario = scenario_from_args(args)
        result = simulate(scenario)
    except (DelayToolsError, ControllerError, PlantError) as exc:  # the user's input
        print(f'sim: {exc}', file=sys.stderr)
        return 2
    err = result.tracking_error
    joints = {name: {'rms_error': rms(err[:, j]), 'max_error': max_abs(err[:, j]),
                     'effort_peak': max_abs(result.applied_effort[:, j])}
              for j, name in enumerate(result.joint_names)}
    out = {'scenario': scenario.to_dict(), 'joints': joints, 'ticks': len(result.stamp_ns)}
    if args.json:
        print(json.dumps(out, sort_keys=True))
    else:
        for name, row in joints.items():
            print(f"{name}: rms {row['rms_error']:.5f} rad, max {row['max_error']:.5f} rad, "
                  f"peak effort {row['effort_peak']:.3f}")
    return 0
