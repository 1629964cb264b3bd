"""``python -m zeroslack.errors LOG.mcap``: see ``zeroslack.errors.main``."""

import sys

from . import main

sys.exit(main())
