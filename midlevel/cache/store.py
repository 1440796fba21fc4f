"""Where cached results are kept: the stores' one small interface (:class:`Store`: get and put
by key and kind) and the in-memory store (:class:`MemoryStore`).

The persistent store is :class:`midlevel.cache.disk.ResultCache` (numpy-array bundles in
SQLite, shared by processes); :class:`MemoryStore` keeps any Python value in this process (the
planning service's workers keep parsed problems, worlds and validation reports in one, the drop
test its verdicts), least recently used first out, with a limit per kind.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping
from typing import Protocol

__all__ = ["Store", "MemoryStore"]


class Store(Protocol):
    """A store of cached results: values by key (of :func:`~midlevel.cache.keys.make_key` or
    another digest of every input) and kind (a name of the kind of result)."""

    def get(self, key: str, kind: str = "") -> object | None:
        """The value kept under ``key``, or ``None``."""
        ...

    def put(self, key: str, value: object, kind: str = "") -> None:
        """Keep ``value`` under ``key`` (replacing any previous one)."""
        ...


class MemoryStore:
    """Values of any type kept in this process, per kind the ``limits[kind]`` most recently used
    (a kind without a limit keeps ``default_limit``; a limit below 1 keeps nothing).

    A key of ``None`` (an input that could not be read, so no key) is never kept: :meth:`get`
    misses and :meth:`put` does nothing.

    >>> memory = MemoryStore({"world": 1})
    >>> memory.put("a", 1, "world"); memory.put("b", 2, "world")
    >>> memory.get("a", "world"), memory.get("b", "world")
    (None, 2)
    """

    def __init__(self, limits: Mapping[str, int] | None = None, default_limit: int = 64) -> None:
        self.limits = dict(limits or {})
        self.default_limit = int(default_limit)
        self._kinds: dict[str, OrderedDict[str, object]] = {}

    def limit(self, kind: str) -> int:
        """How many values of ``kind`` are kept at most."""
        return int(self.limits.get(kind, self.default_limit))

    def get(self, key: str | None, kind: str = "") -> object | None:
        """The value kept under ``key`` for ``kind`` (now the most recently used), or ``None``."""
        memo = self._kinds.get(kind)
        if key is None or memo is None or key not in memo:
            return None
        memo.move_to_end(key)
        return memo[key]

    def put(self, key: str | None, value: object, kind: str = "") -> None:
        """Keep ``value`` under ``key`` for ``kind``, dropping the least recently used value of
        ``kind`` beyond its limit."""
        limit = self.limit(kind)
        if key is None or limit < 1:
            return
        memo = self._kinds.setdefault(kind, OrderedDict())
        memo[key] = value
        memo.move_to_end(key)
        while len(memo) > limit:
            memo.popitem(last=False)

    def __len__(self) -> int:
        return sum(len(memo) for memo in self._kinds.values())
