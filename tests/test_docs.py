"""The documentation that is generated: the FMUs' variable tables in docs/variables/ are the
generator's output from the same table as the modelDescription; the README links them and
points to nothing outside the repository."""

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


def test_the_readme_links_the_tables_and_nothing_outside_the_repository():
    readme = (ROOT / "README.md").read_text()
    assert "docs/variables/MultiscaleController.md" in readme and "docs/variables/MaglevPlant.md" in readme
    assert "../" not in readme and "shared/" not in readme
    for link in re.findall(r"\]\(([^)#]+)\)", readme):
        if not link.startswith("http"):
            assert (ROOT / link).exists(), link
