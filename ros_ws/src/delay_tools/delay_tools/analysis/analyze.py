"""Offline analysis of a recorded run: tracking metrics, loop facts, the channel as it really was.

Everything is computed from the bag alone (:func:`delay_tools.bags.signals.load_signals`), vectorised
over ticks. The rules (stated again in every result under ``rules``):

* **Time axis.** ``t`` = ``/joint_states`` header stamp minus the first one, in s of simulated
  time (in this project's bags the first stamp is 0, so ``t`` is the sim time itself). A window
  ``START:END`` selects the samples with ``START <= t <= END`` (both ends included; either may be
  left out).
* **Tracking error** ``e = q - q_r`` (rad) at equal stamps of ``/joint_states`` and
  ``/reference`` (ticks without a reference are left out of the error metrics).
* **Final window**: the last ``final_fraction`` (default 20 %) of the window's duration,
  ``t >= t_end - 0.2 (t_end - t_start)``; ``final_rms_error`` is the RMS error over it.
* **Efforts** are the applied efforts carried by ``/joint_states`` (saturated, held over the
  previous period); ``command_peak`` is the controller's unsaturated ``/joint_command`` effort.
  ``saturation_time`` = (number of ticks with ``|effort| >= limit``) x dt, ``limit`` = the
  scenario's ``effort_limit`` from the manifest (``None`` without a manifest).
* **Stability verdict** (over a window): ``unstable`` if (1) any position, velocity, effort or
  error is NaN/inf (blow-up); or (2) some joint's ``|e|`` in the final window exceeds
  ``error_limit`` (default 1 rad: tracking lost); or (3) some joint's error envelope (max ``|e|``)
  in the final window exceeds ``growth_factor`` (default 1.5) times its envelope over the rest of
  the window and ``growth_floor`` (default 1e-3 rad): the error is still growing. Else ``stable``.
* **Delays** on ``/joint_states/delayed``: in lockstep the relay releases exactly one message per
  tick, so the n-th delayed message was released at the tick of the n-th ``/joint_states``
  message; its delay is that tick minus its header stamp (simulated time). Without that pairing
  (realtime runs, unequal counts) the release time is the last ``/clock`` value received before
  the delayed message (approximate). **Initial history**: before any sample is due the relay
  repeats the first sample; of the leading run of releases of the first sample, all but the last
  are *history releases* (excluded from the statistics, counted in ``history_releases``); the last
  one is that sample's own release (delay ``d``) unless the run lasts to the end of the bag.
  Every other sample's delay is taken at its first release; later releases of the same sample are
  ``repeats``. ``dropped`` = input samples never released although due before the last release
  (``stamp + expected delay <= last release tick``); the rest are ``in_flight``. A release whose
  stamp is older than one released before it is a ``reordering``. ``p50``/``p95`` use numpy's
  linear interpolation. Wall-clock figures (recorder receive times) are reported apart under
  ``delay.wall``: ``receipt`` = receipt of the delayed copy minus receipt of the original
  measurement, ``hop`` = receipt of the delayed message minus receipt of the tick's
  ``/joint_states`` (the relay hop plus recorder jitter).
* **Lockstep stalls**: ticks whose ``/joint_states`` reached the recorder more than
  ``max(10 x median gap, 5 ms)`` of wall time after the previous tick's.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from delay_tools.errors import BagError
from delay_tools.jsonable import jsonable
from delay_tools.bags.signals import RunSignals, load_signals

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

__all__ = [
    'DEFAULT_ERROR_LIMIT',
    'DEFAULT_FINAL_FRACTION',
    'DEFAULT_GROWTH_FACTOR',
    'Analysis',
    'Channel',
    'Run',
    'Window',
    'align',
    'analyze',
    'analyze_bag',
    'channel_delays',
    'export_csv',
    'json_ready',
    'joint_metrics',
    'loop_facts',
    'parse_window',
    'stability_verdict',
]

FloatArray = NDArray[np.float64]
DEFAULT_FINAL_FRACTION = 0.2
DEFAULT_ERROR_LIMIT = 1.0  # rad
DEFAULT_GROWTH_FACTOR = 1.5
DEFAULT_GROWTH_FLOOR = 1e-3  # rad
STALL_FACTOR = 10.0
STALL_MIN_S = 0.005
STATES, DELAYED, REFERENCE, COMMAND = ('/joint_states', '/joint_states/delayed', '/reference',
                                       '/joint_command')
_NS = 1_000_000_000

RULES = {
    'time': 't = /joint_states stamp minus the first one (s, simulated time); windows '
            'START:END include both ends',
    'error': 'e = q - q_r (rad) at equal stamps of /joint_states and /reference',
    'final_window': 'the last final_fraction (default 20 %) of the window duration: '
                    't >= t_end - final_fraction * (t_end - t_start)',
    'effort': 'applied effort from /joint_states (N m); saturation_time = ticks with '
              '|effort| >= the manifest effort_limit, times dt',
    'verdict': 'unstable if any value is NaN/inf, or a joint |e| in the final window exceeds '
               'error_limit (default 1 rad), or a joint error envelope (max |e|) in the final '
               'window exceeds growth_factor (default 1.5) x its envelope before it and 1e-3 '
               'rad; else stable',
    'delay': 'sim time from header stamp to the release tick on /joint_states/delayed (lockstep: '
             'the tick of the n-th /joint_states message); initial-history releases (the leading '
             'repeats of the first sample before it is due) excluded; each other sample at its '
             'first release; dropped = due but never released; p50/p95 numpy linear',
    'delay_wall': 'wall clock (recorder receive times): receipt = delayed copy minus original, '
                  'hop = delayed message minus the same tick\'s /joint_states',
    'stall': 'a tick whose /joint_states arrived > max(10 x median gap, 5 ms) wall time after '
             'the previous one',
}


# ---------------------------------------------------------------------------------- windows


@dataclass(frozen=True)
class Window:
    """A time window in s of ``t`` (see the module rules); ``None`` = open end."""

    start: float | None = None
    end: float | None = None

    @property
    def label(self) -> str:
        """``START:END`` as given (open ends left empty)."""
        a = '' if self.start is None else f'{self.start:g}'
        b = '' if self.end is None else f'{self.end:g}'
        return f'{a}:{b}'


def parse_window(text: str) -> Window:
    """Parse ``START:END`` (s; either side may be empty) into a :class:`Window`.

    Raises:
        ValueError: Not of that form, not finite, negative, or END < START.

    """
    if text.count(':') != 1:
        msg = f'window {text!r} is not START:END (seconds, e.g. 2:5, 8: or :1.5)'
        raise ValueError(msg)
    parts = []
    for part in text.split(':'):
        part = part.strip()
        if not part:
            parts.append(None)
            continue
        try:
            value = float(part)
        except ValueError:
            msg = f'window {text!r}: {part!r} is not a number of seconds'
            raise ValueError(msg) from None
        if not math.isfinite(value) or value < 0:
            msg = f'window {text!r}: {part!r} must be a finite time >= 0 s'
            raise ValueError(msg)
        parts.append(value)
    start, end = parts
    if start is not None and end is not None and end < start:
        msg = f'window {text!r}: END {end:g} s is before START {start:g} s'
        raise ValueError(msg)
    return Window(start, end)


# ---------------------------------------------------------------------------------- aligned run


@dataclass
class Run:
    """The loop signals aligned on the ``/joint_states`` ticks (K ticks, n joints).

    ``t`` (K,) s from the first stamp; ``position``/``velocity``/``effort`` (K, n) from
    ``/joint_states``; ``reference_*`` and ``error`` (K, n), NaN at ticks without a reference;
    ``has_reference`` (K,) bool; ``command`` (K, n) the ``/joint_command`` effort at equal stamps
    (NaN where none).
    """

    names: tuple[str, ...]
    stamp_ns: NDArray[np.int64]
    t: FloatArray
    position: FloatArray
    velocity: FloatArray
    effort: FloatArray
    reference_position: FloatArray
    reference_velocity: FloatArray
    reference_acceleration: FloatArray
    has_reference: NDArray[np.bool_]
    error: FloatArray
    command: FloatArray
    log_time_ns: NDArray[np.int64]
    duplicate_stamps: int = 0

    @property
    def dt(self) -> float | None:
        """Median sample period (s), ``None`` with fewer than two ticks."""
        if len(self.stamp_ns) < 2:
            return None
        return float(np.median(np.diff(self.stamp_ns))) / _NS

    def mask(self, window: Window | None) -> NDArray[np.bool_]:
        """Ticks inside ``window`` (every tick for ``None``)."""
        if window is None:
            return np.ones(len(self.t), dtype=bool)
        rel = self.stamp_ns - (self.stamp_ns[0] if len(self.stamp_ns) else 0)
        sel = np.ones(len(rel), dtype=bool)
        if window.start is not None:
            sel &= rel >= round(window.start * _NS)
        if window.end is not None:
            sel &= rel <= round(window.end * _NS)
        return sel


def _on_stamps(stamps: NDArray[np.int64], other_stamps: NDArray[np.int64],
               values: FloatArray, n: int) -> tuple[FloatArray, NDArray[np.bool_]]:
    """``values`` (M, n) of the rows whose stamp equals each of ``stamps`` (NaN where none)."""
    out = np.full((len(stamps), n), np.nan)
    if len(other_stamps) == 0:
        return out, np.zeros(len(stamps), dtype=bool)
    order = np.argsort(other_stamps, kind='stable')
    sorted_stamps = other_stamps[order]
    pos = np.searchsorted(sorted_stamps, stamps)
    pos_c = np.minimum(pos, len(sorted_stamps) - 1)
    hit = sorted_stamps[pos_c] == stamps
    out[hit] = values[order[pos_c[hit]]]
    return out, hit


def align(signals: RunSignals) -> Run:
    """Align ``/reference`` and ``/joint_command`` on the ``/joint_states`` ticks.

    Raises:
        BagError: The bag has no ``/joint_states`` topic, or ``/reference`` lacks a joint.

    """
    states = signals.series.get(STATES)
    if states is None:
        msg = f'{signals.path}: bag has no {STATES} (sensor_msgs/JointState) topic'
        raise BagError(msg)
    names = states.names
    n = len(names)
    stamps = states.stamp_ns
    keep = np.arange(len(stamps))
    duplicates = 0
    if len(stamps) > 1 and not (np.diff(stamps) > 0).all():
        order = np.argsort(stamps, kind='stable')
        uniq = np.concatenate(([True], np.diff(stamps[order]) > 0))
        duplicates = int((~uniq).sum())
        keep = order[uniq]
        stamps = stamps[keep]
    position = states.position[keep]
    reference = signals.series.get(REFERENCE)
    ref = {key: np.full((len(stamps), n), np.nan) for key in ('position', 'velocity', 'effort')}
    has_ref = np.zeros(len(stamps), dtype=bool)
    if reference is not None:
        try:
            cols = [reference.names.index(j) for j in names]
        except ValueError:
            msg = (f'{signals.path}: {REFERENCE} names {reference.names} do not cover the joints '
                   f'{names} of {STATES}')
            raise BagError(msg) from None
        for key in ref:
            ref[key], has_ref = _on_stamps(stamps, reference.stamp_ns,
                                           getattr(reference, key)[:, cols], n)
    command_series = signals.series.get(COMMAND)
    command = np.full((len(stamps), n), np.nan)
    if command_series is not None and set(names) <= set(command_series.names):
        cols = [command_series.names.index(j) for j in names]
        command, _ = _on_stamps(stamps, command_series.stamp_ns, command_series.effort[:, cols],
                                n)
    t = (stamps - stamps[0]) / _NS if len(stamps) else np.zeros(0)
    return Run(names=names, stamp_ns=stamps, t=t, position=position,
               velocity=states.velocity[keep], effort=states.effort[keep],
               reference_position=ref['position'], reference_velocity=ref['velocity'],
               reference_acceleration=ref['effort'], has_reference=has_ref,
               error=position - ref['position'], command=command,
               log_time_ns=states.log_time_ns[keep], duplicate_stamps=duplicates)


# ---------------------------------------------------------------------------------- metrics


def _float(value: float | np.floating[Any]) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _final_mask(run: Run, sel: NDArray[np.bool_], fraction: float) -> NDArray[np.bool_]:
    """Ticks of ``sel`` in its last ``fraction`` of duration."""
    if not sel.any():
        return sel
    stamps = run.stamp_ns[sel]
    t0, t1 = int(stamps[0]), int(stamps[-1])
    cut = t1 - round(fraction * (t1 - t0))
    return sel & (run.stamp_ns >= cut)


def _effort_limits(manifest: dict[str, Any], n: int) -> list[float] | None:
    scenario = manifest.get('scenario')
    limit = scenario.get('effort_limit') if isinstance(scenario, dict) else None
    if limit is None:
        return None
    values = [float(limit)] * n if isinstance(limit, (int, float)) else [float(v) for v in limit]
    if len(values) == 1:
        values *= n
    return values if len(values) == n else None


def joint_metrics(run: Run, window: Window | None = None, *,
                  final_fraction: float = DEFAULT_FINAL_FRACTION,
                  effort_limit: Sequence[float] | None = None) -> dict[str, dict[str, Any]]:
    """Per joint tracking and effort metrics over a window (see the module rules).

    Args:
        run: The aligned run.
        window: Time window (default: the whole run).
        final_fraction: Share of the window's duration that is its final window, in (0, 1].
        effort_limit: Saturation limit per joint (N m), or ``None`` (no saturation time).

    Returns:
        Joint name -> ``rms_error``, ``max_error``, ``final_rms_error``, ``mean_error`` (rad),
        ``effort_rms``, ``effort_peak``, ``command_peak`` (N m), ``saturation_time`` (s),
        ``saturation_fraction``, ``effort_limit``, ``samples``; ``None`` where undefined.

    """
    sel = run.mask(window)
    err_sel = sel & run.has_reference
    fin = _final_mask(run, sel, final_fraction) & run.has_reference
    dt = run.dt or 0.0
    out: dict[str, dict[str, Any]] = {}
    for j, name in enumerate(run.names):
        e = run.error[err_sel, j]
        ef = run.error[fin, j]
        u = run.effort[sel, j]
        u_ok = u[~np.isnan(u)]
        c = run.command[sel, j]
        c = c[~np.isnan(c)]
        row: dict[str, Any] = {
            'rms_error': _float(np.sqrt(np.mean(e * e))) if len(e) else None,
            'max_error': _float(np.max(np.abs(e))) if len(e) else None,
            'final_rms_error': _float(np.sqrt(np.mean(ef * ef))) if len(ef) else None,
            'mean_error': _float(np.mean(e)) if len(e) else None,
            'effort_rms': _float(np.sqrt(np.mean(u_ok * u_ok))) if len(u_ok) else None,
            'effort_peak': _float(np.max(np.abs(u_ok))) if len(u_ok) else None,
            'command_peak': _float(np.max(np.abs(c))) if len(c) else None,
            'samples': int(len(e)),
            'effort_limit': None,
            'saturation_time': None,
            'saturation_fraction': None,
        }
        if effort_limit is not None and len(u_ok):
            limit = float(effort_limit[j])
            saturated = int(np.count_nonzero(np.abs(u_ok) >= limit * (1 - 1e-12)))
            row.update(effort_limit=limit, saturation_time=saturated * dt,
                       saturation_fraction=saturated / len(u_ok))
        out[name] = row
    return out


def stability_verdict(run: Run, window: Window | None = None, *,
                      final_fraction: float = DEFAULT_FINAL_FRACTION,
                      error_limit: float = DEFAULT_ERROR_LIMIT,
                      growth_factor: float = DEFAULT_GROWTH_FACTOR,
                      growth_floor: float = DEFAULT_GROWTH_FLOOR) -> dict[str, Any]:
    """The stability verdict over a window (rule in the module docstring).

    Returns:
        ``verdict`` (``stable``/``unstable``; ``None`` when there is nothing to judge: no tick in
        the window or no ``/reference`` in its final part), ``reason`` (one sentence), ``rule``
        and ``checks`` (per joint ``final_envelope`` and ``earlier_envelope`` in rad).

    """
    sel = run.mask(window)
    rule = (f'unstable if any value is NaN/inf, or |e| in the final {final_fraction:.0%} exceeds '
            f'{error_limit:g} rad, or the final envelope max|e| exceeds {growth_factor:g} x the '
            f'envelope before it (and {growth_floor:g} rad)')
    result: dict[str, Any] = {'verdict': 'stable', 'reason': '', 'rule': rule, 'checks': {}}
    if not sel.any():  # nothing to judge (an empty user window)
        result.update(verdict=None, reason='no /joint_states samples in the window')
        return result
    for label, values in (('position', run.position), ('velocity', run.velocity),
                          ('effort', run.effort), ('error', run.error)):
        block = values[sel]
        if label == 'error':
            block = block[run.has_reference[sel]]
        # A field the messages never carried (all NaN, e.g. no velocity) is not a blow-up.
        carried = ~np.isnan(block).all(axis=0) if label in ('velocity', 'effort') \
            else np.ones(block.shape[1], dtype=bool)
        bad = ~np.isfinite(block) & carried
        if bad.any():
            row, col = np.argwhere(bad)[0]
            times = run.t[sel] if label != 'error' else run.t[sel & run.has_reference]
            result.update(verdict='unstable',
                          reason=f'non-finite {label} of {run.names[col]} at t = '
                                 f'{times[row]:.6g} s (blow-up)')
            return result
    fin = _final_mask(run, sel, final_fraction) & run.has_reference
    before = sel & ~_final_mask(run, sel, final_fraction) & run.has_reference
    if not fin.any():  # no tracking error to judge (a bag without /reference)
        result.update(verdict=None, reason='no /reference samples in the final window')
        return result
    t_cut = float(run.t[fin][0])
    worst_final = (0.0, '')
    problems: list[str] = []
    for j, name in enumerate(run.names):
        final_env = float(np.max(np.abs(run.error[fin, j])))
        earlier = float(np.max(np.abs(run.error[before, j]))) if before.any() else None
        result['checks'][name] = {'final_envelope': final_env, 'earlier_envelope': earlier}
        worst_final = max(worst_final, (final_env, name))
        if final_env > error_limit:
            problems.append(f'{name} |e| reaches {final_env:.3g} rad in the final '
                            f'{final_fraction:.0%} (t >= {t_cut:.3g} s), above the '
                            f'{error_limit:g} rad limit (tracking lost)')
        elif earlier is not None and final_env > growth_factor * earlier and \
                final_env > growth_floor:
            problems.append(f'{name} error envelope grows from {earlier:.3g} rad to '
                            f'{final_env:.3g} rad (> {growth_factor:g}x) in the final '
                            f'{final_fraction:.0%} (t >= {t_cut:.3g} s)')
    if problems:
        result.update(verdict='unstable', reason='; '.join(problems))
    else:
        result['reason'] = (f'no NaN/inf; in the final {final_fraction:.0%} (t >= {t_cut:.3g} s) '
                            f'max |e| = {worst_final[0]:.3g} rad ({worst_final[1]}) <= '
                            f'{error_limit:g} rad and not growing (<= {growth_factor:g}x the '
                            'earlier envelope)')
    return result


# ---------------------------------------------------------------------------------- loop facts


def loop_facts(signals: RunSignals, run: Run) -> dict[str, Any]:
    """Ticks, sample period, real-time factor, stalls and the plant's own report.

    ``realtime_factor`` = the plant's sim_seconds / wall_seconds from ``/diagnostics`` when it is
    recorded (``realtime_factor_source`` says which), else the stamp span over the recorder's
    receive-time span of ``/joint_states``.
    """
    diag = signals.plant_diagnostics
    stamps = run.stamp_ns
    dt = run.dt
    span = float(stamps[-1] - stamps[0]) / _NS if len(stamps) else 0.0
    ticks = int(diag['ticks_published']) if 'ticks_published' in diag else len(stamps)
    facts: dict[str, Any] = {
        'ticks': ticks,
        'samples': len(stamps),
        'dt': dt,
        'rate_hz': 1.0 / dt if dt else None,
        'duration': span,
        'start_stamp_s': float(stamps[0]) / _NS if len(stamps) else None,
        'duplicate_stamps': run.duplicate_stamps,
    }
    wall = _num(diag.get('wall_seconds'))
    sim = _num(diag.get('sim_seconds'))
    if wall and wall > 0 and sim is not None:
        facts.update(wall_seconds=wall, sim_seconds=sim, realtime_factor=sim / wall,
                     steps_per_second=ticks / wall, realtime_factor_source='plant diagnostics')
    else:
        log_span = float(run.log_time_ns[-1] - run.log_time_ns[0]) / _NS if len(stamps) > 1 \
            else 0.0
        facts.update(wall_seconds=log_span or None, sim_seconds=span,
                     realtime_factor=span / log_span if log_span > 0 else None,
                     steps_per_second=(len(stamps) - 1) / log_span if log_span > 0 else None,
                     realtime_factor_source='recorder receive times')
    if dt and len(stamps) > 1:
        steps = np.rint(np.diff(stamps) / (dt * _NS)).astype(np.int64)
        facts['missing_ticks'] = int(np.sum(np.maximum(steps - 1, 0)))
    else:
        facts['missing_ticks'] = 0
    gaps = np.diff(run.log_time_ns) / _NS if len(stamps) > 1 else np.zeros(0)
    if len(gaps):
        median = float(np.median(gaps))
        threshold = max(STALL_FACTOR * median, STALL_MIN_S)
        stalls = gaps > threshold
        facts['stalls'] = {'count': int(stalls.sum()), 'threshold_s': threshold,
                           'longest_gap_s': float(gaps.max()), 'median_gap_s': median,
                           'stalled_seconds': float(gaps[stalls].sum()),
                           'clock': 'wall (recorder receive times)'}
    else:
        facts['stalls'] = {'count': 0, 'threshold_s': None, 'longest_gap_s': None,
                           'median_gap_s': None, 'stalled_seconds': 0.0,
                           'clock': 'wall (recorder receive times)'}
    facts['commands_rejected'] = int(diag['commands_rejected']) if 'commands_rejected' in diag \
        else None
    facts['plant_status'] = diag.get('message')
    check = signals.metadata.get('delay_loop_check', {})
    facts['count_check_ok'] = _json_value(check.get('ok')) if check else None
    return facts


def _num(text: str | None) -> float | None:
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def _json_value(text: str | None) -> Any:
    import json  # noqa: PLC0415

    if text is None:
        return None
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


# ---------------------------------------------------------------------------------- channel


@dataclass
class Channel:
    """Per release on the delayed topic (N releases, in receipt order).

    ``stamp_ns`` header stamps, ``release_ns`` release ticks (sim time), ``delay_ns``,
    ``history`` / ``repeat`` / ``counted`` masks (``counted``: the releases in the statistics),
    ``receipt_wall_ns`` / ``hop_wall_ns`` wall-clock latencies (``-1`` where undefined).
    """

    stamp_ns: NDArray[np.int64]
    release_ns: NDArray[np.int64]
    delay_ns: NDArray[np.int64]
    history: NDArray[np.bool_]
    repeat: NDArray[np.bool_]
    counted: NDArray[np.bool_]
    receipt_wall_ns: NDArray[np.int64]
    hop_wall_ns: NDArray[np.int64]
    method: str
    stats: dict[str, Any] = field(default_factory=dict)


def _stats_ns(values: NDArray[np.int64]) -> dict[str, float | None]:
    """mean, p50, p95, max, min, std of ns values, in s (exact for equal values)."""
    if len(values) == 0:
        return {'mean': None, 'p50': None, 'p95': None, 'max': None, 'min': None, 'std': None}
    mean_ns = int(values.sum()) / len(values)
    return {
        'mean': mean_ns / _NS,
        'p50': float(np.percentile(values, 50)) / _NS,
        'p95': float(np.percentile(values, 95)) / _NS,
        'max': int(values.max()) / _NS,
        'min': int(values.min()) / _NS,
        'std': float(np.std(values.astype(np.float64))) / _NS,
    }


def _histogram(delays: NDArray[np.int64], dt_ns: int | None) -> dict[str, list[float] | list[int]]:
    if len(delays) == 0:
        return {'edges': [], 'counts': []}
    lo, hi = int(delays.min()), int(delays.max())
    if dt_ns and dt_ns > 0 and (delays % dt_ns == 0).all() and (hi - lo) // dt_ns < 200:
        k = np.arange(lo // dt_ns, hi // dt_ns + 2)
        edges = (k - 0.5) * dt_ns
    else:
        edges = np.linspace(lo, hi if hi > lo else lo + 1, 51)
    counts, edges = np.histogram(delays, bins=edges)
    return {'edges': (edges / _NS).tolist(), 'counts': counts.tolist()}


def _expected_delay_ns(manifest: dict[str, Any], dt_ns: int | None) -> tuple[Any, int | None]:
    """The manifest's delay model and the release delay it implies on the tick grid."""
    model = manifest.get('delay_model')
    if model is None and isinstance(manifest.get('scenario'), dict) and \
            'delay' in manifest['scenario']:
        model = {'kind': 'constant', 'delay': manifest['scenario']['delay'],
                 'source': 'scenario.delay'}
    if not isinstance(model, dict) or model.get('kind') != 'constant':
        return model, None
    try:
        d_ns = round(float(model['delay']) * _NS)
    except (KeyError, TypeError, ValueError):
        return model, None
    if dt_ns and dt_ns > 0:
        d_ns = -(-d_ns // dt_ns) * dt_ns  # the first tick t >= stamp + d
    return model, d_ns


def channel_delays(signals: RunSignals, run: Run) -> Channel | None:
    """Measure the delay of every release on ``/joint_states/delayed`` (module rules).

    Returns:
        The per-release arrays with ``stats`` (the JSON ``delay`` object), or ``None`` if the bag
        has no delayed topic.

    """
    delayed = signals.series.get(DELAYED)
    states = signals.series.get(STATES)
    if delayed is None or states is None:
        return None
    manifest = signals.manifest()
    stamp = delayed.stamp_ns
    n = len(stamp)
    mode = manifest.get('mode', 'lockstep')
    if mode == 'lockstep' and n == len(states.stamp_ns):
        release = states.stamp_ns.copy()
        method = 'lockstep: n-th delayed message released at the tick of the n-th /joint_states'
    else:
        clock = signals.clock
        src_log, src_stamp = (clock.log_time_ns, clock.stamp_ns) if clock is not None and \
            len(clock.stamp_ns) else (states.log_time_ns, states.stamp_ns)
        at = np.searchsorted(src_log, delayed.log_time_ns, side='right') - 1
        release = np.where(at >= 0, src_stamp[np.maximum(at, 0)], stamp)
        method = 'approximate: the last /clock value received before the delayed message'
    delay = release - stamp
    # Initial history: the leading run of releases of the first sample, all but its last.
    history = np.zeros(n, dtype=bool)
    if n:
        run_len = int(np.argmax(stamp != stamp[0])) if (stamp != stamp[0]).any() else n
        history[:run_len - 1] = True
        if run_len == n:
            history[:] = True
    # Each remaining sample at its first release; later ones are repeats.
    rest = np.flatnonzero(~history)
    repeat = np.zeros(n, dtype=bool)
    if len(rest):
        _, first = np.unique(stamp[rest], return_index=True)
        first_mask = np.zeros(len(rest), dtype=bool)
        first_mask[first] = True
        repeat[rest[~first_mask]] = True
    counted = ~history & ~repeat
    counted_idx = np.flatnonzero(counted)
    released_stamps = stamp[counted_idx]
    reorderings = 0
    if len(released_stamps) > 1:
        running_max = np.maximum.accumulate(released_stamps)
        reorderings = int(np.count_nonzero(released_stamps[1:] < running_max[:-1]))
    # Wall clock: receipt of the delayed copy minus receipt of the original measurement.
    order = np.argsort(states.stamp_ns, kind='stable')
    sorted_stamps = states.stamp_ns[order]
    pos = np.minimum(np.searchsorted(sorted_stamps, stamp), len(sorted_stamps) - 1)
    matched = sorted_stamps[pos] == stamp if len(sorted_stamps) else np.zeros(n, dtype=bool)
    receipt = np.where(matched, delayed.log_time_ns - states.log_time_ns[order[pos]], -1)
    hop = delayed.log_time_ns - states.log_time_ns if n == len(states.stamp_ns) \
        else np.full(n, -1, dtype=np.int64)
    dt_ns = round(run.dt * _NS) if run.dt else None
    model, expected = _expected_delay_ns(manifest, dt_ns)
    delays = delay[counted_idx]
    # Dropped: input samples never released, although due before the last release.
    released_set = np.unique(stamp)
    never = ~np.isin(states.stamp_ns, released_set)
    horizon = int(release.max()) if n else 0
    due_delay = expected if expected is not None else (int(delays.max()) if len(delays) else 0)
    due = states.stamp_ns + due_delay <= horizon
    stats: dict[str, Any] = _stats_ns(delays)
    stats.update({
        'dropped': int(np.count_nonzero(never & due)),
        'in_flight': int(np.count_nonzero(never & ~due)),
        'count': len(delays),
        'releases': n,
        'history_releases': int(history.sum()),
        'repeats': int(repeat.sum()),
        'reorderings': reorderings,
        'unmatched': int(np.count_nonzero(~matched)),
        'histogram': _histogram(delays, dt_ns),
        'method': method,
        'clock': 'simulated time (header stamps and release ticks)',
        'model': model,
        'expected': expected / _NS if expected is not None else None,
    })
    if expected is not None and len(delays):
        deviation = int(np.max(np.abs(delays - expected)))
        stats.update(max_deviation=deviation / _NS, matches_model=deviation == 0)
    else:
        stats.update(max_deviation=None, matches_model=None)
    wall_sel = counted & (receipt >= 0)
    stats['wall'] = {
        'clock': 'wall (recorder receive times), not simulated time',
        'receipt': _stats_ns(receipt[wall_sel]),
        'hop': _stats_ns(hop[counted & (hop >= 0)]) if n == len(states.stamp_ns)
        else _stats_ns(np.zeros(0, dtype=np.int64)),
    }
    return Channel(stamp, release, delay, history, repeat, counted, receipt, hop, method, stats)


# ---------------------------------------------------------------------------------- analysis


@dataclass
class Analysis:
    """One analysed bag: the signals, the aligned run, the channel and the JSON-ready summary."""

    signals: RunSignals
    run: Run
    channel: Channel | None
    summary: dict[str, Any]

    @property
    def name(self) -> str:
        """The bag's name (directory or file stem)."""
        path = self.signals.path
        return path.stem if path.is_file() else path.name


def analyze(signals: RunSignals, *, windows: Sequence[Window] = (),
            final_fraction: float = DEFAULT_FINAL_FRACTION,
            error_limit: float = DEFAULT_ERROR_LIMIT,
            growth_factor: float = DEFAULT_GROWTH_FACTOR) -> Analysis:
    """Analyse decoded signals: metrics, verdict, loop facts, channel (module rules).

    Args:
        signals: From :func:`delay_tools.bags.signals.load_signals`.
        windows: Extra time windows to report metrics and a verdict for.
        final_fraction: Share of a window's duration that is its final window, in (0, 1].
        error_limit: Final-window |e| above which the run is unstable (rad).
        growth_factor: Final/earlier envelope ratio above which the run is unstable.

    Returns:
        The :class:`Analysis`; ``summary`` holds the JSON contract keys ``joints``, ``delay``,
        ``loop``, ``verdict`` and more.

    Raises:
        BagError: The bag lacks ``/joint_states``.
        ValueError: A bad option value.

    """
    if not 0 < final_fraction <= 1:
        msg = f'final_fraction must be in (0, 1], got {final_fraction!r}'
        raise ValueError(msg)
    if not error_limit > 0 or not growth_factor >= 1:
        msg = f'error_limit must be > 0 and growth_factor >= 1, got {error_limit!r}, ' \
              f'{growth_factor!r}'
        raise ValueError(msg)
    run = align(signals)
    manifest = signals.manifest()
    limits = _effort_limits(manifest, len(run.names))
    options = {'final_fraction': final_fraction}
    verdict_options = {**options, 'error_limit': error_limit, 'growth_factor': growth_factor}
    channel = channel_delays(signals, run)
    empty_delay = {**_stats_ns(np.zeros(0, dtype=np.int64)), 'dropped': None}
    summary: dict[str, Any] = {
        'bag': str(signals.path),
        'name': signals.path.stem if signals.path.is_file() else signals.path.name,
        'storage': signals.storage,
        'messages': signals.message_count,
        'counts': dict(signals.counts),
        'types': dict(signals.types),
        'joints': joint_metrics(run, None, effort_limit=limits, **options),
        'delay': channel.stats if channel is not None else empty_delay,
        'loop': loop_facts(signals, run),
        'verdict': stability_verdict(run, None, **verdict_options),
        'windows': [],
        'manifest': manifest,
        'options': {**verdict_options, 'growth_floor': DEFAULT_GROWTH_FLOOR},
        'rules': RULES,
    }
    for window in windows:
        sel = run.mask(window)
        span = run.t[sel]
        summary['windows'].append({
            'window': window.label,
            'start': float(span[0]) if len(span) else None,
            'end': float(span[-1]) if len(span) else None,
            'samples': int(sel.sum()),
            'joints': joint_metrics(run, window, effort_limit=limits, **options),
            'verdict': stability_verdict(run, window, **verdict_options),
        })
    return Analysis(signals, run, channel, summary)


def analyze_bag(path: str | Path, *, windows: Sequence[Window] = (),
                progress: Callable[[int, int], None] | None = None,
                **options: float) -> Analysis:
    """Read a bag and analyse it; ``summary['timing']`` holds read and analysis seconds.

    Raises:
        BagError: Missing, truncated or corrupt bag, or no ``/joint_states``.

    """
    started = time.perf_counter()
    signals = load_signals(path, progress=progress)
    read = time.perf_counter() - started
    result = analyze(signals, windows=windows, **options)
    total = time.perf_counter() - started
    result.summary['timing'] = {'read_seconds': read, 'analysis_seconds': total - read,
                                'messages_per_second': signals.message_count / total
                                if total > 0 else None}
    return result


def json_ready(value: Any) -> Any:
    """``value`` with numpy scalars/arrays made plain and NaN/inf replaced by ``None``.

    The package's one JSON-cleaning function is :func:`delay_tools.jsonable.jsonable`.
    """
    return jsonable(value)


# ---------------------------------------------------------------------------------- CSV export


def export_csv(analysis: Analysis, out_dir: str | Path) -> list[Path]:
    """Write ``signals.csv`` (one row per tick, aligned) and ``delays.csv`` (one per release).

    ``signals.csv``: ``t_s``, ``stamp_ns``, then per joint ``q_<j>`` (rad), ``qd_<j>`` (rad/s),
    ``q_r_<j>``, ``qd_r_<j>``, ``e_<j>`` (rad), ``effort_<j>`` (applied, N m), ``command_<j>``
    (N m); ``nan`` where a topic had no value at that tick. ``delays.csv``: ``index``,
    ``stamp_ns``, ``release_ns``, ``delay_s`` (sim time), ``history``, ``repeat``, ``counted``
    (0/1), ``receipt_wall_s``, ``hop_wall_s`` (wall clock, ``nan`` where undefined).

    Raises:
        BagError: A file cannot be written.

    """
    out = Path(out_dir)
    run = analysis.run
    try:
        out.mkdir(parents=True, exist_ok=True)
        columns: list[tuple[str, NDArray[Any], str]] = [('t_s', run.t, '%.9f'),
                                                         ('stamp_ns', run.stamp_ns, '%d')]
        for j, name in enumerate(run.names):
            for label, values in (('q', run.position), ('qd', run.velocity),
                                  ('q_r', run.reference_position),
                                  ('qd_r', run.reference_velocity), ('e', run.error),
                                  ('effort', run.effort), ('command', run.command)):
                columns.append((f'{label}_{name}', values[:, j], '%.17g'))
        written = [_write_table(out / 'signals.csv', columns)]
        ch = analysis.channel
        if ch is not None:
            def wall(values: NDArray[np.int64]) -> FloatArray:
                return np.where(values >= 0, values / _NS, np.nan)

            written.append(_write_table(out / 'delays.csv', [
                ('index', np.arange(len(ch.stamp_ns)), '%d'),
                ('stamp_ns', ch.stamp_ns, '%d'),
                ('release_ns', ch.release_ns, '%d'),
                ('delay_s', ch.delay_ns / _NS, '%.9f'),
                ('history', ch.history.astype(np.int64), '%d'),
                ('repeat', ch.repeat.astype(np.int64), '%d'),
                ('counted', ch.counted.astype(np.int64), '%d'),
                ('receipt_wall_s', wall(ch.receipt_wall_ns), '%.9f'),
                ('hop_wall_s', wall(ch.hop_wall_ns), '%.9f'),
            ]))
    except OSError as exc:
        msg = f'Cannot write CSV files into {str(out)!r}: {exc}'
        raise BagError(msg) from exc
    return written


def _write_table(path: Path, columns: list[tuple[str, NDArray[Any], str]]) -> Path:
    """Write columns of mixed dtypes (int64 kept exact) as one CSV file with a header line."""
    dtype = [(name, values.dtype) for name, values, _ in columns]
    table = np.empty(len(columns[0][1]), dtype=dtype)
    for name, values, _ in columns:
        table[name] = values
    np.savetxt(path, table, fmt=[f for _, _, f in columns], delimiter=',',
               header=','.join(name for name, _, _ in columns), comments='')
    return path
