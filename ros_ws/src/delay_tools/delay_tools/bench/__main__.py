"""``python -m delay_tools.bench …`` is ``python -m delay_tools bench …``."""

import sys

from delay_tools.cli.main import main

sys.exit(main(['bench', *sys.argv[1:]]))
