"""`BuildCache`: the LRU cache of built NLPs that the LGR and the ZOH planners share (one class, two caches)."""
from __future__ import annotations

import collections
import threading
from typing import Callable


class BuildCache:
    """LRU cache of built NLPs, shared by all planners of the process (thread safe); the build runs outside
    the lock (two threads may build the same key once each: the later one is kept)."""

    def __init__(self, size: int):
        self._items: collections.OrderedDict = collections.OrderedDict()
        self._lock = threading.Lock()
        self.size = size
        self.hits = self.misses = 0

    def get_or_build(self, key, build: Callable):
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                self.hits += 1
                return self._items[key]
        item = build()
        with self._lock:
            self.misses += 1
            self._items[key] = item
            while len(self._items) > self.size:
                self._items.popitem(last=False)
        return item

    def clear(self):
        with self._lock:
            self._items.clear()
