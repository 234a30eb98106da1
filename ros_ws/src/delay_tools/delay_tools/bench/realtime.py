"""``bench``'s realtime cases: the main job in ``--mode realtime`` against the pacing floor.

For each rate: one realtime run of the four processes with the recorder (``launch(...,
mode='realtime')``, what ``scripts/run.sh --mode realtime`` starts) for ``seconds`` of wall
time, scored from its bag alone (the plant's final /diagnostics: period statistics and the
scheduling it was granted; the recorded counts: lost messages), and the floor: the same pacing
loop with nothing to do (:mod:`delay_tools.bench.pacing`) for as long, in its own process.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from delay_tools.loop.scenario import Scenario

#: The issue's targets for realtime mode.
ON_TIME_TARGET = 0.999
RATE_TOLERANCE = 0.005
#: Topics that carry one message per tick in a realtime run.
TICK_TOPICS = ('/clock', '/joint_states')


def realtime_graph(rate_hz: float, seconds: float) -> dict[str, Any]:
    """One realtime run of the main job at ``rate_hz`` (Hz) for ``seconds`` (s).

    Returns:
        The plant's period statistics and grants (``loop.realtime`` of the run summary),
        ``ticks``, ``messages_lost`` (ticks the bag lacks on /clock and /joint_states), and the
        target checks ``meets_on_time``, ``meets_rate``, ``meets_lost``.

    Raises:
        RuntimeError: the run failed (its log tail in the message).
    """
    from delay_tools.analysis.summary import summarize
    from delay_tools.launch.launcher import launch
    with tempfile.TemporaryDirectory() as tmp, open(Path(tmp) / 'log', 'w+') as log:
        bag = Path(tmp) / 'bag'
        result = launch(Scenario(duration=seconds, rate_hz=rate_hz), bag, record=True,
                        log_stream=log, mode='realtime')
        if not result.ok:
            log.seek(0)
            raise RuntimeError(f'realtime run failed: {result.returncodes}\n{log.read()[-2000:]}')
        summary = summarize(bag)
    ticks = int(summary['loop']['ticks'])
    lost = sum(max(ticks - int(summary['counts'].get(topic, 0)), 0) for topic in TICK_TOPICS)
    entry: dict[str, Any] = {'rate_hz': rate_hz, 'seconds': seconds, 'ticks': ticks,
                             'messages_lost': lost, **summary['loop'].get('realtime', {})}
    return score(entry, rate_hz) | {'meets_lost': lost == 0}


def realtime_floor(rate_hz: float, seconds: float) -> dict[str, Any]:
    """The pacing floor at ``rate_hz`` for ``seconds``, in a child process (its own scheduling).

    Raises:
        RuntimeError: the child printed no JSON object.
    """
    from delay_tools.launch.launcher import child_environment
    out = subprocess.run([sys.executable, '-m', 'delay_tools.bench.pacing', '--rate',
                          str(rate_hz), '--seconds', str(seconds)], env=child_environment(),
                         capture_output=True, text=True, timeout=seconds + 120, check=False)
    try:
        entry = json.loads(out.stdout.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError) as exc:
        raise RuntimeError(f'pacing floor printed no result: {out.stdout[-500:]!r} '
                           f'{out.stderr[-1500:]!r}') from exc
    return score(entry, rate_hz)


def score(entry: dict[str, Any], rate_hz: float) -> dict[str, Any]:
    """``entry`` with the on-time and rate checks against the targets added."""
    on_time = entry.get('periods_on_time')
    rate = entry.get('achieved_rate_hz')
    return {**entry, 'on_time_target': ON_TIME_TARGET, 'rate_tolerance': RATE_TOLERANCE,
            'meets_on_time': on_time is not None and on_time >= ON_TIME_TARGET,
            'meets_rate': rate is not None and abs(rate - rate_hz) <= RATE_TOLERANCE * rate_hz}


def realtime_cases(rates: list[float], seconds: float) -> dict[str, tuple[str, float]]:
    """Case name -> (kind, rate): ``realtime_graph_<rate>hz`` and ``realtime_floor_<rate>hz``."""
    cases: dict[str, tuple[str, float]] = {}
    for rate in rates:
        label = f'{rate:g}hz'
        cases[f'realtime_graph_{label}'] = ('graph', rate)
        cases[f'realtime_floor_{label}'] = ('floor', rate)
    return cases


def run_realtime_case(kind: str, rate_hz: float, seconds: float) -> dict[str, Any]:
    """Run one case of :func:`realtime_cases`."""
    return realtime_graph(rate_hz, seconds) if kind == 'graph' else realtime_floor(rate_hz,
                                                                                    seconds)
