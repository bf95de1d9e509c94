"""``python -m auvdepth`` entry point."""

import sys

from auvdepth.cli import main

sys.exit(main())
