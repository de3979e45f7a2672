"""Files written atomically and read with bounds: the project's one way to write a file that
another process or a later session reads (a hidden temporary file beside it, fsynced and
renamed, so it is complete or absent) and to read a file a user names (a regular file of
bounded size, checked before anything is read).

Files are created with the permissions the umask gives (``0666 & ~umask``), so collaborators
in the same group read them on a shared file system.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import stat
import tempfile
from pathlib import Path

from testbed.errors import ConfigError, DiskWriteError

TEMP_SUFFIX = ".tmp"
"""Suffix of the hidden temporary file an atomic write renames into place."""


def file_mode() -> int:
    """Mode of every file a run writes: what ``open`` gives under the process's umask now
    (``0666 & ~umask``)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def disk_error(path: str | Path, exc: OSError) -> DiskWriteError:
    """A :class:`DiskWriteError` naming ``path`` and the reason (``No space left on device``
    for a full disk)."""
    reason = exc.strerror or str(exc)
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        reason += " (the disk or quota is full)"
    return DiskWriteError(f"cannot write {str(path)[:300]}: {reason}")


def atomic_write_bytes(path: str | Path, data: bytes, fsync: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically: a hidden temporary file beside it (mode
    :func:`file_mode`), fsync, rename. :class:`DiskWriteError` naming ``path`` if the disk
    refuses (the previous file, if any, is left as it was)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.",
                                   suffix=TEMP_SUFFIX)
    except OSError as exc:
        raise disk_error(path, exc) from None
    try:
        with os.fdopen(fd, "wb") as handle:
            os.fchmod(handle.fileno(), file_mode())
            handle.write(data)
            handle.flush()
            if fsync:
                os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise disk_error(path, exc) from None
        raise
    if fsync:
        _fsync_dir(path.parent)
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """:func:`atomic_write_bytes` of UTF-8 text."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def file_sha256(path: Path) -> str:
    """Hex sha256 of a file, read in 1 MB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def read_bounded(path: str | Path, limit: int, what: str) -> bytes:
    """The bytes of ``path`` if it is a regular file of at most ``limit`` bytes, checked
    before anything is read (opened non-blocking, so a FIFO never blocks; ``/dev/zero`` is
    not a regular file); :class:`ConfigError` naming ``what`` and the path otherwise."""
    shown = str(path) if len(str(path)) <= 200 else str(path)[:197] + "..."
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise ConfigError(f"cannot read {what} {shown}: {reason}") from None
    try:
        _check_file_status(os.fstat(fd), shown, limit, what)
        chunks, size = [], 0
        while size <= limit:
            block = os.read(fd, min(1 << 20, limit + 1 - size))
            if not block:
                break
            chunks.append(block)
            size += len(block)
        if size > limit:
            raise ConfigError(f"{what} {shown}: more than the {limit >> 20} MB a {what} may "
                              "have")
        return b"".join(chunks)
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {shown}: {exc.strerror or exc}") from None
    finally:
        os.close(fd)


def check_input_file(path: str | Path, limit: int, what: str) -> None:
    """:func:`read_bounded`'s checks without reading: ``path`` is a regular file of at most
    ``limit`` bytes (:class:`ConfigError` otherwise)."""
    shown = str(path) if len(str(path)) <= 200 else str(path)[:197] + "..."
    try:
        info = os.stat(path)
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise ConfigError(f"cannot read {what} {shown}: {reason}") from None
    _check_file_status(info, shown, limit, what)


def _check_file_status(info: os.stat_result, shown: str, limit: int, what: str) -> None:
    """The bounds of an input file from its status: a regular file of at most ``limit``
    bytes (:class:`ConfigError` naming ``what`` and ``shown`` otherwise)."""
    if not stat.S_ISREG(info.st_mode):
        kind = next((name for test, name in _KINDS if test(info.st_mode)), "not a file")
        raise ConfigError(f"{what} {shown}: is {kind}, expected a regular file")
    if info.st_size > limit:
        raise ConfigError(f"{what} {shown}: {info.st_size} bytes, more than the "
                          f"{limit >> 20} MB a {what} may have")
