"""The one caching layer: how results are keyed, versioned and stored.

Planning grasps for an object is the slow step of the mid-level tier, and the regrasp nodes,
placements, task plans, trajectories and validation reports above it depend only on their
inputs too, so results are stored under a key that hashes every input. The layer has three
parts, one module each:

* keying, :mod:`midlevel.cache.keys`: :func:`make_key` and the digests of grippers, grasp sets,
  robots and collision scenes that go into keys;
* versions, :mod:`midlevel.cache.versions`: the one table of versions
  (:data:`ALGORITHM_VERSIONS`), one entry per kind of cached result; :func:`make_key` puts the
  kind's version into its keys, so an entry of another version simply misses;
* storage: :class:`ResultCache` (:mod:`midlevel.cache.disk`, SQLite, shared by processes) and
  :class:`MemoryStore` (:mod:`midlevel.cache.store`, in this process), both behind the
  :class:`Store` interface (get and put by key and kind).

:mod:`midlevel.cache.planners` plans grasps and placements through the cache,
:mod:`midlevel.cache.collision_matrix` derives a robot's self-collision matrix through it. The mid-level is
the lowest tier that caches: :mod:`tamp` uses this layer, :mod:`lowlevel` never needs it.
"""

from midlevel.cache.collision_matrix import cached_collision_matrix, collision_matrix_key
from midlevel.cache.disk import (
    ENV_VAR,
    CacheWarning,
    ResultCache,
    cache_writable,
    default_cache_path,
)
from midlevel.cache.keys import (
    grasps_digest,
    grasps_key,
    gripper_digest,
    make_key,
    obstacles_digest,
    placements_key,
    regrasp_solver_key,
    robot_digest,
)
from midlevel.cache.planners import cached_plan_grasps, cached_plan_placements
from midlevel.cache.store import MemoryStore, Store
from midlevel.cache.versions import (
    ALGORITHM_VERSIONS,
    KIND_VERSIONS,
    SCHEMA_VERSION,
    algorithm_version,
    version,
)

__all__ = [
    "SCHEMA_VERSION",
    "ALGORITHM_VERSIONS",
    "KIND_VERSIONS",
    "algorithm_version",
    "version",
    "make_key",
    "gripper_digest",
    "grasps_digest",
    "robot_digest",
    "obstacles_digest",
    "grasps_key",
    "placements_key",
    "regrasp_solver_key",
    "ENV_VAR",
    "CacheWarning",
    "Store",
    "MemoryStore",
    "ResultCache",
    "cache_writable",
    "default_cache_path",
    "cached_plan_grasps",
    "cached_plan_placements",
    "cached_collision_matrix",
    "collision_matrix_key",
]
