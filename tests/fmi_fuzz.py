#!/usr/bin/env python3
"""Seeded fuzz test of FMI 2.0 co-simulation FMUs against the project's FMI contract.

    python tests/fmi_fuzz.py --fmus DIR [--sequences N] [--seed S] [--timeout SEC]
                             [--max-calls L] [--batch B] [--jobs J] [--only NAME:INDEX] [--show]

The code is the package ``tests/fuzz`` (runner, judge, generator, report; its docstring says
what the test does); this script calls its command, as does ``cd tests && python -m fuzz``.
Run as a script, this file's folder (tests/) is on sys.path, so the package imports as is.
"""

import sys

from fuzz.__main__ import main

if __name__ == "__main__":
    sys.exit(main())
