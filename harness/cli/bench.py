"""``bench``: the cost of a closed-loop step in every host, as ratios to a plain loop."""

from .checks import fmus
from .options import count, number
from .record import add_record_option

__all__ = ["add_parsers"]


def add_parsers(add):
    be = add("bench", help="cost per communication step and real-time factor")
    be.add_argument("--duration", type=number("positive"), default=1.0)
    be.add_argument("--repeat", type=count(1), default=3)
    be.add_argument("--sweep", action="store_true",
                    help="a sweep's cost instead: one run with fresh and with reused instances, "
                         "runs/s with 1 and 2 Dask workers and with --fresh")
    add_record_option(be)
    be.set_defaults(run=run)


def run(args):
    from ..studies.bench import bench

    fmus(args)
    if args.sweep:
        from ..studies.bench import bench_sweep

        bench_sweep(args.fmus, flavour=args.flavour)
        return
    bench(args.fmus, duration=args.duration, repeat=args.repeat, flavour=args.flavour, pair=args.pair)
    if args.pair is None and args.controller is None and args.plant is None:
        from ..studies.bench import bench_hosts

        print()
        bench_hosts(args.fmus, duration=args.duration, repeat=args.repeat)
