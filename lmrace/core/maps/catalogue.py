"""The catalogue: the registry of public tracks that ``lmrace maps fetch`` can download.

The catalogue (``lmrace/data/catalogue.csv``, shipped in the package) has one row per
file: collection (the track's layout), track, repository, commit, path, bytes, sha256.
This module reads it (:func:`load_catalogue`) and says where each file comes from
(:meth:`CatalogueFile.url`) and where it goes in the track cache
(:meth:`CatalogueFile.cache_path`); downloading is :mod:`lmrace.core.maps.download`.
"""

from __future__ import annotations

import csv
import os
import re
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from urllib.parse import quote

from lmrace.core.maps.layouts import LAYOUT_PAPER, LAYOUTS, Layout, one_line, track_key
from lmrace.errors import LmraceError

PACKAGE_DATA_DIR = Path(__file__).resolve().parents[2] / "data"
"""Folder of the data files shipped with the package (``lmrace/data``)."""
CATALOGUE_PATH = PACKAGE_DATA_DIR / "catalogue.csv"
"""The embedded registry of fetchable tracks."""
CATALOGUE_COLUMNS = ("collection", "track", "repository", "commit", "path", "bytes", "sha256")
SHA256_PATTERN = re.compile(r"^[0-9a-f]{64}$")
DEFAULT_BASE_URL = "https://raw.githubusercontent.com/{repository}/{commit}/{path}"
"""Raw-file URL pattern; ``{repository}``, ``{commit}`` and ``{path}`` are URL-quoted."""


class CatalogueError(LmraceError):
    """The track catalogue CSV is malformed (message names file, line)."""


@dataclass(frozen=True)
class CatalogueFile:
    """One downloadable file of a catalogue track."""

    collection: Layout
    track: str
    repository: str
    commit: str
    path: str
    size: int
    sha256: str

    def url(self, base_url: str = DEFAULT_BASE_URL) -> str:
        """The download URL: ``base_url`` with URL-quoted repository, commit and path."""
        return base_url.format(
            repository=quote(self.repository, safe="/"),
            commit=quote(self.commit, safe=""),
            path=quote(self.path, safe="/"),
        )

    def cache_path(self, cache_dir: str | os.PathLike[str]) -> Path:
        """Where the file lives in the cache: paper tracks flat, racetracks in ``Name/``."""
        filename = PurePosixPath(self.path).name
        if self.collection == LAYOUT_PAPER:
            return Path(cache_dir) / filename
        return Path(cache_dir) / self.track / filename


@dataclass(frozen=True)
class Catalogue:
    """The registry of fetchable tracks: files grouped by track, in file order."""

    files: tuple[CatalogueFile, ...]
    source: Path | None = None

    def names(self) -> list[str]:
        """Track names in order of first appearance."""
        return list(dict.fromkeys(f.track for f in self.files))

    def lookup(self, name: str) -> str | None:
        """The catalogue's spelling of ``name`` (case/space-insensitive), or None."""
        key = track_key(name)
        for track in self.names():
            if track_key(track) == key:
                return track
        return None

    def files_for(self, name: str) -> tuple[CatalogueFile, ...]:
        """The files of track ``name`` (empty if unknown)."""
        track = self.lookup(name)
        return tuple(f for f in self.files if f.track == track)


def load_catalogue(path: str | os.PathLike[str] | None = None) -> Catalogue:
    """Read a catalogue CSV (default: the embedded :data:`CATALOGUE_PATH`).

    Raises:
        CatalogueError: missing file, wrong header, bad collection, size or sha256, or an
            unsafe track name or path (one line naming the file and line).
    """
    path = Path(path) if path is not None else CATALOGUE_PATH
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise CatalogueError(f"{path}: cannot read catalogue ({one_line(exc)})") from None
    reader = csv.reader(text.splitlines())
    header = next(reader, None)
    if header is None or tuple(h.strip() for h in header) != CATALOGUE_COLUMNS:
        raise CatalogueError(f"{path}, line 1: header must be {','.join(CATALOGUE_COLUMNS)}")
    files: list[CatalogueFile] = []
    for lineno, row in enumerate(reader, start=2):
        if not row or not "".join(row).strip():
            continue
        if len(row) != len(CATALOGUE_COLUMNS):
            raise CatalogueError(
                f"{path}, line {lineno}: expected {len(CATALOGUE_COLUMNS)} columns, "
                f"found {len(row)}"
            )
        collection, track, repository, commit, file_path, size, sha = (c.strip() for c in row)
        where = f"{path}, line {lineno}"
        if collection not in LAYOUTS:
            raise CatalogueError(f"{where}: collection must be one of {', '.join(LAYOUTS)}")
        if not track or track in (".", "..") or any(c in track for c in "/\\"):
            raise CatalogueError(f"{where}: unsafe track name {track!r}")
        pure = PurePosixPath(file_path)
        if pure.is_absolute() or ".." in pure.parts or pure.name in ("", ".", ".."):
            raise CatalogueError(f"{where}: unsafe path {file_path!r}")
        if not size.isdigit():
            raise CatalogueError(f"{where}: bytes must be a whole number, got {size!r}")
        if not SHA256_PATTERN.match(sha.lower()):
            raise CatalogueError(f"{where}: sha256 must be 64 hex digits")
        files.append(
            CatalogueFile(collection, track, repository, commit, file_path, int(size), sha.lower())  # type: ignore[arg-type]
        )
    return Catalogue(files=tuple(files), source=path)
