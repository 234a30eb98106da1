"""``python -m delay_tools``."""

import sys

from delay_tools.cli.main import main

sys.exit(main())
