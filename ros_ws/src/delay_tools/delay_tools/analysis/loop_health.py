"""Did the loop run as a loop? Watchdog periods and rejected inputs of a recorded run.

A run that spent most of its periods on the plant's safe effort, or whose nodes refused many of
their inputs (forged stamps, malformed messages), is not a success even when every message was
recorded. :func:`loop_health` reads the counters every node publishes on ``/diagnostics``
(the largest value recorded per node and key: the counters only grow; the relay and controller
publish them once a second, so inputs refused in a run's last second may not be in the bag).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from delay_tools.bags.signals import RunSignals

__all__ = ['MAX_REJECTED_FRACTION', 'MAX_WATCHDOG_FRACTION', 'LoopHealth', 'loop_health']

#: Default limit: periods on the watchdog's safe effort / periods of the run.
MAX_WATCHDOG_FRACTION = 0.1
#: Default limit: inputs refused by all nodes together / ticks of the run.
MAX_REJECTED_FRACTION = 0.01

#: (node name on /diagnostics, counter key) of every refused-input counter.
REJECTED_COUNTERS = (('plant', 'commands_rejected'), ('relay', 'rejected'),
                     ('command_relay', 'rejected'), ('controller', 'rejected'))


@dataclass(frozen=True)
class LoopHealth:
    """The counters and the verdict.

    Attributes:
        ticks: ticks the plant published.
        watchdog_episodes: times the plant's watchdog took over (realtime).
        watchdog_ticks: periods the safe effort was applied.
        rejected: refused inputs per ``node.key``.
        problems: why the run is not healthy (empty = healthy).
    """

    ticks: int
    watchdog_episodes: int
    watchdog_ticks: int
    rejected: dict[str, int] = field(default_factory=dict)
    problems: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return not self.problems

    def to_dict(self) -> dict[str, Any]:
        return {'ok': self.ok, 'ticks': self.ticks, 'watchdog_episodes': self.watchdog_episodes,
                'watchdog_ticks': self.watchdog_ticks, 'rejected': dict(self.rejected),
                'problems': list(self.problems)}


def _counters(signals: RunSignals) -> dict[str, dict[str, int]]:
    """node -> key -> the largest integer value recorded."""
    out: dict[str, dict[str, int]] = {}
    for record in signals.diagnostics:
        values = out.setdefault(record.name, {})
        for key, text in record.values.items():
            try:
                value = int(text)
            except ValueError:
                continue
            values[key] = max(values.get(key, value), value)
    return out


def loop_health(signals: RunSignals, *, max_watchdog_fraction: float = MAX_WATCHDOG_FRACTION,
                max_rejected_fraction: float = MAX_REJECTED_FRACTION) -> LoopHealth:
    """Watchdog periods and refused inputs of a run against their limits.

    Args:
        signals: the decoded bag.
        max_watchdog_fraction: largest healthy share of periods on the safe effort (0..1).
        max_rejected_fraction: largest healthy number of refused inputs per tick (0..1).

    Returns:
        The counters and the problems found (none = healthy).
    """
    counters = _counters(signals)
    plant = counters.get('plant', {})
    ticks = plant.get('ticks_published', 0)
    episodes = plant.get('watchdog_episodes', 0)
    watchdog_ticks = plant.get('watchdog_ticks', 0)
    rejected = {f'{node}.{key}': counters[node][key] for node, key in REJECTED_COUNTERS
                if key in counters.get(node, {})}
    problems = []
    periods = max(ticks, 1)
    if watchdog_ticks > max_watchdog_fraction * periods:
        problems.append(f'the watchdog held the safe effort for {watchdog_ticks} of {ticks} '
                        f'periods ({episodes} episodes; limit {max_watchdog_fraction:.0%})')
    total = sum(rejected.values())
    if total > max_rejected_fraction * periods:
        detail = ', '.join(f'{k} {v}' for k, v in rejected.items() if v)
        problems.append(f'{total} inputs were refused for {ticks} ticks ({detail}; limit '
                        f'{max_rejected_fraction:g} per tick)')
    return LoopHealth(ticks, episodes, watchdog_ticks, rejected, tuple(problems))
