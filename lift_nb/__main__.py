"""`python -m lift_nb ...` runs the `lift` command line (lift_nb.cli)."""

import sys

from .cli import main

sys.exit(main())
