"""``python -m delay_tools analyze BAG …`` and ``… compare BAG BAG …``: recorded runs, offline.

:func:`add_parsers` adds both subcommands to the project's argparse subparsers and :func:`main`
runs one of them. ``--json`` prints exactly one JSON object on stdout (logs and the list of
written files go to stderr). Exit codes: 0 done (also for an ``unstable`` verdict), 1 a bag cannot
be read (missing topic, truncated, corrupt) or an output cannot be written, 2 bad arguments.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from delay_tools.analysis.align import parse_window
from delay_tools.analysis.analyze import RULES, analyze_bag, json_ready
from delay_tools.analysis.metrics import (
    DEFAULT_ERROR_LIMIT,
    DEFAULT_FINAL_FRACTION,
    DEFAULT_GROWTH_FACTOR,
)
from delay_tools.analysis.report import export_csv, report_dir, write_report
from delay_tools.analysis.report import format_cell as _f
from delay_tools.errors import DelayToolsError

if TYPE_CHECKING:
    from collections.abc import Sequence

    from delay_tools.analysis.align import Window
    from delay_tools.analysis.analyze import Analysis

__all__ = ['add_parsers', 'format_analysis', 'format_comparison', 'main', 'manifest_differences']

_EPILOG = '\n'.join(f'  {key}: {text}' for key, text in RULES.items())
_IGNORED_MANIFEST_KEYS = ('created_unix_ns',)


# ---------------------------------------------------------------------------------- parsers


def _window(text: str) -> Window:
    try:
        return parse_window(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not 0 < value <= 1:
        raise argparse.ArgumentTypeError(f'{text!r} must be in (0, 1]')
    return value


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f'{text!r} must be > 0')
    return value


def _rule_options(p: argparse.ArgumentParser) -> None:
    p.add_argument('--final-fraction', type=_fraction, default=DEFAULT_FINAL_FRACTION,
                   metavar='F', help='share of a window\'s duration that is its final window '
                   f'(final_rms_error, verdict), in (0, 1] (default {DEFAULT_FINAL_FRACTION:g} '
                   '= the last 20 %%)')
    p.add_argument('--error-limit', type=_positive, default=DEFAULT_ERROR_LIMIT, metavar='RAD',
                   help='verdict: |e| in the final window above this is unstable, rad (default '
                   f'{DEFAULT_ERROR_LIMIT:g})')
    p.add_argument('--growth-factor', type=_positive, default=DEFAULT_GROWTH_FACTOR,
                   metavar='X', help='verdict: a final-window error envelope above X times the '
                   f'envelope before it is unstable (default {DEFAULT_GROWTH_FACTOR:g})')


def add_parsers(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``analyze`` and ``compare`` subcommands to ``subparsers``."""
    fmt = argparse.RawDescriptionHelpFormatter
    a = subparsers.add_parser(
        'analyze', help='metrics, measured delays, verdict and plots of one recorded run',
        formatter_class=fmt,
        description='Analyse one recorded bag (a rosbag2 directory or a lone .mcap file; '
        'ROS need not run): per-joint tracking error (rad) and effort (N m) metrics over the '
        'whole run and over --window, the stability verdict, loop facts, and the channel as it '
        'really was (stamp-to-release delays in s of simulated time, with wall-clock receipt '
        'latencies reported apart). Prints a table, or one JSON object with --json.',
        epilog='rules:\n' + _EPILOG)
    a.add_argument('bag', metavar='BAG', help='rosbag2 bag directory or one .mcap file')
    a.add_argument('--window', type=_window, action='append', default=[], metavar='START:END',
                   help='also report metrics and a verdict over START <= t <= END, s of '
                   'simulated time from the first /joint_states stamp; either side may be '
                   'empty (e.g. 8: or :2); repeatable (default: whole run only)')
    a.add_argument('--json', action='store_true',
                   help='print one JSON object on stdout instead of the table')
    a.add_argument('--csv', metavar='DIR', type=Path,
                   help='write signals.csv (aligned per tick) and delays.csv (per release) '
                   'into DIR (default: none)')
    a.add_argument('--plots', metavar='DIR', type=Path,
                   help='write positions.png, error.png, effort.png, delay_histogram.png into '
                   'DIR (default: none)')
    a.add_argument('--report', metavar='DIR', nargs='?', const='',
                   help='write a one-page Markdown report (report.md) with its plots into DIR '
                   '(default DIR: <bag>_analysis beside the bag; put BAG first)')
    _rule_options(a)
    a.set_defaults(analysis_command='analyze')

    c = subparsers.add_parser(
        'compare', help='compare recorded runs side by side (table and overlay plots)',
        formatter_class=fmt,
        description='Analyse two or more bags and print one table: runs as rows, metrics as '
        'columns (errors in rad, efforts in N m, delays in ms of simulated time, real-time '
        'factor), then the manifest entries that differ between the runs.',
        epilog='rules:\n' + _EPILOG)
    c.add_argument('bags', metavar='BAG', nargs='+',
                   help='two or more bag directories or .mcap files')
    c.add_argument('--json', action='store_true',
                   help='print one JSON object on stdout instead of the table')
    c.add_argument('--plots', metavar='DIR', type=Path,
                   help='write overlay plots compare_*.png into DIR (default: none)')
    _rule_options(c)
    c.set_defaults(analysis_command='compare')


# ---------------------------------------------------------------------------------- progress


class _ProgressBar:
    """A one-line progress bar on a terminal, shown only once reading takes > ``delay`` s."""

    def __init__(self, stream: TextIO, label: str, delay: float = 0.5) -> None:
        self.stream = stream
        self.label = label
        self.delay = delay
        self.started = time.monotonic()
        self.shown = False

    def __call__(self, done: int, total: int) -> None:
        if not self.shown and time.monotonic() - self.started < self.delay:
            return
        self.shown = True
        frac = done / total if total else 1.0
        bar = '#' * int(30 * frac)
        self.stream.write(f'\r{self.label} [{bar:<30}] {frac:4.0%} '
                          f'{done / 1e6:.1f}/{total / 1e6:.1f} MB')
        self.stream.flush()

    def close(self) -> None:
        if self.shown:
            self.stream.write('\r' + ' ' * (len(self.label) + 60) + '\r')
            self.stream.flush()


def _progress(label: str) -> _ProgressBar | None:
    stream = sys.stderr
    return _ProgressBar(stream, label) if hasattr(stream, 'isatty') and stream.isatty() else None


def _load(bag: str, args: argparse.Namespace, windows: Sequence[Window] = ()) -> Analysis:
    bar = _progress(f'reading {Path(bag).name}')
    try:
        return analyze_bag(bag, windows=windows, progress=bar, final_fraction=args.final_fraction,
                           error_limit=args.error_limit, growth_factor=args.growth_factor)
    finally:
        if bar is not None:
            bar.close()


# ---------------------------------------------------------------------------------- text output


def _scenario_line(summary: dict[str, Any]) -> str | None:
    manifest = summary.get('manifest') or {}
    scenario = manifest.get('scenario') if isinstance(manifest, dict) else None
    if not isinstance(scenario, dict):
        return None
    return (f"run: {scenario.get('controller', '?')} controller, d = {scenario.get('delay', '?')} "
            f"s, {scenario.get('duration', '?')} s at {scenario.get('rate_hz', '?')} Hz, "
            f"effort limit {scenario.get('effort_limit', '?')} N m")


def _joint_table(joints: dict[str, dict[str, Any]]) -> list[str]:
    head = (f"{'joint':<10}{'rms e [rad]':>13}{'max e [rad]':>13}{'final rms e':>13}"
            f"{'effort rms':>12}{'peak [N m]':>12}{'saturated [s]':>15}")
    lines = [head]
    for name, row in joints.items():
        lines.append(f"{name:<10}{_f(row['rms_error']):>13}{_f(row['max_error']):>13}"
                     f"{_f(row['final_rms_error']):>13}{_f(row['effort_rms'], '.3f'):>12}"
                     f"{_f(row['effort_peak'], '.3f'):>12}"
                     f"{_f(row['saturation_time'], '.3f'):>15}")
    return lines


def _delay_lines(delay: dict[str, Any]) -> list[str]:
    ms = 1e3
    lines = [
        f"delay, stamp -> release (simulated time): mean {_f(delay['mean'], '.3f', ms)} ms, "
        f"p50 {_f(delay['p50'], '.3f', ms)}, p95 {_f(delay['p95'], '.3f', ms)}, "
        f"max {_f(delay['max'], '.3f', ms)} ms over {delay.get('count', 0)} samples",
        f"  dropped {delay.get('dropped')}, in flight at the end {delay.get('in_flight')}, "
        f"initial-history releases {delay.get('history_releases')} (excluded), repeats "
        f"{delay.get('repeats')}, reorderings {delay.get('reorderings')}",
    ]
    if delay.get('model') is not None:
        verdict = {True: 'matches', False: 'DIFFERS', None: '-'}[delay.get('matches_model')]
        lines.append(f"  model {json.dumps(delay['model'], sort_keys=True)}: expected "
                     f"{_f(delay.get('expected'), '.3f', ms)} ms on the tick grid, {verdict} "
                     f"(max deviation {_f(delay.get('max_deviation'), '.3f', ms)} ms)")
    wall = delay.get('wall')
    if wall:
        r, h = wall['receipt'], wall['hop']
        lines.append(f"  WALL CLOCK at the recorder: receipt latency mean "
                     f"{_f(r['mean'], '.3f', ms)} ms, p95 {_f(r['p95'], '.3f', ms)}, max "
                     f"{_f(r['max'], '.3f', ms)}; relay hop mean {_f(h['mean'], '.3f', ms)} ms, "
                     f"p95 {_f(h['p95'], '.3f', ms)}, max {_f(h['max'], '.3f', ms)}")
    return lines


def _loop_line(loop: dict[str, Any]) -> str:
    stalls = loop.get('stalls') or {}
    return (f"loop: {loop['ticks']} ticks, dt {_f(loop['dt'], '.6g')} s, real-time factor "
            f"{_f(loop.get('realtime_factor'), '.3f')} ({loop.get('realtime_factor_source')}), "
            f"{_f(loop.get('steps_per_second'), '.0f')} steps/s, missing ticks "
            f"{loop.get('missing_ticks')}, stalls {stalls.get('count')} (> "
            f"{_f(stalls.get('threshold_s'), '.3g', 1e3)} ms wall, longest gap "
            f"{_f(stalls.get('longest_gap_s'), '.3g', 1e3)} ms)")


def format_analysis(summary: dict[str, Any]) -> str:
    """The terminal table of one ``analyze`` summary."""
    lines = [f"bag: {summary['bag']}   ({summary['messages']} messages, {summary['storage']})"]
    if (line := _scenario_line(summary)) is not None:
        lines.append(line)
    lines += _joint_table(summary['joints'])
    lines += _delay_lines(summary['delay'])
    lines.append(_loop_line(summary['loop']))
    verdict = summary['verdict']
    lines.append(f"verdict: {str(verdict['verdict']).upper()}: {verdict['reason']}")
    for win in summary.get('windows', []):
        lines.append('')
        lines.append(f"window {win['window']} (t = {_f(win['start'], '.6g')} .. "
                     f"{_f(win['end'], '.6g')} s, {win['samples']} ticks):")
        lines += _joint_table(win['joints'])
        lines.append(f"verdict: {str(win['verdict']['verdict']).upper()}: "
                     f"{win['verdict']['reason']}")
    return '\n'.join(lines)


def _flatten(value: Any, prefix: str = '') -> dict[str, Any]:
    if isinstance(value, dict):
        out: dict[str, Any] = {}
        for key, item in value.items():
            out.update(_flatten(item, f'{prefix}.{key}' if prefix else str(key)))
        return out
    return {prefix: value}


def manifest_differences(manifests: Sequence[dict[str, Any]]) -> dict[str, list[Any]]:
    """Flattened manifest entries (``scenario.delay``, …) whose values differ between runs.

    ``created_unix_ns`` is left out (it always differs); a missing entry is ``None``.
    """
    flat = [_flatten(m) for m in manifests]
    keys: list[str] = []
    for f in flat:
        keys += [k for k in f if k not in keys]
    out = {}
    for key in keys:
        if key in _IGNORED_MANIFEST_KEYS:
            continue
        values = [f.get(key) for f in flat]
        if any(json.dumps(v, sort_keys=True) != json.dumps(values[0], sort_keys=True)
               for v in values[1:]):
            out[key] = values
    return out


def _compare_table(summaries: Sequence[dict[str, Any]]) -> tuple[list[str], list[list[Any]]]:
    joints: list[str] = []
    for s in summaries:
        joints += [j for j in s['joints'] if j not in joints]
    columns = ['run', 'controller', 'd [s]']
    columns += [f'rms e {j} [rad]' for j in joints]
    columns += [f'final rms e {j} [rad]' for j in joints]
    columns += [f'max e {j} [rad]' for j in joints]
    columns += [f'peak effort {j} [N m]' for j in joints]
    columns += ['delay p50 [ms]', 'delay p95 [ms]', 'dropped', 'real-time factor', 'verdict']
    rows = []
    for s in summaries:
        scenario = (s.get('manifest') or {}).get('scenario')
        scenario = scenario if isinstance(scenario, dict) else {}
        row: list[Any] = [s['name'], scenario.get('controller'), scenario.get('delay')]
        for key in ('rms_error', 'final_rms_error', 'max_error', 'effort_peak'):
            row += [s['joints'].get(j, {}).get(key) for j in joints]
        d = s['delay']
        row += [None if d['p50'] is None else d['p50'] * 1e3,
                None if d['p95'] is None else d['p95'] * 1e3, d['dropped'],
                s['loop'].get('realtime_factor'), s['verdict']['verdict']]
        rows.append(row)
    return columns, rows


def format_comparison(result: dict[str, Any]) -> str:
    """The terminal table of one ``compare`` result."""
    columns, rows = result['columns'], result['table']
    cells = [[_f(v, '.5g') for v in row] for row in rows]
    widths = [max(len(c), *(len(r[i]) for r in cells)) for i, c in enumerate(columns)]
    lines = ['  '.join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in
                       enumerate(zip(columns, widths)))]
    for r in cells:
        lines.append('  '.join(v.rjust(w) if i else v.ljust(w) for i, (v, w) in
                               enumerate(zip(r, widths))))
    diffs = result['manifest_differences']
    lines.append('')
    if diffs:
        lines.append('manifest differences:')
        for key, values in diffs.items():
            shown = ', '.join(f'{name}={json.dumps(v)}' for name, v in
                              zip((r[0] for r in rows), values))
            lines.append(f'  {key}: {shown}')
    else:
        lines.append('manifest differences: none (apart from creation times)')
    for s in result['runs']:
        lines.append(f"verdict {s['name']}: {s['verdict']['verdict']}: {s['verdict']['reason']}")
    return '\n'.join(lines)


# ---------------------------------------------------------------------------------- main


def _check_output_dir(path: Path | None, option: str) -> str | None:
    if path is not None and path.exists() and not path.is_dir():
        return f'{option} {str(path)!r} exists and is not a directory'
    return None


def _analyze_main(args: argparse.Namespace) -> int:
    bag = Path(args.bag)
    if not bag.exists():
        # exit codes: 2 = the command line itself is wrong; 1 = a bag it names cannot be used
        # (missing, empty, not a bag, corrupt) or the work failed (README "What the tool refuses")
        print(f'analyze: bag {str(bag)!r} does not exist', file=sys.stderr)
        return 1
    report = None
    if args.report is not None:
        report = report_dir(bag) if args.report == '' else Path(args.report)
    for path, option in ((args.csv, '--csv'), (args.plots, '--plots'), (report, '--report')):
        if (problem := _check_output_dir(path, option)) is not None:
            print(f'analyze: {problem}', file=sys.stderr)
            return 2
    try:
        analysis = _load(str(bag), args, args.window)
        outputs: dict[str, Any] = {}
        if args.csv is not None:
            outputs['csv'] = [str(p) for p in export_csv(analysis, args.csv)]
        if args.plots is not None:
            from delay_tools.analysis.plots import write_plots  # noqa: PLC0415 - matplotlib only when asked for

            outputs['plots'] = {k: str(v) for k, v in write_plots(analysis, args.plots).items()}
        if report is not None:
            outputs['report'] = str(write_report(analysis, report))
    except DelayToolsError as exc:
        print(f'analyze: {exc}', file=sys.stderr)
        return 1
    summary = dict(analysis.summary)
    if outputs:
        summary['outputs'] = outputs
        for key, value in outputs.items():
            print(f'analyze: wrote {key}: {value}', file=sys.stderr)
    if args.json:
        print(json.dumps(json_ready(summary), allow_nan=False))
    else:
        print(format_analysis(summary))
    return 0


def _compare_main(args: argparse.Namespace) -> int:
    if len(args.bags) < 2:
        print('compare: give at least two bags', file=sys.stderr)
        return 2
    if missing := [b for b in args.bags if not Path(b).exists()]:
        print(f'compare: bag(s) do not exist: {", ".join(missing)}', file=sys.stderr)
        return 1  # a bag that cannot be used: 1, like a corrupt one
    if (problem := _check_output_dir(args.plots, '--plots')) is not None:
        print(f'compare: {problem}', file=sys.stderr)
        return 2
    try:
        analyses = [_load(b, args) for b in args.bags]
        plots = None
        if args.plots is not None:
            from delay_tools.analysis.plots import write_compare_plots  # noqa: PLC0415 - matplotlib only if asked

            plots = {k: str(v) for k, v in write_compare_plots(analyses, args.plots).items()}
    except DelayToolsError as exc:
        print(f'compare: {exc}', file=sys.stderr)
        return 1
    summaries = [a.summary for a in analyses]
    columns, rows = _compare_table(summaries)
    runs = []
    for s in summaries:
        manifest = s.get('manifest') or {}
        runs.append({key: s[key] for key in ('name', 'bag', 'joints', 'delay', 'loop', 'verdict')}
                    | {'scenario': manifest.get('scenario') if isinstance(manifest, dict)
                       else None})
    result: dict[str, Any] = {
        'runs': runs, 'columns': columns, 'table': rows,
        'manifest_differences': manifest_differences([s.get('manifest') or {}
                                                      for s in summaries]),
    }
    if plots is not None:
        result['plots'] = plots
        print(f'compare: wrote plots: {plots}', file=sys.stderr)
    if args.json:
        print(json.dumps(json_ready(result), allow_nan=False))
    else:
        print(format_comparison(result))
    return 0


def main(args: argparse.Namespace) -> int:
    """Run ``analyze`` or ``compare`` from parsed arguments; returns the exit code (0/1/2)."""
    command = getattr(args, 'analysis_command', None) or getattr(args, 'command', None)
    if command == 'analyze':
        return _analyze_main(args)
    if command == 'compare':
        return _compare_main(args)
    print(f'delay_tools: unknown analysis command {command!r}', file=sys.stderr)
    return 2

