"""delay_tools.dde.search (the one bisection and sign-change scan) and delay_tools.jsonable."""

from __future__ import annotations

import math

import numpy as np
import pytest

from delay_tools.dde.search import bracket_and_bisect, negative_intervals, sign_changes
from delay_tools.errors import ARGUMENT_ERRORS, ArgumentProblem, DdeError, DelayToolsError
from delay_tools.jsonable import finite_or_none, jsonable


def test_bracket_and_bisect_finds_the_edge_and_reports_the_cap() -> None:
    lo, hi, capped = bracket_and_bisect(lambda x: x < 0.37, start=0.1, cap=10.0, tol=1e-6)
    assert not capped and lo < 0.37 <= hi and hi - lo <= 1e-6
    lo, hi, capped = bracket_and_bisect(lambda x: x < 0.01, start=1.0, cap=10.0, tol=1e-6)
    assert not capped and lo < 0.01 <= hi
    assert bracket_and_bisect(lambda x: True, start=0.1, cap=2.0, tol=1e-3) == (2.0, 2.0, True)
    assert bracket_and_bisect(lambda x: False, start=0.1, cap=2.0, tol=1e-3)[:1] == (0.0,)


def test_sign_changes_and_negative_intervals_of_a_cosine() -> None:
    grid = np.linspace(0.0, 10.0, 101)
    changes = sign_changes(math.cos, grid, xtol=1e-12)
    roots = [x for x, _ in changes]
    assert np.allclose(roots, [math.pi / 2, 3 * math.pi / 2, 5 * math.pi / 2], atol=1e-10)
    assert [into for _, into in changes] == [True, False, True]
    assert sign_changes(math.cos, grid, xtol=1e-12, first=True) == changes[:1]
    iv = negative_intervals(math.cos, grid, xtol=1e-12)
    assert len(iv) == 2 and iv[1][1] == 10.0
    assert iv[0] == pytest.approx((math.pi / 2, 3 * math.pi / 2), abs=1e-10)


def test_jsonable_and_errors() -> None:
    out = jsonable({1: np.array([[1.0, np.nan]]), 'b': np.bool_(True), 'i': np.int64(3),
                    't': (np.float32(0.5), math.inf)})
    assert out == {'1': [[1.0, None]], 'b': True, 'i': 3, 't': [0.5, None]}
    assert finite_or_none(None) is None and finite_or_none(np.float64(-math.inf)) is None
    assert finite_or_none(2) == 2.0 and isinstance(finite_or_none(2), float)
    for cls in ARGUMENT_ERRORS:
        assert issubclass(cls, DelayToolsError) and issubclass(cls, ValueError)
    assert ArgumentProblem in ARGUMENT_ERRORS and DdeError in ARGUMENT_ERRORS
