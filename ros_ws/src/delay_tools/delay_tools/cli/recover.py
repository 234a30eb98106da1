"""``python -m delay_tools recover BAG``: rebuild a readable bag from a recording cut short.

Parses nothing itself (``cli/main.py`` declares the options) and prints what
:func:`delay_tools.bags.recover.recover` saved.
"""

from __future__ import annotations

import json
import sys
from typing import Any

from delay_tools.bags.recover import recover
from delay_tools.errors import BagError

__all__ = ['recover_main']


def recover_main(args: Any) -> int:
    """CLI: prints the report (``--json``: one object) and exits 0 if anything was saved."""
    try:
        report = recover(args.bag, args.out, overwrite=args.overwrite)
    except BagError as exc:
        # the library speaks of its keyword argument; a CLI user has the option
        text = str(exc).replace('pass overwrite=True', 'pass --overwrite')
        print(f'recover: {text}', file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(report.to_dict(), sort_keys=True))
    else:
        print(f'recovered {report.total} messages into {report.output}')
        for topic, count in sorted(report.messages.items()):
            print(f'  {topic}: {count}')
        print(f'  source {"complete" if report.complete else "truncated"}: {report.stopped_at}')
    return 0 if report.total else 1
