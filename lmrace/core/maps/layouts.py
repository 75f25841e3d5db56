"""What a track is on disk: its two layouts, their file names, and track names.

A *track* on disk is a ROS map (YAML + image) and a centre-line CSV, in one of the
layouts below. A track name is matched case-insensitively with white space removed
(:func:`track_key`), so ``MexicoCity``, ``mexico city`` and ``Mexico City`` all name the
folder ``Mexico City/`` (whose files are ``MexicoCity_*``).

Layouts recognised in a search folder ``F``:

``paper``
    ``F/NAME.yaml``, ``F/NAME.png`` (the image the YAML names) and
    ``F/NAME_centerline.csv``: the paper's flat layout. The same three files inside their
    own folder, ``F/NAME/NAME.yaml`` ..., are also a paper-layout track (this is how the
    tracks bundled in the package are stored).
``racetracks``
    ``F/Name/Name_map.yaml``, ``Name_map.png``, ``Name_centerline.csv`` (``#`` header) and
    an optional ``Name_raceline.csv``: the f1tenth_racetracks layout. ``F/Name_map.yaml``
    directly in ``F`` (a search folder that *is* one track's folder) is accepted too.

This module holds the vocabulary every track module shares (:class:`TrackSource`, the
layout and file-name constants, :func:`one_line` for error messages); finding tracks is
:mod:`lmrace.core.maps.discovery`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

Layout = Literal["paper", "racetracks"]
Where = Literal["path", "bundled", "cache"]
LAYOUT_PAPER: Layout = "paper"
LAYOUT_RACETRACKS: Layout = "racetracks"
LAYOUTS: tuple[str, ...] = (LAYOUT_PAPER, LAYOUT_RACETRACKS)

YAML_SUFFIXES = (".yaml", ".yml")
"""File suffixes of map YAML files."""
RACETRACKS_MAP_SUFFIX = "_map"
"""Stem suffix of a racetracks-layout map YAML (``Name_map.yaml``)."""
CENTERLINE_SUFFIX = "_centerline.csv"
RACELINE_SUFFIX = "_raceline.csv"
RECIPE_SUFFIX = ".recipe.yaml"
"""A generated track's recipe, ``NAME.recipe.yaml`` beside its files (the generator
arguments that remake it, :mod:`lmrace.core.maps.generator`); not a map YAML."""

CACHE_META_DIR = ".lmrace"
"""Hidden folder inside the track cache: its presence marks a folder as the cache; it
holds the per-track lock files and the provenance manifests of fetched tracks."""


@dataclass(frozen=True)
class TrackSource:
    """Where one track's files are.

    Attributes:
        name: display name (the folder name for the racetracks layout, e.g. "Mexico City").
        layout: "paper" or "racetracks".
        yaml_path: the ROS map YAML.
        centerline_path: the centre-line CSV (may not exist: reading it then fails).
        raceline_path: the racetracks ``*_raceline.csv``, or None.
        where: "path" (a user folder), "bundled" (in the package) or "cache" (fetched).
    """

    name: str
    layout: Layout
    yaml_path: Path
    centerline_path: Path
    raceline_path: Path | None
    where: Where


def track_key(name: str) -> str:
    """Comparison key of a track name: case-folded, white space removed."""
    return "".join(name.split()).casefold()


def yaml_stem(filename: str) -> str | None:
    """``filename`` without its map-YAML suffix, or None if it is not a map YAML file."""
    lower = filename.casefold()
    if lower.endswith(RECIPE_SUFFIX):
        return None
    for suffix in YAML_SUFFIXES:
        if lower.endswith(suffix):
            return filename[: -len(suffix)]
    return None


def one_line(message: object) -> str:
    """``message`` with its white space (newlines included) collapsed: an error line."""
    return " ".join(str(message).split())
