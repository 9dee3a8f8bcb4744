"""The built distributions and the venv with the wheel installed: made once per test run (session
fixtures), only when a ``wheel``-marked test asks for them (``make test-wheel``)."""

from __future__ import annotations

import sys
import sysconfig
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from dist_helpers import CONSTRAINTS, ROOT, run

REPORT: list[str] = []
"""Sizes and seconds per step of the fixtures below, printed at the end of the run."""


@dataclass
class Dist:
    """What ``python -m build`` made."""
    sdist: Path
    wheel: Path


@dataclass
class WheelVenv:
    """A new venv holding only the wheel; ``site`` is its site-packages (where omnivo is installed)."""
    root: Path
    site: Path

    @property
    def bin(self) -> Path:
        return self.root / "bin"


@pytest.fixture(scope="session")
def dist(tmp_path_factory) -> Dist:
    """The sdist, and the wheel built from it (``python -m build``, an isolated build as a user's)."""
    out = tmp_path_factory.mktemp("dist")
    t0 = time.perf_counter()
    run([sys.executable, "-m", "build", "--outdir", out, ROOT])
    seconds = time.perf_counter() - t0
    (sdist,), (wheel,) = out.glob("*.tar.gz"), out.glob("*.whl")
    REPORT.append(f"python -m build: {seconds:.1f} s; {wheel.name} {wheel.stat().st_size / 1e6:.1f} MB, "
                  f"{sdist.name} {sdist.stat().st_size / 1e6:.1f} MB")
    return Dist(sdist, wheel)


def share_dependencies(site: Path, own: Path, deps: Path) -> None:
    """Let the venv of site-packages ``own`` (made without pip) see this venv's installed packages
    (``site``, pip and setuptools included) without installing them again: symlinks in ``deps`` to
    every entry of ``site`` except omnivo's (the editable install) and .pth files, and a .pth file in
    ``own`` that puts ``deps`` on sys.path, after ``own``. pip sees them as installed outside the
    venv, so it neither downloads nor removes them."""
    deps.mkdir()
    for entry in site.iterdir():
        name = entry.name
        if name.startswith(("omnivo", "__editable__")) or name.endswith(".pth") or name == "__pycache__":
            continue
        (deps / name).symlink_to(entry)
    (own / "omnivo_test_dependencies.pth").write_text(f"{deps}\n")


@pytest.fixture(scope="session")
def wheel_venv(dist, tmp_path_factory) -> WheelVenv:
    """``python -m venv --without-pip``, this venv's packages shared (:func:`share_dependencies`),
    then ``pip install --no-index -c constraints.txt WHEEL`` (pip checks, offline, that the tested
    versions satisfy the wheel's bounds) and ``pip check``."""
    root = tmp_path_factory.mktemp("wheel_venv") / "venv"
    t0 = time.perf_counter()
    run([sys.executable, "-m", "venv", "--without-pip", root])
    python = root / "bin" / "python"
    own = Path(run([python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"]).stdout.strip())
    share_dependencies(Path(sysconfig.get_path("purelib")), own, root / "deps")
    run([python, "-m", "pip", "install", "--no-index", "--progress-bar", "off", "-c", CONSTRAINTS, dist.wheel])
    run([python, "-m", "pip", "check"])
    REPORT.append(f"new venv, pip install of the wheel, pip check: {time.perf_counter() - t0:.1f} s")
    return WheelVenv(root, own)


def pytest_terminal_summary(terminalreporter):
    if REPORT:
        terminalreporter.section("wheel")
        for line in REPORT:
            terminalreporter.write_line(line)
