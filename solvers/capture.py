"""Output a solver's library prints: :class:`CapturedOutput` captures the process's stdout
(and stderr) at the file-descriptor level; :func:`captured_summary` cuts the text for an
answer's ``info["stdout"]``.

Re-exported by :mod:`solvers.base` (``captures_stdout = True`` on a solver class uses it).
"""

from __future__ import annotations

import ctypes
import io
import os
import sys
import tempfile
from typing import Any

try:  # C stdio of this process, to flush what a library printed before an fd is restored
    _LIBC: ctypes.CDLL | None = ctypes.CDLL(None)
except OSError:  # pragma: no cover - no C library to flush (not on Linux or macOS)
    _LIBC = None


class CapturedOutput:
    """Capture what is written to the process's stdout (and stderr with ``stderr=True``) while
    the block runs, by C and C++ libraries as well as by Python code: file descriptor 1 (and 2)
    is redirected to a temporary file (``os.dup2``), C stdio is flushed before it is restored,
    and ``sys.stdout`` (``sys.stderr``) writes into a buffer meanwhile. The text is in ``.text``
    after the block.

    The redirect is process-wide: output of other threads during the block is captured too.
    One instance can be entered many times (not concurrently); each use costs a few µs of
    system calls.
    """

    def __init__(self, stderr: bool = False) -> None:
        self._fds = (1, 2) if stderr else (1,)
        self._file = tempfile.TemporaryFile()
        self._saved: list[int] = []
        self._streams: list[Any] = []
        self._buffer = io.StringIO()
        self.text = ""

    def __enter__(self) -> CapturedOutput:
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:
                stream.flush()
        if _LIBC is not None:
            _LIBC.fflush(None)
        self._file.seek(0)
        self._file.truncate()
        self._buffer.seek(0)
        self._buffer.truncate()
        self._saved = [os.dup(fd) for fd in self._fds]
        for fd in self._fds:
            os.dup2(self._file.fileno(), fd)
        self._streams = [sys.stdout, sys.stderr]
        sys.stdout = self._buffer
        if 2 in self._fds:
            sys.stderr = self._buffer
        return self

    def __exit__(self, *exc: object) -> None:
        sys.stdout, sys.stderr = self._streams
        self._streams = []
        if _LIBC is not None:
            _LIBC.fflush(None)
        for fd, saved in zip(self._fds, self._saved):
            os.dup2(saved, fd)
            os.close(saved)
        self._saved = []
        size = self._file.tell()
        self._file.seek(0)
        self.text = self._file.read(size).decode(errors="replace") + self._buffer.getvalue()


def captured_summary(text: str, limit: int = 600) -> str:
    """The captured text, cut to ``limit`` characters with the count of lines left out."""
    if len(text) <= limit:
        return text
    lines = text.count("\n")
    return f"{text[:limit]}... [{len(text)} characters, {lines} lines in all]"
