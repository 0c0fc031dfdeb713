"""Files read and written at the package's edges: bounded reads, atomic writes, safe names.

* :func:`read_bounded` reads a regular file (gzip streamed and inflated up to a limit), so a
  small gzip bomb or a FIFO named as an input is an error, not a hang or a MemoryError.
* :func:`atomic_write` writes a file whole or not at all: a temporary file made with
  ``O_EXCL`` in the target's folder (never a predictable name a planted link could take),
  renamed over the target; on any error the temporary file is removed and the error names
  the file.
* :func:`file_stem` turns an id into a file name: distinct ids give distinct names (``a/b``
  and ``a_b`` too), and long ids are cut and suffixed with a hash.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import stat
import tempfile
import zlib
from pathlib import Path
from typing import BinaryIO

__all__ = [
    "MAX_INPUT_BYTES",
    "InputFileError",
    "atomic_write",
    "file_stem",
    "read_bounded",
    "require_regular",
]

MAX_INPUT_BYTES = 256 * 1024**2
"""The largest input (bytes, after decompression) read whole: episode and house files. A file
of 100 generated houses inflates to about 5 MB; the bound keeps the peak memory of a gzip bomb
under 1 GiB."""

_CHUNK = 1 << 20


class InputFileError(ValueError):
    """An input file cannot be used: ``"{what} {path}: {problem}"``."""

    def __init__(self, what: str, path: Path, problem: str) -> None:
        super().__init__(f"{what} {path}: {problem}")
        self.path = path
        self.problem = problem


def require_regular(path: Path, what: str = "file") -> None:
    """Raise :class:`InputFileError` unless ``path`` is an existing regular file (a FIFO, a
    device or a folder would block or mislead a reader)."""
    try:
        st = path.stat()
    except OSError as e:
        raise InputFileError(what, path, f"cannot read file: {e.strerror or e}") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputFileError(what, path, "is a folder; give a file")
    if not stat.S_ISREG(st.st_mode):
        raise InputFileError(what, path, "not a regular file (a FIFO or a device); give a file")


def read_bounded(
    path: str | os.PathLike[str], limit: int | None = None, what: str = "file"
) -> bytes | bytearray:
    """The bytes of the regular file ``path``, gzip-inflated when it is gzip (by magic number),
    at most ``limit`` (default :data:`MAX_INPUT_BYTES`) bytes after inflation.

    Raises:
        InputFileError: not a regular file, unreadable, corrupt gzip, or larger than ``limit``.
    """
    p = Path(path)
    limit = MAX_INPUT_BYTES if limit is None else limit
    require_regular(p, what)
    try:
        with open(p, "rb") as f:
            head = f.read(2)
            f.seek(0)
            if head != b"\x1f\x8b":
                data = f.read(limit + 1)
                if len(data) > limit:
                    raise InputFileError(what, p, f"larger than {limit / 1024**2:.0f} MiB; split it")
                return data
            return _inflate(f, p, limit, what)
    except OSError as e:
        raise InputFileError(what, p, f"cannot read file: {e.strerror or e}") from None


def _inflate(f: BinaryIO, p: Path, limit: int, what: str) -> bytearray:
    out = bytearray()
    d = zlib.decompressobj(wbits=31)  # one gzip member; concatenated members follow in turn
    member_open = False
    while chunk := f.read(_CHUNK):
        while chunk:
            try:
                out += d.decompress(chunk, limit + 1 - len(out))
            except zlib.error as e:
                raise InputFileError(what, p, f"not a valid gzip file ({e})") from None
            member_open = True
            if len(out) > limit:
                mib = limit / 1024**2
                raise InputFileError(what, p, f"inflates to more than {mib:.0f} MiB; split it")
            if d.unconsumed_tail:
                chunk = d.unconsumed_tail
            elif d.eof:
                chunk = d.unused_data if d.unused_data.strip(b"\x00") else b""  # zero padding ends it
                d, member_open = zlib.decompressobj(wbits=31), False
            else:
                chunk = b""
    if member_open and not d.eof:
        raise InputFileError(what, p, "not a valid gzip file (truncated)")
    return out  # a bytearray: no second copy


def atomic_write(path: str | os.PathLike[str], data: bytes | str) -> Path:
    """Write ``data`` to ``path`` whole or not at all (see the module docstring); returns the path.

    Raises:
        OSError: naming ``path`` (a full disk, a read-only folder); nothing is left behind.
    """
    p = Path(path)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    try:
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name[:64]}.", suffix=".tmp")
    except OSError as e:
        raise OSError(e.errno, f"cannot write {p}: {e.strerror}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(raw)
            f.flush()
            os.fsync(f.fileno())  # the rename never publishes a file whose bytes are not on disk
        os.replace(tmp, p)
    except BaseException as e:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(e, OSError):
            raise OSError(e.errno, f"cannot write {p}: {e.strerror}") from None
        raise
    return p


_SAFE = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-._")
MAX_STEM = 120
"""Longest file stem made from an id (file systems allow 255 bytes a name)."""


def file_stem(*parts: str) -> str:
    """A file name stem for the id ``parts`` (scene, episode, ...): readable where the id is
    plain (letters, digits, ``-``, ``_``, ``.``), ``+`` between parts, and a hash suffix where
    any character was replaced or the name was cut, so distinct ids never share a name."""
    cleaned = ["".join(c if c in _SAFE else "_" for c in part).strip(".") or "_" for part in parts]
    stem = "+".join(cleaned)
    exact = all(c == part for c, part in zip(cleaned, parts, strict=True))
    if exact and len(stem) <= MAX_STEM:
        return stem
    digest = hashlib.sha256("\x00".join(parts).encode("utf-8", "surrogatepass")).hexdigest()[:12]
    return f"{stem[: MAX_STEM - 13]}-{digest}"
