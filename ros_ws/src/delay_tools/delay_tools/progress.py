"""Progress on long work: a bar on a terminal, nothing otherwise.

The command line opens a :func:`task` around a long command; library code (bisections, sweeps,
graph runs, benchmarks) only calls :func:`step`, a no-op unless a task is open, so no library
module imports tqdm and scripts, tests and ``--json`` see the same output as without a bar. The
bar is tqdm on stderr, shown only when stderr is a terminal, ``--json`` is not given and
``DELAY_LOOP_PROGRESS`` is not ``0``.
"""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Any, Callable, Iterator, TextIO

_current: ContextVar[Callable[[str], None] | None] = ContextVar('delay_loop_progress',
                                                                default=None)


def enabled(*, json_output: bool = False, stream: TextIO | None = None) -> bool:
    """Whether to show a bar: ``stream`` (stderr) is a terminal and no JSON was asked for."""
    stream = sys.stderr if stream is None else stream
    if json_output or os.environ.get('DELAY_LOOP_PROGRESS', '') == '0':
        return False
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


@contextmanager
def task(desc: str, *, total: int | None = None, show: bool = True,
         unit: str = 'step') -> Iterator[None]:
    """Show a bar named ``desc`` while the block runs; each :func:`step` inside advances it.

    Args:
        desc: what is being done (the bar's label).
        total: the expected number of steps (gives an ETA), None if unknown.
        show: False: no bar, :func:`step` stays a no-op (pass :func:`enabled`'s answer).
        unit: what one step is ("solve", "run", ...).
    """
    if not show:
        yield
        return
    try:
        from tqdm import tqdm  # noqa: PLC0415 - only on a terminal
    except ImportError:
        yield
        return
    bar: Any = tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, leave=False,
                    dynamic_ncols=True)

    def advance(detail: str) -> None:
        if detail:
            bar.set_postfix_str(detail, refresh=False)
        bar.update(1)

    token = _current.set(advance)
    try:
        yield
    finally:
        _current.reset(token)
        bar.close()


def step(detail: str = '') -> None:
    """One unit of work done (``detail``: what it was, e.g. ``d = 0.15 s``); no-op without a task."""
    advance = _current.get()
    if advance is not None:
        advance(detail)
