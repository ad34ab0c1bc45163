"""Files in and out: atomic writes through symlinks, streams to devices, checked inputs.

Every file smcjax writes (traces, GAINS.json, REFINED.json, reports, figures, checkpoints,
the tank bridge's run summary) goes through :func:`atomic_write`. What it does depends on
what the path names:

* a regular file, or nothing yet: the bytes go to a temporary file in the folder of the
  target, symlinks followed (so the final rename never crosses a file system and a symlink
  is written through, never replaced), are flushed and fsynced, and only then replace the
  target with ``os.replace``, which is atomic on POSIX and Windows. A full disk, a kill or an
  exception during the write leaves either the earlier file, byte for byte, or the complete
  new one; never a cut one. The temporary file is removed on any failure (a SIGKILL leaves
  it behind as a dot-file beside the target, the only thing that cannot be cleaned up).
* a character device (``/dev/null``, a terminal) or a FIFO: the bytes are streamed to it as
  they come, the way ``open(path, "w")`` writes; the device node itself is never replaced.
* ``-``: the bytes go to standard output.

Anything else (a folder, a block device, a socket) is refused. A write error (a full device,
a read-only file system, a closed pipe) is one :class:`ConfigError` line.

Inputs are read by :func:`read_input`: a FIFO, a terminal or another device named as a
scenario, gains file, log or checkpoint would block the read forever or never end, so
anything but a regular file is refused before it is opened for reading
(:func:`check_input`). :func:`same_file` tells whether two paths name one file (symlinks,
hard links, ``./x`` against ``../dir/x``), for the command line's refusal of an output that
would replace an input.

Imports nothing but the standard library and :mod:`smcjax._spec.errors`: the NumPy-only bridge
uses it too.
"""

import contextlib
import errno
import os
import stat
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from .errors import ConfigError

#: The output path that means standard output.
STDOUT = "-"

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


def is_stdout(path) -> bool:
    """Whether the output ``path`` means standard output (``-``, as given, not ``./-``)."""
    return isinstance(path, str | os.PathLike) and os.fspath(path) == STDOUT


def resolve(path: str | os.PathLike) -> Path:
    """``path`` with every symlink followed: the file a write through it reaches.

    A dangling symlink resolves to the file it names (which the write creates).

    Raises
    ------
    OSError
        ``ELOOP`` for a symlink loop (:func:`os.path.realpath` stops at one).
    """
    resolved = os.path.realpath(path)
    if os.path.islink(resolved):
        raise OSError(errno.ELOOP, os.strerror(errno.ELOOP), os.fspath(path))
    return Path(resolved)


def file_kind(mode: int) -> str:
    """``"file"``, ``"folder"``, ``"character device"``, ``"FIFO"``, ... of a ``st_mode``."""
    kinds = (
        (stat.S_ISREG, "file"),
        (stat.S_ISDIR, "folder"),
        (stat.S_ISCHR, "character device"),
        (stat.S_ISFIFO, "FIFO"),
        (stat.S_ISBLK, "block device"),
        (stat.S_ISSOCK, "socket"),
    )
    return next((name for test, name in kinds if test(mode)), "special file")


#: What an output streams to instead of replacing: a write never replaces a device node.
STREAMED_KINDS = ("character device", "FIFO")


def output_kind(path: str | os.PathLike) -> str:
    """What writing ``path`` would reach: ``"stdout"``, ``"missing"`` (a file to create), or
    the :func:`file_kind` of the existing target, symlinks followed (``/dev/stdout`` on a pipe
    is a ``"FIFO"``).

    Raises
    ------
    OSError
        If the path cannot be looked at (a symlink loop, a name too long, ...).
    """
    if is_stdout(path):
        return "stdout"
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return "missing"
    return file_kind(mode)


def _write_error(target, err: OSError, kept: bool) -> ConfigError:
    reason = err.strerror or str(err)
    tail = "; the earlier file (if any) is kept" if kept else ""
    return ConfigError(f"cannot write {str(target)!r}: {reason}{tail}")


@contextlib.contextmanager
def _stream(target, mode: str, text: dict) -> Iterator[IO]:
    """Write straight to standard output (``target`` ``-``) or to a device or FIFO."""
    if target == STDOUT:
        if mode == "w":  # through sys.stdout itself, in order with what is printed there
            yield sys.stdout
            sys.stdout.flush()
            return
        buffer = getattr(sys.stdout, "buffer", None)
        if buffer is None:  # a text-only stream put in place of sys.stdout
            raise OSError(errno.EINVAL, "standard output takes no bytes here")
        sys.stdout.flush()
        yield buffer
        buffer.flush()
        return
    with open(target, mode, **text) as handle:
        yield handle
        handle.flush()


@contextlib.contextmanager
def atomic_write(
    path: str | os.PathLike, mode: str = "w", *, encoding: str = "utf-8", newline=None
) -> Iterator[IO]:
    """Open ``path`` for writing the way the module docstring describes.

    A regular file (or a new one) is written to a temporary file beside the file that
    ``path`` resolves to; on success it replaces that file atomically, keeping its permission
    bits (and, where allowed, its owner). A character device or a FIFO is streamed to; ``-``
    is standard output.

    Parameters
    ----------
    path : path-like
        The file to write. Its folder (symlinks followed) is created if missing.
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
        If the file cannot be written (full disk or device, read-only file system, no
        permission, a folder or a socket in its place, a closed pipe, ...): one line naming
        the file and the reason. A regular file is then left as it was and the temporary file
        is removed. Any other exception raised inside the block also leaves a regular file
        intact and propagates unchanged; what was streamed to a device stays streamed.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write mode must be 'w' or 'wb', got {mode!r}")
    text = {} if mode == "wb" else {"encoding": encoding, "newline": newline}
    shown = os.fspath(path)
    try:
        kind = output_kind(path)
    except OSError as err:
        raise _write_error(shown, err, kept=False) from None
    if kind == "stdout" or kind in STREAMED_KINDS:
        try:
            # Opened by the name given: the kernel follows every link, /proc's included.
            with _stream(STDOUT if kind == "stdout" else path, mode, text) as handle:
                yield handle
        except OSError as err:
            raise _write_error(shown, err, kept=False) from None
        return
    if kind not in ("file", "missing"):
        raise ConfigError(
            f"cannot write {shown!r}: it is a {kind}; give a file, a character device, a FIFO "
            f"or {STDOUT} (standard output)"
        )
    tmp_name = None
    try:
        target = resolve(path)
        if kind == "file":  # a file open(path, "w") could not write is not replaced either
            os.close(os.open(target, os.O_WRONLY))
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
            earlier = target.stat()
        except FileNotFoundError:
            os.chmod(tmp_name, _new_file_mode())
        else:
            with contextlib.suppress(OSError, AttributeError):  # only root may give files away
                os.chown(tmp_name, earlier.st_uid, earlier.st_gid)
            os.chmod(tmp_name, earlier.st_mode & 0o7777)
        os.replace(tmp_name, target)
        tmp_name = None
        _fsync_folder(target.parent)
    except OSError as err:
        raise _write_error(shown, err, kept=True) from None
    finally:
        if tmp_name is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp_name)


def write_text(path: str | os.PathLike, text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` with :func:`atomic_write`; return the path."""
    with atomic_write(path, "w", encoding=encoding) as handle:
        handle.write(text)
    return Path(path)


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` with :func:`atomic_write`; return the path."""
    with atomic_write(path, "wb") as handle:
        handle.write(data)
    return Path(path)


class _LogStream:
    """A log's text stream whose write errors are one :class:`ConfigError` line."""

    def __init__(self, handle: IO[str], failure) -> None:
        self._handle = handle
        self._failure = failure

    def write(self, text: str) -> int:
        try:
            return self._handle.write(text)
        except OSError as err:
            raise self._failure(err) from None

    def flush(self) -> None:
        try:
            self._handle.flush()
        except OSError as err:
            raise self._failure(err) from None


@contextlib.contextmanager
def open_log(path: str | os.PathLike) -> Iterator[IO[str]]:
    """Open a log that is written line by line while a long run goes on (``tank run``).

    Unlike :func:`atomic_write`, every line is in the file as soon as it is written, so that
    a crash or a kill keeps the steps already run and the log can be followed while it grows.
    A regular file (through symlinks) is truncated and written in place; a character device
    or a FIFO is streamed to; ``-`` is standard output.

    Raises
    ------
    ConfigError
        The log cannot be opened, or a write to it fails (a full disk, a closed pipe, ...),
        at the start or during the run: one line. Other exceptions of the block propagate
        unchanged.
    """
    shown = os.fspath(path)

    def failure(err: OSError) -> ConfigError:
        return ConfigError(f"cannot write the log {shown!r}: {err.strerror or err}")

    try:
        kind = output_kind(path)
        if kind not in ("stdout", "file", "missing", *STREAMED_KINDS):
            raise ConfigError(
                f"cannot write the log {shown!r}: it is a {kind}; give a file, a character "
                f"device, a FIFO or {STDOUT} (standard output)"
            )
        if kind == "stdout":
            handle = sys.stdout
        else:
            if kind == "missing":
                resolve(path).parent.mkdir(parents=True, exist_ok=True)
            handle = open(path, "w", encoding="utf-8", newline="\n")  # noqa: SIM115
    except OSError as err:
        raise failure(err) from None
    # Standard output is flushed, never closed.
    finish = handle.flush if handle is sys.stdout else handle.close
    try:
        yield _LogStream(handle, failure)
    except BaseException:
        with contextlib.suppress(OSError):
            finish()
        raise
    try:
        finish()
    except OSError as err:
        raise failure(err) from None


def check_input(path: str | os.PathLike, what: str) -> None:
    """Refuse the input ``path`` unless it is a regular file (symlinks followed) or missing.

    Looks at the path without opening it: a FIFO's ``open`` would block until a writer came,
    and a terminal or another device would never end. A missing file passes, for the reader
    to report in its own words.

    Raises
    ------
    ConfigError
        ``path`` is a folder, a FIFO, a device or a socket: one line naming ``what``.
    OSError
        The path cannot be looked at (a symlink loop, a name too long, ...).
    """
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return
    _refuse_unless_regular(mode, path, what)


def _refuse_unless_regular(mode: int, path, what: str) -> None:
    kind = file_kind(mode)
    if kind != "file":
        raise ConfigError(
            f"cannot read {what} {str(path)!r}: it is a {kind}, not a regular file"
            + ("" if kind == "folder" else " (reading it could block or never end)")
        )


def read_input(path: str | os.PathLike, what: str) -> bytes:
    """The bytes of the input file ``path``, which must be a regular file (symlinks followed).

    :func:`check_input` looks at the path before it is opened, so that a FIFO or a device is
    refused at once; it is then opened without blocking and looked at again, so that a file
    swapped for a FIFO in between is refused too.

    Raises
    ------
    ConfigError
        ``path`` is a folder, a FIFO, a device or a socket: one line naming ``what``.
    OSError
        The file is missing or cannot be read (the caller words the line).
    """
    check_input(path, what)
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    with os.fdopen(fd, "rb") as handle:
        _refuse_unless_regular(os.fstat(fd).st_mode, path, what)
        return handle.read()


def same_file(first, second) -> bool:
    """Whether two paths name one file: the same device and inode once symlinks are followed
    (hard links, ``./x`` against ``../dir/x``), or for files yet to be made the same resolved
    name. ``-`` (standard output) is the same only as ``-``."""
    if is_stdout(first) or is_stdout(second):
        return is_stdout(first) and is_stdout(second)
    try:
        return os.path.samefile(first, second)
    except (OSError, ValueError):  # one is missing (or unnamable): compare the names
        pass
    try:
        return resolve(first) == resolve(second)
    except (OSError, ValueError):
        return False
