"""Where lmrace keeps files of its own: the user cache folder."""

from __future__ import annotations

from pathlib import Path

APP_NAME = "lmrace"
"""Name of the application folders."""


def user_cache_dir(*parts: str) -> Path:
    """``platformdirs.user_cache_dir("lmrace")`` joined with ``parts`` (not created)."""
    import platformdirs

    return Path(platformdirs.user_cache_dir(APP_NAME)).joinpath(*parts)
