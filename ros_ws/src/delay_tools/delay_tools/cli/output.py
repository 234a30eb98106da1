"""The one output helper of the command lines: one JSON object, or text lines, on stdout."""

from __future__ import annotations

import json
from typing import Any, Sequence

from delay_tools.jsonable import jsonable

__all__ = ['emit']


def emit(obj: dict[str, Any], as_json: bool, lines: Sequence[str] | None = None) -> None:
    """Print ``obj`` as one JSON object (``as_json``), else ``lines`` (default: ``key: value``).

    ``obj`` is cleaned by :func:`delay_tools.jsonable.jsonable` (numpy made plain, NaN/inf as
    null) and printed with sorted keys; without ``lines`` the text form is one ``key: value``
    line per key, sorted.
    """
    obj = jsonable(obj)
    if as_json:
        print(json.dumps(obj, sort_keys=True, allow_nan=False))
        return
    if lines is None:
        lines = [f'{key}: {obj[key]}' for key in sorted(obj)]
    print('\n'.join(lines))
