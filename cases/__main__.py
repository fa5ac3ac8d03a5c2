"""``python3 -m cases``: see cases/cli.py."""

import sys

from cases.cli import main

sys.exit(main())
