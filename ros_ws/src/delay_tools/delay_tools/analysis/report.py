"""What an analysis writes to disk: the one-page markdown report with its plots, and CSV tables.

:func:`report_dir` is where ``python -m delay_tools analyze --report`` and the launcher put the
report by default; :func:`write_report` writes ``report.md`` and its four plots;
:func:`export_csv` writes ``signals.csv`` and ``delays.csv``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from delay_tools.analysis.align import NS_PER_S
from delay_tools.errors import BagError, DelayToolsError

if TYPE_CHECKING:
    from delay_tools.analysis.analyze import Analysis

__all__ = ['export_csv', 'format_cell', 'report_dir', 'write_report']

FloatArray = NDArray[np.float64]


def format_cell(value: Any, fmt: str = '.5f', scale: float = 1.0) -> str:
    """One value for a text or markdown table: ``-`` for ``None``, ``true``/``false`` for a bool,
    a number times ``scale`` in ``fmt``, anything else as ``str``."""
    if value is None:
        return '-'
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (int, float)):
        return format(value * scale, fmt)
    return str(value)


_f = format_cell


def report_dir(bag: str | Path) -> Path:
    """The default report directory: ``<bag>_analysis`` beside the bag (``.mcap`` stripped)."""
    path = Path(bag).resolve()
    stem = path.stem if path.is_file() else path.name
    return path.parent / f'{stem}_analysis'


def _md_table(head: list[str], rows: list[list[str]]) -> list[str]:
    rows = [[cell.replace('|', '\\|') for cell in row] for row in rows]
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '|'.join('---' for _ in head) + '|']
    lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
    return lines


def write_report(analysis: Analysis, out_dir: str | Path) -> Path:
    """Write ``report.md`` (one page) and its four plots into ``out_dir``.

    Raises:
        DelayToolsError: A file cannot be written.

    """
    from delay_tools.analysis.analyze import RULES  # noqa: PLC0415 - analyze is the entry above
    from delay_tools.analysis.plots import write_plots  # noqa: PLC0415 - matplotlib only when asked for

    out = Path(out_dir)
    plots = write_plots(analysis, out)
    s = analysis.summary
    manifest = s.get('manifest') or {}
    scenario = manifest.get('scenario') if isinstance(manifest, dict) else None
    scenario = scenario if isinstance(scenario, dict) else {}
    loop, delay, verdict = s['loop'], s['delay'], s['verdict']
    ms = 1e3
    lines = [f"# Run report: {s['name']}", '']
    lines += _md_table(['', ''], [
        ['bag', f"`{s['bag']}` ({s['messages']} messages, {s['storage']})"],
        ['controller', f"{scenario['controller']} "
                       f"{json.dumps(scenario.get('controller_params', {}), sort_keys=True)}"
         if 'controller' in scenario else '- (no manifest scenario)'],
        ['delay model', json.dumps(delay.get('model'), sort_keys=True)],
        ['run', f"{_f(loop['duration'], '.6g')} s simulated, {loop['ticks']} ticks, dt "
                f"{_f(loop['dt'], '.6g')} s; real-time factor "
                f"{_f(loop.get('realtime_factor'), '.3f')}"],
        ['git revision', str(manifest.get('git_revision', '-'))],
        ['verdict', f"**{verdict['verdict']}**: {verdict['reason']}"],
    ])
    lines += ['', '## Tracking (rad, N m)', '']
    lines += _md_table(
        ['joint', 'rms e', 'max e', 'final rms e', 'effort rms', 'effort peak', 'saturated [s]'],
        [[name, _f(r['rms_error']), _f(r['max_error']), _f(r['final_rms_error']),
          _f(r['effort_rms'], '.3f'), _f(r['effort_peak'], '.3f'),
          _f(r['saturation_time'], '.3f')] for name, r in s['joints'].items()])
    wall = delay.get('wall') or {'receipt': {}, 'hop': {}}
    lines += ['', '## Channel (ms)', '']
    lines += _md_table(
        ['', 'mean', 'p50', 'p95', 'max'],
        [['stamp → release (sim time)'] + [_f(delay.get(k), '.3f', ms) for k in
                                           ('mean', 'p50', 'p95', 'max')],
         ['receipt latency (**wall clock**)'] + [_f(wall['receipt'].get(k), '.3f', ms) for k in
                                                 ('mean', 'p50', 'p95', 'max')]])
    lines += ['', f"{delay.get('count', 0)} samples; dropped {delay.get('dropped')}, in flight "
                  f"{delay.get('in_flight')}, initial-history releases "
                  f"{delay.get('history_releases')} (excluded), reorderings "
                  f"{delay.get('reorderings')}; model expected "
                  f"{_f(delay.get('expected'), '.3f', ms)} ms, matches: "
                  f"{_f(delay.get('matches_model'))}."]
    lines += ['', '## Plots', '']
    for name, title in (('positions', 'joint angles'), ('error', 'tracking error'),
                        ('effort', 'joint torques'), ('delay_histogram', 'delays')):
        lines.append(f'![{title}]({plots[name].name})')
    lines += ['', '## Rules', '']
    lines += [f'- {key}: {text}' for key, text in RULES.items()]
    path = out / 'report.md'
    try:
        path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    except OSError as exc:
        msg = f'Cannot write {str(path)!r}: {exc}'
        raise DelayToolsError(msg) from exc
    return path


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
                return np.where(values >= 0, values / NS_PER_S, np.nan)

            written.append(_write_table(out / 'delays.csv', [
                ('index', np.arange(len(ch.stamp_ns)), '%d'),
                ('stamp_ns', ch.stamp_ns, '%d'),
                ('release_ns', ch.release_ns, '%d'),
                ('delay_s', ch.delay_ns / NS_PER_S, '%.9f'),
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
