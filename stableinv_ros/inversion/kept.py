"""Results kept across solves: the small newest-last caches of layouts, block maps,
block destinations and zero dynamics (the solver node's later requests reuse them)."""
from __future__ import annotations


def keep_newest(cache: dict, key, value, size: int) -> None:
    """Put ``value`` under ``key`` as the newest entry of ``cache`` (dicts keep their
    insertion order) and drop the oldest beyond ``size``."""
    cache.pop(key, None)
    cache[key] = value
    while len(cache) > size:
        cache.pop(next(iter(cache)))
