"""Downloading catalogue tracks into the track cache (:func:`fetch`): the only network
access in lmrace.

Downloads are verified (sha256 from the catalogue), atomic (a track appears complete or
not at all) and safe under concurrency (a lock file per track); see :func:`fetch`.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import os
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Literal

from lmrace.core.io import temp_path_for, write_text_atomic
from lmrace.core.maps.catalogue import (
    DEFAULT_BASE_URL,
    Catalogue,
    CatalogueFile,
    load_catalogue,
)
from lmrace.core.maps.discovery import (
    CLOSE_MATCH_CUTOFF,
    CLOSE_MATCHES,
    UnknownTrackError,
    find_track,
)
from lmrace.core.maps.layouts import CACHE_META_DIR, TrackSource, one_line, track_key, yaml_stem
from lmrace.errors import LmraceError

CACHE_LOCKS = "locks"
"""Sub-folder of the cache's meta folder holding the per-track lock files."""
CACHE_SOURCES = "sources"
"""Sub-folder of the cache's meta folder holding the provenance manifests."""
DEFAULT_TIMEOUT = 30.0
"""Seconds without an answer before a download is abandoned."""
DEFAULT_LOCK_TIMEOUT = 600.0
"""Seconds to wait for another process fetching the same track."""
ERRNO_PATTERN = re.compile(r"\[Errno -?\d+\] ([^'\")\]]+)")
"""Finds the OS reason ("Connection refused") inside a requests exception's text."""
HASH_CHUNK = 1 << 20
"""Bytes read at a time when hashing a file."""

FetchEvent = Literal["cached", "downloaded", "installed"]
ProgressCallback = Callable[[CatalogueFile, FetchEvent], None]


class FetchError(LmraceError):
    """A download failed, timed out or did not match its checksum (partial file removed)."""


def sha256_of(path: str | os.PathLike[str]) -> str:
    """Hex sha256 of a file."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(HASH_CHUNK), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _is_timeout(exc: BaseException) -> bool:
    import requests

    seen: set[int] = set()
    stack: list[BaseException | None] = [exc]
    while stack:
        item = stack.pop()
        if item is None or id(item) in seen:
            continue
        seen.add(id(item))
        if isinstance(item, (requests.exceptions.Timeout, TimeoutError)):
            return True
        if type(item).__name__ in ("ReadTimeoutError", "ConnectTimeoutError"):
            return True
        stack.extend(a for a in getattr(item, "args", ()) if isinstance(a, BaseException))
        stack.extend([item.__cause__, item.__context__])
    return False


def _download(url: str, target: Path, timeout: float) -> None:
    """Download ``url`` to ``target`` with pooch's HTTP downloader, mapping failures."""
    import pooch
    import requests

    downloader = pooch.HTTPDownloader(progressbar=False, timeout=timeout)
    try:
        downloader(url, str(target), None)
    except requests.exceptions.HTTPError as exc:
        response = exc.response
        status = f"HTTP {response.status_code} {response.reason}" if response is not None else exc
        raise FetchError(f"download failed: {status} for {url}") from None
    except Exception as exc:
        if _is_timeout(exc):
            raise FetchError(f"download timed out after {timeout:g} s: {url}") from None
        if isinstance(exc, requests.exceptions.RequestException):
            errno = ERRNO_PATTERN.search(str(exc))
            reason = errno.group(1).strip() if errno else type(exc).__name__
            raise FetchError(f"download failed ({reason}): {url}") from None
        if isinstance(exc, OSError):
            raise FetchError(f"cannot write {target} ({exc.strerror or exc})") from None
        raise


def _ensure_cache(cache_dir: Path) -> Path:
    meta = cache_dir / CACHE_META_DIR
    try:
        (meta / CACHE_LOCKS).mkdir(parents=True, exist_ok=True)
        (meta / CACHE_SOURCES).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FetchError(f"cannot create the track cache {cache_dir} ({exc.strerror})") from None
    return meta


def _fetch_one(
    name: str,
    files: Sequence[CatalogueFile],
    cache_dir: Path,
    base_url: str,
    timeout: float,
    lock_timeout: float,
    progress: ProgressCallback | None,
) -> None:
    from filelock import FileLock, Timeout

    meta = _ensure_cache(cache_dir)
    lock = FileLock(str(meta / CACHE_LOCKS / f"{track_key(name)}.lock"), timeout=lock_timeout)
    try:
        lock.acquire()
    except Timeout:
        raise FetchError(
            f"another process has been fetching '{name}' for over {lock_timeout:g} s "
            f"(lock {lock.lock_file})"
        ) from None
    try:
        pending: list[tuple[CatalogueFile, Path, Path]] = []
        try:
            for item in files:
                dest = item.cache_path(cache_dir)
                if dest.is_file() and sha256_of(dest) == item.sha256:
                    if progress:
                        progress(item, "cached")
                    continue
                dest.parent.mkdir(parents=True, exist_ok=True)
                tmp = temp_path_for(dest)
                pending.append((item, dest, tmp))
                url = item.url(base_url)
                _download(url, tmp, timeout)
                got = sha256_of(tmp)
                if got != item.sha256:
                    raise FetchError(
                        f"checksum mismatch for {url}: expected sha256 {item.sha256[:12]}..., "
                        f"got {got[:12]}... (download removed)"
                    )
                if progress:
                    progress(item, "downloaded")
            # The YAML makes a track visible: install it last.
            for item, dest, tmp in sorted(pending, key=lambda p: yaml_stem(p[1].name) is not None):
                os.replace(tmp, dest)
                if progress:
                    progress(item, "installed")
        except OSError as exc:
            raise FetchError(f"cannot write to the track cache ({one_line(exc)})") from None
        finally:
            for _, _, tmp in pending:
                tmp.unlink(missing_ok=True)
        manifest = {
            "track": name,
            "collection": files[0].collection,
            "files": [
                {
                    "file": str(f.cache_path(cache_dir).relative_to(cache_dir)),
                    "url": f.url(base_url),
                    "sha256": f.sha256,
                }
                for f in files
            ],
        }
        write_text_atomic(
            meta / CACHE_SOURCES / f"{track_key(name)}.json", json.dumps(manifest, indent=1)
        )
    finally:
        lock.release()


def fetch(
    names: Sequence[str],
    cache_dir: str | os.PathLike[str],
    base_url: str = DEFAULT_BASE_URL,
    timeout: float = DEFAULT_TIMEOUT,
    *,
    catalogue: Catalogue | None = None,
    lock_timeout: float = DEFAULT_LOCK_TIMEOUT,
    progress: ProgressCallback | None = None,
) -> list[TrackSource]:
    """Download catalogue tracks into the cache; the only network access in lmrace.

    For each file: skip it if the cache already holds it with the right sha256; else
    download it (pooch's HTTP downloader, with ``timeout``) to a hidden temporary name
    beside its destination and verify its sha256. Only when every file of the track is
    verified are they renamed into place (``os.replace``, the YAML last), so a track
    appears complete or not at all. A per-track lock file (``filelock``, in
    ``cache_dir/.lmrace/locks``) serialises processes (and threads) fetching the same
    track; the second one finds the files present and verified. A provenance manifest
    (URLs, sha256) is written to ``cache_dir/.lmrace/sources``.

    Args:
        names: track names (case/space-insensitive); duplicates are fetched once.
        cache_dir: the track cache folder (created if missing).
        base_url: URL pattern with ``{repository}``, ``{commit}`` and ``{path}``.
        timeout: seconds to wait for the server before giving up.
        catalogue: the registry; default the embedded one.
        lock_timeout: seconds to wait for another fetch of the same track.
        progress: called with (file, event) as files are found cached, downloaded and
            installed.

    Returns:
        The :class:`~lmrace.core.maps.layouts.TrackSource` of each track, in the cache.

    Raises:
        UnknownTrackError: a name is not in the catalogue (close matches suggested).
        FetchError: download failure, HTTP error, timeout or checksum mismatch (nothing
            partial is left behind), or an unwritable cache.
    """
    catalogue = catalogue if catalogue is not None else load_catalogue()
    cache = Path(cache_dir).expanduser()
    wanted: list[str] = []
    for name in names:
        known = catalogue.lookup(name)
        if known is None:
            keys = {track_key(n): n for n in catalogue.names()}
            close = difflib.get_close_matches(
                track_key(name), list(keys), n=CLOSE_MATCHES, cutoff=CLOSE_MATCH_CUTOFF
            )
            hint = (
                f"close matches: {', '.join(keys[c] for c in close)}"
                if close
                else ("no close matches")
            )
            raise UnknownTrackError(
                f"track '{name}' is not in the catalogue ({catalogue.source}); {hint}"
            )
        if known not in wanted:
            wanted.append(known)
    sources = []
    for name in wanted:
        _fetch_one(
            name, catalogue.files_for(name), cache, base_url, timeout, lock_timeout, progress
        )
        sources.append(find_track(name, [cache], catalogue))
    return sources
