"""``build``: build, validate and smoke-run the FMUs."""

import sys

from .options import UsageError

__all__ = ["add_parsers"]


def add_parsers(add):
    b = add("build", help="build, validate and smoke-run the FMUs")
    b.add_argument("--native", action="store_true", help="also the native C FMUs (--flavour native: "
                   "the native ones alone, without pythonfmu)")
    b.add_argument("--spec", help="a plant spec (JSON): its controller and plant, both flavours")
    b.add_argument("--out", default="artifacts", help="output folder (default ./artifacts)")
    b.set_defaults(run=run)


def run(args):
    from ...build import BuildError, build
    from ...interface.spec import SpecError

    try:
        for fmu in build(args.out, native=args.native, spec=args.spec,
                         python=args.flavour == "python"):
            print(f"built {fmu}")
    except SpecError as exc:
        raise UsageError(f"argument --spec: {exc}") from None
    except BuildError as exc:
        print(f"{args.prog}: build failed: {exc}", file=sys.stderr)
        return 1
