"""Packaging metadata, read from the source tree (fast; the built wheel itself: test_wheel.py).

- every requirement has a lower bound; for the dependencies and the dev extra (what CI installs) it is
  the version CI tests (constraints.txt);
- the upper bounds the README's bounds policy names are there, one minor (or major) above the pin;
- the licence file, the project URLs and the classifiers;
- the demo's sample has one home: package data, with ``sequences/sample`` a link to it.
"""

from __future__ import annotations

import sys

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

from omnivo.cli.demo import sample_sequence_path

from dist_helpers import CONSTRAINTS, PYPROJECT, ROOT

PROJECT = PYPROJECT["project"]

TESTED_EXTRAS = ("dev", "cluster")
"""The extras that tools/setup_env.sh installs, and so CI tests: constraints.txt pins them."""
UPPER_BOUNDS = {"rerun-sdk": "minor", "open3d": "minor", "gtsam": "minor", "evo": "major"}
"""The caps of the README's bounds policy: the next minor (0.x and gtsam) or major release above the pin."""


def pins() -> dict[str, Version]:
    """{canonical name: version} of constraints.txt (``name==version`` lines)."""
    out = {}
    for line in CONSTRAINTS.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, _, version = line.partition("==")
            assert version and " " not in line, f"constraints.txt: not name==version: {line!r}"
            out[canonicalize_name(name)] = Version(version)
    return out


def requirements(extras: tuple[str, ...] | None = None) -> list[Requirement]:
    """The dependencies and those of ``extras`` (None: every extra), from pyproject.toml."""
    optional = PROJECT["optional-dependencies"]
    chosen = optional if extras is None else {k: optional[k] for k in extras}
    return [Requirement(r) for r in PROJECT["dependencies"]] + [Requirement(r) for v in chosen.values() for r in v]


TESTED = requirements(TESTED_EXTRAS)
PINS = pins()


@pytest.mark.parametrize("req", requirements(), ids=str)
def test_every_requirement_has_a_lower_bound(req):
    assert [s for s in req.specifier if s.operator == ">="], f"{req}: no lower bound"


@pytest.mark.parametrize("req", TESTED, ids=str)
def test_lower_bound_is_the_tested_version(req):
    pinned = PINS.get(canonicalize_name(req.name))
    assert pinned is not None, f"{req.name} is not in constraints.txt (run tools/freeze_constraints.sh)"
    lower = [Version(s.version) for s in req.specifier if s.operator == ">="]
    assert lower == [pinned], f"{req}: the lower bound must be >={pinned}, the version constraints.txt pins"
    assert req.specifier.contains(pinned)


@pytest.mark.parametrize("name, level", UPPER_BOUNDS.items())
def test_upper_bound_above_the_pin(name, level):
    (req,) = [r for r in TESTED if canonicalize_name(r.name) == name]
    pinned = PINS[name]
    upper = [Version(s.version) for s in req.specifier if s.operator == "<"]
    major, minor = pinned.release[:2]
    expected = Version(f"{major}.{minor + 1}") if level == "minor" else Version(f"{major + 1}")
    assert upper == [expected], f"{req}: expected <{expected} (the next {level} release above {pinned})"


def test_constraints_pin_torch_and_not_omnivo():
    assert "omnivo" not in PINS
    assert not PINS["torch"].local, "the torch pin has no local label: OMNIVO_TORCH_SPEC picks the build"


def test_licence_urls_classifiers():
    assert PROJECT["license"] == "MIT" and PROJECT["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    assert PROJECT["urls"] and all(u.startswith("https://") for u in PROJECT["urls"].values())
    python = Version(f"{sys.version_info.major}.{sys.version_info.minor}")
    assert f"Programming Language :: Python :: {python}" in PROJECT["classifiers"]
    assert Requirement(f"python{PROJECT['requires-python']}").specifier.contains(python)


def test_sample_has_one_home():
    sample = sample_sequence_path()
    link = ROOT / "sequences" / "sample"
    assert link.is_symlink() and link.resolve() == sample.resolve()
    assert sample.is_relative_to(ROOT / "omnivo")
    globs = PYPROJECT["tool"]["setuptools"]["package-data"]["omnivo"]
    assert "data/sample/**/*" in globs
