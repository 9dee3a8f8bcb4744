"""Versions of omnivo, Python and the key dependencies: what ``run.json`` records and ``omnivo --version``
prints (read from the installed packages' metadata, so nothing heavy is imported)."""

from __future__ import annotations

import platform
from importlib import metadata

from omnivo import __version__

KEY_PACKAGES = ("numpy", "opencv-python-headless", "gtsam", "open3d", "evo", "scipy", "torch", "rerun-sdk")
"""Distributions whose versions are recorded, in this order (pip names)."""


def versions() -> dict[str, str | None]:
    """{"omnivo": …, "python": …, each of :data:`KEY_PACKAGES`: its version, None if not installed}."""
    out: dict[str, str | None] = {"omnivo": __version__, "python": platform.python_version()}
    for pkg in KEY_PACKAGES:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    return out


def format_versions(found: dict[str, str | None] | None = None) -> str:
    """``omnivo X.Y.Z`` on the first line, then ``name version`` a line (``not installed`` for None)."""
    found = versions() if found is None else found
    return "\n".join(f"{name} {version or 'not installed'}" for name, version in found.items())
