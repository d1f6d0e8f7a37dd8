"""``python -m granpiv.cli ...``: the same as ``granpiv ...``."""

import sys

from granpiv.cli import main

if __name__ == "__main__":
    sys.exit(main())
