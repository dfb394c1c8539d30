"""``python -m kiwi_tools.validate``: the same as ``kiwi validate``."""

import sys

from kiwi_tools.validate.cli import main

if __name__ == "__main__":
    sys.exit(main())
