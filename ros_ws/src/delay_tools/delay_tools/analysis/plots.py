"""PNG plots of analysed runs (matplotlib, headless: Agg canvas, no pyplot, no display).

Single run (:func:`write_plots`), laid out like the Bahrami-Namvar figures (one panel per joint,
stacked): ``positions.png`` q_i vs q_ri (their Figs. 1 and 3), ``effort.png`` applied torques
(their Fig. 2) with the saturation limits, ``error.png`` the tracking error with the final window
shaded, ``delay_histogram.png`` the measured delays (simulated time) and, below, the wall-clock
receipt latency. Several runs (:func:`write_compare_plots`): the same as overlays, one colour per
run. Sizes are fixed (:data:`DPI`, :data:`WIDTH_IN`, :data:`PANEL_HEIGHT_IN`) so the pixel
dimensions are known: ``800 x 250 n`` for the per-joint figures of n joints, ``800 x 500`` for the
delay histogram.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from delay_tools.errors import DelayToolsError

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from numpy.typing import NDArray

    from delay_tools.analysis.analyze import Analysis

__all__ = ['DPI', 'PANEL_HEIGHT_IN', 'WIDTH_IN', 'write_compare_plots', 'write_plots']

DPI = 100
WIDTH_IN = 8.0
PANEL_HEIGHT_IN = 2.5
HISTOGRAM_HEIGHT_IN = 5.0
MAX_POINTS = 4000  # per line; longer series are reduced to a min/max envelope
_ORDINALS = ('First', 'Second', 'Third', 'Fourth', 'Fifth', 'Sixth', 'Seventh')


def _figure(height_in: float) -> Figure:
    fig = Figure(figsize=(WIDTH_IN, height_in), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=DPI, format='png')
    except OSError as exc:
        msg = f'Cannot write plot {str(path)!r}: {exc}'
        raise DelayToolsError(msg) from exc
    return path


def _envelope(t: NDArray[np.float64], y: NDArray[np.float64],
              max_points: int = MAX_POINTS) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Reduce a long series to the min and max of each of ``max_points / 2`` buckets."""
    if len(t) <= max_points:
        return t, y
    buckets = max_points // 2
    size = len(t) // buckets
    used = size * buckets
    tb = t[:used].reshape(buckets, size)
    yb = y[:used].reshape(buckets, size)
    lo = np.nanmin(yb, axis=1) if np.isfinite(yb).any() else yb[:, 0]
    hi = np.nanmax(yb, axis=1) if np.isfinite(yb).any() else yb[:, 0]
    tt = np.repeat(tb[:, [0, -1]].mean(axis=1), 2)
    yy = np.column_stack((lo, hi)).reshape(-1)
    return tt, yy


def _title(analysis: Analysis) -> str:
    manifest = analysis.summary.get('manifest') or {}
    scenario = manifest.get('scenario') if isinstance(manifest, dict) else None
    parts = [analysis.name]
    if isinstance(scenario, dict):
        if 'controller' in scenario:
            parts.append(f"{scenario['controller']} controller")
        if 'delay' in scenario:
            parts.append(f"d = {scenario['delay']:g} s")
    return ', '.join(parts)


def _label(analysis: Analysis) -> str:
    manifest = analysis.summary.get('manifest') or {}
    scenario = manifest.get('scenario') if isinstance(manifest, dict) else None
    if isinstance(scenario, dict) and 'delay' in scenario:
        return f"{analysis.name} ({scenario.get('controller', '?')}, d = {scenario['delay']:g} s)"
    return analysis.name


def _panel_label(k: int, joint: int, text: str) -> str:
    ordinal = _ORDINALS[joint] if joint < len(_ORDINALS) else f'Joint {joint + 1}:'
    return f'({chr(ord("a") + k)}): {ordinal} joint {text}'


def _limits(analysis: Analysis, name: str) -> float | None:
    row = analysis.summary['joints'].get(name, {})
    return row.get('effort_limit')


def _final_cut(analysis: Analysis) -> float | None:
    run = analysis.run
    if len(run.t) < 2:
        return None
    fraction = float(analysis.summary['options']['final_fraction'])
    return float(run.t[-1] - fraction * (run.t[-1] - run.t[0]))


def _joint_panels(analyses: Sequence[Analysis], path: Path, title: str,
                  draw: Callable[[Any, int, str], None]) -> Path:
    """One stacked panel per joint of the first run: ``draw(ax, j, name)`` fills each, then the
    common grid, legend, x label and title (the run's own for one run, ``title`` for several)."""
    names = analyses[0].run.names
    fig = _figure(PANEL_HEIGHT_IN * len(names))
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
    for j, (ax, name) in enumerate(zip(axes, names)):
        draw(ax, j, name)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc='upper right')
    axes[-1].set_xlabel('t [s]')
    fig.suptitle(_title(analyses[0]) if len(analyses) == 1 else title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def _runs_with(analyses: Sequence[Analysis], name: str) -> list[tuple[int, Analysis, int]]:
    """(overlay index, analysis, column of joint ``name``) for the runs that have that joint."""
    return [(k, a, a.run.names.index(name)) for k, a in enumerate(analyses)
            if name in a.run.names]


def plot_positions(analyses: Sequence[Analysis], path: Path) -> Path:
    """q_i vs q_ri per joint (one stacked panel per joint); overlays for several runs."""
    def draw(ax: Any, j: int, name: str) -> None:
        for k, a, col in _runs_with(analyses, name):
            label = 'q' if len(analyses) == 1 else _label(a)
            ax.plot(*_envelope(a.run.t, a.run.position[:, col]), lw=1.2, color=f'C{k}',
                    label=label)
        ref = analyses[0].run
        ax.plot(*_envelope(ref.t, ref.reference_position[:, j]), 'k--', lw=1.0,
                label='$q_r$')
        ax.set_ylabel(f'{name} [rad]')
        ax.set_title(_panel_label(j, j, f'angle $q_{j + 1}(t)$ vs its desired trajectory '
                                        f'$q_{{r{j + 1}}}(t)$'), fontsize=9)
    return _joint_panels(analyses, path, 'joint angles', draw)


def plot_error(analyses: Sequence[Analysis], path: Path) -> Path:
    """Tracking error e = q - q_r per joint, final window shaded (single run)."""
    def draw(ax: Any, j: int, name: str) -> None:
        for k, a, col in _runs_with(analyses, name):
            sel = a.run.has_reference
            ax.plot(*_envelope(a.run.t[sel], a.run.error[sel, col]), lw=1.0, color=f'C{k}',
                    label=_label(a) if len(analyses) > 1 else f'e = q - q_r ({name})')
        if len(analyses) == 1 and (cut := _final_cut(analyses[0])) is not None:
            ax.axvspan(cut, float(analyses[0].run.t[-1]), color='0.85', zorder=0,
                       label='final window')
        ax.axhline(0.0, color='k', lw=0.5)
        ax.set_ylabel('error [rad]')
        ax.set_title(_panel_label(j, j, f'tracking error $e_{j + 1} = q_{j + 1} - '
                                        f'q_{{r{j + 1}}}$'), fontsize=9)
    return _joint_panels(analyses, path, 'tracking error', draw)


def plot_effort(analyses: Sequence[Analysis], path: Path) -> Path:
    """Applied joint torques per joint with the saturation limit (the papers' Fig. 2 layout)."""
    def draw(ax: Any, j: int, name: str) -> None:
        for k, a, col in _runs_with(analyses, name):
            ax.plot(*_envelope(a.run.t, a.run.effort[:, col]), lw=1.0, color=f'C{k}',
                    label=_label(a) if len(analyses) > 1 else f'$\\tau_{j + 1}$ applied')
        limit = _limits(analyses[0], name)
        if limit is not None:
            for sign in (1, -1):
                ax.axhline(sign * limit, color='r', ls=':', lw=0.8,
                           label='limit' if sign > 0 else None)
        ax.set_ylabel(f'{name} [N m]')
        ax.set_title(f'({chr(ord("a") + j)}): joint torque $\\tau_{{{j + 1}}}$', fontsize=9)
    return _joint_panels(analyses, path, 'joint torques', draw)


def plot_delay_histogram(analyses: Sequence[Analysis], path: Path) -> Path:
    """Measured delay histogram (sim time) and the wall-clock receipt latency below it."""
    fig = _figure(HISTOGRAM_HEIGHT_IN)
    top, bottom = fig.subplots(2, 1, squeeze=True)
    for k, a in enumerate(analyses):
        ch = a.channel
        if ch is None:
            continue
        delays = ch.delay_ns[ch.counted] / 1e6
        hist = ch.stats['histogram']
        label = _label(a) if len(analyses) > 1 else \
            f'{len(delays)} samples ({ch.stats["history_releases"]} history releases excluded)'
        if hist['counts']:
            edges = np.asarray(hist['edges']) * 1e3
            top.stairs(hist['counts'], edges, fill=len(analyses) == 1, color=f'C{k}',
                       alpha=0.7, label=label)
        if ch.stats.get('expected') is not None:
            top.axvline(ch.stats['expected'] * 1e3, color=f'C{k}', ls='--', lw=1.0,
                        label=f'model: {ch.stats["expected"] * 1e3:g} ms')
        wall = ch.receipt_wall_ns[ch.counted & (ch.receipt_wall_ns >= 0)] / 1e6
        if len(wall):
            bottom.hist(wall, bins=50, histtype='stepfilled' if len(analyses) == 1 else 'step',
                        color=f'C{k}', alpha=0.7, label=_label(a))
    right = [a.channel.stats['max'] for a in analyses
             if a.channel is not None and a.channel.stats.get('max') is not None]
    if right:  # from 0, so that one constant delay is a bar, not the whole axis
        top.set_xlim(0.0, 1.15 * max(right) * 1e3 + 1.0)
    top.set_xlabel('delay, stamp to release [ms] (simulated time)')
    top.set_ylabel('messages')
    top.set_title('measured delay on /joint_states/delayed', fontsize=9)
    top.grid(True, alpha=0.3)
    top.legend(fontsize=7, loc='upper right')
    bottom.set_xlabel('receipt latency at the recorder [ms] (WALL CLOCK)')
    bottom.set_ylabel('messages')
    bottom.grid(True, alpha=0.3)
    fig.suptitle(_title(analyses[0]) if len(analyses) == 1 else 'delays', fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


_PLOTS: dict[str, Any] = {
    'positions': plot_positions,
    'error': plot_error,
    'effort': plot_effort,
    'delay_histogram': plot_delay_histogram,
}


def write_plots(analysis: Analysis, out_dir: str | Path) -> dict[str, Path]:
    """Write the four PNGs of one run into ``out_dir`` (created if needed).

    Returns:
        Plot name (``positions``, ``error``, ``effort``, ``delay_histogram``) -> file.

    Raises:
        DelayToolsError: A file cannot be written.

    """
    out = Path(out_dir)
    return {name: fn([analysis], out / f'{name}.png') for name, fn in _PLOTS.items()}


def write_compare_plots(analyses: Sequence[Analysis], out_dir: str | Path) -> dict[str, Path]:
    """Write overlay PNGs of several runs (``compare_<name>.png``) into ``out_dir``.

    Raises:
        DelayToolsError: A file cannot be written.
        ValueError: No run given.

    """
    if not analyses:
        msg = 'write_compare_plots needs at least one analysis'
        raise ValueError(msg)
    out = Path(out_dir)
    return {name: fn(list(analyses), out / f'compare_{name}.png') for name, fn in _PLOTS.items()}
