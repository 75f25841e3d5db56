"""The one packaging step pyproject.toml cannot express: the package list.

The project's own tracks live in the top-level ``maps/`` folder and are installed inside
the package as ``lmrace._maps`` (``lmrace.core.maps.BUNDLED_MAPS_DIR``). setuptools'
``packages.find`` only sees folders under ``lmrace/``, so the list is made here: every
package under ``lmrace/``, ``lmrace._maps`` and one data package per track folder (listing
those keeps setuptools from warning about unlisted data folders). Everything else is in
pyproject.toml.
"""

from pathlib import Path

from setuptools import find_namespace_packages, setup

MAPS_DIR = "maps"
MAPS_PACKAGE = "lmrace._maps"


def maps_packages() -> list[str]:
    """``lmrace._maps`` and ``lmrace._maps.NAME`` for each track folder ``maps/NAME``."""
    root = Path(__file__).resolve().parent / MAPS_DIR
    tracks = [
        d.name
        for d in sorted(root.iterdir())
        if d.is_dir() and d.name.isidentifier() and not d.name.startswith("_")
    ]
    return [MAPS_PACKAGE, *(f"{MAPS_PACKAGE}.{name}" for name in tracks)]


setup(
    packages=[*find_namespace_packages(include=["lmrace*"]), *maps_packages()],
    package_dir={MAPS_PACKAGE: MAPS_DIR},
)
