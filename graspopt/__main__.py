"""``python -m graspopt``: the command line (see :mod:`graspopt.cli`)."""

import sys

from .cli import main

sys.exit(main())
