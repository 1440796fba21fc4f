"""A persistent result cache for grasp and placement planning (embedded SQLite).

Planning grasps for an object is the slow step of the mid-level tier and its result depends
only on its inputs, so results are stored under a key that hashes every input:

``sha256(kind, schema version, algorithm version, object digest, gripper name + geometry
digest, every field of the parameter dataclass, ...)``; placements also hash the grasp set and
the obstacle bodies (geometry and poses). The algorithm version (:data:`ALGORITHM_VERSIONS`) is
added by :func:`make_key` itself, so a result computed by older code is never served.

Values are dictionaries of numpy arrays serialised with :func:`numpy.savez` (no pickles) and
stored with a sha256 checksum. The database lives at
``platformdirs.user_cache_dir("reorient-tamp")/cache.sqlite``, or in the directory named by the
``REORIENT_CACHE_DIR`` environment variable, or wherever the caller says. A database that is
not one (garbage bytes), a row whose checksum fails or a schema-version mismatch is reported
with a one-line :class:`CacheWarning` and the cache is rebuilt; the cache never makes planning
fail. A cache that cannot be written (a read-only folder or database file) is read but neither
rebuilt nor deleted; writing is skipped with one warning. Several processes may share one
database (WAL journal, lock timeouts).
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import os
import sqlite3
import threading
import time
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType

import numpy as np

__all__ = [
    "SCHEMA_VERSION",
    "ALGORITHM_VERSIONS",
    "robot_digest",
    "algorithm_version",
    "cache_writable",
    "ENV_VAR",
    "CacheWarning",
    "ResultCache",
    "default_cache_path",
    "make_key",
    "gripper_digest",
    "grasps_digest",
    "obstacles_digest",
    "cached_plan_grasps",
    "cached_plan_placements",
]

#: Bumped whenever the layout of stored values changes; older databases are rebuilt.
SCHEMA_VERSION = 1

#: Version of the algorithm behind each kind of cached result; :func:`make_key` puts it into
#: every key, so entries written by another version are never served (they simply miss).
#: Bump a number in the same commit as any change that alters what that code returns for the
#: same inputs:
#:
#: * ``"grasps"``: :func:`midlevel.grasps.plan_grasps` (sampling, pad seating, friction-cone
#:   test, robustness under pose noise, hand rotations, hand collision, de-duplication) and the
#:   gripper models it uses;
#: * ``"placements"``: :func:`midlevel.placements.plan_placements` (stable facets, margins,
#:   drop probabilities, tipping angles, which placements hold, the MuJoCo drop test of
#:   :mod:`midlevel.droptest` (its :data:`~midlevel.droptest.DROP_VERSION`), grasp association
#:   against the table and obstacles);
#: * ``"regrasp-nodes"``: the offline part of :class:`midlevel.regrasp.RegraspSolver` (the
#:   grasps that survive hand collision, IK, the straight primitives and robot collision at
#:   each regrasp or goal node), including the IK and collision code of :mod:`lowlevel` it
#:   calls.
ALGORITHM_VERSIONS: Mapping[str, int] = MappingProxyType(
    {"grasps": 9, "placements": 6, "regrasp-nodes": 11}
)
#: Cache kinds (the first argument of :func:`make_key`) -> entry of :data:`ALGORITHM_VERSIONS`.
_KIND_ALGORITHM: Mapping[str, str] = MappingProxyType(
    {
        "grasps": "grasps",
        "placements": "placements",
        "regrasp-solver": "regrasp-nodes",
        "regrasp-nodes": "regrasp-nodes",
        "goal-node": "regrasp-nodes",
        "start-node": "regrasp-nodes",
    }
)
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
    import platformdirs

    return Path(platformdirs.user_cache_dir(_APP)) / _FILENAME


# --- keys ------------------------------------------------------------------------------------
_PLAIN = (str, int, bool, type(None))


def _jsonable(value):
    kind = type(value)
    if kind in _PLAIN:
        return value
    if kind is float:
        return value if math.isfinite(value) else repr(value)
    if kind is list or kind is tuple:
        kinds = set(map(type, value))
        if kinds <= {str, int, bool, float, type(None)} and (
            float not in kinds or all(math.isfinite(v) for v in value if type(v) is float)
        ):
            return list(value)  # plain scalars: as the general case below gives them
        return [_jsonable(v) for v in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return {"dtype": str(value.dtype), "shape": list(value.shape), "data": value.tolist()}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return repr(value)
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return repr(value)


def algorithm_version(kind: str, versions: Mapping[str, int] | None = None) -> object:
    """The algorithm version that goes into the keys of ``kind``: its entry of ``versions``
    (default :data:`ALGORITHM_VERSIONS`), or for a kind not listed in ``_KIND_ALGORITHM`` the
    whole table (so that bumping any version invalidates it too)."""
    table = ALGORITHM_VERSIONS if versions is None else versions
    family = _KIND_ALGORITHM.get(kind)
    if family is None:
        return dict(sorted(table.items()))
    return {family: int(table[family])}


def make_key(kind: str, **parts) -> str:
    """sha256 hex key of ``kind``, :data:`SCHEMA_VERSION`, the algorithm version of ``kind``
    (:func:`algorithm_version`) and the keyword ``parts`` (strings, numbers, arrays,
    dataclasses, mappings and sequences of them)."""
    payload = {
        "kind": kind,
        "schema": SCHEMA_VERSION,
        "algorithm": algorithm_version(kind),
        "parts": _jsonable(parts),
    }
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _hash_arrays(h, *arrays) -> None:
    for a in arrays:
        arr = np.ascontiguousarray(a)
        h.update(f"{arr.dtype.str}{arr.shape}".encode())
        h.update(arr.tobytes())


def gripper_digest(gripper) -> str:
    """sha256 hex digest of a :class:`~midlevel.gripper.Gripper`'s name and geometry (stroke,
    pads, mount and every part's mesh, pose and finger sign)."""
    h = hashlib.sha256()
    h.update(
        json.dumps(
            [
                gripper.name,
                float(gripper.max_width),
                float(gripper.min_width),
                float(gripper.finger_length),
                float(gripper.pad_width),
            ]
        ).encode()
    )
    _hash_arrays(h, np.asarray(gripper.T_mount_tcp, dtype=np.float64))
    for part in gripper.parts:
        h.update(f"{part.name}|{int(part.finger_sign)}|{bool(part.is_box)}".encode())
        _hash_arrays(
            h,
            np.asarray(part.vertices, dtype=np.float64),
            np.asarray(part.faces, dtype=np.int64),
            np.asarray(part.T_tcp_part_closed, dtype=np.float64),
        )
    return h.hexdigest()


def grasps_digest(grasps) -> str:
    """sha256 hex digest of a :class:`~midlevel.grasps.GraspSet` (all arrays, gripper, mu)."""
    h = hashlib.sha256()
    h.update(f"{grasps.gripper}|{float(grasps.mu)!r}".encode())
    _hash_arrays(
        h, grasps.T_object_tcp, grasps.widths, grasps.contacts, grasps.normals, grasps.quality,
        grasps.robustness,
    )  # fmt: skip
    return h.hexdigest()


#: Directions in which mesh obstacles are fingerprinted (6 axes and 8 diagonals).
_FINGERPRINT_DIRECTIONS = np.vstack(
    [
        np.eye(3),
        -np.eye(3),
        np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) / np.sqrt(3.0),
    ]
)


def robot_digest(robot) -> str:
    """sha256 hex digest of a :class:`~lowlevel.robot.Robot`: its URDF file, TCP frame, base
    pose, home configuration, joint limits and the geometry of a tool mounted on it."""
    h = hashlib.sha256()
    h.update(Path(robot.urdf_path).read_bytes())
    h.update(robot.tcp_frame.encode())
    for arr in (robot.T_world_base, robot.q_home, robot.q_lower, robot.q_upper):
        h.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
    for part in getattr(robot.tool, "parts", ()) if robot.tool is not None else ():
        h.update(np.ascontiguousarray(part.vertices, dtype=np.float64).tobytes())
        h.update(np.ascontiguousarray(part.T_flange_part, dtype=np.float64).tobytes())
    return h.hexdigest()


def obstacles_digest(obstacles) -> str:
    """sha256 hex digest of a :class:`~lowlevel.collision.CollisionScene`: for every body (by
    name) its name, geometry type, world pose and shape.

    Boxes, spheres and half-spaces are hashed by their parameters, mesh bodies added with their
    triangles (:meth:`~lowlevel.collision.CollisionScene.add_mesh`) by those. A bare fcl mesh
    does not expose its triangles, so it is fingerprinted by its support function in 14 directions
    (its extent along the axes and diagonals, to 1e-8 m): changing a mesh's size or outline
    changes the key, an edit that leaves all 14 extents unchanged (a hole drilled inside the
    outline) does not.
    """
    if obstacles is None or len(obstacles) == 0:
        return "none"
    from lowlevel.collision import geometry_support, halfspace_parameters

    h = hashlib.sha256()
    for name in obstacles.names:
        body = obstacles.body(name)
        geom = body.geometry
        h.update(f"{name}|{type(geom).__name__}".encode())
        _hash_arrays(h, np.round(np.asarray(body.T_world_body, dtype=np.float64), 12))
        hs = halfspace_parameters(geom)
        if getattr(body, "mesh", None) is not None:
            _hash_arrays(
                h,
                np.asarray(body.mesh[0], dtype=np.float64),
                np.asarray(body.mesh[1], dtype=np.int64),
            )
        elif hs is not None:
            _hash_arrays(h, np.round(hs[0], 12), np.round(np.array([hs[1]]), 12))
        elif hasattr(geom, "side"):
            _hash_arrays(h, np.round(np.asarray(geom.side, dtype=np.float64), 12))
        elif hasattr(geom, "radius") and not hasattr(geom, "lz"):
            _hash_arrays(h, np.round(np.array([float(geom.radius)]), 12))
        else:
            _hash_arrays(h, np.round(geometry_support(geom, _FINGERPRINT_DIRECTIONS), 8))
    return h.hexdigest()


# --- storage ---------------------------------------------------------------------------------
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
    """Named numpy-array bundles in an SQLite file, keyed by :func:`make_key` strings.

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
    def get(self, key: str) -> dict[str, np.ndarray] | None:
        """The arrays stored under ``key``, or ``None`` (miss, or a bad row, which is deleted
        after a warning unless the cache is read-only)."""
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


# --- cached planners -------------------------------------------------------------------------
def _grasps_from_arrays(a: Mapping[str, np.ndarray]):
    from midlevel.grasps import GRASP_ARRAYS, GraspSet

    return GraspSet(
        **{name: a[name] for name in GRASP_ARRAYS}, gripper=str(a["gripper"]), mu=float(a["mu"])
    )


def _grasps_to_arrays(grasps) -> dict[str, np.ndarray]:
    from midlevel.grasps import GRASP_ARRAYS

    return {
        **{name: getattr(grasps, name) for name in GRASP_ARRAYS},
        "gripper": np.array(grasps.gripper),
        "mu": np.array(grasps.mu),
    }


def _placements_to_arrays(placements) -> dict[str, np.ndarray]:
    ids = [np.asarray(p.grasp_ids, dtype=np.int64) for p in placements]
    normals = [np.full(3, np.nan) if p.facet_normal is None else p.facet_normal for p in placements]
    return {
        "T_world_object": np.stack([p.T_world_object for p in placements]).reshape(-1, 4, 4),
        "margin": np.array([p.margin for p in placements], dtype=np.float64),
        "drop_probability": np.array([p.drop_probability for p in placements], dtype=np.float64),
        "relative_margin": np.array([p.relative_margin for p in placements], dtype=np.float64),
        "fragility": np.array([p.fragility for p in placements], dtype=np.float64),
        "com_height": np.array([p.com_height for p in placements], dtype=np.float64),
        "tip_angle": np.array([p.tip_angle for p in placements], dtype=np.float64),
        "holds": np.array([p.holds for p in placements], dtype=bool),
        "why": np.array([p.why for p in placements], dtype=str),
        "drop_shift": np.array([p.drop_shift for p in placements], dtype=np.float64),
        "drop_tilt": np.array([p.drop_tilt for p in placements], dtype=np.float64),
        "facet_normal": np.array(normals, dtype=np.float64).reshape(-1, 3),
        "grasp_ids": np.concatenate(ids) if ids else np.zeros(0, dtype=np.int64),
        "offsets": np.cumsum([0] + [len(i) for i in ids]).astype(np.int64),
    }


def _placements_from_arrays(a: Mapping[str, np.ndarray]):
    from midlevel.placements import Placement

    out = []
    offsets = a["offsets"]
    for i in range(len(a["margin"])):
        n = a["facet_normal"][i]
        out.append(
            Placement(
                T_world_object=a["T_world_object"][i],
                margin=float(a["margin"][i]),
                grasp_ids=tuple(a["grasp_ids"][offsets[i] : offsets[i + 1]].tolist()),
                drop_probability=float(a["drop_probability"][i]),
                facet_normal=None if np.any(np.isnan(n)) else n,
                relative_margin=float(a["relative_margin"][i]),
                fragility=float(a["fragility"][i]),
                com_height=float(a["com_height"][i]),
                tip_angle=float(a["tip_angle"][i]),
                holds=bool(a["holds"][i]),
                why=str(a["why"][i]),
                drop_shift=float(a["drop_shift"][i]),
                drop_tilt=float(a["drop_tilt"][i]),
            )
        )
    return out


def _cached(cache, key, decode, label):
    """Decoded cached value or ``None``; a stored value that does not decode is dropped."""
    arrays = cache.get(key)
    if arrays is None:
        return None
    try:
        return decode(arrays)
    except Exception as exc:
        _warn(f"result cache {cache.path}: {label} entry {key[:12]} invalid ({exc}); recomputing")
        return None


def cached_plan_grasps(
    obj,
    gripper,
    params=None,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
):
    """:func:`midlevel.grasps.plan_grasps` through the cache.

    Returns:
        ``(GraspSet, hit)`` where ``hit`` says whether the result came from the cache.
    """
    from midlevel.grasps import GraspParams, plan_grasps

    params = GraspParams() if params is None else params
    if not use_cache:
        return plan_grasps(obj, gripper, params), False
    cache = ResultCache(cache_dir)
    key = make_key(
        "grasps", object=obj.digest, gripper=[gripper.name, gripper_digest(gripper)], params=params
    )
    grasps = _cached(cache, key, _grasps_from_arrays, "grasps")
    if grasps is not None:
        return grasps, True
    grasps = plan_grasps(obj, gripper, params)
    cache.put(key, _grasps_to_arrays(grasps), kind="grasps")
    return grasps, False


def cached_plan_placements(
    obj,
    grasps,
    gripper,
    obstacles=None,
    params=None,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
):
    """:func:`midlevel.placements.plan_placements` through the cache (the key also covers the
    grasp set and the obstacle bodies, see :func:`obstacles_digest`).

    Returns:
        ``(placements, hit)``.
    """
    from midlevel.droptest import DROP_VERSION
    from midlevel.placements import PlacementParams, plan_placements

    params = PlacementParams() if params is None else params
    if not use_cache:
        return plan_placements(obj, grasps, gripper, obstacles, params), False
    cache = ResultCache(cache_dir)
    key = make_key(
        "placements",
        object=obj.digest,
        gripper=[gripper.name, gripper_digest(gripper)],
        grasps=grasps_digest(grasps),
        obstacles=obstacles_digest(obstacles),
        params=params,
        drop_test=DROP_VERSION,
    )
    placements = _cached(cache, key, _placements_from_arrays, "placements")
    if placements is not None:
        return placements, True
    placements = plan_placements(obj, grasps, gripper, obstacles, params)
    cache.put(key, _placements_to_arrays(placements), kind="placements")
    return placements, False
