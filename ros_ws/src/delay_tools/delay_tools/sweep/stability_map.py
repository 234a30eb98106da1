"""``map.png`` of a 2-D sweep: the metric as a heatmap, the stable/unstable boundary, and for
computed torque over delay x gain (``wn``, or ``kp`` with ``kd``) the exact linear delay margin of
:func:`delay_tools.dde.margin.computed_torque_margin` drawn over it."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from delay_tools.dde.margin import computed_torque_margin
from delay_tools.sweep.grid import Axis, critically_damped_gains

__all__ = ['margin_curve', 'write_map']


def margin_curve(gain_key: str, gains: Sequence[float], base_kd: float | None = None
                 ) -> list[float | None]:
    """The exact linear margin (s) of computed torque at each gain value (``wn``: kp = wn^2,
    kd = 2 wn; ``kp``: with ``base_kd``); None where it is undefined."""
    out: list[float | None] = []
    for g in gains:
        if gain_key == 'wn':
            kp, kd = critically_damped_gains(g)
        elif gain_key == 'kp' and base_kd is not None:
            kp, kd = g, base_kd
        else:
            out.append(None)
            continue
        out.append(computed_torque_margin(kp, kd) if kp > 0 and kd > 0 else None)
    return out


def write_map(path: Path, axes: Sequence[Axis], points: Sequence[dict[str, Any]], metric: str, *,
              controller: str, base_kd: float | None = None) -> dict[str, Any] | None:
    """Draw the map of a two-axis grid (one ``--grid`` pair); returns what it drew, or None."""
    grid = [a for a in axes if not a.zipped]
    if len(grid) != 2:
        return None
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    xa, ya = grid if grid[1].key == 'delay' else grid[::-1]  # delay (if any) on the y axis
    xs, ys = list(xa.values), list(ya.values)
    value = np.full((len(ys), len(xs)), np.nan)
    stable = np.zeros((len(ys), len(xs)))
    for p in points:
        i, j = ys.index(p['params'][ya.key]), xs.index(p['params'][xa.key])
        value[i, j] = np.nan if p['p50'] is None else p['p50']
        stable[i, j] = p['stable_fraction']
    fig, ax = plt.subplots(figsize=(7, 5))
    mesh = ax.pcolormesh(xs, ys, np.log10(np.maximum(value, 1e-9)), shading='nearest',
                         cmap='viridis')
    fig.colorbar(mesh, ax=ax, label=f'log10 {metric} (p50)')
    if len(xs) > 1 and len(ys) > 1:
        ax.contour(xs, ys, stable, levels=[0.5], colors='white', linewidths=1.5)
    drawn: dict[str, Any] = {'x': xa.key, 'y': ya.key, 'margin': None}
    if controller == 'computed_torque' and ya.key == 'delay':
        fine = np.linspace(min(xs), max(xs), 200)
        curve = margin_curve(xa.key, [float(v) for v in fine], base_kd)
        if any(c is not None for c in curve):
            ax.plot(fine, [np.nan if c is None else c for c in curve], 'r--',
                    label='exact linear margin (computed_torque_margin)')
            ax.legend(loc='upper right')
            drawn['margin'] = margin_curve(xa.key, [float(v) for v in xs], base_kd)
    ax.set_xlabel(xa.key)
    ax.set_ylabel(f'{ya.key} (s)' if ya.key == 'delay' else ya.key)
    ax.set_ylim(min(ys), max(ys))
    ax.set_title('stability map (white: stable/unstable boundary)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return drawn
