"""The plant's side of the loop protocol, ROS-free: ticks, deadlines, watchdog, silent nodes.

``lockstep``: the plant publishes tick k (t_k = k * period), then waits for the command stamped
t_k (``command_pairing='stamp'``; ``'sequence'``: the next command, stamped <= t_k, behind a
command-path relay); a command for another tick, or none before the deadline (``command_timeout``
seconds of monotonic wall time after the tick went out), is a hard error naming the silent node.
``realtime``: the plant steps on a wall-clock timer, holds the latest valid command (zero-order
hold) and, after ``watchdog_periods`` periods without one, applies the safe effort until commands
come back.

:class:`PlantProtocol` holds that state machine and every text the plant node logs about it; the
node (:mod:`delay_plant.plant_node`) only translates messages and timers into its calls, as the
relay node does with :class:`delay_tools.loop.delay_line.DelayLine`. All times passed in are
monotonic wall-clock seconds (``time.monotonic()``); simulation times are integer nanoseconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from .errors import CommandError, PlantError
from .timebase import seconds_from_ns, stamp_lead_error

MODES = ('lockstep', 'realtime')
#: Period of the relay's /diagnostics reports (s; relay_node publishes them at 1 Hz).
RELAY_REPORT_PERIOD = 1.0
#: Longest wait past a missed deadline for a relay report newer than the tick (s).
RELAY_REPORT_GRACE = 3.0
COMMAND_PAIRINGS = ('stamp', 'sequence')


def period_statistics(step_wall: Sequence[float], period_ns: int) -> dict[str, float]:
    """The statistics of a paced loop's steps: rate, period percentiles, deadlines.

    Args:
        step_wall: monotonic wall time of each step, s, shape (K,); step k is due at
            ``step_wall[0] + k * period``.
        period_ns: the target period, ns.

    Returns:
        ``achieved_rate_hz``; ``period_p50_us``/``p95``/``p99``/``max`` and ``jitter_p99_us``
        (|period - target|) in microseconds; ``deadline_misses``: steps that began more than one
        period after their scheduled time, i.e. after the next step was due;
        ``periods_on_time``: the fraction of periods (step to step) within half a period of the
        target. Empty with fewer than 3 steps.
    """
    if len(step_wall) < 3:
        return {}
    walls = np.asarray(step_wall, dtype=np.float64)
    periods = np.diff(walls) * 1e6
    target = period_ns * 1e-3
    lateness = walls - walls[0] - np.arange(len(walls)) * (period_ns * 1e-9)
    return {
        'achieved_rate_hz': 1e6 / float(np.mean(periods)),
        'period_p50_us': float(np.percentile(periods, 50)),
        'period_p95_us': float(np.percentile(periods, 95)),
        'period_p99_us': float(np.percentile(periods, 99)),
        'period_max_us': float(np.max(periods)),
        'jitter_p99_us': float(np.percentile(np.abs(periods - target), 99)),
        'deadline_misses': float(np.count_nonzero(lateness > period_ns * 1e-9)),
        'periods_on_time': float(np.mean(np.abs(periods - target) <= 0.5 * target)),
    }


def check_mode(mode: str) -> None:
    """Refuse a ``mode`` parameter other than 'lockstep' or 'realtime'.

    Raises:
        PlantError: naming the parameter.
    """
    if mode not in MODES:
        raise PlantError(f"parameter mode must be 'lockstep' or 'realtime', got {mode!r}")


@dataclass
class PlantProtocol:
    """The plant's tick / deadline / watchdog state machine (no ROS, no model).

    Attributes:
        mode: 'lockstep' or 'realtime'.
        period_ns: control period, ns.
        last_ticks: index of the last tick (duration * rate); the run ends after it.
        command_timeout: lockstep: wall-clock seconds a tick waits for its command.
        command_pairing: lockstep: 'stamp' (the command carries the tick's stamp) or 'sequence'
            (the next command answers the awaited tick; its stamp must not be later).
        command_topic: the topic commands come on (it names the silent node).
        watchdog_periods: realtime: periods without a valid command before the safe effort.
        max_command_age_ns: realtime: commands stamped more than this before now are refused, ns.
        max_stamp_lead_ns: commands stamped more than this after the current tick are refused
            as forged and counted, never taken as a tick's answer (both modes), ns.
        tick: the current tick k (t_k = k * period_ns).
        awaiting: a published tick waits for its command.
        deadline: monotonic wall time (s) by which the awaited command must arrive.
        published: ticks published.
        rejected: commands rejected (counted by the node).
        stamps_rejected: of those, commands refused for a stamp beyond ``max_stamp_lead_ns``.
        last_rejection: why the latest command was refused (the deadline error quotes it: a
            controller whose commands are all absurd is not "silent").
        last_command_tick: realtime: tick of the latest valid command.
        watchdog_active: realtime: the safe effort is applied.
        watchdog_episodes: realtime: times the watchdog took over.
        watchdog_ticks: realtime: periods the safe effort was applied.
        step_wall: realtime: monotonic wall time (s) of each period's step.
        relay_released: samples the relay reported released (its /diagnostics), None = unheard.
        relay_heard: monotonic wall time (s) of the relay's latest report, None = unheard.
        tick_wall: monotonic wall time (s) the awaited tick went out.
    """

    mode: str
    period_ns: int
    last_ticks: int
    command_timeout: float = 10.0
    command_pairing: str = 'stamp'
    command_topic: str = '/joint_command'
    watchdog_periods: int = 50
    max_command_age_ns: int = 1_000_000_000
    max_stamp_lead_ns: int = 1_000_000_000
    tick: int = 0
    awaiting: bool = False
    deadline: float = 0.0
    published: int = 0
    rejected: int = 0
    stamps_rejected: int = 0
    last_rejection: str = ''
    last_command_tick: int = 0
    watchdog_active: bool = False
    watchdog_episodes: int = 0
    watchdog_ticks: int = 0
    step_wall: list[float] = field(default_factory=list)
    relay_released: int | None = None
    relay_heard: float | None = None
    tick_wall: float = 0.0

    def __post_init__(self) -> None:
        check_mode(self.mode)
        if self.command_pairing not in COMMAND_PAIRINGS:
            raise PlantError(f"parameter command_pairing must be 'stamp' or 'sequence', "
                             f"got {self.command_pairing!r}")

    # -- ticks ---------------------------------------------------------------------------------
    @property
    def t_ns(self) -> int:
        """Simulation time of the current tick, ns."""
        return self.tick * self.period_ns

    @property
    def done(self) -> bool:
        """The current tick is the last one."""
        return self.tick >= self.last_ticks

    def tick_published(self, now: float) -> None:
        """Tick ``tick`` went out at monotonic wall time ``now`` (s): await its command."""
        self.published += 1
        self.awaiting = True
        self.tick_wall = now
        self.deadline = now + self.command_timeout

    # -- lockstep ------------------------------------------------------------------------------
    def refused(self, reason: str) -> None:
        """A command was refused for ``reason``: count it and keep the reason."""
        self.rejected += 1
        self.last_rejection = reason

    def check_stamp_lead(self, stamp_ns: int) -> None:
        """Refuse a command stamped more than ``max_stamp_lead_ns`` after the current tick.

        Such a command is forged (or from another run): it is counted in ``stamps_rejected``
        and never reaches :meth:`accept`, so it cannot stop or stall the run.

        Raises:
            CommandError: the stamp ``stamp_ns`` (ns) is too far ahead.
        """
        forged = stamp_lead_error(stamp_ns, self.t_ns, self.max_stamp_lead_ns,
                                  topic=self.command_topic)
        if forged is not None:
            self.stamps_rejected += 1
            raise CommandError(forged)

    def accept(self, stamp_ns: int) -> bool:
        """Lockstep: take the command stamped ``stamp_ns`` (ns) as the awaited tick's answer.

        Returns:
            True: integrate this period, then call :meth:`advance`; False: the run is complete
            (the command answered the last tick).

        Raises:
            CommandError: no tick is awaited, or the command is for another tick. The node
                counts and logs it like any refused command: one forged or replayed message
                cannot stop the run; a second controller on the domain shows as a command
                refused every tick (the run's health check, ``delay_tools run``, fails it).
        """
        wrong = stamp_ns != self.t_ns if self.command_pairing == 'stamp' else \
            stamp_ns > self.t_ns
        if not self.awaiting or wrong:
            raise CommandError(
                f'lockstep: got a {self.command_topic} stamped {stamp_ns} ns while waiting '
                f'for tick {self.t_ns} ns (awaiting={self.awaiting}); a second '
                f'controller or a replayed command is on this ROS_DOMAIN_ID?')
        self.awaiting = False
        return not self.done

    def advance(self) -> None:
        """Lockstep: the period was integrated; move to the next tick."""
        self.tick += 1

    def deadline_missed(self, now: float) -> str | None:
        """Lockstep: the error text when the awaited command is late at wall time ``now`` (s).

        Before it blames the relay, the plant waits (up to :data:`RELAY_REPORT_GRACE` s past the
        deadline) for a relay report sent after the relay had time to release the tick (one
        that arrived :data:`RELAY_REPORT_PERIOD` s after the tick went out): a report that is
        merely old (a loaded machine delays the 1 Hz diagnostics) must not blame the relay for
        a controller that died. A relay that stays silent is blamed when the grace ends.
        """
        if not (self.awaiting and now > self.deadline):
            return None
        released = self.relay_released
        if (released is None or released <= self.tick) and now <= self.deadline + \
                RELAY_REPORT_GRACE and not self._fresh_relay_report():
            return None  # the relay looks silent, but its last report is older than the tick
        refused = ''
        if self.rejected:
            refused = f' ({self.rejected} commands refused so far'
            refused += f'; the last: {self.last_rejection})' if self.last_rejection else ')'
        return (f'lockstep: no /joint_command for tick {self.tick} (t = '
                f'{seconds_from_ns(self.t_ns):.6f} s) within {self.command_timeout} s: '
                f'{self.silent_node()} is silent{refused}')

    def relay_reported(self, relayed: int, now: float | None = None) -> None:
        """The relay's diagnostics say it released ``relayed`` samples so far (heard at ``now``,
        monotonic wall s)."""
        self.relay_released = relayed
        self.relay_heard = now

    def _fresh_relay_report(self) -> bool:
        """A relay report arrived a report period after the awaited tick went out."""
        return self.relay_heard is not None and \
            self.relay_heard >= self.tick_wall + RELAY_REPORT_PERIOD

    def silent_node(self) -> str:
        """Which node went silent on the awaited tick, from the relay's released count."""
        # A SIGKILLed node stays on the graph for the DDS lease (> 10 s): decide from what the
        # relay reported it released (its /diagnostics): if the tick's delayed sample went out,
        # the relay did its part and the controller is the silent one.
        released = self.relay_released
        if released is None or released <= self.tick:
            return (f'the relay ({released if released is not None else "no"} samples released '
                    f'on /joint_states/delayed for {self.tick + 1} ticks, by its diagnostics)')
        if self.command_topic != '/joint_command':
            return (f'the controller or the command relay (tick {self.tick} was released to the '
                    f'controller, no command came back on {self.command_topic})')
        return (f'the controller (tick {self.tick} was released on /joint_states/delayed, no '
                '/joint_command came back)')

    # -- realtime ------------------------------------------------------------------------------
    def check_command_stamp(self, stamp_ns: int) -> None:
        """Realtime: refuse a command stamped in the future or older than max_command_age.

        Raises:
            CommandError: the stamp ``stamp_ns`` (ns) is after now or too old.
        """
        now = self.t_ns
        if stamp_ns > now:
            raise CommandError(f'/joint_command stamp {seconds_from_ns(stamp_ns):.6f} s is in the '
                               f'future (now {seconds_from_ns(now):.6f} s)')
        if now - stamp_ns > self.max_command_age_ns:
            raise CommandError(f'/joint_command stamp {seconds_from_ns(stamp_ns):.6f} s is older '
                               f'than max_command_age '
                               f'({seconds_from_ns(self.max_command_age_ns):g} s)')

    def command_received(self) -> str | None:
        """Realtime: a valid command arrived; the text to log when it ends a watchdog episode."""
        self.last_command_tick = self.tick
        if not self.watchdog_active:
            return None
        self.watchdog_active = False
        return f'watchdog: valid commands again at t = {seconds_from_ns(self.t_ns):.3f} s'

    def period_started(self, now: float, safe_effort: str, *,
                       catch_up: bool = False) -> tuple[bool, str | None]:
        """Realtime: a timer period began at wall time ``now`` (s).

        Args:
            now: monotonic wall time, s.
            safe_effort: the safe effort's name ('zero' or 'gravity'), for the log text.
            catch_up: the period is stepped right after another one in the same late timer
                call (the plant catching up with wall time); no command could arrive in between,
                so it does not count towards ``watchdog_periods`` (while the watchdog is off).

        Returns:
            (apply the safe effort this period, the warning to log when the watchdog takes over).
        """
        self.step_wall.append(now)
        if catch_up and not self.watchdog_active:
            self.last_command_tick += 1
        if self.tick - self.last_command_tick <= self.watchdog_periods:
            return False, None
        message = None
        if not self.watchdog_active:
            self.watchdog_active = True
            self.watchdog_episodes += 1
            message = (f'watchdog: no valid command for {self.watchdog_periods} periods at t = '
                       f'{seconds_from_ns(self.t_ns):.3f} s; applying {safe_effort} effort')
        self.watchdog_ticks += 1
        return True, message

    def period_ended(self) -> bool:
        """Realtime: the period's tick went out; False when it was the last (the run ends)."""
        self.awaiting = False
        if self.done:
            return False
        self.tick += 1
        return True

    def period_statistics(self) -> dict[str, float]:
        """Realtime: achieved rate (Hz), the wall-clock period's percentiles (microseconds), and
        the deadlines.

        ``deadline_misses``: steps that began more than one period after their scheduled wall
        time (first step + k periods), i.e. after the next step was due. ``periods_on_time``:
        the fraction of periods (step to step) within half a period of the target.
        """
        return period_statistics(self.step_wall, self.period_ns)

    # -- reports -------------------------------------------------------------------------------
    def status_values(self, wall_seconds: float, *,
                      statistics: bool = True) -> dict[str, str]:
        """The counters the plant's /diagnostics carry (key -> formatted value).

        ``statistics``: include the realtime period statistics (:meth:`period_statistics`).
        They walk every period of the run so far (milliseconds after a minute at 1 kHz), so the
        1 Hz status of a running plant leaves them out and the final one carries them.
        """
        values = {
            'ticks_published': str(self.published),
            'periods_integrated': str(self.tick),
            'commands_rejected': str(self.rejected),
            'stamps_rejected': str(self.stamps_rejected),
            'wall_seconds': f'{wall_seconds:.6f}',
            'sim_seconds': f'{seconds_from_ns(self.t_ns):.9f}',
            'mode': self.mode,
            'watchdog_episodes': str(self.watchdog_episodes),
            'watchdog_ticks': str(self.watchdog_ticks),
        }
        if statistics:
            values.update({k: f'{v:.6f}' if k == 'periods_on_time' else f'{v:.3f}'
                           for k, v in self.period_statistics().items()})
        return values

    def summary(self, wall_seconds: float) -> list[str]:
        """The lines logged when the run finishes after ``wall_seconds`` (s) of wall time."""
        wall = wall_seconds
        lines = [(
            f'finished: {self.published} ticks, {self.tick} periods in {wall:.3f} s wall '
            f'({self.published / max(wall, 1e-9):.1f} steps/s, real-time factor '
            f'{seconds_from_ns(self.t_ns) / max(wall, 1e-9):.2f}), {self.rejected} commands '
            'rejected')]
        if self.mode == 'realtime':
            stats = self.period_statistics()
            lines.append('realtime: ' + ', '.join(
                f'{k} {v:.4f}' if k == 'periods_on_time' else f'{k} {v:.1f}'
                for k, v in stats.items()) +
                         f'; watchdog episodes {self.watchdog_episodes} '
                         f'({self.watchdog_ticks} periods)')
        return lines
