"""The dependency ranges of pyproject.toml are the tested ones: .ci/lower-bounds.txt pins every
direct dependency (and those of the test extra) at the lower bound pyproject.toml declares, and
.ci/run runs the suite once more in a venv installed with it as constraints, where
MULTISCALE_FMU_AT_LOWER_BOUNDS=1 has the installed versions checked to be exactly those."""

import os
from importlib.metadata import version
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

try:
    import tomllib
except ImportError:                      # Python 3.10: pytest brings tomli there
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent


def _declared():
    """{name: Requirement} of pyproject.toml's dependencies and its test extra."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = [Requirement(r) for r in project["dependencies"] + project["optional-dependencies"]["test"]]
    return {canonicalize_name(r.name): r for r in reqs}


def _lower_bound(req):
    """The one lower bound of a requirement: X of >=X, ~=X or ==X.* (or ==X)."""
    bounds = [s.version.removesuffix(".*") for s in req.specifier if s.operator in (">=", "~=", "==")]
    assert len(bounds) == 1, f"{req}: no single lower bound"
    return Version(bounds[0])


def _pins():
    pins = {}
    for line in (ROOT / ".ci" / "lower-bounds.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, _, v = line.partition("==")
            assert v, f"lower-bounds.txt: {line!r} is not name==version"
            pins[canonicalize_name(name)] = Version(v)
    return pins


def test_the_lower_bounds_file_pins_every_dependency_at_its_declared_lower_bound():
    declared, pins = _declared(), _pins()
    assert sorted(pins) == sorted(declared)
    for name, req in declared.items():
        assert pins[name] == _lower_bound(req), (name, str(pins[name]), str(req))
        assert req.specifier.contains(pins[name], prereleases=True), (name, str(req))


def test_the_installed_versions_are_in_the_declared_ranges():
    at_bounds = os.environ.get("MULTISCALE_FMU_AT_LOWER_BOUNDS") == "1"
    pins = _pins()
    for name, req in _declared().items():
        have = Version(version(name))
        assert req.specifier.contains(have, prereleases=True), (name, str(have), str(req))
        if at_bounds:
            assert have == pins[name], (name, str(have), str(pins[name]))
