"""Sweep grids: ``--grid KEY=a:b:step`` / ``KEY=v1,v2``, products, ``--zip``, and how one point's
values become a :class:`~delay_tools.loop.scenario.Scenario`.

Keys (what :func:`apply_point` does with ``KEY=value``):

* a scenario field (``delay``, ``duration``, ``rate_hz``, ``substeps``, ``command_delay``;
  ``controller`` and ``model``, which, like ``sim --controller``, drop the scenario's own law
  parameters);
* a channel field (``jitter``, ``drop_probability``, ``kind``, ... of
  :class:`~delay_tools.loop.channel.ChannelModel`), or ``channel.KEY``;
* ``model_params.KEY`` / ``controller_model_params.KEY`` / ``noise.KEY``: an entry of that mapping;
* ``wn``: critically damped PD gains kp = wn^2 (1/s^2), kd = 2 wn (1/s) on every joint;
* anything else (``kp``, ``kd``, ``reference_time``, ...): an entry of ``controller_params``.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, fields
from typing import Any, Sequence

from delay_tools.errors import ScenarioError, SweepError
from delay_tools.loop.channel import ChannelModel
from delay_tools.loop.scenario import Scenario

__all__ = ['Axis', 'apply_point', 'critically_damped_gains', 'expand', 'parse_axis', 'point_key',
           'scenario_hash']

_SCENARIO_FIELDS = {'delay', 'duration', 'rate_hz', 'substeps', 'command_delay'}
_CHANNEL_FIELDS = {f.name for f in fields(ChannelModel)} - {'delay'}
_MAPPINGS = ('channel', 'model_params', 'controller_model_params', 'noise')


def critically_damped_gains(wn: float) -> tuple[float, float]:
    """(kp, kd) = (wn^2, 2 wn) of the computed-torque PD with natural frequency ``wn`` (rad/s):
    the one rule behind the ``wn`` grid key, the map's margin curve and the sweep benchmark."""
    return wn * wn, 2.0 * wn


@dataclass(frozen=True)
class Axis:
    """One ``--grid`` (``zipped=False``) or ``--zip`` (paired with the previous axis) key."""

    key: str
    values: tuple[Any, ...]
    zipped: bool = False


def _number(text: str) -> Any:
    try:
        value = float(text)
    except ValueError:
        return text
    return int(value) if text.strip().lstrip('-').isdigit() else value


def parse_axis(text: str, *, zipped: bool = False) -> Axis:
    """``KEY=a:b:step`` (a to b inclusive, by step) or ``KEY=v1,v2,...`` as an :class:`Axis`.

    Raises:
        SweepError: no ``=``, an empty list, or a bad range.
    """
    key, sep, spec = text.partition('=')
    key = key.strip()
    if not sep or not key or not spec:
        raise SweepError(f'grid {text!r}: expected KEY=a:b:step or KEY=v1,v2,...')
    if ':' in spec:
        parts = spec.split(':')
        try:
            a, b, step = (float(p) for p in parts)
        except ValueError:
            raise SweepError(f'grid {text!r}: a:b:step needs three numbers') from None
        if not step > 0 or b < a or not all(map(math.isfinite, (a, b, step))):
            raise SweepError(f'grid {text!r}: need step > 0 and b >= a')
        count = int(math.floor((b - a) / step + 1e-9)) + 1
        values: tuple[Any, ...] = tuple(round(a + i * step, 12) for i in range(count))
    else:
        values = tuple(_number(v) for v in spec.split(',') if v.strip())
    if not values:
        raise SweepError(f'grid {text!r}: no values')
    return Axis(key, values, zipped)


def expand(axes: Sequence[Axis]) -> list[dict[str, Any]]:
    """The points of the grid: the product of the ``--grid`` axes, each ``--zip`` axis paired
    element by element with the axis before it (so it must have as many values).

    Raises:
        SweepError: a ``--zip`` first, or of another length than the axis it pairs with.
    """
    blocks: list[list[dict[str, Any]]] = []
    last: Axis | None = None
    for axis in axes:
        if axis.zipped:
            if last is None or not blocks:
                raise SweepError(f'--zip {axis.key}: needs a --grid before it')
            if len(axis.values) != len(last.values):
                raise SweepError(f'--zip {axis.key} has {len(axis.values)} values, the grid '
                                 f'{last.key} before it has {len(last.values)}')
            for row, value in zip(blocks[-1], axis.values):
                row[axis.key] = value
        else:
            blocks.append([{axis.key: v} for v in axis.values])
            last = axis
    keys = [k for block in blocks for k in block[0]] if blocks else []
    if len(keys) != len(set(keys)):
        raise SweepError(f'a key appears twice in the grid: {keys}')
    return [{k: v for row in combo for k, v in row.items()}
            for combo in itertools.product(*blocks)] if blocks else [{}]


def apply_point(scenario: Scenario, point: dict[str, Any], *, seed: int | None = None) -> Scenario:
    """``scenario`` with one grid point's values (module docstring) and, with ``seed``, the
    channel's and the noise's seed set to it.

    Raises:
        SweepError: a value the scenario refuses.
    """
    data = scenario.to_dict()
    for key in ('model', 'controller'):
        if key in point and point[key] != data[key]:
            # as override_scenario: the scenario's gains belong to its own law (and model)
            data[key] = point[key]
            data['controller_params'] = {}
    for key, value in point.items():
        if key in ('model', 'controller'):
            continue
        head, dot, tail = key.partition('.')
        if dot and head in _MAPPINGS:
            data[head] = {**(data[head] or {}), tail: value}
        elif key in _SCENARIO_FIELDS:
            data[key] = value
        elif key in _CHANNEL_FIELDS:
            data['channel'] = {**data['channel'], key: value}
        elif key == 'wn':
            n = len(data['initial_position'])
            kp, kd = critically_damped_gains(float(value))
            data['controller_params'] = {**data['controller_params'], 'kp': [kp] * n,
                                         'kd': [kd] * n}
        else:
            data['controller_params'] = {**data['controller_params'], key: value}
    if seed is not None:
        data['channel'] = {**data['channel'], 'seed': int(seed)}
        if data['noise']:
            data['noise'] = {**data['noise'], 'seed': int(seed)}
    try:
        result = Scenario.from_dict(data, source='sweep point')
        result.channel_model()
    except (ScenarioError, TypeError) as exc:
        raise SweepError(f'point {point}: {exc}') from None
    return result


def scenario_hash(scenario: Scenario) -> str:
    """The key of a point: sha256 of the scenario's canonical JSON, 16 hex digits."""
    text = json.dumps(scenario.to_dict(), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def point_key(point: dict[str, Any]) -> str:
    """A point's grid values as canonical JSON (the non-seed identity of a row)."""
    return json.dumps(point, sort_keys=True, default=str)
