"""Atomic file output: a failed or interrupted write leaves the earlier file as it was.

Every file smcjax writes (traces, GAINS.json, REFINED.json, reports, figures, checkpoints,
the tank bridge's run summary) goes through :func:`atomic_write`: the bytes go to a temporary
file in the target's own folder (so the final rename never crosses a file system), are
flushed and fsynced, and only then replace the target with ``os.replace``, which is atomic on
POSIX and Windows. A full disk, a kill or an exception during the write leaves either the
earlier file, byte for byte, or the complete new one; never a cut one. The temporary file is
removed on any failure (a SIGKILL leaves it behind as a dot-file beside the target, the only
thing that cannot be cleaned up).

Imports nothing but the standard library and :mod:`smcjax._spec.errors`: the NumPy-only bridge
uses it too.
"""

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from .errors import ConfigError

_UMASK = None


def _new_file_mode() -> int:
    """The permission bits ``open(path, "w")`` would give a new file (0o666 less umask)."""
    global _UMASK
    if _UMASK is None:
        # os.umask can only be read by setting it; do it once, before any threads write.
        _UMASK = os.umask(0o022)
        os.umask(_UMASK)
    return 0o666 & ~_UMASK


def _fsync_folder(folder: Path) -> None:
    """Make the rename itself durable (POSIX); a no-op where folders cannot be opened."""
    with contextlib.suppress(OSError, AttributeError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_write(
    path: str | os.PathLike, mode: str = "w", *, encoding: str = "utf-8", newline=None
) -> Iterator[IO]:
    """Open a temporary file beside ``path``; on success it replaces ``path`` atomically.

    Parameters
    ----------
    path : path-like
        The file to write. Its folder is created if missing.
    mode : {"w", "wb"}
        Text or binary.
    encoding, newline
        As for :func:`open` (text mode only).

    Yields
    ------
    file object
        Write to it; leaving the ``with`` block normally commits the file.

    Raises
    ------
    ConfigError
        If the file cannot be written (full disk, unwritable folder, ...): one line naming
        the file and the reason. The earlier file, if any, is left as it was, and the
        temporary file is removed. Any other exception raised inside the block also leaves
        the earlier file intact and propagates unchanged.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write mode must be 'w' or 'wb', got {mode!r}")
    target = Path(path)
    text = {} if mode == "wb" else {"encoding": encoding, "newline": newline}
    tmp_name = None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(
            # The name is cut so that a target name near the 255-byte limit still fits.
            dir=target.parent,
            prefix=f".{target.name[:100]}.",
            suffix=".tmp",
        )
        with os.fdopen(fd, mode, **text) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        try:
            mode_bits = target.stat().st_mode & 0o7777
        except OSError:
            mode_bits = _new_file_mode()
        os.chmod(tmp_name, mode_bits)
        os.replace(tmp_name, target)
        tmp_name = None
        _fsync_folder(target.parent)
    except OSError as err:
        reason = err.strerror or str(err)
        raise ConfigError(
            f"cannot write {str(target)!r}: {reason}; the earlier file (if any) is kept"
        ) from None
    finally:
        if tmp_name is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp_name)


def write_text(path: str | os.PathLike, text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (:func:`atomic_write`); return the path."""
    with atomic_write(path, "w", encoding=encoding) as handle:
        handle.write(text)
    return Path(path)


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_write`); return the path."""
    with atomic_write(path, "wb") as handle:
        handle.write(data)
    return Path(path)
