"""Atomic file writes: a result is either complete on disk or not there at all."""

from __future__ import annotations

import os
import stat as _stat
import sys
import tempfile
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["atomic_write_text", "atomic_write_bytes", "read_text_file", "parse_toml", "MAX_FILE_BYTES"]

MAX_FILE_BYTES = 1 << 20
"""Largest scenario or robot file read (1 MiB)."""


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)      # mkstemp makes 0600; give the usual file mode
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def read_text_file(path: str | Path, what: str, *, max_bytes: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text (a byte-order mark allowed) of a regular file of at most ``max_bytes``
    (:data:`MAX_FILE_BYTES` by default).

    Raises
    ------
    ValueError
        Naming ``what`` and the file: missing, a directory or another non-regular file (a
        FIFO, a device), too large, unreadable, or not UTF-8 text.
    """
    path = Path(path)
    try:
        st = path.stat()
    except ValueError:   # a NUL byte in the name
        raise ValueError(f"{what}: invalid file name {str(path)[:80]!r} (it holds a NUL byte)") from None
    except OSError as exc:
        raise ValueError(f"{what}: file not found: {path}" if isinstance(exc, FileNotFoundError)
                         else f"{what}: cannot read {path}: {exc.strerror or exc}") from None
    if _stat.S_ISDIR(st.st_mode):
        raise ValueError(f"{what}: expected a file, got a directory: {path}")
    if not _stat.S_ISREG(st.st_mode):
        raise ValueError(f"{what}: expected a regular file, got a special file (FIFO or device): {path}")
    if st.st_size > max_bytes:
        raise ValueError(f"{what}: file {path} has {st.st_size:,} bytes, at most {max_bytes:,}")
    try:
        with open(path, "rb") as fh:
            raw = fh.read(max_bytes + 1)
    except OSError as exc:
        raise ValueError(f"{what}: cannot read {path}: {exc.strerror or exc}") from None
    if len(raw) > max_bytes:
        raise ValueError(f"{what}: file {path} has more than {max_bytes:,} bytes")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{what}: file {path} is not UTF-8 text (byte {exc.start})") from None
    if "\x00" in text:
        raise ValueError(f"{what}: file {path} is not a text file (it holds NUL bytes)")
    return text


def parse_toml(text: str, what: str) -> dict:
    """TOML text parsed, with every failure a one-line ValueError naming ``what``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{what}: invalid TOML: {str(exc).splitlines()[0]}") from None
    except RecursionError:
        raise ValueError(f"{what}: invalid TOML: nested too deeply") from None
