"""``crosscheck``: reference results of every FMU in the FMI cross-check layout."""

import os

from ..runtime.files import output_folder
from .checks import check_out

__all__ = ["add_parsers"]


def add_parsers(add):
    cc = add("crosscheck", help="reference results in the FMI cross-check layout")
    cc.add_argument("--out", default=os.path.join("artifacts", "cross-check"))
    cc.set_defaults(run=run)


def run(args):
    from ..hosts.crosscheck import write_cross_check

    check_out(args.out)
    with output_folder(args.out, manifest=args.manifest) as out:
        written = write_cross_check(args.fmus, out)
    for model in written:
        print(f"{model}: {args.out}")
