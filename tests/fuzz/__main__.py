"""The fuzz test's command: ``cd tests && python -m fuzz --fmus DIR ...``; ``python
tests/fmi_fuzz.py --fmus DIR ...`` calls the same :func:`main`. Options: ``--help``."""

import argparse
import json
import os
import shlex
import shutil
import sys
import tempfile
import time
from pathlib import Path

from . import __doc__ as FUZZ_DOC
from .generator import generate
from .report import fuzz, print_reports, show_sequences
from .runner import prepare


def main(argv=None):
    ap = argparse.ArgumentParser(description=FUZZ_DOC.split("\n\n")[0])
    ap.add_argument("--fmus", required=True, help="folder with the *.fmu to test")
    ap.add_argument("--sequences", type=int, default=100, help="sequences per FMU (default 100)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=10.0,
                    help="seconds without progress (one call, or the exit) before a hang is declared")
    ap.add_argument("--max-calls", type=int, default=40, help="calls per sequence, at most (about)")
    ap.add_argument("--batch", type=int, default=10, help="sequences per child process")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 2, help="child processes at a time")
    ap.add_argument("--show-mismatches", type=int, default=6, help="mismatches printed in full per FMU")
    ap.add_argument("--only", action="append", default=None, metavar="NAME:INDEX",
                    help="run only this sequence (repeatable); NAME is the FMU file's stem")
    ap.add_argument("--show", action="store_true", help="print every call of the --only sequences")
    ap.add_argument("--dump", metavar="FILE", help="write the --only sequences' calls as JSON")
    ap.add_argument("--coverage", action="store_true", help="print (function, state) pairs reached")
    ap.add_argument("--record", metavar="FILE", help="also write the reports into a Markdown page")
    args = ap.parse_args(argv)

    paths = sorted(Path(args.fmus).glob("*.fmu"))
    if not paths:
        print(f"fmi_fuzz: no *.fmu in {args.fmus}", file=sys.stderr)
        return 2
    only = None
    if args.only:
        only = {}
        for item in args.only:
            name, _, idx = item.rpartition(":")
            only.setdefault(name, []).append(int(idx))
        paths = [p for p in paths if p.stem in only]
    workdir = tempfile.mkdtemp(prefix="fmi_fuzz_")
    try:
        fmus = prepare(paths, workdir)
        if args.dump and only:
            seqs = {f"{f.name}:{j}": generate(f, args.seed, j, args.max_calls).calls
                    for f in fmus for j in only.get(f.name, [])}
            Path(args.dump).write_text(json.dumps(seqs, indent=1))
        t0 = time.monotonic()
        if args.show and only:
            failed = show_sequences(fmus, only, args.seed, args.max_calls, args.timeout, workdir)
            return 1 if failed else 0
        reports = fuzz(fmus, args.sequences, args.seed, args.timeout, args.batch, args.jobs,
                       args.max_calls, workdir, only)
        elapsed = time.monotonic() - t0
        failed, page, verdict = print_reports(fmus, reports, elapsed, args.show_mismatches, args.fmus,
                                              args.coverage)
        if args.record:
            from multiscale_fmu.harness.cli.record import write_page

            command = "python tests/fmi_fuzz.py " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
            write_page(args.record, "Robustness: the FMI fuzz test", command,
                       "\n\n".join(page + [verdict]))
        return 1 if failed else 0
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
