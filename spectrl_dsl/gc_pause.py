"""``paused()``: CPython's cyclic garbage collector off for the duration of a phase.

The front end's phases (parsing, checking, building the IR) allocate many small
objects that all stay alive and form no cycles; CPython's generational
collections then rescan the growing heap again and again, and a phase gets
slower per item the larger its input (measured on 10,000 duplicate
declarations: parsing 5.3 s with the collector running, 2.9 s paused).  The
collector's previous state is restored afterwards, also when the phase raises.

Pausing alone only defers that cost: the first allocation after the phase
starts a young collection over everything the phase left alive, and those
objects are rescanned again in each older generation (70,000 declarations: about
0.45 s of collections after a 1.1 s parse).  So a phase that leaves at least
``FREEZE_AFTER`` new tracked objects ends with ``gc.freeze()``: every object alive
at that moment moves to the permanent generation, which collections never scan.
Those objects are still freed by reference counting as usual; only a reference
cycle among them that becomes garbage later is not collected (the ASTs, IRs and
diagnostics frozen here form none).  Small inputs (every example, the tests'
generated specs) stay below the threshold and change nothing.
"""

from __future__ import annotations

import gc
from contextlib import contextmanager
from typing import Iterator

__all__ = ["paused", "FREEZE_AFTER"]

#: Net new tracked objects (``gc.get_count()[0]``) after which a phase freezes the heap.
FREEZE_AFTER = 200_000


@contextmanager
def paused() -> Iterator[None]:
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if gc.get_count()[0] >= FREEZE_AFTER:
            gc.freeze()
        if enabled:
            gc.enable()
