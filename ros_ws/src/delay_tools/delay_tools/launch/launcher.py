"""The launcher: one experiment end to end as separate ``python -m`` processes.

Starts the recorder, relay, controller and plant (in that order), each with a generated
``--params-file``; the plant waits for every endpoint to match (no fixed sleeps) and runs the
scenario in lockstep; the recorder closes the bag once every tick is recorded; the launcher then
stops every process it started. (The ``run`` command, :mod:`delay_tools.cli.run`, prints the
summary read back from the bag.)
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from delay_tools.errors import ScenarioError
from delay_tools.launch.domains import ensure_domain_id
from delay_tools.launch.parameters import node_parameters, scenario_manifest, write_params_file
from delay_tools.loop.scenario import Scenario
from delay_tools.progress import step

NODE_MODULES = {
    'recorder': 'delay_tools.recorder_node',
    'relay': 'delay_tools.relay_node',
    'command_relay': 'delay_tools.relay_node',
    'controller': 'delay_controller.controller_node',
    'plant': 'delay_plant.plant_node',
}


def child_environment() -> dict[str, str]:
    """The environment of every node process: localhost discovery, the run's domain id.

    Unless the user set ROS_DOMAIN_ID, this process reserves one no other run of the project
    holds (and keeps it while it lives), so concurrent runs never share a domain.
    """
    ensure_domain_id()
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
        """The plant finished with 0 and the recorder (if any) closed its bag with 0."""
        return not self.failed and self.returncodes.get('plant') == 0 and \
            self.returncodes.get('recorder', 0) == 0


def check_scenario(scenario: Scenario) -> None:
    """Build the scenario's model, plant stepper and law offline, before any process starts.

    Raises:
        DelayToolsError, ValueError: what the model, stepper or law refuses (names the value).
    """
    from delay_controller.registry import make_law
    from delay_plant.models import make_model
    from delay_plant.plant import PlantStepper
    model = make_model(scenario.model, scenario.model_params)
    PlantStepper.create(model, rate_hz=scenario.rate_hz, substeps=scenario.substeps,
                        effort_limit=scenario.effort_limit)
    make_law(scenario.controller, model, scenario.controller_params)


def _die_with_parent() -> None:
    """In the child, before exec: get SIGTERM if the launcher dies (Linux prctl)."""
    try:
        import ctypes
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _stop(proc: subprocess.Popen, timeout: float) -> int | None:
    """SIGINT ``proc``, wait ``timeout`` s, then kill it; its exit code."""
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
           manifest: dict[str, Any] | None = None, mode: str = 'lockstep',
           foxglove: tuple[str, int] | None = None) -> LaunchResult:
    """Run ``scenario`` through the ROS graph as four processes; the bag goes to ``bag``.

    ``foxglove=(host, port)`` makes the recorder serve every topic live on a Foxglove WebSocket
    server (see :mod:`delay_tools.live.server`).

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
    if foxglove is not None:
        if 'recorder' not in params:
            raise ScenarioError('the Foxglove live view is served by the recorder: record=True')
        params['recorder'].update(foxglove_host=foxglove[0], foxglove_port=int(foxglove[1]))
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
                # A recorder that exits 0 has closed a complete bag (the plant finished and is
                # only slow to exit, e.g. on a loaded machine): not an early exit.
                early = [(n, p.returncode) for n, p in procs.items()
                         if n != 'plant' and p.poll() is not None
                         and not (n == 'recorder' and p.returncode == 0)]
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
    step(f'run {bag.name} ({result.wall_seconds:.0f} s)')
    return result


def default_bag_path(scenario: Scenario, root: Path = Path('runs')) -> Path:
    """runs/<UTC time>_<controller>_d<delay>_<pid> (unique per second and process)."""
    stamp = time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())
    return root / f'{stamp}_{scenario.controller}_d{scenario.delay:g}_{os.getpid()}'
