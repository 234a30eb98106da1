"""Kept so ``python -m delay_tools.analyze_cli analyze|compare …`` still works.

It is ``python -m delay_tools analyze|compare …``.
"""

import sys

from delay_tools.cli.main import main

if __name__ == '__main__':
    sys.exit(main())
