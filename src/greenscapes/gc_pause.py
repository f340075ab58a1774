"""A context without Python's cyclic garbage collector, for building large acyclic documents."""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def paused_gc() -> Iterator[None]:
    """Run the block with the cyclic collector off, restored after (reference counting still frees
    everything acyclic at once).

    Building a document of ~10⁵ new lists and dicts (a district's CityJSON, GeoJSON, inventory)
    triggers the collector's full passes over every object the process holds; a batch's client
    and workers hold ~3·10⁵ (the district's features): central Helsinki's CityJSON took 0.30 s
    with the collector and 0.11 s without. Use it only where the block creates no reference
    cycles to reclaim.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()
