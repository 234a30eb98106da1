"""The launcher: one experiment end to end as separate ``python -m`` processes.

Starts the recorder, relay, controller and plant (in that order), each with a generated
``--params-file``; the plant waits for every endpoint to match (no fixed sleeps) and runs the
scenario in lockstep; the recorder closes the bag once every tick is recorded; the launcher then
stops every process it started and prints the summary read back from the bag.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml

from delay_tools.errors import DelayToolsError, ScenarioError
from delay_tools.loop.scenario import Scenario

NODE_MODULES = {
    'recorder': 'delay_tools.recorder_node',
    'relay': 'delay_tools.relay_node',
    'command_relay': 'delay_tools.relay_node',
    'controller': 'delay_controller.controller_node',
    'plant': 'delay_plant.plant_node',
}


def node_parameters(scenario: Scenario, bag: Path, *, mode: str = 'lockstep',
                    record: bool = True, manifest: dict[str, Any] | None = None,
                    overwrite: bool = False) -> dict[str, dict[str, Any]]:
    """The ROS parameters of every node for ``scenario`` (node name -> parameter dict)."""
    if mode not in ('lockstep', 'realtime'):
        raise ScenarioError(f"mode must be 'lockstep' or 'realtime', got {mode!r}")
    n = len(scenario.initial_position)
    controller: dict[str, Any] = {'controller': scenario.controller, 'model': scenario.model,
                                  'mode': mode}
    for key, value in scenario.controller_params.items():
        if isinstance(value, (list, tuple)):
            # ROS parameters are flat arrays: a matrix (e.g. K) goes row-major
            try:
                controller[key] = [float(v) for v in np.asarray(value, dtype=np.float64).ravel()]
            except (TypeError, ValueError):
                raise ScenarioError(f'controller_params.{key}: must be numbers or a numeric '
                                    f'matrix, got {value!r}') from None
        elif key in ('kp', 'kd', 'k1', 'k2', 'trajectory_start', 'trajectory_goal',
                     'trajectory_v_max', 'trajectory_a_max', 'effort_limit'):
            controller[key] = [float(value)] * n
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            controller[key] = float(value)
        else:
            controller[key] = value
    if scenario.controller in ('delay_based', 'predictor'):
        controller['rate_hz'] = float(scenario.rate_hz)
    controller['min_command_subscribers'] = 2 if record else 1
    if scenario.gains_file:
        controller['gains_file'] = str(Path(scenario.gains_file).resolve())
        controller['expected_delay'] = float(scenario.delay)
    plant: dict[str, Any] = {
        'model': scenario.model, 'mode': mode, 'rate_hz': float(scenario.rate_hz),
        'substeps': int(scenario.substeps), 'duration': float(scenario.duration),
        'initial_position': [float(v) for v in scenario.initial_position],
        'initial_velocity': [float(v) for v in scenario.initial_velocity],
        'effort_limit': [float(v) for v in scenario.effort_limit],
        'min_state_subscribers': 2 if record else 1,
        'min_clock_subscribers': 2 if record else 1,
    }
    plant.update(model_parameters(scenario.model, scenario.model_params, n))
    controller.update(model_parameters(scenario.model, scenario.law_model_params, n))
    noise = scenario.noise_model()
    if noise.kind != 'none':
        plant.update({'noise': noise.kind, 'noise_amplitude': float(noise.amplitude),
                      'noise_f0': float(noise.f0), 'noise_f1': float(noise.f1),
                      'noise_windows': noise.flat_windows(), 'noise_seed': int(noise.seed)})
    params = {
        'plant': plant,
        'relay': relay_parameters(scenario, mode),
        'controller': controller,
    }
    if scenario.command_delay > 0:
        params['command_relay'] = {
            'delay': float(scenario.command_delay), 'mode': mode,
            'input_topic': '/joint_command', 'output_topic': '/joint_command/delayed'}
        plant['command_topic'] = '/joint_command/delayed'
        plant['command_pairing'] = 'sequence'
    if record:
        params['recorder'] = {
            'output': str(bag), 'overwrite': overwrite, 'mode': mode,
            'manifest_json': json.dumps(manifest or {}, sort_keys=True),
        }
        extra = []
        if scenario.command_delay > 0:
            extra.append('/joint_command/delayed=sensor_msgs/msg/JointState')
        if noise.kind != 'none':
            extra.append('/joint_states/true=sensor_msgs/msg/JointState')
        if extra:
            params['recorder']['extra_topics'] = extra
    return params


def model_parameters(model: str, values: dict[str, Any], n: int) -> dict[str, Any]:
    """``<model>.<constant>`` ROS parameters for a node (plant or controller)."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, str):
            out[f'{model}.{key}'] = value
        elif isinstance(value, (list, tuple)):
            out[f'{model}.{key}'] = [float(v) for v in value]
        elif model == 'motor_joints':
            out[f'{model}.{key}'] = [float(value)] * n
        else:
            out[f'{model}.{key}'] = float(value)
    return out


def relay_parameters(scenario: Scenario, mode: str = 'lockstep') -> dict[str, Any]:
    """The relay's parameters for the scenario's channel model."""
    model = scenario.channel_model()
    data = model.to_dict()
    params: dict[str, Any] = {'delay': float(scenario.delay), 'mode': mode,
                              'channel': data.pop('kind')}
    delay_max = data.pop('delay_max')
    params['delay_max'] = -1.0 if delay_max is None else float(delay_max)
    data.pop('delay')
    for key, value in data.items():
        params[key] = value if isinstance(value, str) else int(value) if key == 'seed' \
            else float(value)
    return params


def scenario_manifest(scenario: Scenario, mode: str = 'lockstep') -> dict[str, Any]:
    """What the bag manifest says about the scenario: parameters, mode, delay models."""
    gains = None
    if scenario.gains_file:
        import hashlib
        gains = {'path': str(scenario.gains_file),
                 'sha256': hashlib.sha256(Path(scenario.gains_file).read_bytes()).hexdigest()}
    return {'scenario': scenario.to_dict(), 'mode': mode, 'gains': gains,
            'delay_model': scenario.channel_model().to_dict(),
            'command_delay_model': {'kind': 'constant', 'delay': scenario.command_delay}
            if scenario.command_delay > 0 else None,
            'noise_model': scenario.noise_model().to_dict()}


def write_params_file(params: dict[str, dict[str, Any]], path: Path) -> Path:
    """A ROS 2 params file with one section per node name."""
    data = {name: {'ros__parameters': values} for name, values in params.items()}
    path.write_text(yaml.safe_dump(data, sort_keys=True))
    return path


def child_environment() -> dict[str, str]:
    """The environment of every node process: localhost discovery, the run's domain id.

    Unless the user set ROS_DOMAIN_ID, this process reserves one no other run of the project
    holds (and keeps it while it lives), so concurrent runs never share a domain.
    """
    if 'ROS_DOMAIN_ID' not in os.environ:
        from delay_plant.ros_common import reserve_domain_ids
        os.environ['ROS_DOMAIN_ID'] = str(reserve_domain_ids(1))
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    return env


@dataclass
class LaunchResult:
    """Exit codes of the processes, the bag path and the wall time of the whole launch."""

    bag: Path
    returncodes: dict[str, int | None] = field(default_factory=dict)
    wall_seconds: float = 0.0
    failed: str = ''

    @property
    def ok(self) -> bool:
        return not self.failed and self.returncodes.get('plant') == 0 and \
            self.returncodes.get('recorder', 0) == 0


def _die_with_parent() -> None:
    """In the child, before exec: get SIGTERM if the launcher dies (Linux prctl)."""
    try:
        import ctypes
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _stop(proc: subprocess.Popen, timeout: float) -> int | None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    return proc.returncode


def launch(scenario: Scenario, bag: Path, *, overwrite: bool = False, record: bool = True,
           log_stream: Any = None, timeout: float | None = None,
           manifest: dict[str, Any] | None = None, mode: str = 'lockstep') -> LaunchResult:
    """Run ``scenario`` through the ROS graph as four processes; the bag goes to ``bag``.

    Raises:
        ScenarioError: the bag directory exists and ``overwrite`` is false.
    """
    bag = Path(bag)
    if bag.exists() and not bag.is_dir():
        raise ScenarioError(f'output {bag} is a file, not a bag directory')
    if bag.exists() and any(bag.iterdir()) and not overwrite:
        raise ScenarioError(f'output {bag} exists; choose another --out or pass --overwrite')
    bag.parent.mkdir(parents=True, exist_ok=True)
    run_manifest = scenario_manifest(scenario, mode)
    run_manifest.update(manifest or {})
    params = node_parameters(scenario, bag, record=record, manifest=run_manifest,
                             overwrite=overwrite, mode=mode)
    env = child_environment()
    out = log_stream if log_stream is not None else sys.stderr
    result = LaunchResult(bag)
    started = time.monotonic()
    procs: dict[str, subprocess.Popen] = {}
    limit = timeout if timeout is not None else 120.0 + scenario.ticks / 50.0
    with tempfile.TemporaryDirectory(prefix='delay_loop_') as tmp:
        params_file = write_params_file(params, Path(tmp) / 'params.yaml')
        try:
            for name in ('recorder', 'relay', 'command_relay', 'controller', 'plant'):
                if name not in params:
                    continue
                rename = ['-r', f'__node:={name}'] if name == 'command_relay' else []
                procs[name] = subprocess.Popen(
                    [sys.executable, '-m', NODE_MODULES[name], '--ros-args', *rename,
                     '--params-file', str(params_file)],
                    env=env, stdout=out, stderr=out, stdin=subprocess.DEVNULL,
                    preexec_fn=_die_with_parent)
            plant = procs['plant']
            deadline = time.monotonic() + limit
            while plant.poll() is None:
                early = [(n, p.returncode) for n, p in procs.items()
                         if n != 'plant' and p.poll() is not None]
                if early:
                    name, code = early[0]
                    print(f'launcher: the {name} exited early with code {code}; stopping the '
                          'run', file=sys.stderr)
                    result.failed = f'{name} exited early with code {code}'
                    break
                if time.monotonic() > deadline:
                    print(f'launcher: the plant did not finish within {limit:.0f} s; stopping',
                          file=sys.stderr)
                    result.failed = f'the plant did not finish within {limit:.0f} s'
                    break
                time.sleep(0.1)
            if 'recorder' in procs:
                recorder = procs['recorder']
                if plant.returncode == 0:
                    try:
                        recorder.wait(30.0)
                    except subprocess.TimeoutExpired:
                        print('launcher: the recorder did not close the bag within 30 s',
                              file=sys.stderr)
        except (KeyboardInterrupt, SystemExit):
            print('launcher: interrupted, stopping every node', file=sys.stderr)
            result.failed = 'interrupted'
        finally:
            for name in ('plant', 'controller', 'command_relay', 'relay', 'recorder'):
                if name in procs:
                    result.returncodes[name] = _stop(procs[name], 15.0)
    result.wall_seconds = time.monotonic() - started
    return result


def default_scenario() -> Scenario:
    """The default experiment, from the package's ``config/default.yaml``."""
    from importlib.resources import files
    return Scenario.from_yaml(Path(str(files('delay_tools') / 'config' / 'default.yaml')))


def default_bag_path(scenario: Scenario, root: Path = Path('runs')) -> Path:
    """runs/<UTC time>_<controller>_d<delay>_<pid> (unique per second and process)."""
    stamp = time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())
    return root / f'{stamp}_{scenario.controller}_d{scenario.delay:g}_{os.getpid()}'


def run_main(argv: Sequence[str] | None, *, parser: Any) -> int:
    """``python -m delay_tools run``: see ``--help``."""
    from delay_tools.analysis.summary import format_summary, summarize
    args = parser.parse_args(argv)
    # SIGTERM (a CI job's stop, `kill`) stops the nodes like Ctrl-C instead of orphaning them.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    try:
        scenario = Scenario.from_yaml(args.scenario) if args.scenario else default_scenario()
        changes: dict[str, Any] = {}
        if args.duration is not None:
            changes['duration'] = args.duration
        if args.delay is not None:
            changes['delay'] = args.delay
        if args.rate is not None:
            changes['rate_hz'] = args.rate
        ctrl = dict(scenario.controller_params)
        for key in ('kp', 'kd'):
            value = getattr(args, key)
            if value is not None:
                ctrl[key] = [float(v) for v in value.split(',')]
        if args.reference_time is not None:
            ctrl['reference_time'] = args.reference_time
        changes['controller_params'] = ctrl
        from delay_tools.cli.main import channel_from_args
        changes['channel'] = channel_from_args(args, scenario.channel)
        if args.command_delay is not None:
            changes['command_delay'] = args.command_delay
        if args.gains is not None:
            changes['gains_file'] = args.gains
        if args.controller is not None and args.controller != scenario.controller:
            changes['controller'] = args.controller
            # the scenario's gains belong to its own law; keep only what was given here
            changes['controller_params'] = {k: v for k, v in ctrl.items()
                                            if k not in scenario.controller_params}
        if args.model is not None:
            changes['model'] = args.model
        scenario = scenario.replace(**changes)
        scenario.channel_model()
        # Validate everything offline before starting processes.
        from delay_controller.factory import make_law
        from delay_plant.models import make_model
        from delay_plant.plant import PlantStepper
        model = make_model(scenario.model, scenario.model_params)
        PlantStepper.create(model, rate_hz=scenario.rate_hz, substeps=scenario.substeps,
                            effort_limit=scenario.effort_limit)
        make_law(scenario.controller, model, scenario.controller_params)
        bag = Path(args.out) if args.out else default_bag_path(scenario)
        print(f'launcher: {args.mode} {scenario.controller} at d = {scenario.delay:g} s for '
              f'{scenario.duration:g} s (ROS_DOMAIN_ID={child_environment()["ROS_DOMAIN_ID"]}) '
              f'-> {bag}', file=sys.stderr)
        result = launch(scenario, bag, overwrite=args.overwrite, mode=args.mode)
    except (DelayToolsError, ValueError) as exc:
        print(f'run: {exc}', file=sys.stderr)
        return 2
    if not result.ok:
        print(f'run: failed ({result.failed or "a node failed"}), exit codes '
              f'{result.returncodes}', file=sys.stderr)
        return 1
    summary = summarize(bag)
    summary['launch_wall_seconds'] = result.wall_seconds
    if not args.no_analysis:
        # The run ends with the analysis of the bag it just wrote: report and plots beside it.
        from delay_tools.analysis.analyze import analyze_bag
        from delay_tools.analysis.report import report_dir, write_report
        analysis = analyze_bag(bag)
        report = write_report(analysis, report_dir(bag))
        summary['report'] = str(report)
        summary['verdict'] = analysis.summary.get('verdict')
    if args.json:
        print(json.dumps(summary, sort_keys=True))
    else:
        print(format_summary(summary))
        if 'report' in summary:
            verdict = summary['verdict'] or {}
            print(f"verdict: {verdict.get('verdict')} ({verdict.get('reason')})")
            print(f"report: {summary['report']}")
    return 0
