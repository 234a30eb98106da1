"""The progress helper: a bar only on a terminal without --json; library steps are no-ops otherwise."""

from __future__ import annotations

import io
import time

import pytest

from delay_tools import progress
from delay_tools.dde.search import bracket_and_bisect


class FakeTerminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_enabled_only_on_a_terminal_without_json(monkeypatch) -> None:
    monkeypatch.delenv('DELAY_LOOP_PROGRESS', raising=False)
    assert not progress.enabled(stream=io.StringIO())
    assert progress.enabled(stream=FakeTerminal())
    assert not progress.enabled(stream=FakeTerminal(), json_output=True)
    monkeypatch.setenv('DELAY_LOOP_PROGRESS', '0')
    assert not progress.enabled(stream=FakeTerminal())


def test_steps_outside_a_task_do_nothing() -> None:
    progress.step('nothing listens')  # no error, no output
    lo, hi, capped = bracket_and_bisect(lambda x: x < 0.3, start=0.1, cap=1.0, tol=1e-3)
    assert lo < 0.3 <= hi and hi - lo <= 1e-3 and not capped


def test_a_task_counts_every_bisection_step(monkeypatch) -> None:
    tqdm = pytest.importorskip('tqdm')
    screen = FakeTerminal()
    monkeypatch.setattr('sys.stderr', screen)
    calls = []
    with progress.task('bisect', show=True):
        # tqdm redraws at most every 0.1 s: slow steps, so each one is drawn
        bracket_and_bisect(lambda x: calls.append(x) or time.sleep(0.15) or x < 0.3,
                           start=0.1, cap=1.0, tol=0.05)
    shown = screen.getvalue()
    assert tqdm is not None and 'bisect' in shown
    assert f'bisect: {len(calls) - 1}step' in shown and 'not ok' in shown
    with progress.task('hidden', show=False):
        progress.step('x')
    assert 'hidden' not in screen.getvalue()
