"""Build, complete and validate the FMUs: ``python build_fmu.py [--native] [--spec FILE] [--out DIR]``.

A thin command over :mod:`multiscale_fmu.build` (the same as ``multiscale-fmu build``), for
the checkout after ``pip install -e .``.
"""

import sys

from multiscale_fmu.build import main

if __name__ == "__main__":
    sys.exit(main())
