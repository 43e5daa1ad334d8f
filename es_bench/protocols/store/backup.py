"""Durability of a run directory: the write-ahead log check, consistent copies, atomic writes.

* :func:`wal_damage` reads ``store.sqlite-wal`` the way SQLite's recovery does (header, salts,
  cumulative checksums) and says when SQLite would silently drop committed transactions.
* :func:`copy_database` copies an open database with SQLite's online backup API into one
  self-contained file (rollback journal mode, no ``-wal`` beside it), written atomically.
* :func:`write_atomic` writes a file through a temporary file in the same directory and
  ``os.replace``, so a reader (or a crash) never sees half a file.

What SQLite can and cannot detect: a WAL frame carries a checksum chained over every frame
before it, and salts that tie it to its header. On recovery SQLite keeps the frames up to the
last commit of the longest valid prefix and ignores the rest *without a word*: a damaged
header, or a damaged frame, silently rolls back every transaction from there on. A damaged last
transaction cannot be told from one that a crash cut short (both are an invalid tail), so it is
not reported; what is reported is a damaged header in front of frames, and committed frames of
the current WAL generation *after* a damaged one, which no crash produces. Damage inside
``store.sqlite`` itself is found by ``PRAGMA quick_check`` (b-tree structure, not the values).
"""

from __future__ import annotations

import os
import sqlite3
import struct
import time
from pathlib import Path

WAL_SUFFIX = "-wal"
_WAL_MAGIC = (0x377F0682, 0x377F0683)  # little-endian / big-endian checksums
_WAL_VERSION = 3007000
_WAL_HEADER = 32
_FRAME_HEADER = 24
_READ_TRIES = 5


def wal_path(db: Path) -> Path:
    """The write-ahead log beside a database file."""
    return Path(str(db) + WAL_SUFFIX)


def wal_size(db: Path) -> int:
    """Size in bytes of the database's WAL file (0 when there is none)."""
    try:
        return wal_path(db).stat().st_size
    except FileNotFoundError:
        return 0


def wal_damage(db: Path) -> str | None:
    """Say why SQLite would silently drop committed transactions of a database's WAL.

    The file is read whole, then its header again: if a writer restarted the log meanwhile
    (a new header), it is read again, so a live study is not mistaken for damage.

    Args:
        db: The database file (``store.sqlite``).

    Returns:
        A short reason (``"its header is invalid"``, ...), or None when the WAL is absent,
        empty or sound.
    """
    path = wal_path(db)
    data = b""
    for _ in range(_READ_TRIES):
        try:
            data = path.read_bytes()
            with path.open("rb") as f:
                again = f.read(_WAL_HEADER)
        except FileNotFoundError:
            return None
        if again == data[:_WAL_HEADER]:
            break
        time.sleep(0.01)
    return _wal_problem(data)


def _checksum(data: bytes, big_endian: bool, s0: int = 0, s1: int = 0) -> tuple[int, int]:
    """SQLite's WAL checksum of ``data`` (a multiple of 8 bytes), continuing from ``(s0, s1)``."""
    words = struct.unpack(f"{'>' if big_endian else '<'}{len(data) // 4}I", data)
    mask = 0xFFFFFFFF
    for i in range(0, len(words), 2):
        s0 = (s0 + words[i] + s1) & mask
        s1 = (s1 + words[i + 1] + s0) & mask
    return s0, s1


def _wal_problem(data: bytes) -> str | None:
    """The reason a WAL's content would be dropped (see :func:`wal_damage`), or None."""
    if len(data) <= _WAL_HEADER:  # empty, or a header a crash cut short: no frame to lose
        return None
    magic, version, page_size, _, salt1, salt2, ck1, ck2 = struct.unpack(">8I", data[:_WAL_HEADER])
    valid_size = 512 <= page_size <= 65536 and page_size & (page_size - 1) == 0
    if magic not in _WAL_MAGIC or version != _WAL_VERSION or not valid_size:
        return "its header is invalid"
    big_endian = magic == _WAL_MAGIC[1]
    if _checksum(data[:24], big_endian) != (ck1, ck2):
        return "its header checksum is wrong"
    frame = _FRAME_HEADER + page_size
    offset, sums = _WAL_HEADER, (ck1, ck2)
    while offset + frame <= len(data):
        _, _, f_salt1, f_salt2, f_ck1, f_ck2 = struct.unpack(">6I", data[offset : offset + _FRAME_HEADER])
        if (f_salt1, f_salt2) != (salt1, salt2):
            return None  # an older generation of the log: the end of the current one
        body = data[offset : offset + 8] + data[offset + _FRAME_HEADER : offset + frame]
        sums = _checksum(body, big_endian, *sums)
        if sums != (f_ck1, f_ck2):
            break
        offset += frame
    else:
        return None
    return _committed_after(data, offset, frame, (salt1, salt2))


def _committed_after(data: bytes, bad: int, frame: int, salts: tuple[int, int]) -> str | None:
    """A reason if a frame of the current generation after the bad one at ``bad`` commits."""
    index = (bad - _WAL_HEADER) // frame
    for offset in range(bad + frame, len(data) - frame + 1, frame):
        _, commit, salt1, salt2 = struct.unpack(">4I", data[offset : offset + 16])
        if (salt1, salt2) == salts and commit:
            return f"frame {index} is damaged and committed transactions after it would be dropped"
    return None


def copy_database(source: sqlite3.Connection, dest: Path) -> None:
    """Copy an open database into ``dest`` with SQLite's backup API, atomically.

    The copy is consistent (a snapshot, even while writers commit) and self-contained: its
    journal mode is DELETE, so the one file holds everything. It is written next to ``dest``
    under a temporary name, checked with ``PRAGMA quick_check``, then renamed into place.

    Args:
        source: An open connection to the database to copy.
        dest: The file to create.

    Raises:
        sqlite3.DatabaseError: If the copy fails its check.
        OSError: If the file cannot be written.
    """
    tmp = dest.with_name(f".{dest.name}.tmp-{os.getpid()}")
    try:
        target = sqlite3.connect(tmp, isolation_level=None)
        try:
            source.backup(target)
            target.execute("PRAGMA journal_mode = DELETE")
            verdict = target.execute("PRAGMA quick_check").fetchone()[0]
            if verdict != "ok":
                raise sqlite3.DatabaseError(f"the copy fails its check: {verdict}")
        finally:
            target.close()
        fsync_file(tmp)
        os.replace(tmp, dest)
    finally:
        Path(tmp).unlink(missing_ok=True)
        for suffix in ("-journal", WAL_SUFFIX, "-shm"):
            Path(str(tmp) + suffix).unlink(missing_ok=True)
    fsync_dir(dest.parent)


def write_atomic(path: Path, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same directory.

    A reader sees the old file or the new one, never a part; a crash leaves at most a
    ``.NAME.tmp-PID`` file, removed on the next write.

    Args:
        path: The file to write.
        data: Text (written as UTF-8) or bytes.

    Returns:
        ``path``.

    Raises:
        OSError: If the directory cannot be written (read-only, full disk, ...).
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    payload = data.encode("utf-8") if isinstance(data, str) else data
    try:
        with open(tmp, "wb") as f:
            f.write(payload)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def fsync_file(path: Path) -> None:
    """Flush a file's data to disk (by path: opens, fsyncs and closes it).

    Never call it on a live store: closing a descriptor of a database drops this process's
    SQLite locks on it (see ``database._check_file``).
    """
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(path: Path) -> None:
    """Make a rename in ``path`` durable (best effort: not every platform can open a folder)."""
    try:
        fsync_file(path)
    except OSError:
        pass
