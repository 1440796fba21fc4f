"""The persistent result store: named numpy-array bundles in an embedded SQLite file.

Values are dictionaries of numpy arrays stored as one bundle (a JSON header and the raw bytes;
``.npz`` archives of earlier versions are still read, no pickles) with a sha256 checksum. The
database lives at ``platformdirs.user_cache_dir("reorient-tamp")/cache.sqlite``, or in the
directory named by the ``REORIENT_CACHE_DIR`` environment variable, or wherever the caller
says. A database that is not one (garbage bytes), a row whose checksum fails or a
schema-version mismatch is reported with a one-line :class:`CacheWarning` and the cache is
rebuilt; the cache never makes planning fail. A cache that cannot be written (a read-only
folder or database file) is read but neither rebuilt nor deleted; writing is skipped with one
warning. Several processes may share one database (WAL journal, lock timeouts).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import sqlite3
import threading
import time
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import platformdirs

from midlevel.cache.versions import SCHEMA_VERSION

__all__ = ["ENV_VAR", "CacheWarning", "ResultCache", "cache_writable", "default_cache_path"]

#: Environment variable naming the cache directory.
ENV_VAR = "REORIENT_CACHE_DIR"
_FILENAME = "cache.sqlite"
_APP = "reorient-tamp"


class CacheWarning(UserWarning):
    """The cache had to be rebuilt or bypassed (planning went on without it)."""


def _warn(message: str) -> None:
    warnings.warn(" ".join(message.split()), CacheWarning, stacklevel=3)


def cache_writable(path: Path) -> bool:
    """Whether the database file ``path`` can be written by this process: the file (if it
    exists) and its folder (the WAL journal lives next to it), or else the nearest existing
    folder above it, allow writing."""
    path = Path(path)
    if path.exists():
        return os.access(path, os.W_OK) and os.access(path.parent, os.W_OK | os.X_OK)
    for folder in path.parents:
        if folder.exists():
            return folder.is_dir() and os.access(folder, os.W_OK | os.X_OK)
    return False


def default_cache_path(cache_dir: str | os.PathLike | None = None) -> Path:
    """The database file: ``cache_dir/cache.sqlite`` if given, else ``$REORIENT_CACHE_DIR/
    cache.sqlite``, else ``platformdirs.user_cache_dir("reorient-tamp")/cache.sqlite``."""
    if cache_dir is not None:
        return Path(cache_dir).expanduser() / _FILENAME
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env).expanduser() / _FILENAME

    return Path(platformdirs.user_cache_dir(_APP)) / _FILENAME


#: First bytes of a stored bundle: the magic, then the header's length (4 bytes, little
#: endian), the header (JSON: name, dtype, shape per array) and the arrays' bytes, in order.
_MAGIC = b"RTCB1\n"


def _pack(arrays: Mapping[str, np.ndarray]) -> bytes:
    """One stored bundle of ``arrays`` (any dtype but objects): a JSON header and the raw,
    C-ordered bytes; reading it back is one slice per array (an ``.npz`` archive costs a zip
    member per array, which dominates bundles of a hundred small arrays)."""
    items = [(str(k), np.asarray(v)) for k, v in arrays.items()]
    for name, a in items:
        if a.dtype.hasobject:
            raise TypeError(f"cannot store array {name!r} of dtype object")
    header = json.dumps([[n, a.dtype.str, list(a.shape)] for n, a in items]).encode()
    return b"".join(
        [
            _MAGIC,
            len(header).to_bytes(4, "little"),
            header,
            *(a.tobytes(order="C") for _, a in items),
        ]
    )


def _unpack(payload: bytes) -> dict[str, np.ndarray]:
    """The arrays of a bundle of :func:`_pack` (writable copies), or of an ``.npz`` archive
    (the format of earlier versions)."""
    if not payload.startswith(_MAGIC):
        with np.load(io.BytesIO(payload), allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    at = len(_MAGIC) + 4
    end = at + int.from_bytes(payload[len(_MAGIC) : at], "little")
    out = {}
    for name, dtype, shape in json.loads(payload[at:end]):
        dt = np.dtype(dtype)
        count = int(np.prod(shape, dtype=np.int64))
        a = np.frombuffer(payload, dtype=dt, count=count, offset=end).reshape(shape).copy()
        out[name] = a
        end += count * dt.itemsize
    if end != len(payload):
        raise ValueError(f"bundle of {len(payload)} bytes holds {end}")
    return out


class ResultCache:
    """Named numpy-array bundles in an SQLite file, keyed by
    :func:`~midlevel.cache.keys.make_key` strings (a :class:`~midlevel.cache.store.Store`).

    Args:
        path: a directory (the database is ``cache.sqlite`` inside it) or a file path ending
            in ``.sqlite`` / ``.db``; ``None`` uses :func:`default_cache_path`.
        timeout: seconds to wait for another process's lock.
        writable: ``writable(database_path) -> bool`` says whether the cache may be written
            (``None``: :func:`cache_writable`). A cache that may not be written is opened
            read-only (``mode=ro``): it is read, never rebuilt or deleted, and :meth:`put`
            skips writing with one :class:`CacheWarning` per instance.

    >>> cache = ResultCache("/tmp/reorient-cache")
    >>> cache.put("k", {"x": np.arange(3)})
    >>> cache.get("k")["x"]
    array([0, 1, 2])
    """

    def __init__(
        self,
        path: str | os.PathLike | None = None,
        timeout: float = 30.0,
        writable: Callable[[Path], bool] | None = None,
    ) -> None:
        if path is None:
            self.path = default_cache_path()
        else:
            p = Path(path).expanduser()
            self.path = p if p.suffix in (".sqlite", ".db") else p / _FILENAME
        self.timeout = float(timeout)
        self._writable = writable
        self._warned_read_only = False
        self._unusable = False  # a read-only database found stale or unreadable (warned once)
        self._local = threading.local()  # this thread's open connection (see _open)

    def close(self) -> None:
        """Close the connection this thread holds open (a later call opens a new one)."""
        self._drop()

    def __del__(self) -> None:
        local = self.__dict__.get("_local")
        if local is not None and getattr(local, "entry", None) is not None:
            self._drop()

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        del state["_local"]  # connections stay with the process and thread that opened them
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._local = threading.local()

    @property
    def read_only(self) -> bool:
        """Whether the cache cannot be written now (read-only folder or database file)."""
        writable = cache_writable if self._writable is None else self._writable
        return not writable(self.path)

    # --- connection and schema -------------------------------------------------------------
    def _connect(self) -> sqlite3.Connection:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        con = sqlite3.connect(self.path, timeout=self.timeout, isolation_level=None)
        try:
            con.execute("PRAGMA journal_mode=WAL")
            con.execute(f"PRAGMA busy_timeout={int(self.timeout * 1000)}")
            con.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
            row = con.execute("SELECT value FROM meta WHERE key = 'schema'").fetchone()
            if row is not None and row[0] != str(SCHEMA_VERSION):
                _warn(
                    f"result cache {self.path}: schema version {row[0]} != {SCHEMA_VERSION}, "
                    "rebuilding it"
                )
                con.execute("DROP TABLE IF EXISTS results")
            con.execute(
                "CREATE TABLE IF NOT EXISTS results (key TEXT PRIMARY KEY, kind TEXT, "
                "payload BLOB NOT NULL, checksum TEXT NOT NULL, created REAL)"
            )
            if row is None or row[0] != str(SCHEMA_VERSION):
                con.execute(
                    "INSERT OR REPLACE INTO meta (key, value) VALUES ('schema', ?)",
                    (str(SCHEMA_VERSION),),
                )
        except BaseException:
            con.close()
            raise
        return con

    def _connect_read_only(self) -> sqlite3.Connection | None:
        """A read-only connection, or ``None`` (after one warning per instance for anything
        but a missing file) when there is nothing usable to read; never changes the files."""
        if self._unusable or not self.path.is_file():
            return None
        uri = self.path.resolve().as_uri()
        # a WAL database whose -shm file is gone cannot be opened plainly read-only in a
        # folder that is not writable; "immutable" reads it without the shared memory file
        error: sqlite3.Error | None = None
        for query in ("mode=ro", "mode=ro&immutable=1"):
            con = sqlite3.connect(f"{uri}?{query}", uri=True, timeout=self.timeout)
            try:
                row = con.execute("SELECT value FROM meta WHERE key = 'schema'").fetchone()
                has_results = con.execute(
                    "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'results'"
                ).fetchone()
            except sqlite3.Error as exc:
                con.close()
                error = exc
                continue
            if row is None or row[0] != str(SCHEMA_VERSION) or has_results is None:
                con.close()
                found = "no schema" if row is None else f"schema version {row[0]}"
                self._unusable = True
                _warn(
                    f"result cache {self.path} is read-only and holds {found} (expected "
                    f"{SCHEMA_VERSION}); not used"
                )
                return None
            return con
        self._unusable = True
        _warn(f"result cache {self.path} is read-only and unreadable ({error}); not used")
        return None

    def _remove_files(self) -> None:
        for suffix in ("", "-wal", "-shm", "-journal"):
            try:
                Path(str(self.path) + suffix).unlink()
            except FileNotFoundError:
                pass

    def _file_identity(self) -> tuple[int, int] | None:
        try:
            st = os.stat(self.path)
        except OSError:
            return None
        return st.st_dev, st.st_ino

    def _open(self) -> tuple[sqlite3.Connection, bool] | None:
        """A connection and whether it may write, rebuilding a corrupt writable database once;
        ``None`` (after a warning) when the cache cannot be used at all.

        The connection stays open for the next call from the same process and thread while the
        database file is the same one (not deleted or replaced) and may still be written as
        before; :meth:`_drop` closes it."""
        read_only = self.read_only
        entry = getattr(self._local, "entry", None)
        if entry is not None:
            pid, con, can_write, identity = entry
            if (
                pid == os.getpid()
                and can_write == (not read_only)
                and identity is not None
                and identity == self._file_identity()
            ):
                return con, can_write
            self._drop()
        opened = self._open_new(read_only)
        if opened is not None:
            self._local.entry = (os.getpid(), *opened, self._file_identity())
        return opened

    def _drop(self) -> None:
        """Close this thread's open connection (a forked child only forgets its parent's)."""
        entry = getattr(self._local, "entry", None)
        self._local.entry = None
        if entry is not None and entry[0] == os.getpid():
            try:
                entry[1].close()
            except sqlite3.Error:
                pass

    def _open_new(self, read_only: bool) -> tuple[sqlite3.Connection, bool] | None:
        if read_only:
            con = self._connect_read_only()
            return None if con is None else (con, False)
        try:
            return self._connect(), True
        except sqlite3.DatabaseError as exc:
            if isinstance(exc, sqlite3.OperationalError) and "locked" in str(exc):
                _warn(f"result cache {self.path} is locked ({exc}); running without it")
                return None
            if "readonly" in str(exc) or "read-only" in str(exc):  # e.g. a read-only mount
                con = self._connect_read_only()
                return None if con is None else (con, False)
            _warn(f"result cache {self.path} is corrupt ({exc}); rebuilding it")
        except OSError as exc:
            _warn(f"result cache {self.path} unusable ({exc}); running without it")
            return None
        try:
            self._remove_files()
            return self._connect(), True
        except (sqlite3.Error, OSError) as exc:
            _warn(f"result cache {self.path} could not be rebuilt ({exc}); running without it")
            return None

    def _warn_read_only(self) -> None:
        """One warning per instance that results are not written (read-only, or the folder
        cannot be created because a regular file stands in its way)."""
        if self._warned_read_only:
            return
        self._warned_read_only = True
        blocker = next((p for p in self.path.parents if p.exists()), None)
        if blocker is not None and not blocker.is_dir():
            _warn(
                f"result cache {self.path} cannot be created ({blocker} is a file, not a "
                "folder); results are not cached"
            )
        else:
            _warn(
                f"result cache {self.path} is read-only; it is read but new results are not written"
            )

    # --- API -------------------------------------------------------------------------------
    def get(self, key: str, kind: str = "") -> dict[str, np.ndarray] | None:
        """The arrays stored under ``key``, or ``None`` (miss, or a bad row, which is deleted
        after a warning unless the cache is read-only). ``kind`` names the kind of result, as
        for :meth:`put` (a key of :func:`~midlevel.cache.keys.make_key` holds it already, so it
        is not looked up)."""
        opened = self._open()
        if opened is None:
            return None
        con, can_write = opened
        try:
            row = con.execute(
                "SELECT payload, checksum FROM results WHERE key = ?", (key,)
            ).fetchone()
            if row is None:
                return None
            payload, checksum = bytes(row[0]), row[1]
            if hashlib.sha256(payload).hexdigest() != checksum:
                _warn(
                    f"result cache {self.path}: entry {key[:12]} fails its checksum; "
                    + ("dropped" if can_write else "ignored")
                )
                if can_write:
                    con.execute("DELETE FROM results WHERE key = ?", (key,))
                return None
            try:
                return _unpack(payload)
            except Exception as exc:  # a payload that is not a bundle
                _warn(
                    f"result cache {self.path}: entry {key[:12]} unreadable ({exc}); "
                    + ("dropped" if can_write else "ignored")
                )
                if can_write:
                    con.execute("DELETE FROM results WHERE key = ?", (key,))
                return None
        except sqlite3.DatabaseError as exc:
            self._drop()
            if not can_write:
                _warn(f"result cache {self.path}: read failed ({exc}); not used (read-only)")
                return None
            _warn(f"result cache {self.path}: read failed ({exc}); rebuilding it")
            self._rebuild()
            return None

    def put(self, key: str, arrays: Mapping[str, np.ndarray], kind: str = "") -> None:
        """Store ``arrays`` under ``key`` (replacing any previous value); failures only warn,
        and a read-only cache is left as it is (one warning)."""
        if self.read_only:
            self._warn_read_only()
            return
        payload = _pack(arrays)
        checksum = hashlib.sha256(payload).hexdigest()
        opened = self._open()
        if opened is None:
            return
        con, can_write = opened
        try:
            if not can_write:
                self._warn_read_only()
                return
            con.execute(
                "INSERT OR REPLACE INTO results (key, kind, payload, checksum, created) "
                "VALUES (?, ?, ?, ?, ?)",
                (key, kind, sqlite3.Binary(payload), checksum, time.time()),
            )
        except sqlite3.DatabaseError as exc:
            self._drop()
            if "readonly" in str(exc) or "read-only" in str(exc):
                self._warn_read_only()
            else:
                _warn(f"result cache {self.path}: write failed ({exc}); result not cached")

    def clear(self) -> None:
        """Delete every stored result (a read-only cache is left as it is, with a warning)."""
        opened = self._open()
        if opened is None:
            return
        con, can_write = opened
        try:
            if can_write:
                con.execute("DELETE FROM results")
            else:
                _warn(f"result cache {self.path} is read-only; not cleared")
        except sqlite3.DatabaseError as exc:
            self._drop()
            _warn(f"result cache {self.path}: clearing failed ({exc})")

    def __len__(self) -> int:
        opened = self._open()
        if opened is None:
            return 0
        con, _ = opened
        try:
            return int(con.execute("SELECT COUNT(*) FROM results").fetchone()[0])
        except sqlite3.DatabaseError:
            self._drop()
            raise

    def _rebuild(self) -> None:
        self._drop()
        try:
            self._remove_files()
            self._connect().close()
        except (sqlite3.Error, OSError) as exc:
            _warn(f"result cache {self.path} could not be rebuilt ({exc})")
