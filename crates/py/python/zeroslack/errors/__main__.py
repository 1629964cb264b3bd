"""``python -m zeroslack.errors LOG.mcap``: see ``zeroslack.errors.main``."""

import sys

from . import main

if __name__ == "__main__":
    sys.exit(main())
