"""``paused()``: CPython's cyclic garbage collector off for the duration of a phase.

The front end's phases (parsing, checking, building the IR) allocate many small
objects that all stay alive and form no cycles; CPython's generational
collections then rescan the growing heap again and again, and a phase gets
slower per item the larger its input (measured on 10,000 duplicate
declarations: parsing 5.3 s with the collector running, 2.9 s paused).  The
collector's previous state is restored afterwards, also when the phase raises.
"""

from __future__ import annotations

import gc
from contextlib import contextmanager
from typing import Iterator

__all__ = ["paused"]


@contextmanager
def paused() -> Iterator[None]:
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()
