"""Tracks: finding, reading, downloading and generating them; one job per module.

- :mod:`~lmrace.core.maps.layouts`: what a track is on disk (layouts, file names,
  :class:`TrackSource`, track names);
- :mod:`~lmrace.core.maps.formats`: centre-line CSVs, loading a track or a circuit;
- :mod:`~lmrace.core.maps.discovery`: the search path, finding a track by name, listing;
- :mod:`~lmrace.core.maps.catalogue`: the registry of fetchable public tracks;
- :mod:`~lmrace.core.maps.download`: fetching catalogue tracks into the cache;
- :mod:`~lmrace.core.maps.generator`: synthetic tracks and their recipes.

The figure of a track is :func:`lmrace.core.report.maps.circuit_figure`. This package
never reads the environment and never prints; every error a user can cause is an
:class:`~lmrace.errors.LmraceError` subclass with a one-line message naming the file (and
line) or the track. The names below are re-exported for ``from lmrace.core.maps import``.
"""

from lmrace.core.maps.catalogue import (
    CATALOGUE_COLUMNS,
    CATALOGUE_PATH,
    DEFAULT_BASE_URL,
    Catalogue,
    CatalogueError,
    CatalogueFile,
    load_catalogue,
)
from lmrace.core.maps.discovery import (
    BUNDLED_MAPS_DIR,
    TrackListing,
    UnknownTrackError,
    find_track,
    list_tracks,
    load,
    load_file,
    search_path,
)
from lmrace.core.maps.download import DEFAULT_TIMEOUT, FetchError, fetch, sha256_of
from lmrace.core.maps.formats import (
    Circuit,
    TrackFormatError,
    load_circuit,
    load_track,
    read_centerline,
    write_centerline,
)
from lmrace.core.maps.generator import (
    CENTERLINE_SPACING,
    DEFAULT_RESOLUTION,
    DEFAULT_WIDTH,
    MIN_RADIUS,
    TrackGenerationError,
    TrackRecipe,
    check_track,
    generate_track,
    read_recipe,
    write_track,
)
from lmrace.core.maps.layouts import CACHE_META_DIR, TrackSource, track_key

__all__ = [
    "BUNDLED_MAPS_DIR",
    "CACHE_META_DIR",
    "CATALOGUE_COLUMNS",
    "CATALOGUE_PATH",
    "CENTERLINE_SPACING",
    "DEFAULT_BASE_URL",
    "DEFAULT_RESOLUTION",
    "DEFAULT_TIMEOUT",
    "DEFAULT_WIDTH",
    "MIN_RADIUS",
    "Catalogue",
    "CatalogueError",
    "CatalogueFile",
    "Circuit",
    "FetchError",
    "TrackFormatError",
    "TrackGenerationError",
    "TrackListing",
    "TrackRecipe",
    "TrackSource",
    "UnknownTrackError",
    "check_track",
    "fetch",
    "find_track",
    "generate_track",
    "list_tracks",
    "load",
    "load_file",
    "load_catalogue",
    "load_circuit",
    "load_track",
    "read_centerline",
    "read_recipe",
    "search_path",
    "sha256_of",
    "track_key",
    "write_centerline",
    "write_track",
]
