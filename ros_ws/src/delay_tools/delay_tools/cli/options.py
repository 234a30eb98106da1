"""Command-line options shared by ``run`` and ``sim``: the law and model choices, the channel."""

from __future__ import annotations

import argparse
from typing import Any

from delay_controller.registry import law_names
from delay_tools.errors import ArgumentProblem
from delay_tools.loop.channel import CHANNEL_PARAMETERS, ChannelParameter

#: ``--controller`` choices.
CONTROLLER_CHOICES = law_names()
#: ``--model`` choices.
MODEL_CHOICES = ('arm2dof', 'motor_joints')


def _channel_help(parameter: ChannelParameter) -> str:
    """The option's help: the table's description, unit and default."""
    text = parameter.description
    if parameter.unit not in ('', '1'):
        text += f', {parameter.unit}'
    default = 'none' if parameter.none_below_zero else parameter.default
    return f'{text} (default {default})'


def add_channel_arguments(p: argparse.ArgumentParser) -> None:
    """The relay's channel model (see README "When the network is worse").

    One option per :data:`~delay_tools.loop.channel.CHANNEL_PARAMETERS` entry marked ``option``
    (``--delay-min`` for ``delay_min``), ``--channel-param KEY=VALUE`` for the others, and
    ``--command-delay``. Every option defaults to None (= the scenario's value).
    """
    g = p.add_argument_group('channel (relay)')
    for parameter in CHANNEL_PARAMETERS:
        if not parameter.option:
            continue
        option = '--' + parameter.name.replace('_', '-')
        if parameter.choices is not None:
            g.add_argument(option, choices=parameter.choices, help=_channel_help(parameter))
        else:
            g.add_argument(option, type=parameter.type, help=_channel_help(parameter))
    g.add_argument('--channel-param', action='append', default=[], metavar='KEY=VALUE',
                   help='any other channel parameter, e.g. p_good_to_bad=0.02 (repeatable)')
    g.add_argument('--command-delay', type=float,
                   help='constant delay of a second relay on the command path (input delay), s')


def channel_options(args: argparse.Namespace) -> dict[str, Any]:
    """The channel entries given on the command line (keys of the scenario's ``channel``).

    The named options first, then every ``--channel-param KEY=VALUE`` (VALUE a number if it
    parses as one, else the string).

    Raises:
        ValueError: a ``--channel-param`` without ``=``.
    """
    channel: dict[str, Any] = {}
    for parameter in CHANNEL_PARAMETERS:
        value = getattr(args, parameter.name, None) if parameter.option else None
        if value is not None:
            channel[parameter.field] = value
    for item in getattr(args, 'channel_param', []):
        key, sep, value = item.partition('=')
        if not sep:
            raise ArgumentProblem(f'--channel-param expects KEY=VALUE, got {item!r}')
        try:
            channel[key] = float(value)
        except ValueError:
            channel[key] = value
    return channel


def per_joint(text: str | None) -> list[float] | None:
    """``'1,2'`` -> ``[1.0, 2.0]`` (one value or one per joint); None stays None.

    Raises:
        ArgumentProblem: a value is not a number.
    """
    if text is None:
        return None
    try:
        return [float(v) for v in text.split(',')]
    except ValueError:
        raise ArgumentProblem(f'expected a number or comma-separated numbers, got {text!r}') from None


def given(**values: Any) -> dict[str, Any]:
    """The ``values`` that are not None."""
    return {k: v for k, v in values.items() if v is not None}
