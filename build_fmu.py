"""Build, complete and validate the FMUs: ``python build_fmu.py [--native] [--spec FILE] [--out DIR]``.

A thin command over the package :mod:`fmu_src.fmu_build` (one module per
concern; its docstring says what is built). Any problem ends the build with
a non-zero exit and one line.
"""

import sys

from fmu_src.fmu_build import BuildError, build, main  # noqa: F401  (build: the tests' entry)

if __name__ == "__main__":
    sys.exit(main())
