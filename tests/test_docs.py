"""The documentation: the FMUs' variable tables in docs/variables/ are the generator's output
from the same table as the modelDescription; the README is a guide (at most 250 lines) whose
links, and those of the pages in docs/, point into the repository; the measurement pages are
written by the commands they name (--record), which the tests run."""

import re
from pathlib import Path

from multiscale_fmu.build.docs import variable_table
from multiscale_fmu.interface.parameters import CONTROLLER, PLANT

ROOT = Path(__file__).resolve().parent.parent


def test_the_committed_variable_tables_are_the_generated_ones():
    for iface in (CONTROLLER, PLANT):
        committed = (ROOT / "docs" / "variables" / f"{iface.model_identifier}.md").read_text()
        assert committed == variable_table(iface), (
            f"regenerate with: python -m multiscale_fmu.build.docs docs/variables ({iface.model_identifier})")


def test_every_real_variable_has_a_unit_and_a_description():
    for iface in (CONTROLLER, PLANT):
        for v in iface.variables:
            assert v.description
            if v.type == "Real":
                assert v.unit, v.name


def test_the_readme_is_a_guide_that_links_only_into_the_repository():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 250
    assert "docs/variables/MultiscaleController.md" in readme and "docs/variables/MaglevPlant.md" in readme
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = page.read_text()
        assert "../" not in text and "shared/" not in text, page
        for link in re.findall(r"\]\(([^)#]+)\)", text):
            if not link.startswith("http"):
                assert (page.parent / link).exists(), (page.name, link)


MEASURED = {"results.md": "multiscale-fmu paper", "speed.md": "multiscale-fmu bench",
            "robustness.md": "multiscale-fmu --flavour native sweep --preset robustness",
            "fuzz.md": "python tests/fmi_fuzz.py"}


def test_the_measurement_pages_name_the_command_that_wrote_them():
    for name, command in MEASURED.items():
        text = (ROOT / "docs" / name).read_text()
        head = text.splitlines()[2]
        assert head.startswith(f"Written by `{command}") and "--record docs/" + name in head, name


def test_a_measuring_command_records_its_output(fmu_dir, tmp_path):
    """demo --record: the page names the command, the machine, and holds the demo's own table."""
    import contextlib
    import io

    from multiscale_fmu.harness.cli import main

    page = tmp_path / "demo.md"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main(["--fmus", str(fmu_dir), "demo", "--out", str(tmp_path / "d"), "--record", str(page)])
    assert status == 0
    text = page.read_text()
    assert text.startswith("# The default co-simulation\n")
    assert f"`multiscale-fmu --fmus {fmu_dir} demo --out {tmp_path / 'd'} --record {page}`" in text
    assert "cores" in text and "numpy" in text
    printed = out.getvalue()
    table = printed[printed.index("run "):printed.index("recorded")].strip()
    assert table.splitlines()[0] in text and "multiscale (q_int = 1e+12)" in text
