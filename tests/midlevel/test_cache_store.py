"""The in-memory store of the cache layer (:class:`midlevel.cache.MemoryStore`)."""

from midlevel.cache import MemoryStore


def test_memory_store_keeps_the_most_recently_used_per_kind():
    memory = MemoryStore({"world": 2, "problem": 1})
    memory.put("a", 1, "world")
    memory.put("b", 2, "world")
    memory.put("a", 3, "problem")  # kinds are kept apart
    assert memory.get("a", "world") == 1  # "a" is now the most recently used world
    memory.put("c", 4, "world")
    assert (memory.get("a", "world"), memory.get("b", "world"), memory.get("c", "world")) == (
        1,
        None,
        4,
    )
    memory.put("b", 5, "problem")
    assert (memory.get("a", "problem"), memory.get("b", "problem")) == (None, 5)
    assert len(memory) == 3


def test_memory_store_without_room_or_key_keeps_nothing():
    memory = MemoryStore({"world": 0}, default_limit=1)
    memory.put("a", 1, "world")
    memory.put(None, 2, "report")
    assert memory.get("a", "world") is None and memory.get(None, "report") is None
    memory.put("x", 1, "other")
    memory.put("y", 2, "other")  # a kind without a limit keeps default_limit
    assert (memory.get("x", "other"), memory.get("y", "other")) == (None, 2)
