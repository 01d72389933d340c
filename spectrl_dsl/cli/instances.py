"""Instance ranges as the command line writes them: ``0..7``, ``0,2,4..6``, ``8..``.

Used by ``spectrl`` (run, eval, render) and ``spectrl plot``; a module of its own so that
neither command module imports the other.
"""

from __future__ import annotations

import re

from ..catalog import MAX_INSTANCE_INDEX

__all__ = ["Ranges", "parse_instances"]

Ranges = tuple[tuple[int, "int | None"], ...]

_ITEM = re.compile(r"^\s*(\d+)\s*(?:(\.\.)\s*(\d+)?)?\s*$")


def parse_instances(text: str) -> Ranges:
    """``"0..7"``, ``"0,2,4..6"``, ``"8.."`` -> inclusive ``(start, stop)`` ranges (``None``: open).

    Indices lie in ``0..MAX_INSTANCE_INDEX``. Raises ``ValueError`` with a
    message fit for the user.
    """
    if not text or not text.strip():
        raise ValueError("no instances given; write e.g. 0..7, 0,2,4..6 or 8..")
    ranges = []
    for item in text.split(","):
        match = _ITEM.match(item)
        if not match:
            stripped = item.strip()
            if stripped.startswith("-") or re.match(r"^-?\d+\s*\.\.\s*-", stripped):
                raise ValueError(f"{stripped!r}: instance indices are integers >= 0")
            raise ValueError(f"{stripped!r} is not an instance or a range "
                             "(write e.g. 3, 0..7 or 8..)")
        for digits in (match.group(1), match.group(3)):
            if digits is not None and (len(digits) > 12 or int(digits) > MAX_INSTANCE_INDEX):
                raise ValueError(f"instance {digits[:20]}{'...' if len(digits) > 20 else ''} is "
                                 f"out of range: instance indices are at most {MAX_INSTANCE_INDEX}")
        start = int(match.group(1))
        if match.group(2) is None:
            ranges.append((start, start))
        elif match.group(3) is None:
            ranges.append((start, None))
        else:
            stop = int(match.group(3))
            if stop < start:
                raise ValueError(f"{item.strip()!r} is empty: the range ends before it starts "
                                 f"(ranges are inclusive: {stop}..{start}?)")
            ranges.append((start, stop))
    return tuple(ranges)
