"""``build``: build, validate and smoke-run the FMUs."""

import sys
from pathlib import Path

from .options import UsageError

__all__ = ["add_parsers"]


def add_parsers(add):
    b = add("build", help="build, validate and smoke-run the FMUs")
    b.add_argument("--native", action="store_true", help="also the native C FMUs (--flavour native: "
                   "the native ones alone, without pythonfmu)")
    b.add_argument("--spec", metavar="FILE|NAME", help="a plant spec: a JSON file, or the name of "
                   f"a shipped one ({', '.join(shipped_specs())}): its controller and plant, both "
                   "flavours")
    b.add_argument("--out", default="artifacts", help="output folder (default ./artifacts)")
    b.add_argument("--fmi", choices=("2", "3"), default="2", help="FMI version of the FMUs "
                   "(default 2): 3 builds FMI 3.0 co-simulation FMUs (the controller's sampling an input "
                   "Clock), of the flavours chosen as for 2, without SSP archives; one --out folder "
                   "holds one FMI version")
    b.set_defaults(run=run)


def shipped_specs():
    """The names of the specs shipped with the package (``interface/specs/<name>.json``)."""
    from ...interface.spec import SPEC_DIR

    return sorted(p.stem for p in SPEC_DIR.glob("*.json"))


def spec_file(text):
    """``--spec``'s file: the path given, or a shipped spec by its name."""
    from ...interface.spec import SPEC_DIR

    if text is None or Path(text).exists() or text not in shipped_specs():
        return text
    return str(SPEC_DIR / f"{text}.json")


def run(args):
    from ...build import BuildError, build
    from ...interface.spec import SpecError

    try:
        fmi3 = args.fmi == "3"
        for fmu in build(args.out, native=args.native, spec=spec_file(args.spec),
                         python=args.flavour == "python",
                         report=lambda line: print(f"build: {line}", file=sys.stderr, flush=True),
                         fmi_version="3.0" if fmi3 else "2.0"):
            print(f"built {fmu}")
    except SpecError as exc:
        raise UsageError(f"argument --spec: {exc}") from None
    except BuildError as exc:
        print(f"{args.prog}: build failed: {exc}", file=sys.stderr)
        return 1
