"""Kept so ``python -m delay_tools.gomez_cli gomez …`` still works.

It is ``python -m delay_tools gomez …``.
"""

import sys

from delay_tools.cli.main import main

if __name__ == '__main__':
    sys.exit(main())
