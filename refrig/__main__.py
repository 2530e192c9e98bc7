"""``python -m refrig``: the same command line as the ``refrig`` console script."""

import sys

from refrig.cli.main import main

if __name__ == "__main__":
    sys.exit(main())
