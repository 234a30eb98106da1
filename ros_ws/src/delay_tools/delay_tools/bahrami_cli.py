"""Kept so ``python -m delay_tools.bahrami_cli lmi|margin|design …`` still works.

It is ``python -m delay_tools lmi|margin|design …``.
"""

import sys

from delay_tools.cli.main import main

if __name__ == '__main__':
    sys.exit(main())
