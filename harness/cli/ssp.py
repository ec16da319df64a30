"""``ssp``: run an SSP 1.0 archive of FMUs with this master."""


from ..runtime.files import output_folder, write_table
from ..runtime.master import ORDERS, RunError
from .checks import check_out, memory_check
from .options import UsageError, archive, number

__all__ = ["add_parsers"]


def add_parsers(add):
    sp = add("ssp", help="run an SSP 1.0 archive of FMUs with this master")
    sp.add_argument("file", type=archive("SSP archive"))
    sp.add_argument("--order", choices=ORDERS, default="jacobi")
    sp.add_argument("--step", type=number("positive"), help="step size in s (default: the archive's)")
    sp.add_argument("--stop", type=number("positive"), help="stop time in s (default: the archive's)")
    sp.add_argument("--out", help="folder for result.csv")
    sp.set_defaults(run=run)


def run(args):
    from ..hosts.ssp import read_ssp, run_ssp

    try:
        system = read_ssp(args.file)
    except Exception as exc:  # noqa: BLE001 (a broken archive: many reasons)
        raise UsageError(f"argument file: {args.file}: not a readable SSP archive ({exc})") from None
    if not (args.step or system.step_size) or (args.stop is None and system.stop_time is None):
        raise UsageError(f"argument --step/--stop: {args.file} gives no step size or stop time: "
                         "give them")
    h = args.step or system.step_size
    stop = args.stop if args.stop is not None else system.stop_time
    memory_check(int(round(stop / h)) + 1, 40, "--stop")
    if args.out:
        check_out(args.out)
    try:
        result = run_ssp(args.file, order=args.order, step_size=args.step, stop_time=args.stop,
                         progress=True)
    except RunError as exc:
        if args.out:
            with output_folder(args.out, manifest=args.manifest) as out:
                write_table(out / "result.csv", exc.partial.table)
                raise                          # the folder is marked partial, with the reason
        raise
    last = result.table[-1]
    print(f"{args.file}: {len(result.table)} steps of {result.h:g} s ({result.order})")
    for name in result.columns[1:]:
        print(f"  {name:<24} {last[name]: .9g}")
    if args.out:
        with output_folder(args.out, manifest=args.manifest) as out:
            write_table(out / "result.csv", result.table)
        print(f"wrote {args.out}/result.csv")
