"""Kept so ``python -m delay_tools.pingpong`` still works.

The module is now :mod:`delay_tools.bench.pingpong`.
"""

import sys

from delay_tools.bench.pingpong import main

if __name__ == '__main__':
    sys.exit(main())
