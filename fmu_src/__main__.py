"""``python -m multiscale_fmu COMMAND``: the command line (:mod:`multiscale_fmu.harness.cli`)."""

import sys

from .harness.cli import main

sys.exit(main())
