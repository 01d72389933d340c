"""``spectrlc explain CODE``: a code's entry of the diagnostics catalogue, docs/diagnostics.md.

The catalogue ships inside the wheel as ``spectrl_dsl/docs/diagnostics.md`` (pyproject's
force-include, like the grammar) and is read from the checkout otherwise. An entry is
its ``### CODE: title`` section (up to the next heading), or, for a code catalogued only as
a row of a table (the defensive E6xx), that row.
"""

from __future__ import annotations

import functools
import re
from importlib import resources
from pathlib import Path

__all__ = ["catalogue_text", "explain", "catalogued_codes"]

_CATALOGUE = "diagnostics.md"
_CODE = re.compile(r"^[Ee]\d{3}$")


def _locations() -> list:
    places = []
    try:  # installed wheel: spectrl_dsl/docs/diagnostics.md
        places.append(resources.files("spectrl_dsl") / "docs" / _CATALOGUE)
    except (ModuleNotFoundError, TypeError):  # pragma: no cover
        pass
    places.append(Path(__file__).resolve().parents[1] / "docs" / _CATALOGUE)  # checkout
    return places


@functools.lru_cache(maxsize=1)
def catalogue_text() -> str:
    """The text of docs/diagnostics.md, from the installed package or the checkout."""
    for place in _locations():
        try:
            if place.is_file():
                return place.read_text(encoding="utf-8")
        except OSError:  # pragma: no cover
            continue
    raise FileNotFoundError("the diagnostics catalogue (docs/diagnostics.md) is not installed")


def catalogued_codes() -> list[str]:
    """Every code with a section or a table row, sorted."""
    text = catalogue_text()
    codes = set(re.findall(r"^### (E\d{3})\b", text, flags=re.M))
    codes |= set(re.findall(r"^\| (E\d{3}) \|", text, flags=re.M))
    return sorted(codes)


def explain(code: str) -> str | None:
    """The catalogue's entry for ``code`` (``E103`` or ``e103``), or None if it has none."""
    code = code.strip().upper()
    if not _CODE.match(code):
        return None
    text = catalogue_text()
    lines = text.splitlines()
    for k, line in enumerate(lines):
        if re.match(rf"^### {code}\b", line):
            # A heading inside a fenced block (``# comment`` in a spec) is no heading.
            j, fenced = k + 1, False
            while j < len(lines):
                if lines[j].startswith("```"):
                    fenced = not fenced
                elif not fenced and lines[j].startswith("#"):
                    break
                j += 1
            end = j
            return "\n".join(lines[k:end]).strip() + "\n"
    for line in lines:
        row = re.match(rf"^\| {code} \| (.*) \|$", line)
        if row:
            return f"### {code}\n\n{row.group(1).strip()}\n"
    return None
