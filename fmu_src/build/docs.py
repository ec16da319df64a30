"""The variable table of an FMU as Markdown, made from the same table as its modelDescription.

    python -m multiscale_fmu.build.docs DIR      (re)write DIR/<Model>.md for the paper's FMUs

``build`` writes ``<Model>.variables.md`` beside every FMU it builds; the
tables of the paper's two FMUs are kept in the repository (docs/variables/),
checked against this generator by the tests.
"""

import sys
from pathlib import Path

__all__ = ["variable_table", "write_tables"]


def _cell(text):
    return str(text).replace("|", "\\|")


def _count(n, what):
    return f"{n} {what}{'s' if n != 1 else ''}"


def variable_table(iface):
    """Markdown: the FMU's variables in value-reference order (name, causality, type, unit,
    start, the values a parameter takes (from the parameter rules), description)."""
    from ..interface.rules import domain_of

    kind = "controller" if iface.kind == "controller" else "plant"
    lines = [f"# {iface.model_identifier}: variables", "",
             f"The {kind} FMU of the {iface.spec.description} ({_count(iface.spec.n, 'state')}, "
             f"{_count(iface.spec.r, 'input')}, {_count(iface.spec.p, 'tracked output')}). Both flavours "
             f"(`{iface.model_identifier}.fmu`, `{iface.model_identifier}Native.fmu`) have these "
             "variables, value references and start values; generated from the table that "
             "writes their modelDescription; the valid values are the parameter rules that "
             "both flavours check (a value outside them: fmi2Error naming the variable).", "",
             "| vr | name | causality | type | unit | start | valid | description |",
             "|---|---|---|---|---|---|---|---|"]
    for vr, v in enumerate(iface.variables):
        start = "" if v.start is None else ("INF" if v.start == float("inf") else f"{v.start:.10g}") \
            if isinstance(v.start, float) else v.start
        lines.append(f"| {vr} | `{_cell(v.name)}` | {v.causality} | {v.type} | {_cell(v.unit or '')} "
                     f"| {start} | {_cell(domain_of(iface.kind, v))} | {_cell(v.description)} |")
    return "\n".join(lines) + "\n"


def write_tables(folder, interfaces):
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for iface in interfaces:
        path = folder / f"{iface.model_identifier}.md"
        path.write_text(variable_table(iface))
        written.append(path)
    return written


if __name__ == "__main__":
    from ..interface.parameters import CONTROLLER, PLANT

    for path in write_tables(sys.argv[1] if len(sys.argv) > 1 else "docs/variables", (CONTROLLER, PLANT)):
        print(f"wrote {path}")
