"""Kept so ``python -m delay_tools.analysis_bench`` still works.

The module is now :mod:`delay_tools.bench.analysis`.
"""

import sys

from delay_tools.bench.analysis import main

if __name__ == '__main__':
    sys.exit(main())
