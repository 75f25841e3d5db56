"""Atomic file writing: a file is either its old complete self or its new complete self.

Every writer here writes to a temporary file in the *same folder* as the target (so the
final :func:`os.replace` is a rename on one file system, atomic on POSIX and Windows),
then renames it over the target. If anything fails, or the process is interrupted by an
exception (including ``KeyboardInterrupt``), the temporary file is removed and the
target is left untouched. Readers therefore never see a half-written file.

Temporary files are named ``.<target name>.<random>.tmp<target suffix>``: hidden, unique
per writer (so concurrent writers of one target never share a temporary file; the last
rename wins), and ending with the target's suffix, so libraries that pick a format from
the file name (matplotlib, PIL) still do. They are created with the permissions an
ordinary ``open(path, "w")`` would give (mode 0o666 minus the umask), not ``mkstemp``'s
0o600.

By default the data is not ``fsync``'d: the rename already guarantees complete-or-absent
files against crashes of the *process*; pass ``fsync=True`` to also survive a power cut.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure

NEW_FILE_MODE = 0o666
"""Permissions requested for new files (the umask is applied by the OS)."""
TEMP_TOKEN_BYTES = 6
"""Random bytes in a temporary file name (12 hex characters)."""
_CREATE_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)


def temp_path_for(target: str | os.PathLike[str]) -> Path:
    """A fresh, unused temporary path beside ``target`` (the file is not created)."""
    target = Path(target)
    token = secrets.token_hex(TEMP_TOKEN_BYTES)
    return target.with_name(f".{target.name}.{token}.tmp{target.suffix}")


def _create_empty(path: Path) -> None:
    """Create ``path`` exclusively, with umask-respecting permissions."""
    os.close(os.open(path, _CREATE_FLAGS, NEW_FILE_MODE))


def _fsync_file(path: Path) -> None:
    with open(path, "rb") as handle:
        os.fsync(handle.fileno())


@contextlib.contextmanager
def atomic_path(
    target: str | os.PathLike[str], *, fsync: bool = False, make_parents: bool = True
) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``target`` atomically.

    The temporary file exists (empty) when the body starts, so a writer may open it in
    any mode or hand the path to a library (``fig.savefig(tmp)``, ``img.save(tmp)``).
    When the body raises, the temporary file is removed and the exception propagates;
    ``target`` is unchanged.

    Args:
        target: the file to (re)place.
        fsync: flush the written data to disk before the rename.
        make_parents: create ``target``'s folder (and its parents) if missing.

    Yields:
        The temporary path, in the same folder as ``target``.

    Example::

        with atomic_path("results/laps.csv") as tmp:
            frame.to_csv(tmp)
    """
    target = Path(target)
    if make_parents:
        target.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path_for(target)
    try:  # created inside the try: an interrupt right after the creation removes it too
        _create_empty(tmp)
        yield tmp
        if fsync:
            _fsync_file(tmp)
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes, *, fsync: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically (see the module docstring); return the path."""
    path = Path(path)
    with atomic_path(path, fsync=fsync) as tmp:
        tmp.write_bytes(data)
    return path


def write_text_atomic(
    path: str | os.PathLike[str],
    text: str,
    *,
    encoding: str = "utf-8",
    newline: str | None = None,
    fsync: bool = False,
) -> Path:
    """Write ``text`` to ``path`` atomically; return the path.

    Args:
        path: the file to write.
        text: its full contents.
        encoding: text encoding.
        newline: passed to :func:`open`; ``None`` translates ``\\n`` to the platform's
            line ending, ``""`` writes it unchanged.
        fsync: flush to disk before the rename.
    """
    path = Path(path)
    with atomic_path(path, fsync=fsync) as tmp:
        with open(tmp, "w", encoding=encoding, newline=newline) as handle:
            handle.write(text)
    return path


def save_figure_atomic(
    fig: Figure, path: str | os.PathLike[str], *, fsync: bool = False, **savefig_kwargs: Any
) -> Path:
    """Save a matplotlib figure to ``path`` atomically; return the path.

    The format comes from ``path``'s suffix (``.png``, ``.pdf``, ``.svg``, ...) unless
    ``format=`` is given. Extra keyword arguments go to ``Figure.savefig`` (``dpi``,
    ``bbox_inches``, ...). Works with a bare ``matplotlib.figure.Figure`` (no pyplot,
    no GUI backend needed).
    """
    path = Path(path)
    savefig_kwargs.setdefault("format", path.suffix.lstrip(".").lower() or None)
    with atomic_path(path, fsync=fsync) as tmp:
        fig.savefig(tmp, **savefig_kwargs)
    return path
