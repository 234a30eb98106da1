"""Kept so ``python -m delay_tools.lmi_bench`` still works.

The module is now :mod:`delay_tools.bench.lmi`.
"""

import sys

from delay_tools.bench.lmi import main

if __name__ == '__main__':
    sys.exit(main())
