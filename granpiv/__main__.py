import sys

from granpiv.cli import main

sys.exit(main())
